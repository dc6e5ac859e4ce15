//! Time histories of one instance at a chosen output rate (for `traces.parquet` and the plots).

use super::integrator::StepRecord;
use super::Simulation;
use crate::model::{MAX_JOINTS, MAX_REVOLUTE};
use nalgebra::Vector3;

/// One sample of a trace.
#[derive(Clone, Debug, Default)]
pub struct TraceRow {
    /// [s]
    pub time: f64,
    /// Revolute joint angles [deg].
    pub joint_angle_deg: [f64; MAX_REVOLUTE],
    /// Revolute joint rates [deg/s].
    pub joint_rate_deg_s: [f64; MAX_REVOLUTE],
    /// Revolute joint torques applied over the last step [N m].
    pub joint_torque: [f64; MAX_REVOLUTE],
    /// Slider coordinate [m].
    pub slider_position: f64,
    /// Slider rate [m/s].
    pub slider_rate: f64,
    /// Slider force applied over the last step [N].
    pub slider_force: f64,
    /// Contact force magnitude over the last step [N].
    pub contact_force: f64,
    /// Penetration [m] (negative: gap).
    pub penetration: f64,
    /// Base CoM position in I [m].
    pub base_position: [f64; 3],
    /// Base attitude quaternion (w, x, y, z).
    pub base_attitude: [f64; 4],
    /// Base CoM velocity in I [m/s].
    pub base_velocity: [f64; 3],
    /// Base angular rate in I [deg/s].
    pub base_rate_deg_s: [f64; 3],
    /// Target centre in I [m].
    pub target_position: [f64; 3],
    /// Target velocity in I [m/s].
    pub target_velocity: [f64; 3],
}

/// A trace of one instance.
#[derive(Clone, Debug, Default)]
pub struct Trace {
    /// Steps between samples.
    pub every: u64,
    pub n_revolute: usize,
    pub rows: Vec<TraceRow>,
    /// The run's events: (time [s], what), e.g. the capture and the schedule's phases, for the
    /// plots.
    pub events: Vec<(f64, String)>,
}

/// The events of a run: when each phase of the impedance schedule fired and the capture.
pub fn events(m: &crate::sim::metrics::RunMetrics) -> Vec<(f64, String)> {
    let mut events: Vec<(f64, String)> = m
        .phase_time
        .iter()
        .enumerate()
        .filter(|(_, t)| t.is_finite())
        .map(|(k, t)| (*t, format!("phase {}", k + 1)))
        .collect();
    if m.captured {
        events.push((m.capture_time, "capture".into()));
    }
    events.sort_by(|a, b| a.0.total_cmp(&b.0));
    events
}

impl Trace {
    /// A trace sampled at `rate` [Hz] for a run of step `dt`.
    pub fn new(rate: f64, dt: f64, n_revolute: usize) -> Self {
        Trace {
            every: ((1.0 / (rate * dt)).round() as u64).max(1),
            n_revolute,
            rows: Vec::new(),
            events: Vec::new(),
        }
    }

    pub fn record_initial(&mut self, sim: &Simulation) {
        let zero: StepRecord = StepRecord {
            applied: [0.0; MAX_JOINTS],
            contact_force: 0.0,
            penetration: sim.contact().penetration,
        };
        self.rows.push(row(sim, &zero));
    }

    pub fn record(&mut self, sim: &Simulation, record: &StepRecord) {
        if sim.clock.step_index.is_multiple_of(self.every) || sim.finished() {
            self.rows.push(row(sim, record));
        }
    }
}

fn row(sim: &Simulation, record: &StepRecord) -> TraceRow {
    let mech = &sim.model.mech;
    let s = &sim.state.robot;
    let nr = mech.n_revolute;
    let slider = mech.slider();
    let r = s.base_orientation.to_rotation_matrix();
    let v = &s.velocity;
    let q = &s.base_orientation;
    let mut out = TraceRow {
        time: sim.time(),
        slider_position: s.joint_positions[slider],
        slider_rate: v[6 + slider],
        slider_force: record.applied[slider],
        contact_force: record.contact_force,
        penetration: record.penetration,
        base_position: s.base_position.into(),
        base_attitude: [q.w, q.x, q.y, q.z],
        base_velocity: (r * Vector3::new(v[0], v[1], v[2])).into(),
        base_rate_deg_s: (r * Vector3::new(v[3], v[4], v[5]))
            .map(f64::to_degrees)
            .into(),
        ..TraceRow::default()
    };
    for k in 0..nr {
        out.joint_angle_deg[k] = s.joint_positions[k].to_degrees();
        out.joint_rate_deg_s[k] = v[6 + k].to_degrees();
        out.joint_torque[k] = record.applied[k];
    }
    if sim.model.target.enabled > 0.5 {
        out.target_position = sim.state.target.position.into();
        out.target_velocity = sim.state.target.velocity.into();
    }
    out
}
