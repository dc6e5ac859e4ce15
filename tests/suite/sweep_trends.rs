//! Physics trends on a small sweep that nobody tuned: controller "prismatic" around the paper's
//! case. Each trend is derived from the physics, not read off a run:
//!
//! - Approach speed up, peak contact force up: the arm drives the slider's base at the virtual
//!   trajectory's speed v while the heavy target stops the EE, so the slider damper transmits
//!   about D v (plus the small spring force E lambda); a faster approach pushes harder.
//! - Slider damping D up, peak contact force up: the same force D v with a larger D.
//! - Approach speed up, contact time down: the target is set moving at a speed that grows with
//!   the push, and the arm's travel into the target envelope (the 2 mm overshoot) is covered
//!   sooner, so the EE and the receding target part sooner.
//! - D up, contact time down: a harder push gives the target more momentum over a shorter
//!   time, and the stiffer path stops following it sooner.
//!
//! (No trend is asserted for the slider stiffness E: in this quasi-static push a stiffer spring
//! makes the contact slightly longer, because the slider re-extends fast enough to follow the
//! receding target.)

use crate::common::*;
use ffsweep::sim::metrics::Status;
use ffsweep::sim::scenario::{ControllerKind, Scenario};

fn short_paper() -> Scenario {
    let (_, mut s) = paper();
    s.approach.gap = 0.001;
    s.approach.hold_time = 3.0;
    s
}

fn metrics_over(values: &[f64], set: impl Fn(&mut Scenario, f64)) -> Vec<(f64, f64)> {
    let model = model();
    values
        .iter()
        .map(|&v| {
            let mut s = short_paper();
            set(&mut s, v);
            let m = run(&model, &s, ControllerKind::Prismatic);
            assert_eq!(m.status, Status::Ok, "{v}: {}", m.failure);
            println!(
                "value {v:.3e}: peak contact force {:.4} N, contact time {:.3} s",
                m.peak_contact_force, m.contact_time
            );
            (m.peak_contact_force, m.contact_time)
        })
        .collect()
}

fn assert_trend(name: &str, points: &[(f64, f64)]) {
    for w in points.windows(2) {
        assert!(
            w[1].0 > w[0].0,
            "{name}: peak contact force must grow: {points:?}"
        );
        assert!(
            w[1].1 < w[0].1,
            "{name}: contact time must shrink: {points:?}"
        );
    }
}

#[test]
fn faster_approach_pushes_harder_and_parts_sooner() {
    let points = metrics_over(&[3e-4, 6e-4, 1.2e-3], |s, v| s.approach.speed = v);
    assert_trend("approach speed", &points);
}

#[test]
fn more_slider_damping_pushes_harder_and_parts_sooner() {
    let points = metrics_over(&[250.0, 500.0, 1000.0], |s, d| s.slider.damping = d);
    assert_trend("slider damping", &points);
}
