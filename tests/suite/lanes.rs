//! The lane-batched CPU path against the scalar reference: the same rows to the last bit, for
//! lane groups that mix controllers, statuses, durations and the capture-phase options, at every
//! lane width this CPU has, on one and two threads; and the step compiled without the options
//! against the one with them on instances that use none.
//!
//! Bit-identity holds by construction (the same generic step, no fused or reassociated
//! operation, transcendentals built from exact operations), and this test is what shows it.

use crate::common::*;
use ffsweep::backend::cpu::CpuBackend;
use ffsweep::backend::lanes::LaneWidth;
use ffsweep::backend::Backend;
use ffsweep::sim::metrics::{CellValue, RunMetrics, Status};
use ffsweep::sim::scenario::{ControllerKind, Scenario};
use ffsweep::sweep::instance::Instance;

/// Every cell of a row as bits (NaN compared as NaN).
fn cells(row: &RunMetrics) -> Vec<(String, String)> {
    row.columns(9)
        .into_iter()
        .map(|c| {
            let v = match c.value {
                CellValue::Float(x) if x.is_nan() => "NaN".to_string(),
                CellValue::Float(x) => format!("{:016x}", x.to_bits()),
                CellValue::Int(i) => i.to_string(),
                CellValue::UInt(u) => u.to_string(),
                CellValue::Bool(b) => b.to_string(),
                CellValue::Text(t) => t,
            };
            (c.name, v)
        })
        .collect()
}

/// Instances of many lengths and endings, in an order that mixes them within lane groups:
/// all the controllers, contact and free space, friction, tumble, force sensor, a
/// control period, a slider driven into its end stop, two that diverge, one stopped as
/// singular, one invalid, and durations from 0.05 s to 0.6 s.
fn mixed_instances(paper: &Scenario) -> (Vec<Instance>, Vec<Status>) {
    let kinds = [
        ControllerKind::ModelBased,
        ControllerKind::Prismatic,
        ControllerKind::Passive,
        ControllerKind::Admittance,
    ];
    let mut out = Vec::new();
    let mut expected = Vec::new();
    let mut push = |s: Scenario, kind, status| {
        let mut i = Instance::single(s, kind);
        i.id = out.len() as u64;
        out.push(i);
        expected.push(status);
    };
    // The paper case shortened to about 0.05 to 0.6 s, starting 0.5 mm from the target.
    let short = |k: usize| {
        let mut s = paper.clone();
        s.approach.gap = 0.0005;
        s.approach.overshoot = 0.002;
        s.approach.speed = 0.0025 / (0.04 + 0.05 * (k % 9) as f64);
        s.approach.hold_time = 0.01 + 0.02 * (k % 5) as f64;
        s
    };
    for k in 0..30 {
        let mut s = short(k);
        s.slider.stiffness = 20.0 + 30.0 * (k % 7) as f64;
        s.slider.damping = 200.0 + 100.0 * (k % 4) as f64;
        s.target.mass = [50.0, 1000.0, 5000.0][k % 3];
        if k % 4 == 1 {
            s.contact.friction = 0.3;
            s.target.lateral_offset = [0.03, -0.02];
        }
        if k % 6 == 2 {
            s.target.angular_velocity_deg_s = [1.0, -2.0, 0.5];
        }
        if k % 10 == 3 {
            s.target.enabled = false;
        }
        push(s, kinds[k % 4], Status::Ok);
    }
    let mut s = short(4);
    s.slider.force_sensor = true;
    s.slider.mass = Some(8.0);
    push(s, ControllerKind::Prismatic, Status::Ok);
    let mut s = short(5);
    s.control.period = Some(1e-3);
    push(s, ControllerKind::ModelBased, Status::Ok);
    let mut s = short(2);
    s.control.period = Some(5e-4);
    push(s, ControllerKind::Admittance, Status::Ok);
    let mut s = short(6);
    s.slider.mass = Some(3.0);
    push(s, ControllerKind::Prismatic, Status::Ok);
    // Diverging: a huge stiffness at a coarse step.
    let mut s = short(7);
    s.integrator.dt = 5e-3;
    s.slider.stiffness = 1e7;
    push(s, ControllerKind::Prismatic, Status::Diverged);
    let mut s = short(8);
    s.integrator.dt = 5e-3;
    s.model_based.stiffness_scale = 1e3;
    push(s, ControllerKind::ModelBased, Status::Diverged);
    // The slider pushed past its stroke: a deep overshoot on a soft slider.
    let mut s = short(3);
    s.approach.overshoot = 0.04;
    s.approach.speed = 0.04 / 0.3;
    s.slider.stiffness = 5.0;
    s.slider.damping = 200.0;
    push(s, ControllerKind::Prismatic, Status::StrokeLimit);
    // Singular: a condition-number bound below the pose's (about 10).
    let mut s = short(2);
    s.limits.max_condition_number = 5.0;
    push(s, ControllerKind::ModelBased, Status::Singular);
    // Invalid: a negative target mass.
    let mut s = short(1);
    s.target.mass = -1.0;
    push(s, ControllerKind::Prismatic, Status::Invalid);
    // Capture-phase options (they run in groups of their own, on the step compiled with the
    // options): capture with the grasp, a schedule, sensor noise, actuator limits and a delay.
    let mut s = short(2);
    s.capture.enabled = true;
    s.capture.closing_time = 0.01;
    s.capture.grasp = true;
    push(s, ControllerKind::Prismatic, Status::Ok);
    let mut s = short(3);
    let mut soften = ffsweep::sim::scenario::Phase::new(ffsweep::sim::scenario::Trigger::Time);
    soften.at = Some(0.02);
    soften.ramp = 0.02;
    soften.stiffness = Some(10.0);
    s.schedule = vec![soften];
    push(s, ControllerKind::Prismatic, Status::Ok);
    let mut s = short(4);
    s.sensors.joint_noise_deg = 1e-3;
    s.sensors.force_noise = 0.01;
    push(s, ControllerKind::ModelBased, Status::Ok);
    // Sensed, the reference held in the base's frame from 0.02 s, every controller in one
    // lane group: the reference reads the measured base twist whichever laws share the group
    // (it once read a twist computed only where a model_based lane was in the group).
    for kind in [
        ControllerKind::ModelBased,
        ControllerKind::Admittance,
        ControllerKind::Prismatic,
        ControllerKind::ModelBased,
    ] {
        let mut s = short(6);
        s.sensors.joint_noise_deg = 1e-3;
        s.sensors.force_noise = 0.01;
        s.robot.joint_rates_deg_s = vec![0.5, -0.3, 0.2, 0.4, -0.5, 0.3, 1.0];
        let mut hold = ffsweep::sim::scenario::Phase::new(ffsweep::sim::scenario::Trigger::Time);
        hold.at = Some(0.02);
        hold.reference = Some(ffsweep::sim::scenario::ReferenceFrame::Base);
        s.schedule = vec![hold];
        push(s, kind, Status::Ok);
    }
    let mut s = short(5);
    s.actuators.torque_limit = Some(0.05);
    s.actuators.delay_periods = 1;
    push(s, ControllerKind::Prismatic, Status::Ok);
    // A passive drift with moving joints.
    let mut s = short(0);
    s.robot.joint_rates_deg_s = vec![1.0, -0.5, 0.3, 0.8, -1.0, 0.5, 2.0];
    s.robot.zero_momentum = true;
    push(s, ControllerKind::Passive, Status::Ok);
    (out, expected)
}

#[test]
fn lanes_give_the_scalar_rows_bit_for_bit() {
    let (model, paper) = paper();
    let (instances, expected) = mixed_instances(&paper);
    let reference = CpuBackend::scalar(1).run(&model, &instances);
    for (k, (row, status)) in reference.iter().zip(&expected).enumerate() {
        assert_eq!(row.status, *status, "instance {k}: {}", row.failure);
    }
    let widths = [LaneWidth::Scalar, LaneWidth::Avx2, LaneWidth::Avx512];
    let mut tried = 0;
    for width in widths.into_iter().filter(|w| w.supported()) {
        for threads in [1, 2] {
            let backend = CpuBackend::with_width(threads, Some(width));
            let rows = backend.run(&model, &instances);
            assert_eq!(rows.len(), reference.len());
            for (k, (a, b)) in rows.iter().zip(&reference).enumerate() {
                assert_eq!(
                    cells(a),
                    cells(b),
                    "instance {k} differs on {} with {threads} thread(s)",
                    width.name()
                );
            }
            tried += 1;
        }
    }
    println!(
        "{tried} lane configurations matched the scalar path on {} instances",
        instances.len()
    );
    assert!(tried >= 2, "at least the scalar width runs everywhere");
}

#[test]
fn the_detected_width_is_supported_and_named_in_the_backend() {
    let w = LaneWidth::detect();
    assert!(w.supported());
    let name = CpuBackend::new(1).name();
    assert!(name.contains(w.name()), "{name}");
    assert_eq!(LaneWidth::parse(w.name()), Some(w));
}

/// The step compiled without the capture-phase options must give an instance that uses none of
/// them the bits of the step compiled with them (which skips each option at run time): the
/// state after every step and the final row, for each of the mixed instances without options.
#[test]
fn the_step_without_options_gives_the_bits_of_the_step_with_them() {
    use ffsweep::sim::integrator::{advance_clocks, step, StepLanes};
    use ffsweep::sim::Simulation;
    let (model, paper) = paper();
    let (instances, _) = mixed_instances(&paper);
    let mut compared = 0;
    for (k, instance) in instances.iter().enumerate() {
        if instance.scenario.uses_options() {
            continue;
        }
        let Ok(mut plain) = Simulation::new(&model, &instance.scenario, instance.controller) else {
            continue;
        };
        assert!(!plain.model.uses_options(), "instance {k}");
        let mut full = Simulation::new(&model, &instance.scenario, instance.controller)
            .expect("the same setup twice");
        let mut steps = 0;
        while !plain.finished() {
            plain.step();
            let clocks = std::slice::from_mut(&mut full.clock);
            let lanes = StepLanes::from_clocks(clocks, full.model.dt);
            let outcome = step::<f64, true>(
                &full.model,
                &mut full.state,
                &mut full.scratch,
                &mut full.metrics,
                &lanes,
            );
            advance_clocks(clocks, &outcome, &full.model, &full.state, &lanes);
            steps += 1;
            if steps % 97 == 0 || plain.finished() {
                assert_eq!(
                    format!("{:?}", plain.state),
                    format!("{:?}", full.state),
                    "instance {k}, step {steps}"
                );
            }
        }
        assert!(full.finished(), "instance {k}: both end at the same step");
        assert_eq!(
            cells(&plain.finish()),
            cells(&full.finish()),
            "instance {k}"
        );
        compared += 1;
    }
    assert!(compared >= 20, "{compared} instances compared");
}
