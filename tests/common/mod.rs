//! Helpers shared by the integration tests.
#![allow(dead_code)]

use ffsweep::model::{urdf, RobotModel};
use ffsweep::sim::metrics::RunMetrics;
use ffsweep::sim::scenario::{ControllerKind, Scenario};
use ffsweep::sim::Simulation;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The shipped paper scenario and its model.
pub fn paper() -> (Arc<RobotModel>, Scenario) {
    let scenario = Scenario::load(&root().join("sweeps/paper.toml")).expect("paper.toml loads");
    let model = urdf::load(&scenario.robot.urdf).expect("URDF loads");
    (Arc::new(model), scenario)
}

pub fn model() -> Arc<RobotModel> {
    Arc::new(urdf::load(&root().join("sweeps/paper_arm.urdf")).unwrap())
}

/// The default scenario with the repository's URDF.
pub fn default_scenario() -> Scenario {
    let mut s = Scenario::default();
    s.resolve_paths(&root().join("sweeps"));
    s
}

pub fn run(model: &Arc<RobotModel>, scenario: &Scenario, kind: ControllerKind) -> RunMetrics {
    Simulation::new(model, scenario, kind)
        .expect("instance builds")
        .run(None)
}

/// |a - b| / max(|b|, floor).
pub fn relative_difference(a: f64, b: f64, floor: f64) -> f64 {
    (a - b).abs() / b.abs().max(floor)
}

pub fn exists(p: &Path) -> bool {
    p.exists()
}
