//! Convergence in dt: halving dt changes the paper case's headline metrics by
//! less than 1 %. Quantities that are physically near zero are judged against a floor of 1e-4 of
//! the largest value of their family, as in the precision budget of the GPU backend.

use crate::common::*;
use ffsweep::sim::metrics::{RunMetrics, Status};
use ffsweep::sim::scenario::ControllerKind;

fn family_max(values: &[f64]) -> f64 {
    values.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// (name, value at dt, value at dt/2, floor) for every headline metric.
fn headline(a: &RunMetrics, b: &RunMetrics, nr: usize) -> Vec<(String, f64, f64, f64)> {
    let mut out = Vec::new();
    let torque_floor = 1e-4 * family_max(&b.peak_joint_torque[..nr]);
    for j in 0..nr {
        out.push((
            format!("peak torque joint {}", j + 1),
            a.peak_joint_torque[j],
            b.peak_joint_torque[j],
            torque_floor,
        ));
    }
    out.push((
        "peak slider force".into(),
        a.peak_slider_force,
        b.peak_slider_force,
        1e-12,
    ));
    out.push((
        "peak contact force".into(),
        a.peak_contact_force,
        b.peak_contact_force,
        1e-12,
    ));
    out.push(("contact time".into(), a.contact_time, b.contact_time, 1e-12));
    let rate_floor = 1e-4 * family_max(&b.final_base_rate);
    let velocity_floor = 1e-4 * family_max(&b.final_base_velocity);
    for k in 0..3 {
        out.push((
            format!("final base rate {k}"),
            a.final_base_rate[k],
            b.final_base_rate[k],
            rate_floor,
        ));
        out.push((
            format!("final base velocity {k}"),
            a.final_base_velocity[k],
            b.final_base_velocity[k],
            velocity_floor,
        ));
    }
    out.push((
        "peak base rate".into(),
        a.peak_base_rate,
        b.peak_base_rate,
        1e-12,
    ));
    out
}

fn assert_converged(kind: ControllerKind) {
    let (model, scenario) = paper();
    let mut fine = scenario.clone();
    fine.integrator.dt = scenario.integrator.dt / 2.0;
    let a = run(&model, &scenario, kind);
    let b = run(&model, &fine, kind);
    assert_eq!(a.status, Status::Ok);
    assert_eq!(b.status, Status::Ok);
    let mut worst = (String::new(), 0.0);
    for (name, x, y, floor) in headline(&a, &b, model.n_revolute) {
        let d = relative_difference(x, y, floor);
        if d > worst.1 {
            worst = (name.clone(), d);
        }
        assert!(
            d < 0.01,
            "{kind:?}: {name} changed by {:.3} % when dt was halved ({x:e} vs {y:e})",
            d * 100.0
        );
    }
    println!(
        "{kind:?}: largest change on halving dt: {} by {:.4} %",
        worst.0,
        worst.1 * 100.0
    );
}

#[test]
fn model_based_paper_case_converges_in_dt() {
    assert_converged(ControllerKind::ModelBased);
}

#[test]
fn prismatic_paper_case_converges_in_dt() {
    assert_converged(ControllerKind::Prismatic);
}
