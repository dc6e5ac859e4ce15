//! The controllers in free space (target removed) against what their gains imply.
//!
//! - "prismatic": the revolute joints run a Cartesian velocity loop thetad -> J_W+ G_ee e_W
//!   behind a stiff joint-rate loop (G_thetad = 150 N m s/rad), so W obeys
//!   d(x_W)/dt ~ G_ee e_W, a first-order (type-1) loop: following the quintic it lags by
//!   e_W(t) ~ xd0(t) / G_ee, with corrections of order xdd0 / G_ee^2 (0.2 % here).
//! - "prismatic" slider: with the arm holding W and position feedback only, the slider is the
//!   1-DoF impedance m_s lambda'' + D lambda' + E lambda = F_axial (Md = m_s), and with the
//!   axial-force-sensor option, Md lambda'' + D lambda' + E lambda = F_axial.
//! - "model_based": with zero momentum and no external force the GJM is exact and the closed
//!   loop is the impedance Md e'' + D e' + E e = 0 (diagonal in frame A), so in free space the EE
//!   follows the virtual trajectory exactly up to discretisation and the DLS damping, and an
//!   initial error decays with the second-order response of (Md, D, E). (Under a sustained
//!   external force a free-floating robot accelerates as a whole at F / m_total, so a constant
//!   probe force cannot test this controller's inertial impedance; the slider, a joint-space
//!   coordinate, can be tested that way.)

use crate::common::*;
use ffsweep::dynamics::{kinematics, Data};
use ffsweep::sim::metrics::Status;
use ffsweep::sim::scenario::{ControllerKind, Scenario};
use ffsweep::sim::Simulation;
use nalgebra::Vector3;

/// Step response d(t) / (F / k) of m d'' + c d' + k d = F from rest.
fn step_response(m: f64, c: f64, k: f64, t: f64) -> f64 {
    let wn = (k / m).sqrt();
    let zeta = c / (2.0 * (k * m).sqrt());
    if zeta < 1.0 {
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        1.0 - (-zeta * wn * t).exp()
            * ((wd * t).cos() + zeta / (1.0 - zeta * zeta).sqrt() * (wd * t).sin())
    } else {
        let s = (zeta * zeta - 1.0).sqrt();
        let (r1, r2) = (-wn * (zeta - s), -wn * (zeta + s));
        1.0 - (r2 * (r1 * t).exp() - r1 * (r2 * t).exp()) / (r2 - r1)
    }
}

/// Free space, the paper's trajectory.
fn free_space() -> Scenario {
    let mut s = default_scenario();
    s.target.enabled = false;
    s
}

/// Free space, the virtual trajectory at rest (it moves 1 nm at t = 0), `hold` seconds.
fn stationary(hold: f64) -> Scenario {
    let mut s = free_space();
    s.approach.gap = 0.0;
    s.approach.overshoot = 1e-9;
    s.approach.speed = 1.0;
    s.approach.hold_time = hold;
    s
}

/// Run and sample (t, W or EE point, virtual point, slider lambda) at the given times.
fn samples(
    sim: &mut Simulation,
    times: &[f64],
    use_w: bool,
) -> Vec<(f64, Vector3<f64>, Vector3<f64>, f64)> {
    let mech = sim.model.mech.clone();
    let mut data = Data::new();
    let mut out = Vec::new();
    let mut next = 0;
    while !sim.finished() && next < times.len() {
        sim.step();
        let t = sim.time();
        if t + 0.5 * sim.dt() >= times[next] {
            kinematics::forward_kinematics(&mech, &mut data, &sim.state.robot);
            let lambda = sim.state.robot.joint_positions[mech.slider()];
            let mut p = kinematics::ee_point(&mech, &data);
            if use_w {
                p -= data.joint_axis[mech.slider()] * lambda;
            }
            out.push((t, p, sim.model.trajectory.at(t).position, lambda));
            next += 1;
        }
    }
    assert_eq!(
        out.len(),
        times.len(),
        "the run stopped early: {:?}",
        sim.clock.failure
    );
    out
}

#[test]
fn prismatic_tracking_lags_by_speed_over_pose_gain() {
    let model = model();
    let s = free_space();
    let gain = s.tracking.pose_gain;
    let mut sim = Simulation::new(&model, &s, ControllerKind::Prismatic).unwrap();
    let peak_lag = 1.875 * (s.approach.gap + s.approach.overshoot) / s.approach_duration() / gain;
    let times = [1.0, 3.0, 5.0, 7.5, 10.0, 12.0, 14.0];
    for (t, w, x0, _) in samples(&mut sim, &times, true) {
        let expected = sim.model.trajectory.at(t).velocity / gain;
        let error = x0 - w;
        let miss = (error - expected).norm();
        println!(
            "t = {t:5.2} s: |e_W| = {:.4e} m, expected {:.4e} m, miss {:.2e}",
            error.norm(),
            expected.norm(),
            miss
        );
        assert!(
            miss < 0.03 * peak_lag,
            "t = {t}: e_W = {error:?}, expected {expected:?}"
        );
    }
    let m = sim.run(None);
    assert_eq!(m.status, Status::Ok);
}

#[test]
fn prismatic_tracking_settles_after_the_approach() {
    let model = model();
    let s = free_space();
    let mut sim = Simulation::new(&model, &s, ControllerKind::Prismatic).unwrap();
    let end = s.duration() - 1e-3;
    let (_, w, x0, _) = samples(&mut sim, &[end], true)[0];
    // Five seconds after the trajectory stopped, a first-order loop with 1/G_ee = 10 ms has
    // no lag left: what remains is far below the peak lag of ~8.8 um.
    assert!((x0 - w).norm() < 1e-8, "residual {:e} m", (x0 - w).norm());
}

#[test]
fn model_based_follows_the_virtual_trajectory_in_free_space() {
    let model = model();
    let s = free_space();
    let mut sim = Simulation::new(&model, &s, ControllerKind::ModelBased).unwrap();
    let times = [2.0, 5.0, 7.5, 10.0, 13.0, 16.0];
    let travel = s.approach.gap + s.approach.overshoot;
    let mut worst: f64 = 0.0;
    for (_, x, x0, _) in samples(&mut sim, &times, false) {
        worst = worst.max((x0 - x).norm());
    }
    println!("model_based free-space tracking error: {worst:.3e} m over a {travel} m travel");
    // Continuous time: e == 0 for all t. Left over: the DLS damping (lambda^2 / sigma^2 ~ 1e-4
    // of the commanded acceleration) and O(dt) discretisation, both far below 1e-4 of the travel
    // and below 1 % of the prismatic controller's designed lag.
    assert!(worst < 1e-4 * travel, "tracking error {worst:e} m");
}

/// Slider response to a constant axial force; returns (t, lambda, expected) at the sample
/// times, and checks lambda within `tolerance` (relative) from `settled` seconds on.
///
/// The arm is a series element: it holds W through its tracking loop, whose bandwidth is about
/// G_ee = 100 1/s. While that loop is in its transient, link 7 accelerates and the slider is not a
/// 1-DoF system yet; once it settles, link 7 is still and the slider obeys its impedance. With
/// the force sensor, the slider motor pushes the arm with (1 - m_s / Md) F from the first
/// instant, so the arm's transient is larger and lasts over the slower fast pole D / Md.
fn slider_step(
    virtual_mass: Option<f64>,
    times: &[f64],
    settled: f64,
    tolerance: f64,
) -> Vec<(f64, f64, f64)> {
    let model = model();
    let mut s = stationary(3.0);
    if let Some(md) = virtual_mass {
        s.slider.mass = Some(md);
        s.slider.force_sensor = true;
    }
    let m = virtual_mass.unwrap_or(model.end_effector_mass());
    let (e, d) = (s.slider.stiffness, s.slider.damping);
    let mut sim = Simulation::new(&model, &s, ControllerKind::Prismatic).unwrap();
    let force = -0.4; // N along k_a: pushes the EE back, as the contact does
    sim.model.probe_force = sim.model.trajectory.direction * force;
    let mut out = Vec::new();
    for (t, _, _, lambda) in samples(&mut sim, times, true) {
        let expected = force / e * step_response(m, d, e, t);
        println!("Md = {m}: t = {t:4.2} s lambda = {lambda:.5e} m, expected {expected:.5e} m");
        if t >= settled {
            assert!(
                (lambda - expected).abs() < tolerance * expected.abs(),
                "t = {t}: lambda = {lambda:e}, expected {expected:e}"
            );
        }
        out.push((t, lambda, expected));
    }
    out
}

#[test]
fn slider_responds_to_an_axial_force_as_its_impedance() {
    let samples = slider_step(None, &[0.05, 0.2, 0.5, 1.0, 2.0, 2.9], 0.2, 0.005);
    // The slow pole E / D dominates: at 2.9 s lambda is 1 - exp(-E t / D) of F / E.
    let (_, lambda, _) = samples[samples.len() - 1];
    let slow = -0.4 / 40.0 * (1.0 - (-40.0 * 2.9 / 500.0f64).exp());
    assert!(
        (lambda - slow).abs() < 0.02 * slow.abs(),
        "{lambda:e} vs {slow:e}"
    );
}

#[test]
fn slider_with_force_sensor_realises_a_different_virtual_mass() {
    let samples = slider_step(Some(40.0), &[0.2, 0.5, 1.0, 2.0, 2.9], 0.5, 0.015);
    // At 0.2 s the fast pole D / Md still shows: the response is the Md = 40 kg one, well apart
    // from the m_s = 4 kg one.
    let (t, lambda, expected) = samples[0];
    let with_slider_mass = -0.4 / 40.0 * step_response(4.0, 500.0, 40.0, t);
    assert!((lambda - expected).abs() < 0.25 * (lambda - with_slider_mass).abs());
}

#[test]
fn model_based_impedance_returns_from_an_initial_error_as_md_d_e_imply() {
    // No external force, so momentum is conserved and the GJM is exact: with the virtual
    // trajectory at rest and an initial pose error e0, the closed loop is
    // Md e'' + D e' + E e = 0, e(t) = e0 (1 - step(t)) along each axis of A.
    let model = model();
    let s = stationary(3.0);
    let mut sim = Simulation::new(&model, &s, ControllerKind::ModelBased).unwrap();
    let frame = sim.model.trajectory.frame;
    let offset_a = Vector3::new(1e-3, 0.0, -1e-3);
    sim.model.trajectory.start += frame * offset_a;
    let mb = &s.model_based;
    for (t, x, x0, _) in samples(&mut sim, &[0.05, 0.1, 0.2, 0.5, 1.0, 2.0], false) {
        let e_a = frame.transpose() * (x0 - x);
        for axis in [0usize, 2] {
            let expected = offset_a[axis]
                * (1.0 - step_response(mb.mass[axis], mb.damping[axis], mb.stiffness[axis], t));
            println!(
                "t = {t:4.2} s axis {axis}: e = {:.5e} m, expected {expected:.5e} m",
                e_a[axis]
            );
            assert!(
                (e_a[axis] - expected).abs() < 0.01 * offset_a[axis].abs(),
                "t = {t} axis {axis}: e = {:e}, expected {expected:e}",
                e_a[axis]
            );
        }
        assert!(
            e_a[1].abs() < 0.01 * 1e-3,
            "y_A had no initial error: e = {:e}",
            e_a[1]
        );
    }
}

// Controller "admittance": the reference frame obeys Ma e'' + Da e' + Ea e = F_int about the
// virtual trajectory (e = p_r - x0), exactly up to the semi-implicit Euler of one control period,
// and the arm tracks the reference with the GJM velocity controller, its twist fed forward.

#[test]
fn admittance_follows_the_virtual_trajectory_in_free_space() {
    let model = model();
    let s = free_space();
    let mut sim = Simulation::new(&model, &s, ControllerKind::Admittance).unwrap();
    let times = [2.0, 5.0, 7.5, 10.0, 13.0, 16.0];
    let travel = s.approach.gap + s.approach.overshoot;
    let mut worst: f64 = 0.0;
    for (_, x, x0, lambda) in samples(&mut sim, &times, false) {
        worst = worst.max((x0 - x).norm());
        assert_eq!(lambda, 0.0, "the slider is locked");
    }
    println!("admittance free-space tracking error: {worst:.3e} m over a {travel} m travel");
    // Without a wrench the reference follows x0 up to the Euler step of its impedance (O(dt)),
    // and with the reference's twist fed forward the arm's velocity loop follows it with no lag
    // of order xd0 / G_ee (the prismatic controller's 8.8 um here): what remains is of order
    // xdd0 / G_ee^2, far below 1e-4 of the travel.
    assert!(worst < 1e-4 * travel, "tracking error {worst:e} m");
}

#[test]
fn admittance_reference_returns_from_an_initial_offset_as_ma_da_ea_imply() {
    // The virtual trajectory at rest and moved by e0 after the controller took its start: the
    // reference starts e0 away from x0 and, without a wrench, returns as the step response of
    // (Ma, Da, Ea) along each axis of A (the reference's own dynamics, whatever the arm does);
    // the EE follows the reference.
    let model = model();
    let s = stationary(2.0);
    let mut sim = Simulation::new(&model, &s, ControllerKind::Admittance).unwrap();
    let frame = sim.model.trajectory.frame;
    let offset_a = Vector3::new(1e-3, 0.0, -1e-3);
    sim.model.trajectory.start += frame * offset_a;
    // The reference where the controller took it, at the old start (its offset from the
    // trajectory's start is what the controller keeps).
    sim.state.controller.admittance.reference_offset = -(frame * offset_a);
    let mb = &s.model_based;
    let start = sim.model.trajectory.start;
    for &t_sample in &[0.05, 0.1, 0.2, 0.5, 1.0] {
        let (t, x, x0, _) = samples(&mut sim, &[t_sample], false)[0];
        let reference = start + sim.state.controller.admittance.reference_offset;
        let e_ref = frame.transpose() * (x0 - reference);
        let e_ee = frame.transpose() * (x0 - x);
        for axis in [0usize, 2] {
            let expected = offset_a[axis]
                * (1.0 - step_response(mb.mass[axis], mb.damping[axis], mb.stiffness[axis], t));
            println!(
                "t = {t:4.2} s axis {axis}: reference {:.5e} m, EE {:.5e} m, expected {expected:.5e} m",
                e_ref[axis], e_ee[axis]
            );
            // The reference: Euler over 1e-4 s against time constants of 20 ms and more.
            assert!(
                (e_ref[axis] - expected).abs() < 2e-3 * offset_a[axis].abs(),
                "t = {t} axis {axis}: reference e = {:e}, expected {expected:e}",
                e_ref[axis]
            );
            // The EE follows the reference through the joint-rate loops (G_thetad against the
            // arm's inertia: a lag of tens of ms while the reference moves at up to 2.7 cm/s),
            // and has caught up once the reference slows down.
            let bound = if t < 0.5 { 0.15 } else { 2e-3 };
            assert!(
                (e_ee[axis] - e_ref[axis]).abs() < bound * offset_a[axis].abs(),
                "t = {t} axis {axis}: EE e = {:e}, reference {:e}",
                e_ee[axis],
                e_ref[axis]
            );
        }
        assert!(e_ref[1].abs() < 1e-3 * 1e-3, "y_A had no initial offset");
    }
}

#[test]
fn admittance_and_model_based_realise_the_same_impedance_on_the_papers_case() {
    // The same target impedance, realised by force (model_based) and by position (admittance):
    // on the paper's contact the headline figures agree to a few percent (the difference is the
    // admittance's tracking loop and its discrete reference), and both differ from the prismatic
    // controller's by far more.
    let (model, paper) = paper();
    let run = |kind| {
        let mut sim = Simulation::new(&model, &paper, kind).unwrap();
        let m = sim.run(None);
        assert_eq!(m.status, Status::Ok, "{kind:?}");
        m
    };
    let mb = run(ControllerKind::ModelBased);
    let ad = run(ControllerKind::Admittance);
    let pr = run(ControllerKind::Prismatic);
    let close = |name: &str, a: f64, m: f64, p: f64| {
        let rel = (a - m).abs() / m.abs();
        println!("{name}: admittance {a:.5e}, model_based {m:.5e}, prismatic {p:.5e}");
        assert!(rel < 0.05, "{name}: {a} against model_based's {m}");
        assert!(
            (p - m).abs() > 4.0 * (a - m).abs(),
            "{name}: prismatic {p} is not farther from model_based {m} than admittance {a}"
        );
    };
    close(
        "peak contact force [N]",
        ad.peak_contact_force,
        mb.peak_contact_force,
        pr.peak_contact_force,
    );
    close(
        "peak base rate [deg/s]",
        ad.peak_base_rate,
        mb.peak_base_rate,
        pr.peak_base_rate,
    );
    close(
        "target final speed [m/s]",
        ad.final_target_velocity
            .iter()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt(),
        mb.final_target_velocity
            .iter()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt(),
        pr.final_target_velocity
            .iter()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt(),
    );
    assert_eq!(ad.slider_min, 0.0);
    assert_eq!(ad.slider_max, 0.0);
}

// model_based's G = Jdot_D thetad is a backward difference of J_D over one control period. It
// divided by the nominal `control.period` while the updates came every `period / dt` steps
// rounded, so a period that is not a whole number of steps scaled G by their ratio (2 % at
// 0.98 ms, against the 1 ms its updates are apart).
#[test]
fn model_based_differences_j_d_over_the_time_between_updates_not_the_nominal_period() {
    let (model, mut s) = crate::common::paper();
    s.approach.speed *= 4.0;
    s.approach.hold_time = 0.5;
    // Debug prints every metric in full (and a NaN as NaN, which == would not match).
    let run = |period: f64| {
        let mut s = s.clone();
        s.control.period = Some(period);
        let mut sim = Simulation::new(&model, &s, ControllerKind::ModelBased).unwrap();
        sim.run(None)
    };
    let same = |a: &ffsweep::sim::metrics::RunMetrics, b: &ffsweep::sim::metrics::RunMetrics| {
        format!("{a:?}") == format!("{b:?}")
    };
    // 0.98 ms, 1 ms and 1.02 ms all update every 10 steps of 0.1 ms: the same run.
    let whole = run(1e-3);
    assert_eq!(whole.status, Status::Ok);
    assert!(whole.peak_contact_force > 0.0, "the case makes contact");
    for period in [0.98e-3, 1.02e-3] {
        let other = run(period);
        assert!(
            same(&other, &whole),
            "{period} s: {other:?}\n1 ms: {whole:?}"
        );
    }
}
