//! The commands behind the CLI, as library functions (so tests can call them too).

use crate::error::{Error, InputError, InputErrors};
use crate::model::{urdf, RobotModel};
use crate::sim::metrics::RunMetrics;
use crate::sim::scenario::{ControllerKind, Scenario};
use crate::sim::trace::Trace;
use crate::sim::Simulation;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// A scenario with its robot model loaded.
pub struct Loaded {
    pub scenario: Scenario,
    pub model: Arc<RobotModel>,
    pub file: String,
}

/// Load a scenario file and its URDF, with every problem as an input error.
pub fn load(path: &Path) -> Result<Loaded, Error> {
    let scenario = Scenario::load(path)?;
    let model = urdf::load(&scenario.robot.urdf).map_err(|e| {
        Error::Input(InputErrors(vec![InputError {
            file: e.file.clone(),
            line: e.line.map(|l| l as usize),
            column: None,
            key: None,
            message: format!("{} (robot.urdf in {})", e.message, path.display()),
        }]))
    })?;
    Ok(Loaded {
        scenario,
        model: Arc::new(model),
        file: path.display().to_string(),
    })
}

/// Build one instance, mapping a setup problem to an input error naming the file.
pub fn instance(
    loaded: &Loaded,
    scenario: &Scenario,
    kind: ControllerKind,
) -> Result<Simulation, Error> {
    Simulation::new(&loaded.model, scenario, kind)
        .map_err(|e| Error::input(&loaded.file, Some(&e.key), e.message))
}

/// `ffsweep run`: every controller of the scenario, traces and metrics.
pub fn run(path: &Path, out: Option<&Path>) -> Result<(), Error> {
    let loaded = load(path)?;
    let scenario = &loaded.scenario;
    let name = scenario.run.name.clone().unwrap_or_else(|| {
        path.file_stem()
            .map_or("run".into(), |s| s.to_string_lossy().into_owned())
    });
    let out: PathBuf = out.map_or_else(|| PathBuf::from("results").join(&name), Path::to_path_buf);
    std::fs::create_dir_all(&out).map_err(|e| {
        Error::input(
            out.display().to_string(),
            None,
            format!("cannot create the output folder: {e}"),
        )
    })?;
    let mut results: Vec<(ControllerKind, RunMetrics, Trace, f64)> = Vec::new();
    for &kind in &scenario.run.controllers {
        let mut sim = instance(&loaded, scenario, kind)?;
        let mut trace = Trace::new(
            scenario.run.trace_rate,
            scenario.integrator.dt,
            loaded.model.n_revolute,
        );
        let start = Instant::now();
        let metrics = sim.run(Some(&mut trace));
        let seconds = start.elapsed().as_secs_f64();
        eprintln!(
            "{}: {} steps in {:.2} s ({:.2} us/step), status {}",
            kind.name(),
            metrics.steps,
            seconds,
            seconds / metrics.steps.max(1) as f64 * 1e6,
            metrics.status.name()
        );
        results.push((kind, metrics, trace, seconds));
    }
    for (kind, m, _, _) in &results {
        println!("== {}", kind.name());
        for c in m.columns(loaded.model.n_revolute) {
            println!("{:32} {:?}", c.name, c.value);
        }
    }
    Ok(())
}

/// `ffsweep bench`: microseconds per step, one thread, per controller.
pub fn bench(path: Option<&Path>, steps: u64) -> Result<(), Error> {
    let default = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/sweeps/paper.toml"));
    let loaded = load(path.unwrap_or(&default))?;
    for kind in ControllerKind::all() {
        let mut sim = instance(&loaded, &loaded.scenario, kind)?;
        sim.total_steps = u64::MAX;
        for _ in 0..1000 {
            sim.step();
        }
        let start = Instant::now();
        for _ in 0..steps {
            sim.step();
        }
        let us = start.elapsed().as_secs_f64() / steps as f64 * 1e6;
        println!("{:12} {:8.3} us/step", kind.name(), us);
    }
    Ok(())
}
