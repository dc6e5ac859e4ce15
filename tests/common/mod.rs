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

/// A fresh, empty folder under the system temp dir, unique to this test process.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ffsweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Every cell of a table as text, floats as their bits (NaN equals NaN, -0 differs from +0),
/// row by row: for row-for-row equality of two tables.
pub fn cells(df: &polars::prelude::DataFrame) -> Vec<Vec<String>> {
    use polars::prelude::DataType;
    let mut rows = vec![Vec::new(); df.height()];
    for c in df.columns() {
        let s = c.as_materialized_series();
        for (i, row) in rows.iter_mut().enumerate() {
            let v = s.get(i).unwrap();
            let text = match s.dtype() {
                DataType::Float64 => format!("{:016x}", v.extract::<f64>().unwrap().to_bits()),
                _ => format!("{v}"),
            };
            row.push(format!("{}={text}", c.name()));
        }
    }
    rows
}

/// The cells of `dir/runs.parquet`.
pub fn table(dir: &Path) -> Vec<Vec<String>> {
    cells(&ffsweep::output::parquet::read_table(&dir.join("runs.parquet")).unwrap())
}
