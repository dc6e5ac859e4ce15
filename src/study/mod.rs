//! Design studies on the physics: `ffsweep optimize` (each controller's parameters optimised
//! over dispersed replicates, with constraints, one generation per batch on a backend) and
//! `ffsweep sensitivity` (Sobol indices or Morris screening of metrics over factors). They sit
//! beside the sweep engine: they make instances, run them on the same [`Backend`]
//! (crate::backend::Backend), read metric rows, and store them in the same chunked, resumable
//! way; the algorithms themselves are in [`crate::search`].

pub mod config;
pub mod evaluate;
pub mod optimize;
pub mod report;
pub mod sensitivity;
pub mod store;

use crate::backend::Backend;
use crate::error::{Error, InputError, InputErrors};
use crate::model::{urdf, RobotModel};
use crate::sim::scenario::Scenario;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The robot model of a study's base scenario and the URDF's text (hashed into the folder's
/// identity).
pub fn load_model(base: &Scenario) -> Result<(Arc<RobotModel>, String), Error> {
    let path = &base.robot.urdf;
    let text = std::fs::read_to_string(path).map_err(|e| {
        Error::input(
            path.display().to_string(),
            Some("robot.urdf"),
            format!("cannot read the robot model: {e}"),
        )
    })?;
    let model = urdf::parse(&text, &path.display().to_string()).map_err(|e| {
        Error::Input(InputErrors(vec![InputError {
            file: e.file.clone(),
            line: e.line.map(|l| l as usize),
            column: None,
            key: None,
            message: e.message.clone(),
        }]))
    })?;
    Ok((Arc::new(model), text))
}

/// The metric names a study may use, for the model of a scenario (the table's numeric and
/// boolean columns); given by the caller so that the config loader needs no model.
pub type MetricNames = dyn Fn(&Scenario) -> Result<Vec<String>, InputErrors>;

/// `ffsweep optimize`: load and validate `config`, run (or resume) it on `backend` into `out`
/// (None: results/NAME), write its outputs; returns summary.md's text.
pub fn run_optimize(
    config: &Path,
    out: Option<&Path>,
    budget: Option<u64>,
    restart: bool,
    backend: &dyn Backend,
    metrics: &MetricNames,
) -> Result<String, Error> {
    let config = config::OptimizeConfig::load(config, metrics)?;
    let (model, urdf_text) = load_model(&config.base)?;
    let out = out.map_or_else(
        || PathBuf::from("results").join(&config.name),
        Path::to_path_buf,
    );
    let store = optimize::store_for(&config, &urdf_text, &out, restart)?;
    eprintln!(
        "optimize {}: {} on {}, controllers {}, {} replicates per candidate, budget {} evaluations each",
        config.name,
        config.algorithm.name(),
        backend.name(),
        config
            .controllers()
            .iter()
            .map(|c| c.name())
            .collect::<Vec<_>>()
            .join(", "),
        config.file.optimize.replicates,
        budget.unwrap_or(config.file.optimize.budget)
    );
    let outcome = optimize::optimize(
        &config,
        &model,
        backend,
        &store,
        &optimize::OptimizeOptions {
            budget,
            progress: true,
        },
    )?;
    let text = report::write_outputs(&config, &outcome, &store)?;
    eprintln!("wrote {}", out.display());
    Ok(text)
}

/// `ffsweep sensitivity`: load and validate `config`, run (or resume) its design on `backend`
/// into `out` (None: results/NAME), write its outputs; returns summary.md's text.
pub fn run_sensitivity(
    config: &Path,
    out: Option<&Path>,
    restart: bool,
    backend: &dyn Backend,
    metrics: &MetricNames,
) -> Result<String, Error> {
    let config = config::SensitivityConfig::load(config, metrics)?;
    let (model, urdf_text) = load_model(&config.base)?;
    let out = out.map_or_else(
        || PathBuf::from("results").join(&config.name),
        Path::to_path_buf,
    );
    let store = sensitivity::store_for(&config, &urdf_text, &out, restart)?;
    eprintln!(
        "sensitivity {}: {} instances on {}",
        config.name,
        sensitivity::instance_count(&config),
        backend.name()
    );
    let options = sensitivity::SensitivityOptions {
        out: out.clone(),
        restart,
        progress: true,
    };
    let stats = sensitivity::run(&config, &model, backend, &store, &options)?;
    let text = sensitivity::write_outputs(&config, &store, &stats)?;
    eprintln!("wrote {}", out.display());
    Ok(text)
}
