//! Capture, the impedance schedule, sensors and actuators, each against what it implies:
//!
//! - everything is off by default, and a schedule that names the values already in force
//!   changes nothing (to the bit);
//! - the capture comes the closing time after the first contact when that contact holds, and
//!   not at all when no contact holds that long;
//! - with the grasp, the target stays on the EE (the spring-damper's static deflection) and the
//!   robot and target momenta still cancel;
//! - the rebound of a free target off the passive robot: an elastic contact (Hunt-Crossley
//!   alpha = 0) separates at the approach speed, a damped one at Hunt-Crossley's restitution;
//! - zero noise in the `noisy` rate mode is the ideal sensor to the bit; the slider force's noise
//!   in the `difference` mode has the standard deviation derived from the filter;
//! - closing the revolute loops on differences with the default gains diverges, reported, not a
//!   crash; a torque limit holds every joint at or under it, for a reported time;
//! - a gap trigger fires when the gap first reaches its value; a retracted setpoint delays the
//!   first contact;
//! - the lane backend gives the scalar reference's rows to the bit with all of it on (a held
//!   setpoint and the base-frame reference in some lanes of a group, not in others).

use crate::common::*;
use ffsweep::backend::cpu::CpuBackend;
use ffsweep::backend::Backend;
use ffsweep::dynamics::{kinematics, Data};
use ffsweep::sim::metrics::{RunMetrics, Status};
use ffsweep::sim::scenario::{
    ControllerKind, Phase, ReferenceFrame, Setpoint, Trigger, VelocityMode,
};
use ffsweep::sim::trace::Trace;
use ffsweep::sim::Simulation;
use ffsweep::sweep::instance::Instance;

/// Every column of two rows, as text (NaN equal to NaN).
fn same_rows(a: &RunMetrics, b: &RunMetrics) -> bool {
    let text = |m: &RunMetrics| {
        m.columns(7)
            .into_iter()
            .map(|c| format!("{}={:?}", c.name, c.value))
            .collect::<Vec<_>>()
    };
    text(a) == text(b)
}

#[test]
fn a_schedule_that_names_the_values_in_force_changes_nothing() {
    let (model, base) = paper();
    for kind in [ControllerKind::Prismatic, ControllerKind::ModelBased] {
        let plain = run(&model, &base, kind);
        let mut s = base.clone();
        let mut p = Phase::new(Trigger::Time);
        p.at = Some(1.0);
        p.ramp = 0.5;
        p.stiffness = Some(s.slider.stiffness);
        p.damping = Some(s.slider.damping);
        p.setpoint = Some(ffsweep::sim::scenario::Setpoint::Value(0.0));
        p.damping_scale = Some(s.model_based.damping_scale);
        p.stiffness_scale = Some(s.model_based.stiffness_scale);
        s.schedule = vec![p];
        let mut scheduled = run(&model, &s, kind);
        assert!((scheduled.phase_time[0] - 1.0).abs() < 1e-9, "{kind:?}");
        scheduled.phase_time = plain.phase_time;
        assert!(same_rows(&plain, &scheduled), "{kind:?}");
    }
}

#[test]
fn capture_comes_the_closing_time_after_a_contact_that_holds() {
    let (model, base) = paper();
    let plain = run(&model, &base, ControllerKind::Prismatic);
    assert!(
        plain.contact_time > 1.0,
        "the paper's push holds {} s",
        plain.contact_time
    );
    let mut s = base.clone();
    s.capture.enabled = true;
    s.capture.closing_time = 0.5;
    let m = run(&model, &s, ControllerKind::Prismatic);
    assert!(m.captured);
    let expected = plain.first_contact_time + 0.5;
    assert!(
        (m.capture_time - expected).abs() <= 2.0 * s.integrator.dt,
        "captured at {} s, expected {expected} s",
        m.capture_time
    );
    // Without the grasp, capture is only recorded: the run is the same.
    assert_eq!(m.peak_contact_force, plain.peak_contact_force);
    assert_eq!(m.peak_base_rate, plain.peak_base_rate);
    assert!(m.peak_base_rate_after_capture <= m.peak_base_rate);

    s.capture.closing_time = plain.contact_time + 1.0;
    let never = run(&model, &s, ControllerKind::Prismatic);
    assert!(!never.captured);
    assert!(never.capture_time.is_nan() && never.peak_base_rate_after_capture.is_nan());
}

/// The EE centre and the target centre at the end of a run.
fn centres(sim: &Simulation) -> (nalgebra::Vector3<f64>, nalgebra::Vector3<f64>) {
    let mut d = Data::new();
    kinematics::forward_kinematics(&sim.model.mech, &mut d, &sim.state.robot);
    (
        kinematics::ee_point(&sim.model.mech, &d),
        sim.state.target.position,
    )
}

#[test]
fn the_grasp_holds_the_target_on_the_ee_and_momentum_still_cancels() {
    let (model, base) = paper();
    let mut s = base.clone();
    s.capture.enabled = true;
    s.capture.grasp = true;
    let mut sim = Simulation::new(&model, &s, ControllerKind::Prismatic).unwrap();
    let m = sim.run(None);
    assert_eq!(m.status, Status::Ok, "{}", m.failure);
    assert!(m.captured && m.peak_grasp_force > 0.0);
    // After the capture the pair moves together: the relative speed at the end is that of a
    // spring-damper pair settling, far below the approach speed.
    assert!(
        m.final_relative_speed < 1e-3,
        "relative speed {} m/s at the end",
        m.final_relative_speed
    );
    let (ee, target) = centres(&sim);
    let held = (target - ee).norm() - s.target.radius - sim.model.mech.ee_radius;
    assert!(held.abs() < 5e-3, "gap {held} m between the held spheres");
    // The grasp is internal: the total momentum stays what it was (the integrator's drift).
    let plain = run(&model, &base, ControllerKind::Prismatic);
    assert!(
        m.linear_momentum_drift < 10.0 * plain.linear_momentum_drift.max(1e-9),
        "drift {} vs {} without the grasp",
        m.linear_momentum_drift,
        plain.linear_momentum_drift
    );
}

/// A free target flying at `speed` into the EE of the passive robot (its slider free), with
/// the contact's Hunt-Crossley `alpha`.
fn rebound(alpha: f64, speed: f64) -> RunMetrics {
    let (model, mut s) = paper();
    s.capture.enabled = true;
    s.capture.closing_time = 10.0;
    s.contact.damping = alpha;
    s.contact.friction = 0.0;
    // One impact: the run ends (0.5 s) before the slider, sent off at about twice the
    // target's speed, could come back.
    s.approach.speed = (s.approach.gap + s.approach.overshoot) / 0.5;
    s.approach.hold_time = 0.0;
    let sim = Simulation::new(&model, &s, ControllerKind::Passive).unwrap();
    let (ee, target) = centres(&sim);
    let towards = (ee - target).normalize() * speed;
    s.target.velocity = [towards.x, towards.y, towards.z];
    run(&model, &s, ControllerKind::Passive)
}

#[test]
fn an_elastic_contact_separates_at_the_approach_speed_and_a_damped_one_slower() {
    let speed = 0.02;
    let elastic = rebound(0.0, speed);
    assert_eq!(
        elastic.contact_episodes, 1,
        "the target reaches the EE once"
    );
    assert!(
        (elastic.separation_speed - speed).abs() < 0.01 * speed,
        "elastic: separates at {} m/s, approached at {speed}",
        elastic.separation_speed
    );
    // Hunt-Crossley's damping alpha = 3 (1 - e) / (2 v_in) gives the restitution
    // e = 1 - 2 alpha v_in / 3 for small alpha v_in.
    let alpha = 0.3;
    let damped = rebound(alpha, speed);
    let restitution = 1.0 - 2.0 * alpha * speed / 3.0;
    assert!(damped.separation_speed < elastic.separation_speed);
    assert!(
        (damped.separation_speed / speed - restitution).abs() < 1e-3,
        "damped: separates at {} m/s, restitution {restitution} implies {} m/s",
        damped.separation_speed,
        restitution * speed
    );
}

#[test]
fn zero_noise_on_noisy_rates_is_the_ideal_sensor() {
    let (model, base) = paper();
    let mut s = base.clone();
    s.sensors.velocity = VelocityMode::Noisy;
    for kind in [ControllerKind::Prismatic, ControllerKind::ModelBased] {
        let ideal = run(&model, &base, kind);
        let noisy = run(&model, &s, kind);
        assert!(same_rows(&ideal, &noisy), "{kind:?}");
    }
}

/// Slider force samples [N] of the free-space hold with the revolute loops open (no gain), the
/// slider's position measured with noise `sigma` [m] and its rate by filtered differences.
fn slider_forces(sigma: f64, cutoff: f64, seed: u64) -> Vec<f64> {
    let (model, mut s) = paper();
    s.target.enabled = false;
    s.approach.gap = 0.0;
    s.approach.overshoot = 1e-9;
    s.approach.speed = 1.0;
    s.approach.hold_time = 1.0;
    s.tracking.joint_gain = 0.0;
    s.sensors.velocity = VelocityMode::Difference;
    s.sensors.slider_noise = sigma;
    s.sensors.rate_cutoff_hz = cutoff;
    s.run.trace_rate = 1.0 / s.integrator.dt;
    let mut sim = Simulation::with_seed(&model, &s, ControllerKind::Prismatic, seed).unwrap();
    let mut trace = Trace::new(s.run.trace_rate, s.integrator.dt, model.n_revolute);
    let m = sim.run(Some(&mut trace));
    assert_eq!(m.status, Status::Ok, "{}", m.failure);
    trace.rows.iter().skip(10).map(|r| r.slider_force).collect()
}

#[test]
fn the_slider_force_noise_of_filtered_differences_has_the_derived_deviation() {
    let (_, s) = paper();
    let sigma = 1e-6;
    let cutoff = 1000.0;
    let period = s.integrator.dt;
    let a = period / (period + 1.0 / (std::f64::consts::TAU * cutoff));
    let (e, d) = (s.slider.stiffness, s.slider.damping);
    // u_noise = -E n_k - D y_k, y the low-passed difference (n_k - n_(k-1)) / T_c:
    // var = E^2 s^2 + D^2 (a/T_c)^2 s^2 2/(2-a) + 2 E D (a/T_c) s^2.
    let g = a / period;
    let expected = (e * e + d * d * g * g * 2.0 / (2.0 - a) + 2.0 * e * d * g).sqrt() * sigma;
    let clean = slider_forces(0.0, cutoff, 7);
    let noisy = slider_forces(sigma, cutoff, 7);
    let diff: Vec<f64> = noisy.iter().zip(&clean).map(|(x, y)| x - y).collect();
    let n = diff.len() as f64;
    let mean = diff.iter().sum::<f64>() / n;
    let std = (diff.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    assert!(
        (std / expected - 1.0).abs() < 0.05,
        "slider force noise {std} N, derived {expected} N"
    );
    // Reproducible in the seed, and another seed draws other noise.
    assert_eq!(noisy, slider_forces(sigma, cutoff, 7));
    assert_ne!(noisy, slider_forces(sigma, cutoff, 8));
}

#[test]
fn revolute_loops_closed_on_differences_diverge_and_are_reported() {
    let (model, mut s) = paper();
    s.sensors.velocity = VelocityMode::Difference;
    // Predicted before the run: the explicit loop's fastest mode is past its bound.
    let sim = Simulation::new(&model, &s, ControllerKind::Prismatic).unwrap();
    let predicted = ffsweep::sim::rate_loop::explicit_rate_loop(&sim).unwrap();
    assert!(!predicted.stable(), "{predicted:?}");
    assert!(ffsweep::sim::rate_loop::warning(&sim).is_some());
    let m = run(&model, &s, ControllerKind::Prismatic);
    assert_eq!(m.status, Status::Diverged, "{}", m.failure);
    assert!(!m.failure.is_empty());
}

#[test]
fn the_rate_loop_bound_parts_gains_that_diverge_on_differences_from_those_that_do_not() {
    // Control at 1 kHz, rates by unfiltered differences: the gain the bound allows, 20 % under
    // and 30 % over it, on the paper's approach shortened to 0.5 s.
    let (model, mut s) = paper();
    s.sensors.velocity = VelocityMode::Difference;
    s.control.period = Some(1e-3);
    let sim = Simulation::new(&model, &s, ControllerKind::Prismatic).unwrap();
    let bound = ffsweep::sim::rate_loop::explicit_rate_loop(&sim).unwrap();
    assert!(!bound.stable());
    assert_eq!(
        bound.joint, 6,
        "the wrist joint, of the smallest inertia: {bound:?}"
    );
    for (factor, diverges) in [(0.8, false), (1.3, true)] {
        let mut t = s.clone();
        t.tracking.joint_gain = factor * bound.largest_stable_joint_gain;
        t.slider.damping *= t.tracking.joint_gain / s.tracking.joint_gain;
        let sim = Simulation::new(&model, &t, ControllerKind::Prismatic).unwrap();
        let r = ffsweep::sim::rate_loop::explicit_rate_loop(&sim).unwrap();
        assert_eq!(r.stable(), !diverges, "{r:?}");
        let m = Simulation::new(
            &model,
            &ffsweep::bench::shortened(&t, 0.5),
            ControllerKind::Prismatic,
        )
        .unwrap()
        .run(None);
        assert_eq!(
            m.status == Status::Diverged,
            diverges,
            "gain {} N m s/rad ({factor} of the bound): {} {}",
            t.tracking.joint_gain,
            m.status.name(),
            m.failure
        );
    }
}

#[test]
fn a_torque_limit_holds_every_joint_at_or_under_it_for_a_reported_time() {
    let (model, base) = paper();
    let plain = run(&model, &base, ControllerKind::Prismatic);
    let peak = plain.peak_joint_torque.iter().cloned().fold(0.0, f64::max);
    let limit = 0.5 * peak;
    let mut s = base.clone();
    s.actuators.torque_limit = Some(limit);
    let m = run(&model, &s, ControllerKind::Prismatic);
    assert_eq!(m.status, Status::Ok, "{}", m.failure);
    for (j, t) in m.peak_joint_torque.iter().enumerate() {
        assert!(
            *t <= limit * (1.0 + 1e-12),
            "joint {}: {t} N m > {limit}",
            j + 1
        );
    }
    assert!(m.saturation_time > 0.0 && m.saturation_time < m.simulated_time);
    assert_eq!(plain.saturation_time, 0.0);
}

#[test]
fn a_gap_trigger_fires_when_the_gap_first_reaches_its_value() {
    let (model, base) = paper();
    let plain = run(&model, &base, ControllerKind::Prismatic);
    let mut s = base.clone();
    let mut p = Phase::new(Trigger::Gap);
    p.gap = Some(0.0);
    p.stiffness = Some(s.slider.stiffness);
    s.schedule = vec![p];
    let m = run(&model, &s, ControllerKind::Prismatic);
    // The gap reaches 0 in the step before the first contact.
    assert!(
        (m.phase_time[0] - plain.first_contact_time).abs() <= 1.5 * s.integrator.dt,
        "fired at {} s, first contact at {} s",
        m.phase_time[0],
        plain.first_contact_time
    );
}

#[test]
fn a_retracted_setpoint_starts_the_slider_there_and_delays_the_first_contact() {
    let (model, base) = paper();
    let plain = run(&model, &base, ControllerKind::Prismatic);
    let mut s = base.clone();
    // Retracted 1 mm: the virtual trajectory's 2 mm overshoot still reaches the target.
    s.slider.setpoint = -0.001;
    let sim = Simulation::new(&model, &s, ControllerKind::Prismatic).unwrap();
    let slider = sim.model.mech.n_revolute;
    assert_eq!(sim.state.robot.joint_positions[slider], -0.001);
    let m = run(&model, &s, ControllerKind::Prismatic);
    assert!(
        m.first_contact_time > plain.first_contact_time,
        "{} vs {}",
        m.first_contact_time,
        plain.first_contact_time
    );
}

#[test]
fn the_lane_backend_matches_the_scalar_reference_with_capture_noise_and_limits() {
    let (model, base) = paper();
    let mut s = base.clone();
    s.capture.enabled = true;
    s.capture.grasp = true;
    let mut soften = Phase::new(Trigger::Gap);
    soften.gap = Some(0.002);
    soften.stiffness = Some(20.0);
    soften.ramp = 0.05;
    let mut rigid = Phase::new(Trigger::Capture);
    rigid.delay = 0.2;
    rigid.stiffness = Some(400.0);
    rigid.stiffness_scale = Some(2.0);
    rigid.ramp = 0.3;
    s.schedule = vec![soften, rigid];
    s.sensors.joint_noise_deg = 0.001;
    s.sensors.velocity = VelocityMode::Noisy;
    s.sensors.joint_rate_noise_deg_s = 0.01;
    s.sensors.force_noise = 0.05;
    s.sensors.force_bias = [0.02, -0.01, 0.0];
    s.sensors.force_cutoff_hz = 200.0;
    s.actuators.torque_limit = Some(5.0);
    s.actuators.delay_periods = 1;
    let instances: Vec<Instance> = (0..6u64)
        .map(|k| {
            let controller = if k % 2 == 0 {
                ControllerKind::Prismatic
            } else {
                ControllerKind::ModelBased
            };
            let mut scenario = s.clone();
            scenario.target.mass *= 1.0 + 0.1 * k as f64;
            if k >= 2 {
                // Lanes that hold the setpoint and the reference in the base frame beside
                // lanes that do not, on a target drifting in.
                scenario.schedule[0].setpoint = Some(Setpoint::Hold);
                scenario.schedule[1].reference = Some(ReferenceFrame::Base);
                scenario.target.closing_speed = Some(5e-4 * k as f64);
            }
            let mut instance = Instance::single(scenario, controller);
            instance.id = k;
            instance.seed = 1000 + k;
            instance
        })
        .collect();
    let reference = CpuBackend::scalar(1).run(&model, &instances);
    let lanes = CpuBackend::new(2).run(&model, &instances);
    for (a, b) in reference.iter().zip(&lanes) {
        assert!(same_rows(a, b));
    }
    assert!(reference.iter().any(|m| m.captured));
}

#[test]
fn sweeping_a_phase_the_base_scenario_lacks_is_refused_with_the_line_and_key() {
    let dir = temp_dir("capture-missing-phase");
    let base = root().join("sweeps/capture_paper.toml");
    let config = dir.join("sweep.toml");
    std::fs::write(
        &config,
        format!(
            "[sweep]\nbase = {base:?}\ncontrollers = [\"prismatic\"]\n\n[[axes]]\nparameter = \"schedule[3].gap\"\nvalues = [0.001, 0.002]\n"
        ),
    )
    .unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args(["sweep", config.to_str().unwrap(), "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("sweep.toml:6:1: key `axes[0].parameter`")
            && stderr.contains("the base scenario has 3 phases"),
        "{stderr}"
    );
}

/// Run `ffsweep COMMAND CONFIG --out DIR` on `config` (text, written to `dir`/`name`); its exit
/// code and standard error.
fn refused_config(
    dir: &std::path::Path,
    name: &str,
    command: &str,
    config: &str,
) -> (Option<i32>, String) {
    let path = dir.join(name);
    std::fs::write(&path, config).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args([command, path.to_str().unwrap(), "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn optimizing_a_phase_the_base_scenario_lacks_is_refused_with_the_line_and_key() {
    let dir = temp_dir("capture-missing-phase-optimize");
    let base = root().join("sweeps/capture_paper.toml");
    let (code, stderr) = refused_config(
        &dir,
        "optimize.toml",
        "optimize",
        &format!(
            "[optimize]\nbase = {base:?}\ncontrollers = [\"prismatic\"]\nbudget = 8\n\n[[variables]]\nparameter = \"schedule[3].stiffness\"\nmin = 10.0\nmax = 100.0\n\n[[objectives]]\nmetric = \"peak_base_rate_degps\"\n"
        ),
    );
    assert_eq!(code, Some(2), "{stderr}");
    assert!(
        stderr.contains("optimize.toml:7:1: key `variables[0].parameter`")
            && stderr.contains("`schedule[3].stiffness` names phase 3 of the schedule")
            && stderr.contains("the base scenario has 3 phases"),
        "{stderr}"
    );
    // A phase the base has is accepted by the same check (the file fails on nothing else).
    let path = dir.join("fine.toml");
    std::fs::write(
        &path,
        format!(
            "[optimize]\nbase = {base:?}\ncontrollers = [\"prismatic\"]\nbudget = 8\n\n[[variables]]\nparameter = \"schedule[2].stiffness\"\nmin = 10.0\nmax = 100.0\n\n[[objectives]]\nmetric = \"peak_base_rate_degps\"\n"
        ),
    )
    .unwrap();
    let config =
        ffsweep::study::config::OptimizeConfig::load(&path, &ffsweep::sweep::load::model_facts);
    assert!(config.is_ok(), "{:?}", config.err());
}

#[test]
fn a_sensitivity_factor_on_a_phase_the_base_scenario_lacks_is_refused_with_the_line_and_key() {
    let dir = temp_dir("capture-missing-phase-sensitivity");
    let base = root().join("sweeps/capture_paper.toml");
    let config = |k: usize| {
        format!(
            "[sensitivity]\nbase = {base:?}\ncontrollers = [\"prismatic\"]\nmethod = \"morris\"\nsamples = 4\nmetrics = [\"peak_base_rate_degps\"]\n\n[[factors]]\nparameter = \"approach.speed\"\nmin = 2.0e-4\nmax = 8.0e-4\n\n[[factors]]\nparameter = \"schedule[{k}].delay\"\nmin = 0.0\nmax = 1.0\n"
        )
    };
    let (code, stderr) = refused_config(&dir, "sensitivity.toml", "sensitivity", &config(3));
    assert_eq!(code, Some(2), "{stderr}");
    assert!(
        stderr.contains("sensitivity.toml:14:1: key `factors[1].parameter`")
            && stderr.contains("`schedule[3].delay` names phase 3 of the schedule")
            && stderr.contains("the base scenario has 3 phases"),
        "{stderr}"
    );
    let path = dir.join("fine.toml");
    std::fs::write(&path, config(2)).unwrap();
    let loaded =
        ffsweep::study::config::SensitivityConfig::load(&path, &ffsweep::sweep::load::model_facts);
    assert!(loaded.is_ok(), "{:?}", loaded.err());
}

#[test]
fn a_sweep_summary_counts_the_captures_per_controller() {
    let dir = temp_dir("capture-summary");
    let base = root().join("sweeps/capture_paper.toml");
    let config = dir.join("captures.toml");
    std::fs::write(
        &config,
        format!(
            "[sweep]\nbase = {base:?}\ncontrollers = [\"model_based\", \"prismatic\"]\n\n[[axes]]\nparameter = \"slider.stiffness\"\nvalues = [40.0, 400.0]\n"
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args(["sweep", config.to_str().unwrap(), "--threads", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    let section = summary
        .split("## Captures")
        .nth(1)
        .unwrap_or_else(|| panic!("{summary}"));
    let runs = ffsweep::output::parquet::read_table(&out.join("runs.parquet")).unwrap();
    let captured = ffsweep::study::store::float_column(&runs, "captured").unwrap();
    let controller = ffsweep::study::store::text_column(&runs, "controller").unwrap();
    for c in ["model_based", "prismatic"] {
        let n = (0..runs.height())
            .filter(|&i| controller[i] == c && captured[i] == 1.0)
            .count();
        assert!(
            section.contains(&format!("| {c} | {n} | 2 |")),
            "{c}: {n} captured; {section}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_heatmap_of_the_captured_share_and_one_conditioned_on_capture() {
    use ffsweep::sweep::config::Condition;
    let c = Condition::parse("captured").unwrap();
    assert!(c.holds(1.0) && !c.holds(0.0) && !c.holds(f64::NAN));
    let c = Condition::parse("not captured").unwrap();
    assert!(c.holds(0.0) && !c.holds(1.0));
    let c = Condition::parse("peak_contact_force_N <= 5").unwrap();
    assert!(c.holds(5.0) && !c.holds(5.1) && c.describe() == "peak_contact_force_N <= 5");
    assert!(Condition::parse("captured or not").is_err());
    assert!(Condition::parse("x < five").is_err());

    let dir = temp_dir("capture-heatmap-where");
    let base = root().join("sweeps/capture_paper.toml");
    let text = |condition: &str| {
        format!(
            "[sweep]\nbase = {base:?}\ncontrollers = [\"model_based\", \"prismatic\"]\n\n[scenario.target]\nmass = 500.0\n\n[[axes]]\nparameter = \"slider.stiffness\"\nvalues = [40.0, 400.0]\n\n[[axes]]\nparameter = \"slider.damping\"\nvalues = [100.0, 400.0]\n\n[[heatmaps]]\nx = \"slider.stiffness\"\ny = \"slider.damping\"\nmetric = \"captured\"\naggregate = \"share\"\n\n[[heatmaps]]\nx = \"slider.stiffness\"\ny = \"slider.damping\"\nmetric = \"peak_base_rate_degps\"\nwhere = {condition:?}\n\n[[scatter]]\nx = \"peak_contact_force_N\"\ny = \"peak_base_rate_degps\"\nwhere = \"captured\"\n"
        )
    };
    // A condition on a column that does not exist: refused with its line.
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, text("captred")).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args(["sweep", bad.to_str().unwrap(), "--out"])
        .arg(dir.join("bad"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("key `heatmaps[1].where`") && stderr.contains("did you mean `captured`"),
        "{stderr}"
    );
    let config = dir.join("where.toml");
    std::fs::write(&config, text("captured")).unwrap();
    let out = dir.join("out");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args(["sweep", config.to_str().unwrap(), "--threads", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("Share of runs: captured") && summary.contains("where captured"),
        "{summary}"
    );
    assert!(
        summary.contains("scenario: target.mass = 500 kg"),
        "{summary}"
    );
    for f in [
        "captured__slider.damping_vs_slider.stiffness__share.png",
        "peak_base_rate_degps__slider.damping_vs_slider.stiffness__mean__where_captured.png",
    ] {
        assert!(out.join("heatmaps").join(f).exists(), "{f}: {summary}");
    }
    let scatter = "peak_base_rate_degps_vs_peak_contact_force_N__by_controller__where_captured.png";
    assert!(out.join("figures").join(scatter).exists(), "{summary}");
    assert!(
        summary.contains(
            "Peak base angular rate against peak contact force (8 instances, where captured)"
        ) || summary.contains("where captured); scenario"),
        "{summary}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
