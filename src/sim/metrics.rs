//! What each run reports (SPEC section 8), accumulated step by step, and the one place that
//! defines the table schema: [`RunMetrics::columns`] gives every column's name, unit and value,
//! and the Parquet writer, the summaries and the heatmaps all read it.

use crate::model::MAX_REVOLUTE;
use serde::Serialize;

/// How an instance ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Ran to the end.
    Ok,
    /// Ran to the end, but the slider went past a stroke limit (the end stop acted).
    StrokeLimit,
    /// Stopped: state not finite, penetration past the EE radius, or a joint rate past its bound.
    Diverged,
    /// Stopped: the GJM's condition number passed its bound.
    Singular,
    /// Not run: the instance's parameters do not make a valid scenario (see `failure`).
    Invalid,
}

impl Status {
    /// Every status, in table order.
    pub const ALL: [Status; 5] = [
        Status::Ok,
        Status::StrokeLimit,
        Status::Diverged,
        Status::Singular,
        Status::Invalid,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::StrokeLimit => "stroke_limit",
            Status::Diverged => "diverged",
            Status::Singular => "singular",
            Status::Invalid => "invalid",
        }
    }

    /// Whether the run stopped early.
    pub fn is_failure(self) -> bool {
        matches!(self, Status::Diverged | Status::Singular | Status::Invalid)
    }
}

/// One instance's results.
#[derive(Clone, Debug, PartialEq)]
pub struct RunMetrics {
    pub status: Status,
    /// Why a run stopped early (empty when it did not).
    pub failure: String,
    /// Integration steps completed.
    pub steps: u64,
    /// Simulated time [s].
    pub simulated_time: f64,
    /// Peak |tau_i| of each revolute joint [N m], as applied over each step.
    pub peak_joint_torque: [f64; MAX_REVOLUTE],
    /// Peak |u| of the slider [N] (end stops excluded).
    pub peak_slider_force: f64,
    /// Peak contact force magnitude [N].
    pub peak_contact_force: f64,
    /// Total time in contact [s].
    pub contact_time: f64,
    /// Number of separate contact episodes.
    pub contact_episodes: u32,
    /// Time of the first contact [s] (NaN: never).
    pub first_contact_time: f64,
    /// Largest penetration [m].
    pub max_penetration: f64,
    /// Smallest and largest slider coordinate [m].
    pub slider_min: f64,
    pub slider_max: f64,
    /// Base CoM velocity in I at the end [m/s].
    pub final_base_velocity: [f64; 3],
    /// Base angular rate in I at the end [deg/s].
    pub final_base_rate: [f64; 3],
    /// Peak norm of the base angular rate over the run [deg/s].
    pub peak_base_rate: f64,
    /// Target velocity at the end [m/s].
    pub final_target_velocity: [f64; 3],
    /// The EE still touches the target at the end.
    pub in_contact_at_end: bool,
    /// Largest |P(t) - P(0)| over the run, relative to the largest linear momentum of any body.
    pub linear_momentum_drift: f64,
    /// Largest |L(t) - L(0)| (about I's origin), relative to the largest angular momentum of any body.
    pub angular_momentum_drift: f64,
    /// Largest condition number of the controller's GJM seen (sampled).
    pub max_condition_number: f64,
}

/// A value of one table cell.
#[derive(Clone, Debug, PartialEq)]
pub enum CellValue {
    Float(f64),
    Int(i64),
    /// An unsigned 64-bit integer (a seed).
    UInt(u64),
    Bool(bool),
    Text(String),
}

/// One column of the runs table: name (unit in the name's suffix), unit, description, value.
#[derive(Clone, Debug)]
pub struct Column {
    pub name: String,
    pub unit: &'static str,
    pub value: CellValue,
}

impl RunMetrics {
    /// The metric columns of the runs table, in order.
    pub fn columns(&self, n_revolute: usize) -> Vec<Column> {
        let mut c = Vec::with_capacity(40);
        let f = |name: String, unit: &'static str, v: f64| Column {
            name,
            unit,
            value: CellValue::Float(v),
        };
        c.push(Column {
            name: "status".into(),
            unit: "",
            value: CellValue::Text(self.status.name().into()),
        });
        c.push(Column {
            name: "failure".into(),
            unit: "",
            value: CellValue::Text(self.failure.clone()),
        });
        c.push(Column {
            name: "steps".into(),
            unit: "",
            value: CellValue::Int(self.steps as i64),
        });
        c.push(f("simulated_time_s".into(), "s", self.simulated_time));
        for j in 0..n_revolute {
            c.push(f(
                format!("peak_torque_joint{}_Nm", j + 1),
                "N m",
                self.peak_joint_torque[j],
            ));
        }
        c.push(f("peak_slider_force_N".into(), "N", self.peak_slider_force));
        c.push(f(
            "peak_contact_force_N".into(),
            "N",
            self.peak_contact_force,
        ));
        c.push(f("contact_time_s".into(), "s", self.contact_time));
        c.push(Column {
            name: "contact_episodes".into(),
            unit: "",
            value: CellValue::Int(self.contact_episodes as i64),
        });
        c.push(f(
            "first_contact_time_s".into(),
            "s",
            self.first_contact_time,
        ));
        c.push(f("max_penetration_m".into(), "m", self.max_penetration));
        c.push(f("slider_min_m".into(), "m", self.slider_min));
        c.push(f("slider_max_m".into(), "m", self.slider_max));
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            c.push(f(
                format!("final_base_velocity_{axis}_mps"),
                "m/s",
                self.final_base_velocity[k],
            ));
        }
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            c.push(f(
                format!("final_base_rate_{axis}_degps"),
                "deg/s",
                self.final_base_rate[k],
            ));
        }
        c.push(f(
            "peak_base_rate_degps".into(),
            "deg/s",
            self.peak_base_rate,
        ));
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            c.push(f(
                format!("final_target_velocity_{axis}_mps"),
                "m/s",
                self.final_target_velocity[k],
            ));
        }
        c.push(Column {
            name: "in_contact_at_end".into(),
            unit: "",
            value: CellValue::Bool(self.in_contact_at_end),
        });
        c.push(f(
            "linear_momentum_drift".into(),
            "",
            self.linear_momentum_drift,
        ));
        c.push(f(
            "angular_momentum_drift".into(),
            "",
            self.angular_momentum_drift,
        ));
        c.push(f(
            "max_condition_number".into(),
            "",
            self.max_condition_number,
        ));
        c
    }

    /// Largest peak joint torque over the revolute joints [N m].
    pub fn max_joint_torque(&self) -> f64 {
        self.peak_joint_torque.iter().fold(0.0, |m, &x| m.max(x))
    }
}

/// The running accumulators of one instance.
#[derive(Clone, Debug)]
pub struct MetricsAccumulator {
    pub metrics: RunMetrics,
    was_in_contact: bool,
    initial_momentum: Option<([f64; 3], [f64; 3])>,
    largest_linear: f64,
    largest_angular: f64,
}

impl MetricsAccumulator {
    pub fn new(initial_slider: f64) -> Self {
        MetricsAccumulator {
            metrics: RunMetrics {
                status: Status::Ok,
                failure: String::new(),
                steps: 0,
                simulated_time: 0.0,
                peak_joint_torque: [0.0; MAX_REVOLUTE],
                peak_slider_force: 0.0,
                peak_contact_force: 0.0,
                contact_time: 0.0,
                contact_episodes: 0,
                first_contact_time: f64::NAN,
                max_penetration: 0.0,
                slider_min: initial_slider,
                slider_max: initial_slider,
                final_base_velocity: [0.0; 3],
                final_base_rate: [0.0; 3],
                peak_base_rate: 0.0,
                final_target_velocity: [0.0; 3],
                in_contact_at_end: false,
                linear_momentum_drift: 0.0,
                angular_momentum_drift: 0.0,
                max_condition_number: 0.0,
            },
            was_in_contact: false,
            initial_momentum: None,
            largest_linear: 0.0,
            largest_angular: 0.0,
        }
    }

    /// Record the total momentum (linear, angular about the origin) and the largest body
    /// momenta at one instant.
    pub fn observe_momentum(
        &mut self,
        total: ([f64; 3], [f64; 3]),
        largest_linear: f64,
        largest_angular: f64,
    ) {
        self.largest_linear = self.largest_linear.max(largest_linear);
        self.largest_angular = self.largest_angular.max(largest_angular);
        let (p0, l0) = *self.initial_momentum.get_or_insert(total);
        let dp = ((0..3).map(|k| (total.0[k] - p0[k]).powi(2)).sum::<f64>()).sqrt();
        let dl = ((0..3).map(|k| (total.1[k] - l0[k]).powi(2)).sum::<f64>()).sqrt();
        let m = &mut self.metrics;
        if self.largest_linear > 0.0 {
            m.linear_momentum_drift = m.linear_momentum_drift.max(dp / self.largest_linear);
        }
        if self.largest_angular > 0.0 {
            m.angular_momentum_drift = m.angular_momentum_drift.max(dl / self.largest_angular);
        }
    }

    /// Record one step that started at time `t` and lasted `dt`.
    #[allow(clippy::too_many_arguments)]
    pub fn observe_step(
        &mut self,
        t: f64,
        dt: f64,
        applied_torque: &[f64],
        slider_force: f64,
        contact_force: f64,
        in_contact: bool,
        penetration: f64,
        slider_position: f64,
        base_rate_norm_deg: f64,
    ) {
        let m = &mut self.metrics;
        for (peak, tau) in m.peak_joint_torque.iter_mut().zip(applied_torque) {
            *peak = peak.max(tau.abs());
        }
        m.peak_slider_force = m.peak_slider_force.max(slider_force.abs());
        m.peak_contact_force = m.peak_contact_force.max(contact_force);
        if in_contact {
            m.contact_time += dt;
            if !self.was_in_contact {
                m.contact_episodes += 1;
                if m.first_contact_time.is_nan() {
                    m.first_contact_time = t;
                }
            }
        }
        self.was_in_contact = in_contact;
        m.max_penetration = m.max_penetration.max(penetration);
        m.slider_min = m.slider_min.min(slider_position);
        m.slider_max = m.slider_max.max(slider_position);
        m.peak_base_rate = m.peak_base_rate.max(base_rate_norm_deg);
        m.steps += 1;
        m.simulated_time = m.steps as f64 * dt;
    }
}
