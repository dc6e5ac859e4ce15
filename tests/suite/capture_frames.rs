//! The capture options of SPEC section 10 that follow the robot's satellite and the target's
//! approach, each against what it implies:
//!
//! - a target drifting in at 1 cm/s, captured with grasp and rigidised: with the reference held
//!   in the base frame (`reference = "base"`) the compound drifts and the run ends `ok` over an
//!   8 s hold, with the inertial reference it is dragged back and the run does not;
//! - the target's velocity in frame A is the inertial velocity it maps to (the same rows to the
//!   bit), closes along -z_A, and is refused together with an inertial one;
//! - `setpoint = "hold"` puts lambda0 at the slider's position at the trigger (the slider's
//!   spring exerts nothing at that step);
//! - `peak_base_rate_from_contact_degps` lies between 0 and the run's peak, its RMS
//!   (`rms_base_rate_from_contact_degps`) below it, and both are NaN without contact;
//! - a schedule key may name its phase by name (`schedule[soften].stiffness`), and an unknown
//!   name is refused with file, line and key;
//! - a `corners+random` replicate design puts the first replicates at the dispersions'
//!   extremes and leaves the random ones as the `random` design draws them.

use crate::common::*;
use ffsweep::control::schedule::SETPOINT;
use ffsweep::sim::metrics::{RunMetrics, Status};
use ffsweep::sim::scenario::{ControllerKind, ReferenceFrame, Scenario, Setpoint};
use ffsweep::sim::Simulation;
use std::path::Path;

/// sweeps/capture_paper.toml with the target drifting in at `closing` [m/s] and an 8 s hold,
/// its post-capture phase (the third) in frame `reference`.
fn drifting(closing: f64, reference: ReferenceFrame) -> Scenario {
    let mut s = Scenario::load(&root().join("sweeps/capture_paper.toml")).unwrap();
    s.approach.hold_time = 8.0;
    s.target.closing_speed = Some(closing);
    s.schedule[2].reference = Some(reference);
    s
}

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
fn a_captured_drifting_target_held_in_the_base_frame_stays_stable() {
    let model = model();
    for kind in [ControllerKind::ModelBased, ControllerKind::Prismatic] {
        let held = run(&model, &drifting(0.01, ReferenceFrame::Base), kind);
        assert!(held.captured, "{kind:?}: captured");
        assert_eq!(held.status, Status::Ok, "{kind:?}: {}", held.failure);
        assert!(
            held.max_condition_number < 20.0,
            "{kind:?}: condition {}",
            held.max_condition_number
        );
        assert!(
            held.peak_base_rate_after_capture < 1.0,
            "{kind:?}: {} deg/s after capture",
            held.peak_base_rate_after_capture
        );
        // The compound drifts on with the target's momentum.
        let compound = 1000.0 * 0.01 / (1000.0 + 100.0 + 28.39);
        let drift = nalgebra::Vector3::from(held.final_base_velocity).norm();
        assert!(
            (drift - compound).abs() < 0.2 * compound,
            "{kind:?}: base drifts at {drift} m/s, the compound's momentum gives {compound}"
        );
        let dragged = run(&model, &drifting(0.01, ReferenceFrame::Inertial), kind);
        assert!(dragged.captured, "{kind:?}: captured in I too");
        assert_ne!(
            dragged.status,
            Status::Ok,
            "{kind:?}: the inertial reference drags the compound back"
        );
    }
}

#[test]
fn the_target_velocity_in_frame_a_is_the_inertial_velocity_it_maps_to() {
    let model = model();
    let mut a = default_scenario();
    a.approach.hold_time = 0.5;
    a.target.closing_speed = Some(0.003);
    a.target.lateral_speed_x = Some(-0.001);
    a.target.lateral_speed_y = Some(0.0005);
    let sim = Simulation::new(&model, &a, ControllerKind::Prismatic).unwrap();
    let v = sim.state.target.velocity;
    let frame = sim.model.trajectory.frame;
    let along = |c: usize| v.dot(&frame.column(c));
    assert!((along(2) + 0.003).abs() < 1e-15, "closing along -z_A");
    assert!((along(0) + 0.001).abs() < 1e-15 && (along(1) - 0.0005).abs() < 1e-15);
    assert!(
        v.dot(&sim.model.trajectory.direction) < 0.0,
        "towards the robot"
    );
    let mut inertial = default_scenario();
    inertial.approach.hold_time = 0.5;
    inertial.target.velocity = v.into();
    for kind in [ControllerKind::Prismatic, ControllerKind::ModelBased] {
        assert!(
            same_rows(&run(&model, &a, kind), &run(&model, &inertial, kind)),
            "{kind:?}"
        );
    }
    // Both forms at once are refused, with the key.
    let text = "[target]\nvelocity = [0.0, 0.0, 0.01]\nclosing_speed = 0.01\n";
    let err = Scenario::from_toml(text, "both.toml")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("both.toml") && err.contains("target.velocity") && err.contains("frame A"),
        "{err}"
    );
}

#[test]
fn a_held_setpoint_is_the_slider_position_at_the_trigger() {
    let model = model();
    let mut s = Scenario::load(&root().join("sweeps/capture_paper.toml")).unwrap();
    s.approach.hold_time = 0.5;
    // The gap phase holds the slider where a slow extension has brought it.
    s.schedule[0].ramp = 40.0;
    s.schedule[1].setpoint = Some(Setpoint::Hold);
    s.schedule[1].stiffness = Some(4000.0);
    s.schedule[1].ramp = 0.0;
    let mut sim = Simulation::new(&model, &s, ControllerKind::Prismatic).unwrap();
    let slider = sim.model.mech.slider();
    let mut checked = false;
    while !sim.finished() {
        let lambda = sim.state.robot.joint_positions[slider];
        let before = sim.state.schedule.fired_at[1];
        sim.step();
        let t = sim.state.schedule.fired_at[1];
        if before.is_nan() && !t.is_nan() {
            let g =
                ffsweep::control::schedule::gains_at(&sim.model.schedule, &sim.state.schedule, t);
            assert_eq!(g.value[SETPOINT], lambda, "lambda0 at the trigger");
            assert!(lambda < -1e-4, "still partly retracted: {lambda}");
            checked = true;
        }
    }
    assert!(checked, "the gap phase fired");
    // A held setpoint in the TOML form, and a word that is not one.
    let ok = "[[schedule]]\ntrigger = \"time\"\nat = 1.0\nsetpoint = \"hold\"\n";
    assert!(Scenario::from_toml(ok, "hold.toml").unwrap().schedule[0].holds_setpoint());
    let bad = "[[schedule]]\ntrigger = \"time\"\nat = 1.0\nsetpoint = \"keep\"\n";
    let err = Scenario::from_toml(bad, "keep.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("keep.toml") && err.contains("hold"), "{err}");
}

#[test]
fn the_peak_base_rate_from_contact_lies_within_the_run_peak() {
    let (model, paper) = paper();
    for kind in [ControllerKind::Prismatic, ControllerKind::ModelBased] {
        let m = run(&model, &paper, kind);
        let from = m.peak_base_rate_from_contact;
        assert!(
            from >= 0.0 && from <= m.peak_base_rate,
            "{kind:?}: {from} vs peak {}",
            m.peak_base_rate
        );
        // Its RMS over the same steps lies below it.
        let rms = m.rms_base_rate_from_contact;
        assert!(
            rms > 0.0 && rms <= from,
            "{kind:?}: RMS {rms} vs peak {from}"
        );
        let mut s = paper.clone();
        s.target.enabled = false;
        s.approach.hold_time = 0.5;
        let untouched = run(&model, &s, kind);
        assert!(untouched.peak_base_rate_from_contact.is_nan());
        assert!(untouched.rms_base_rate_from_contact.is_nan());
    }
    // On the drifting capture it is the disturbance from the contact on.
    let m = run(
        &model,
        &drifting(0.01, ReferenceFrame::Base),
        ControllerKind::Prismatic,
    );
    assert!(m.peak_base_rate_from_contact >= m.peak_base_rate_after_capture);
    assert!(m.peak_base_rate_from_contact <= m.peak_base_rate);
    assert!(m.rms_base_rate_from_contact <= m.peak_base_rate_from_contact);
}

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn schedule_keys_may_name_their_phase() {
    use ffsweep::sweep::config::SweepConfig;
    use ffsweep::sweep::load::model_facts;
    let dir = temp_dir("phase-names");
    let scenario = std::fs::read_to_string(root().join("sweeps/capture_paper.toml"))
        .unwrap()
        .replace(
            "urdf = \"paper_arm.urdf\"",
            &format!(
                "urdf = \"{}\"",
                root().join("sweeps/paper_arm.urdf").display()
            ),
        )
        .replace("trigger = \"gap\"", "name = \"soften\"\ntrigger = \"gap\"");
    write(&dir, "named.toml", &scenario);
    let sweep = |parameter: &str| {
        format!(
            "[sweep]\nname = \"named\"\nbase = \"named.toml\"\n\n[[axes]]\nparameter = \"{parameter}\"\nvalues = [10.0, 40.0]\n"
        )
    };
    let path = write(&dir, "by_name.toml", &sweep("schedule[soften].stiffness"));
    let config = SweepConfig::load(&path, &model_facts).unwrap();
    assert_eq!(config.file.axes[0].parameter, "schedule[1].stiffness");
    let path = write(&dir, "unknown.toml", &sweep("schedule[soft].stiffness"));
    let err = SweepConfig::load(&path, &model_facts)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("unknown.toml")
            && err.contains("axes[0].parameter")
            && err.contains("schedule[soft]"),
        "{err}"
    );
    // A name must be unique and not a number.
    let twice = scenario.replace(
        "trigger = \"capture\"",
        "name = \"soften\"\ntrigger = \"capture\"",
    );
    let err = Scenario::from_toml(&twice, "twice.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("schedule[2].name"), "{err}");
}

#[test]
fn a_corners_design_puts_the_first_replicates_at_the_extremes() {
    use ffsweep::study::config::OptimizeConfig;
    use ffsweep::study::evaluate::{instances, Candidate};
    use ffsweep::sweep::load::model_facts;
    let dir = temp_dir("corners");
    let config = |design: &str, replicates: u64| {
        format!(
            r#"
[optimize]
name = "corners"
base = "{}"
controllers = ["prismatic"]
replicates = {replicates}
budget = 10
seed = 3
{design}

[[variables]]
parameter = "slider.stiffness"
min = 10.0
max = 1000.0

[[objectives]]
metric = "peak_base_rate_degps"

[[dispersions]]
parameter = "target.mass"
distribution = "uniform"
min = -0.5
max = 0.5
relative = true

[[dispersions]]
parameter = "target.closing_speed"
distribution = "normal"
mean = 0.02
std = 0.005

[[dispersions]]
parameter = "approach.speed"
distribution = "normal"
std = 1.0e-4
bounds = [4.0e-4, 5.0e-4]
"#,
            root().join("sweeps/paper.toml").display()
        )
    };
    let load = |name: &str, text: String| {
        OptimizeConfig::load(&write(&dir, name, &text), &model_facts).unwrap()
    };
    let candidate = Candidate {
        controller: ControllerKind::Prismatic,
        study: 0,
        generation: 0,
        evaluation: 0,
        run: 0,
        index: 0,
        unit: vec![0.5],
        values: vec![40.0],
    };
    let values = |c: &OptimizeConfig| -> Vec<[f64; 3]> {
        instances(c, &candidate)
            .iter()
            .map(|i| {
                let s = &i.scenario;
                [
                    s.target.mass,
                    s.target.closing_speed.unwrap(),
                    s.approach.speed,
                ]
            })
            .collect()
    };
    // Eight corners in ten replicates: every corner once, then two random draws as the
    // random design draws replicates 8 and 9.
    let corners = values(&load(
        "c.toml",
        config("replicate_design = \"corners+random\"", 10),
    ));
    let random = values(&load("r.toml", config("", 10)));
    let (lo, hi) = ([500.0, 0.02 - 0.01, 4.0e-4], [1500.0, 0.02 + 0.01, 5.0e-4]);
    for (r, v) in corners.iter().take(8).enumerate() {
        for i in 0..3 {
            let want = if r >> i & 1 == 1 { hi[i] } else { lo[i] };
            assert!(
                (v[i] - want).abs() <= 1e-12 * want.abs(),
                "replicate {r}, dispersion {i}: {} vs {want}",
                v[i]
            );
        }
    }
    assert_eq!(&corners[8..], &random[8..]);
    // Fewer replicates than corners: each dispersion's extremes one at a time, the others at
    // their centre.
    let one_at_a_time = values(&load(
        "o.toml",
        config("replicate_design = \"corners+random\"", 7),
    ));
    let centre = [1000.0, 0.02, 4.666666666666667e-4];
    for (r, v) in one_at_a_time.iter().take(6).enumerate() {
        for i in 0..3 {
            let want = if i == r / 2 {
                if r % 2 == 1 {
                    hi[i]
                } else {
                    lo[i]
                }
            } else {
                centre[i]
            };
            assert!(
                (v[i] - want).abs() <= 1e-12 * want.abs(),
                "replicate {r}, dispersion {i}: {} vs {want}",
                v[i]
            );
        }
    }
    // Too few replicates for the extremes: refused with the key.
    let err = OptimizeConfig::load(
        &write(
            &dir,
            "few.toml",
            &config("replicate_design = \"corners+random\"", 5),
        ),
        &model_facts,
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("optimize.replicate_design") && err.contains("6"),
        "{err}"
    );
}

#[test]
fn a_sweep_of_the_closing_speed_runs_and_one_mixing_velocity_forms_is_refused() {
    use ffsweep::sweep::config::SweepConfig;
    use ffsweep::sweep::load::model_facts;
    let dir = temp_dir("velocity-forms");
    let sweep = |axes: &str| {
        format!(
            "[sweep]\nname = \"closing\"\nbase = \"{}\"\n{axes}",
            root().join("sweeps/paper.toml").display()
        )
    };
    let closing = "\n[[axes]]\nparameter = \"target.closing_speed\"\nvalues = [0.01, 0.05]\n";
    let config = SweepConfig::load(&write(&dir, "ok.toml", &sweep(closing)), &model_facts);
    assert!(config.is_ok(), "{:?}", config.err().map(|e| e.to_string()));
    let mixed =
        format!("{closing}\n[[axes]]\nparameter = \"target.velocity.x\"\nvalues = [0.0, 0.001]\n");
    let err = SweepConfig::load(&write(&dir, "mixed.toml", &sweep(&mixed)), &model_facts)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("mixed.toml") && err.contains("axes[1].parameter") && err.contains("frame A"),
        "{err}"
    );
}
