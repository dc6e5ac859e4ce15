//! Loading a sweep: its config (validated against the robot model) and the model itself.

use super::config::{ModelFacts, ModelProbe, SweepConfig, MAX_TOTAL_STEPS};
use super::design;
use crate::error::{locate_key, Error, InputError, InputErrors};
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

// The entry points of a sweep config live here, above both the config and the design: the
// config validates what the file says, the design makes the instances, and the last check
// (the instance-steps in all) needs both.
impl SweepConfig {
    /// Load and validate a sweep file; `model` reads the robot model of the base scenario.
    pub fn load(path: &Path, model: ModelProbe) -> Result<SweepConfig, InputErrors> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            InputErrors::cannot_read(path.display().to_string(), "the sweep file", &e)
        })?;
        Self::from_text(&text, path, model)
    }

    /// Validate a sweep file's text: every problem of the file at once (unknown keys, wrong
    /// types, bad ranges, values outside a parameter's domain, limits), each naming the file,
    /// the line and the key.
    pub fn from_text(
        text: &str,
        path: &Path,
        model: ModelProbe,
    ) -> Result<SweepConfig, InputErrors> {
        let config = Self::validate_text(text, path, model)?;
        let total = design::total_steps_estimate(&config);
        if total > MAX_TOTAL_STEPS {
            let line = locate_key(text, "sweep").map(|(l, _)| l);
            return Err(InputErrors(vec![InputError {
                file: path.display().to_string(),
                line,
                column: line.map(|_| 1),
                key: Some("sweep".to_string()),
                message: format!("the sweep runs about {total:.3e} instance-steps in all; expected at most {MAX_TOTAL_STEPS:.0e}"),
            }]));
        }
        Ok(config)
    }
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
