//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod process;
pub mod stages;

use ffsweep::model::{urdf, RobotModel};
use ffsweep::sim::metrics::RunMetrics;
use ffsweep::sim::scenario::{ControllerKind, Scenario};
use ffsweep::sim::Simulation;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Copy the plain files of folder `from` into `to` (created), not its subfolders.
pub fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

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

/// The paper's URDF changed into another arm of `revolute` joints (6 to the maximum): a rotated
/// joint frame and an oblique axis, then joint 7 removed (6) or joints 8, 9, ... added (short
/// light links, axes y, x, z in turn), so that nothing of the paper's robot is assumed.
pub fn arm_urdf(revolute: usize) -> String {
    let text = std::fs::read_to_string(root().join("sweeps/paper_arm.urdf")).unwrap();
    let mut text = text
        .replacen(
            "<origin xyz=\"0 0 0.6\" rpy=\"0 0 0\"/>",
            "<origin xyz=\"0 0.01 0.6\" rpy=\"0.1 -0.2 0.3\"/>",
            1,
        )
        .replacen("<axis xyz=\"0 0 1\"/>", "<axis xyz=\"0.6 0 0.8\"/>", 2);
    let joint7 = text.find("<joint name=\"joint7\"").unwrap();
    let slider = text.find("<joint name=\"slider\"").unwrap();
    let last = if revolute == 6 {
        text.replace_range(joint7..slider, "");
        "link6".to_string()
    } else {
        let mut extra = String::new();
        for j in 8..=revolute {
            let axis = ["0 1 0", "1 0 0", "0 0 1"][(j - 8) % 3];
            extra.push_str(&format!(
                "  <joint name=\"joint{j}\" type=\"revolute\">\n    <parent link=\"link{p}\"/>\n    <child link=\"link{j}\"/>\n    <origin xyz=\"0 0 0.1\" rpy=\"0 0 0\"/>\n    <axis xyz=\"{axis}\"/>\n    <limit lower=\"-6.2832\" upper=\"6.2832\" effort=\"100\" velocity=\"10\"/>\n  </joint>\n  <link name=\"link{j}\">\n    <inertial>\n      <origin xyz=\"0 0 0.05\" rpy=\"0 0 0\"/>\n      <mass value=\"0.3\"/>\n      <inertia ixx=\"2e-4\" ixy=\"0\" ixz=\"0\" iyy=\"{iyy}\" iyz=\"0\" izz=\"{izz}\"/>\n    </inertial>\n  </link>\n",
                p = j - 1,
                iyy = if j % 2 == 0 { "2e-4" } else { "1e-4" },
                izz = if j % 2 == 0 { "1e-4" } else { "2e-4" },
            ));
        }
        text.insert_str(slider, &extra);
        format!("link{}", revolute.max(7))
    };
    text.replace(
        "<parent link=\"link7\"/>\n    <child link=\"end_effector\"/>",
        &format!("<parent link=\"{last}\"/>\n    <child link=\"end_effector\"/>"),
    )
}

/// Initial joint angles [deg] for [`arm_urdf`]: the paper's pose, then 20, -15, 10, ... for
/// the added joints.
pub fn arm_angles(revolute: usize) -> Vec<f64> {
    let paper = [10.0, -57.0, -7.0, -72.0, 7.0, 65.0, 0.0];
    (0..revolute)
        .map(|k| {
            if k < paper.len() {
                paper[k]
            } else {
                [20.0, -15.0, 10.0][(k - paper.len()) % 3]
            }
        })
        .collect()
}

/// A small deterministic generator (xorshift64*), so that the instances are the same on every run.
pub struct Rng(pub u64);

impl Rng {
    /// The next draw, uniform on [0, 1) (not an iterator: the stream never ends).
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }

    pub fn log_range(&mut self, lo: f64, hi: f64) -> f64 {
        (lo.ln() + (hi.ln() - lo.ln()) * self.next()).exp()
    }

    /// A value in [lo, hi] that f32 holds exactly.
    pub fn f32_range(&mut self, lo: f64, hi: f64) -> f32 {
        self.range(lo, hi) as f32
    }

    pub fn chance(&mut self, p: f64) -> bool {
        self.next() < p
    }

    pub fn word(&mut self) -> u64 {
        (self.next() * (1u64 << 53) as f64) as u64 ^ ((self.next() * 65536.0) as u64) << 48
    }
}
