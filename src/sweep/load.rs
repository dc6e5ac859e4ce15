//! Loading a sweep: its config (validated against the robot model) and the model itself.

use super::config::{ModelFacts, SweepConfig};
use crate::error::{Error, InputErrors};
use crate::inputs::{load_model, Source};
use crate::model::RobotModel;
use crate::sim::metrics::CellValue;
use crate::sim::scenario::Scenario;
use std::path::Path;
use std::sync::Arc;

/// A loaded sweep: config, model, the URDF text (hashed into the manifest).
pub struct LoadedSweep {
    pub config: SweepConfig,
    pub model: Arc<RobotModel>,
    pub urdf_text: String,
}

/// The metric columns of the runs table for a model of `n_revolute` joints (every column of
/// the one schema that is not text), in order.
pub fn metric_columns(n_revolute: usize) -> Vec<String> {
    crate::backend::cpu::invalid(String::new())
        .columns(n_revolute)
        .into_iter()
        .filter(|c| !matches!(c.value, CellValue::Text(_)))
        .map(|c| c.name)
        .collect()
}

/// What a sweep config needs of the robot model of `scenario` (read from its URDF).
pub fn model_facts(scenario: &Scenario, asked: &Source) -> Result<ModelFacts, InputErrors> {
    let (model, _) = load_model(&scenario.robot.urdf, asked)?;
    Ok(ModelFacts {
        n_revolute: model.n_revolute,
        metrics: metric_columns(model.n_revolute),
        model: Some(std::sync::Arc::new(model)),
    })
}

/// Refuse a base scenario that no instance could start from: set up under each of
/// `controllers` on `model` (the checks that need the model: joint counts, torque limits per
/// joint, link keys, triggers that cannot fire), a problem is an input error of `file`, at its
/// line where the key is among the overrides (`[scenario.*]` of `text`).
pub fn probe_setup(
    file: &Path,
    text: &str,
    base: &Scenario,
    controllers: &[crate::sim::scenario::ControllerKind],
    model: &Arc<RobotModel>,
) -> Result<(), Error> {
    for &kind in controllers {
        if let Err(e) = crate::sim::Simulation::new(model, base, kind) {
            let key = format!("scenario.{}", e.key);
            return Err(
                if crate::error::locate_key(text, &key).is_some() || e.key.is_empty() {
                    Error::input_in(file.display().to_string(), text, &key, e.message)
                } else {
                    Error::input(
                        file.display().to_string(),
                        Some(&e.key),
                        format!("in the base scenario: {}", e.message),
                    )
                },
            );
        }
    }
    Ok(())
}

/// Load and validate a sweep config and its robot model.
pub fn load_sweep(path: &Path) -> Result<LoadedSweep, Error> {
    let config = SweepConfig::load(path, &model_facts)?;
    let (model, urdf_text) = load_model(&config.base.robot.urdf, &config.urdf_source)?;
    let model = Arc::new(model);
    probe_setup(
        path,
        &config.text,
        &config.base,
        &config.controllers,
        &model,
    )?;
    Ok(LoadedSweep {
        config,
        model,
        urdf_text,
    })
}
