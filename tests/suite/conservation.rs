//! Momentum conservation: no external force acts, so the total linear and
//! angular momentum of robot + target is conserved by the physics. The contact exchange cancels
//! exactly; the semi-implicit Euler step in generalized coordinates conserves the rest to first
//! order in dt. So the drift must be small (below 1e-5 of the largest body momentum at
//! dt = 1e-4) and shrink linearly with dt (halving dt about halves it).

use crate::common::*;
use ffsweep::sim::metrics::{RunMetrics, Status};
use ffsweep::sim::scenario::{ControllerKind, Scenario};

fn drift(m: &RunMetrics) -> f64 {
    m.linear_momentum_drift.max(m.angular_momentum_drift)
}

/// Drift at dt and at dt / 2, each below the bound, and their ratio near 2.
fn assert_first_order(name: &str, scenario: &Scenario, kind: ControllerKind) {
    let model = model();
    let mut coarse = scenario.clone();
    coarse.integrator.dt = 2e-4;
    let mut fine = scenario.clone();
    fine.integrator.dt = 1e-4;
    let m_coarse = run(&model, &coarse, kind);
    let m_fine = run(&model, &fine, kind);
    // A free slider may reach its end stops in a drift: they are internal forces too.
    for m in [&m_fine, &m_coarse] {
        assert!(
            matches!(m.status, Status::Ok | Status::StrokeLimit),
            "{name}: {:?} {}",
            m.status,
            m.failure
        );
    }
    let (d_coarse, d_fine) = (drift(&m_coarse), drift(&m_fine));
    println!(
        "{name}: drift {d_coarse:.3e} at dt = 2e-4, {d_fine:.3e} at dt = 1e-4 (linear {:.2e}, angular {:.2e}), ratio {:.2}",
        m_fine.linear_momentum_drift,
        m_fine.angular_momentum_drift,
        d_coarse / d_fine
    );
    assert!(d_fine < 1e-5, "{name}: drift {d_fine:e} at dt = 1e-4");
    assert!(
        d_fine > 0.0,
        "{name}: a drift of exactly zero means the check measured nothing"
    );
    let ratio = d_coarse / d_fine;
    assert!(
        (1.6..2.5).contains(&ratio),
        "{name}: halving dt changed the drift by {ratio:.3}, expected about 2"
    );
}

#[test]
fn passive_free_drift_conserves_momentum_to_first_order() {
    let mut s = default_scenario();
    s.target.enabled = false;
    // Arm rates of a few deg/s, the base starting at rest. The first-order drift grows with the
    // square of the rates (checked: 4x the rates gives about 30x the drift); at these rates the
    // slider stays inside its stroke.
    s.robot.joint_rates_deg_s = vec![2.0, -1.5, 2.5, 3.0, -2.25, 3.75, 5.0];
    s.approach.speed = s.approach.gap + s.approach.overshoot; // 1 s approach
    s.approach.hold_time = 2.0;
    assert_first_order("passive drift", &s, ControllerKind::Passive);
}

#[test]
fn model_based_contact_run_conserves_momentum_to_first_order() {
    let (_, s) = paper();
    assert_first_order("model_based contact", &s, ControllerKind::ModelBased);
}

#[test]
fn prismatic_contact_run_conserves_momentum_to_first_order() {
    let (_, s) = paper();
    assert_first_order("prismatic contact", &s, ControllerKind::Prismatic);
}

#[test]
fn contact_runs_exchange_momentum_with_the_target() {
    // Guard against a vacuous pass: the contact runs above must move the target.
    let (model, s) = paper();
    for kind in [ControllerKind::ModelBased, ControllerKind::Prismatic] {
        let m = run(&model, &s, kind);
        let v: f64 = m
            .final_target_velocity
            .iter()
            .map(|x| x * x)
            .sum::<f64>()
            .sqrt();
        assert!(
            m.contact_time > 0.1 && v > 1e-5,
            "{kind:?}: contact {} s, target speed {v}",
            m.contact_time
        );
    }
}
