//! The derived metrics of the runs table: `largest_peak_joint_torque_Nm` is the largest of the
//! joints' peaks, and `base_attitude_change_deg` is the angle of the base's rotation over the
//! run, checked against the base rate integrated over the trace.
//!
//! For a rotation vector theta(t) (the attitude relative to the start), theta' = omega +
//! (1/2) theta x omega + O(|theta|^2 |omega|): the integral of the angular rate equals the
//! rotation vector up to the cross term, whose size is bounded by (1/2) int |theta| |omega| dt.
//! The test computes that bound from the trace itself and requires the metric to lie within
//! it (plus the trapezoid rule's error at the trace rate), so the expected value comes from
//! kinematics, not from the code under test.

use crate::common::paper;
use ffsweep::sim::metrics::{
    CellValue, RunMetrics, BASE_ATTITUDE_CHANGE_COLUMN, LARGEST_JOINT_TORQUE_COLUMN,
};
use ffsweep::sim::scenario::ControllerKind;
use ffsweep::sim::trace::Trace;
use ffsweep::sim::Simulation;

fn value(m: &RunMetrics, n: usize, name: &str) -> f64 {
    match m
        .columns(n)
        .into_iter()
        .find(|c| c.name == name)
        .unwrap_or_else(|| panic!("no column {name}"))
        .value
    {
        CellValue::Float(x) => x,
        other => panic!("{name}: {other:?}"),
    }
}

#[test]
fn base_attitude_change_matches_the_integrated_base_rate() {
    let (model, mut scenario) = paper();
    // A tumbling target makes the base turn about a moving axis.
    scenario.target.angular_velocity_deg_s = [2.0, -1.0, 3.0];
    for kind in [ControllerKind::ModelBased, ControllerKind::Prismatic] {
        let mut sim = Simulation::new(&model, &scenario, kind).unwrap();
        let mut trace = Trace::new(2000.0, scenario.integrator.dt, model.n_revolute);
        let m = sim.run(Some(&mut trace));
        assert!(!m.status.is_failure(), "{kind:?}: {}", m.failure);
        let change = value(&m, model.n_revolute, BASE_ATTITUDE_CHANGE_COLUMN);

        // The rotation vector by the trapezoid rule, and the bound of the cross term.
        let rows = &trace.rows;
        let mut theta = [0.0f64; 3];
        let mut bound = 0.0;
        let mut omega_max: f64 = 0.0;
        for w in rows.windows(2) {
            let dt = w[1].time - w[0].time;
            let norm = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let before = norm(theta);
            for (k, t) in theta.iter_mut().enumerate() {
                *t += 0.5 * dt * (w[0].base_rate_deg_s[k] + w[1].base_rate_deg_s[k]);
            }
            let omega = 0.5 * (norm(w[0].base_rate_deg_s) + norm(w[1].base_rate_deg_s));
            omega_max = omega_max.max(omega);
            bound += 0.5 * dt * 0.5 * (before + norm(theta)) * omega.to_radians();
        }
        let integrated = (theta[0] * theta[0] + theta[1] * theta[1] + theta[2] * theta[2]).sqrt();
        // The trapezoid rule's error is far below the cross term at 2 kHz; allow 1e-6 of the
        // angle for it and for rounding.
        let tolerance = bound + 1e-6 * integrated;
        assert!(
            (change - integrated).abs() <= tolerance,
            "{kind:?}: metric {change} deg, integrated rate {integrated} deg, bound {tolerance}"
        );
        assert!(
            integrated > 100.0 * tolerance.max(1e-12) || integrated < 1e-9,
            "{kind:?}: the check is not sharp ({integrated} deg against {tolerance})"
        );
        assert!(
            change > 0.01,
            "{kind:?}: the base barely turned ({change} deg)"
        );

        // The metric is the final trace row's attitude (the trace's last row is the end).
        let [w, x, y, z] = rows.last().unwrap().base_attitude;
        let from_trace = (2.0 * (x * x + y * y + z * z).sqrt().atan2(w.abs())).to_degrees();
        assert_eq!(change, from_trace, "{kind:?}");

        // The largest peak joint torque is the largest of the joints' columns.
        let largest = value(&m, model.n_revolute, LARGEST_JOINT_TORQUE_COLUMN);
        let joints: Vec<f64> = (1..=model.n_revolute)
            .map(|j| value(&m, model.n_revolute, &format!("peak_torque_joint{j}_Nm")))
            .collect();
        assert_eq!(largest, joints.iter().copied().fold(0.0, f64::max));
        assert!(joints.contains(&largest));
    }
}

#[test]
fn the_attitude_change_takes_the_shorter_way_round_and_is_nan_when_unknown() {
    let mut m = RunMetrics::empty(0.0);
    assert!(
        m.base_attitude_change_deg().is_nan(),
        "unknown before a run"
    );
    let about_axis = |deg: f64, axis: [f64; 3]| {
        let h = deg.to_radians() / 2.0;
        [
            h.cos(),
            axis[0] * h.sin(),
            axis[1] * h.sin(),
            axis[2] * h.sin(),
        ]
    };
    let s = 1.0 / 3f64.sqrt();
    for (deg, expected) in [
        (0.0, 0.0),
        (30.0, 30.0),
        (179.0, 179.0),
        (190.0, 170.0),
        (-40.0, 40.0),
    ] {
        m.final_base_attitude = about_axis(deg, [s, -s, s]);
        assert!(
            (m.base_attitude_change_deg() - expected).abs() < 1e-9,
            "{deg}: {}",
            m.base_attitude_change_deg()
        );
        // q and -q are the same attitude.
        let q = m.final_base_attitude;
        m.final_base_attitude = [-q[0], -q[1], -q[2], -q[3]];
        assert!(
            (m.base_attitude_change_deg() - expected).abs() < 1e-9,
            "{deg}"
        );
    }
    // An invalid instance has no final attitude.
    assert!(RunMetrics::invalid("x".into())
        .base_attitude_change_deg()
        .is_nan());
}
