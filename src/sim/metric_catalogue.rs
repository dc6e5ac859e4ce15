//! Every column of the runs table, declared once: its name, unit, human name, meaning, shape
//! (one value, one per revolute joint, one per axis of I, one per schedule phase) and how to
//! read it from a [`RunMetrics`]. The table's schema ([`RunMetrics::columns`]), the figures'
//! labels ([`crate::output::labels::metric_name`]) and the reference in `docs/metrics.md`
//! ([`markdown`], held by a test) follow from [`METRICS`].
//!
//! How `ffsweep check` judges its GPU values against the CPU's follows from the entry's
//! [`GpuComparison`] (its family and budget, SPEC section 9).
//!
//! A metric computed from what the run already accumulates (a derived metric) is one entry
//! here. One that needs a new accumulation adds its field, its CPU step and its GPU fields and
//! readback in `metrics.rs` (`device_metrics!`, from which the GPU's buffer struct on both
//! sides follows) and its GPU step in `shaders/metrics.wgsl`.

use super::metrics::{CellValue, RunMetrics};
use crate::sim::scenario::MAX_PHASES;

/// How many columns one entry has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// One column.
    One,
    /// One per revolute joint: `{}` in the name and the human name is the joint's number (1-).
    PerJoint,
    /// One per axis of I: `{}` is x, y, z.
    PerAxis,
    /// One per schedule phase: `{}` is the phase's number (1-).
    PerPhase,
}

/// One entry of the runs table.
pub struct MetricSpec {
    /// The column's name (with `{}` for the index where the shape has one; the unit's suffix
    /// last).
    pub column: &'static str,
    /// Its unit ("" for counts, flags, ratios and text).
    pub unit: &'static str,
    /// Its human name for figures (with `{}` as in `column`).
    pub label: &'static str,
    /// What it means, for the reference.
    pub meaning: &'static str,
    pub shape: Shape,
    /// Its value in a row: the metrics, the index (joint, axis or phase; 0-based), and the
    /// model's number of revolute joints.
    pub value: fn(&RunMetrics, usize, usize) -> CellValue,
    /// How `ffsweep check` and the equivalence tests compare its GPU value with the CPU's
    /// (None: not compared, e.g. an identity, a text, or a figure derived from compared ones).
    pub gpu: Option<GpuComparison>,
}

/// The comparison of an entry's GPU values with its CPU values (SPEC section 9): each value's
/// relative difference |gpu - cpu| / max(|cpu|, floor), the floor [`FLOOR`] of the largest
/// |cpu| of its family over the compared instances.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GpuComparison {
    /// The family it is compared in: every column of the entries of one family name shares
    /// one floor (all joints' peak torques, all three base-rate components).
    pub family: &'static str,
    /// The largest relative difference allowed (None: reported, not judged).
    pub budget: Option<f64>,
}

/// The floor of a GPU comparison's denominator, relative to its family's largest value.
pub const FLOOR: f64 = 1e-4;

fn float(x: f64) -> CellValue {
    CellValue::Float(x)
}

/// The runs table's metric columns, in table order.
pub const METRICS: &[MetricSpec] = &[
    MetricSpec {
        column: "status",
        unit: "",
        label: "Status",
        meaning: "how the run ended: `ok`, `stroke_limit` (ran to the end; the slider reached an end stop), `diverged`, `singular` (the GJM's condition number passed its bound), `invalid` (not run: its parameters make no valid scenario)",
        shape: Shape::One,
        value: |m, _, _| CellValue::Text(m.status.name().into()),
        gpu: None,
    },
    MetricSpec {
        column: "failure",
        unit: "",
        label: "Why the run stopped",
        meaning: "the reason a run stopped early or was not run (empty otherwise)",
        shape: Shape::One,
        value: |m, _, _| CellValue::Text(m.failure.clone()),
        gpu: None,
    },
    MetricSpec {
        column: "steps",
        unit: "",
        label: "Integration steps",
        meaning: "integration steps taken",
        shape: Shape::One,
        value: |m, _, _| CellValue::Int(m.steps as i64),
        gpu: None,
    },
    MetricSpec {
        column: "simulated_time_s",
        unit: "s",
        label: "Simulated time",
        meaning: "the simulated time those steps cover",
        shape: Shape::One,
        value: |m, _, _| float(m.simulated_time),
        gpu: None,
    },
    MetricSpec {
        column: "peak_torque_joint{}_Nm",
        unit: "N m",
        label: "Peak torque of joint {}",
        meaning: "largest |torque| of revolute joint {}, as the integrator applied it over each step (the implicit damping terms at the end-of-step velocity)",
        shape: Shape::PerJoint,
        value: |m, j, _| float(m.peak_joint_torque[j]),
        gpu: Some(GpuComparison {
            family: "peak joint torque",
            budget: Some(0.01),
        }),
    },
    MetricSpec {
        column: super::metrics::LARGEST_JOINT_TORQUE_COLUMN,
        unit: "N m",
        label: "Largest peak joint torque",
        meaning: "the largest of the `peak_torque_joint{}_Nm` (NaN if any is)",
        shape: Shape::One,
        value: |m, _, n| float(m.largest_joint_torque(n)),
        gpu: None,
    },
    MetricSpec {
        column: "peak_slider_force_N",
        unit: "N",
        label: "Peak slider force",
        meaning: "largest |force| of the slider's actuator (end stops excluded; 0 where the controller locks the slider)",
        shape: Shape::One,
        value: |m, _, _| float(m.peak_slider_force),
        gpu: Some(GpuComparison {
            family: "peak slider force",
            budget: Some(0.01),
        }),
    },
    MetricSpec {
        column: "peak_contact_force_N",
        unit: "N",
        label: "Peak contact force",
        meaning: "largest contact force magnitude",
        shape: Shape::One,
        value: |m, _, _| float(m.peak_contact_force),
        gpu: Some(GpuComparison {
            family: "peak contact force",
            budget: Some(0.01),
        }),
    },
    MetricSpec {
        column: "contact_time_s",
        unit: "s",
        label: "Contact time",
        meaning: "total time in contact",
        shape: Shape::One,
        value: |m, _, _| float(m.contact_time),
        gpu: Some(GpuComparison {
            family: "contact time",
            budget: Some(0.01),
        }),
    },
    MetricSpec {
        column: "contact_episodes",
        unit: "",
        label: "Contact episodes",
        meaning: "the number of separate contacts",
        shape: Shape::One,
        value: |m, _, _| CellValue::Int(m.contact_episodes as i64),
        gpu: Some(GpuComparison {
            family: "contact episodes",
            budget: None,
        }),
    },
    MetricSpec {
        column: "first_contact_time_s",
        unit: "s",
        label: "First contact time",
        meaning: "when contact first began (NaN: no contact)",
        shape: Shape::One,
        value: |m, _, _| float(m.first_contact_time),
        gpu: Some(GpuComparison {
            family: "first contact time",
            budget: None,
        }),
    },
    MetricSpec {
        column: "max_penetration_m",
        unit: "m",
        label: "Largest penetration",
        meaning: "deepest penetration of the end-effector sphere into the target",
        shape: Shape::One,
        value: |m, _, _| float(m.max_penetration),
        gpu: Some(GpuComparison {
            family: "max penetration",
            budget: None,
        }),
    },
    MetricSpec {
        column: "slider_min_m",
        unit: "m",
        label: "Smallest slider position",
        meaning: "the slider's smallest position over the run",
        shape: Shape::One,
        value: |m, _, _| float(m.slider_min),
        gpu: Some(GpuComparison {
            family: "slider stroke",
            budget: None,
        }),
    },
    MetricSpec {
        column: "slider_max_m",
        unit: "m",
        label: "Largest slider position",
        meaning: "the slider's largest position over the run",
        shape: Shape::One,
        value: |m, _, _| float(m.slider_max),
        gpu: Some(GpuComparison {
            family: "slider stroke",
            budget: None,
        }),
    },
    MetricSpec {
        column: "final_base_velocity_{}_mps",
        unit: "m/s",
        label: "Final base velocity, {} in I",
        meaning: "the satellite's (centre-of-mass) velocity at the end, in I",
        shape: Shape::PerAxis,
        value: |m, k, _| float(m.final_base_velocity[k]),
        gpu: Some(GpuComparison {
            family: "final base velocity",
            budget: Some(0.02),
        }),
    },
    MetricSpec {
        column: "final_base_rate_{}_degps",
        unit: "deg/s",
        label: "Final base angular rate, {} in I",
        meaning: "the satellite's angular rate at the end, in I",
        shape: Shape::PerAxis,
        value: |m, k, _| float(m.final_base_rate[k]),
        gpu: Some(GpuComparison {
            family: "final base rate",
            budget: Some(0.02),
        }),
    },
    MetricSpec {
        column: "peak_base_rate_degps",
        unit: "deg/s",
        label: "Peak base angular rate",
        meaning: "largest magnitude of the satellite's angular rate over the run",
        shape: Shape::One,
        value: |m, _, _| float(m.peak_base_rate),
        gpu: Some(GpuComparison {
            family: "peak base rate",
            budget: None,
        }),
    },
    MetricSpec {
        column: super::metrics::BASE_ATTITUDE_CHANGE_COLUMN,
        unit: "deg",
        label: "Base attitude change",
        meaning: "angle of the satellite's rotation from its initial attitude to its final one",
        shape: Shape::One,
        value: |m, _, _| float(m.base_attitude_change_deg()),
        // The base's rotation over the run, the integral of its rate: the base rates' 2 %.
        gpu: Some(GpuComparison {
            family: "base attitude change",
            budget: Some(0.02),
        }),
    },
    MetricSpec {
        column: "final_target_velocity_{}_mps",
        unit: "m/s",
        label: "Final target velocity, {} in I",
        meaning: "the target's velocity at the end, in I",
        shape: Shape::PerAxis,
        value: |m, k, _| float(m.final_target_velocity[k]),
        gpu: Some(GpuComparison {
            family: "final target velocity",
            budget: None,
        }),
    },
    MetricSpec {
        column: "in_contact_at_end",
        unit: "",
        label: "In contact at the end",
        meaning: "whether the end effector still touches the target at the end",
        shape: Shape::One,
        value: |m, _, _| CellValue::Bool(m.in_contact_at_end),
        gpu: Some(GpuComparison {
            family: "in contact at end",
            budget: None,
        }),
    },
    MetricSpec {
        column: "linear_momentum_drift",
        unit: "",
        label: "Linear momentum drift (relative)",
        meaning: "largest change of the total linear momentum (robot and target), relative to the largest momentum of a body over the run: a diagnostic of the integration (no external force acts)",
        shape: Shape::One,
        value: |m, _, _| float(m.linear_momentum_drift),
        gpu: None,
    },
    MetricSpec {
        column: "angular_momentum_drift",
        unit: "",
        label: "Angular momentum drift (relative)",
        meaning: "the same for the angular momentum about the origin of I",
        shape: Shape::One,
        value: |m, _, _| float(m.angular_momentum_drift),
        gpu: None,
    },
    MetricSpec {
        column: "max_condition_number",
        unit: "",
        label: "Largest GJM condition number",
        meaning: "largest condition number of the controller's GJM, sampled every 10 ms",
        shape: Shape::One,
        value: |m, _, _| float(m.max_condition_number),
        gpu: Some(GpuComparison {
            family: "max condition number",
            budget: None,
        }),
    },
    MetricSpec {
        column: "captured",
        unit: "",
        label: "Captured",
        meaning: "whether the contact held for the gripper's closing time (with `[capture]`)",
        shape: Shape::One,
        value: |m, _, _| CellValue::Bool(m.captured),
        gpu: None,
    },
    MetricSpec {
        column: "capture_time_s",
        unit: "s",
        label: "Capture time",
        meaning: "when the target was captured (NaN: not captured)",
        shape: Shape::One,
        value: |m, _, _| float(m.capture_time),
        gpu: None,
    },
    MetricSpec {
        column: "separation_speed_mps",
        unit: "m/s",
        label: "Separation speed (rebound)",
        meaning: "the rebound: the largest relative normal speed at a break of the held contact (NaN: it never broke)",
        shape: Shape::One,
        value: |m, _, _| float(m.separation_speed),
        gpu: None,
    },
    MetricSpec {
        column: "peak_grasp_force_N",
        unit: "N",
        label: "Peak grasp force",
        meaning: "the grasp's largest force",
        shape: Shape::One,
        value: |m, _, _| float(m.peak_grasp_force),
        gpu: None,
    },
    MetricSpec {
        column: "peak_base_rate_after_capture_degps",
        unit: "deg/s",
        label: "Peak base angular rate after capture",
        meaning: "the satellite's largest angular rate after the capture (NaN: not captured)",
        shape: Shape::One,
        value: |m, _, _| float(m.peak_base_rate_after_capture),
        gpu: None,
    },
    MetricSpec {
        column: "peak_base_rate_from_contact_degps",
        unit: "deg/s",
        label: "Peak base angular rate from first contact",
        meaning: "the satellite's largest angular rate from the first contact on (NaN: no contact): what the contact and the capture cause, apart from the arm's approach",
        shape: Shape::One,
        value: |m, _, _| float(m.peak_base_rate_from_contact),
        gpu: Some(GpuComparison {
            family: "peak base rate from contact",
            budget: None,
        }),
    },
    MetricSpec {
        column: "rms_base_rate_from_contact_degps",
        unit: "deg/s",
        label: "RMS base angular rate from first contact",
        meaning: "RMS of the satellite's angular rate (its norm) from the first contact on (NaN: no contact): the disturbance of `peak_base_rate_from_contact_degps` over the whole contact and capture, which the rate sensors' noise at one step moves little",
        shape: Shape::One,
        value: |m, _, _| float(m.rms_base_rate_from_contact),
        // A base rate, as the final ones: the base rates' 2 %.
        gpu: Some(GpuComparison {
            family: "RMS base rate from contact",
            budget: Some(0.02),
        }),
    },
    MetricSpec {
        column: "final_relative_speed_mps",
        unit: "m/s",
        label: "Final EE-target relative speed",
        meaning: "the relative speed of the end-effector and target centres at the end (with `[capture]`; NaN otherwise)",
        shape: Shape::One,
        value: |m, _, _| float(m.final_relative_speed),
        gpu: None,
    },
    MetricSpec {
        column: "saturation_time_s",
        unit: "s",
        label: "Time at an actuator limit",
        meaning: "time with a joint held at its actuator limit",
        shape: Shape::One,
        value: |m, _, _| float(m.saturation_time),
        gpu: None,
    },
    MetricSpec {
        column: "captured_within_limits",
        unit: "",
        label: "Captured within the actuator limits",
        meaning: "captured and held to the end (the run did not stop early), with no joint ever held at its actuator limit (`saturation_time_s` 0): a capture that the limits allow without the controller leaning on them",
        shape: Shape::One,
        value: |m, _, _| {
            CellValue::Bool(m.captured && !m.status.is_failure() && m.saturation_time == 0.0)
        },
        gpu: None,
    },
    MetricSpec {
        column: "slider_force_rms_contact_N",
        unit: "N",
        label: "RMS slider force in contact",
        meaning: "RMS of the slider force over the time in contact (NaN: no contact)",
        shape: Shape::One,
        value: |m, _, _| float(m.slider_force_rms_contact),
        // A slider force over the contact, as the peak: the slider force's 1 %.
        gpu: Some(GpuComparison {
            family: "slider force RMS over contact",
            budget: Some(0.01),
        }),
    },
    MetricSpec {
        column: "phase{}_time_s",
        unit: "s",
        label: "When schedule phase {} fired",
        meaning: "when phase {} of the schedule fired (NaN: not)",
        shape: Shape::PerPhase,
        value: |m, k, _| float(m.phase_time[k]),
        gpu: None,
    },
];

const AXES: [&str; 3] = ["x", "y", "z"];

impl MetricSpec {
    /// How many columns this entry has for a model of `n_revolute` joints.
    pub fn count(&self, n_revolute: usize) -> usize {
        match self.shape {
            Shape::One => 1,
            Shape::PerJoint => n_revolute,
            Shape::PerAxis => 3,
            Shape::PerPhase => MAX_PHASES,
        }
    }

    /// The text of index `k` in names and labels.
    fn index_text(&self, k: usize) -> String {
        match self.shape {
            Shape::One => String::new(),
            Shape::PerAxis => AXES[k].to_string(),
            Shape::PerJoint | Shape::PerPhase => (k + 1).to_string(),
        }
    }

    /// The name of column `k` of this entry.
    pub fn column_name(&self, k: usize) -> String {
        self.column.replacen("{}", &self.index_text(k), 1)
    }

    /// The index text of `column` where it is a column of this entry.
    fn matches(&self, column: &str) -> Option<String> {
        if self.shape == Shape::One {
            return (column == self.column).then(String::new);
        }
        let (prefix, suffix) = self.column.split_once("{}")?;
        let k = column.strip_prefix(prefix)?.strip_suffix(suffix)?;
        let ok = match self.shape {
            Shape::PerAxis => AXES.contains(&k),
            _ => !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()),
        };
        ok.then(|| k.to_string())
    }
}

/// One family of the GPU comparison: its entries, in table order.
#[derive(Clone)]
pub struct GpuFamily {
    pub name: &'static str,
    pub budget: Option<f64>,
    pub members: Vec<&'static MetricSpec>,
}

impl GpuFamily {
    /// The family's values in a row, each with its component's label ("joint 3", "x"; the
    /// column's name where the family has several entries of one value, "" where it is one).
    pub fn values(&self, m: &RunMetrics, n_revolute: usize) -> Vec<(String, f64)> {
        let mut out = Vec::new();
        for spec in &self.members {
            for k in 0..spec.count(n_revolute) {
                let label = match spec.shape {
                    Shape::PerJoint => format!("joint {}", k + 1),
                    Shape::PerAxis => AXES[k].to_string(),
                    Shape::PerPhase => format!("phase {}", k + 1),
                    Shape::One if self.members.len() > 1 => spec.column.to_string(),
                    Shape::One => String::new(),
                };
                let value = match (spec.value)(m, k, n_revolute) {
                    CellValue::Float(x) => x,
                    CellValue::Int(i) => i as f64,
                    CellValue::UInt(u) => u as f64,
                    CellValue::Bool(b) => b as u8 as f64,
                    CellValue::Text(_) => f64::NAN,
                };
                out.push((label, value));
            }
        }
        out
    }
}

/// The families of the GPU comparison, from the entries' [`GpuComparison`]s: the judged ones
/// first, then those only reported, each in the order of its first entry in the table.
pub fn gpu_families() -> Vec<GpuFamily> {
    let mut families: Vec<GpuFamily> = Vec::new();
    for spec in METRICS {
        let Some(g) = spec.gpu else { continue };
        match families.iter_mut().find(|f| f.name == g.family) {
            Some(f) => {
                assert_eq!(f.budget, g.budget, "one budget per family ({})", g.family);
                f.members.push(spec);
            }
            None => families.push(GpuFamily {
                name: g.family,
                budget: g.budget,
                members: vec![spec],
            }),
        }
    }
    families.sort_by_key(|f| f.budget.is_none());
    families
}

/// The entry of `column` and the human name of that column.
pub fn find(column: &str) -> Option<(&'static MetricSpec, String)> {
    METRICS.iter().find_map(|m| {
        m.matches(column)
            .map(|k| (m, m.label.replacen("{}", &k, 1)))
    })
}

/// The reference of the runs table's metric columns, as `docs/metrics.md` holds it.
pub fn markdown() -> String {
    let mut s = String::from(
        "# The runs table's metrics\n\n\
         Besides the instance's identity (id, controller, seed) and its parameters, every row of \
         `runs.parquet` holds these columns, in this order (generated from `src/sim/metric_catalogue.rs`; a test keeps this file equal \
         to it). `{}` stands for the revolute joint's number (1 to the model's count), the axis \
         of the inertial frame I (x, y, z) or the schedule phase's number (1 to ",
    );
    s.push_str(&format!(
        "{MAX_PHASES}). The last column is how `ffsweep check` compares a column's GPU value \
         with its CPU value: the largest relative difference allowed (|gpu - cpu| / max(|cpu|, \
         floor), the floor 1e-4 of the largest |cpu| value of its family over the compared \
         instances), or `info` where the difference is reported and not judged.\n\n\
         | column | unit | meaning | GPU vs CPU |\n|---|---|---|---|\n"
    ));
    for m in METRICS {
        let unit = if m.unit.is_empty() { "-" } else { m.unit };
        let meaning = m.meaning.replace('|', "\\|");
        let gpu = match m.gpu {
            None => "-".to_string(),
            Some(GpuComparison {
                budget: Some(b),
                family,
            }) => format!("{:.0} % ({family})", b * 100.0),
            Some(GpuComparison { family, .. }) => format!("info ({family})"),
        };
        s.push_str(&format!(
            "| `{}` | {unit} | {meaning} | {gpu} |\n",
            m.column
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_column_is_found_under_its_own_entry() {
        for n in [6, 7, 12] {
            let row = RunMetrics::empty(0.0);
            for c in row.columns(n) {
                let (spec, _) = find(&c.name).unwrap_or_else(|| panic!("{}", c.name));
                assert_eq!(spec.unit, c.unit, "{}", c.name);
            }
        }
        assert!(find("peak_torque_jointx_Nm").is_none());
        assert!(find("final_base_rate_w_degps").is_none());
        assert_eq!(
            find("phase3_time_s").unwrap().1,
            "When schedule phase 3 fired"
        );
    }

    #[test]
    fn the_gpu_budgets_are_those_of_spec_section_9() {
        let judged: Vec<(&str, f64)> = gpu_families()
            .iter()
            .filter_map(|f| f.budget.map(|b| (f.name, b)))
            .collect();
        assert_eq!(
            judged,
            [
                ("peak joint torque", 0.01),
                ("peak slider force", 0.01),
                ("peak contact force", 0.01),
                ("contact time", 0.01),
                ("final base velocity", 0.02),
                ("final base rate", 0.02),
                ("base attitude change", 0.02),
                ("RMS base rate from contact", 0.02),
                ("slider force RMS over contact", 0.01),
            ]
        );
        // A family's entries share its floor: the slider's two extremes are one family.
        let stroke = gpu_families()
            .into_iter()
            .find(|f| f.name == "slider stroke")
            .unwrap();
        let mut m = RunMetrics::empty(0.0);
        m.slider_min = -0.002;
        m.slider_max = 0.003;
        assert_eq!(
            stroke.values(&m, 7),
            [
                ("slider_min_m".into(), -0.002),
                ("slider_max_m".into(), 0.003)
            ]
        );
    }

    #[test]
    fn the_metrics_reference_in_docs_is_the_catalogue() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/metrics.md");
        let written = std::fs::read_to_string(&path).unwrap_or_default();
        if std::env::var_os("FFSWEEP_WRITE_DOCS").is_some() {
            std::fs::write(&path, markdown()).unwrap();
            return;
        }
        assert!(
            written == markdown(),
            "docs/metrics.md differs from the catalogue: run the unit tests with \
             FFSWEEP_WRITE_DOCS=1 to regenerate it"
        );
    }
}
