//! GPU f32 against CPU f64 on the same instances, within the precision budget of SPEC section 9:
//! peak joint torques, peak slider force, peak contact force and contact time within 1 %, final
//! base rates and velocities within 2 %, each with the absolute floor 1e-4 of the largest value
//! of its family over the instances compared; the same status on both.
//!
//! Runs on lavapipe in CI (adapter "llvmpipe"), unchanged on a real GPU. Without any adapter the
//! tests say loudly that they were skipped, except under CI=true, where that is a failure.

mod common;

use ffsweep::backend::cpu::CpuBackend;
use ffsweep::backend::gpu::{self, check, GpuBackend};
use ffsweep::sim::metrics::Status;
use ffsweep::sim::scenario::{ControllerKind, Scenario};
use ffsweep::sweep::instance::Instance;

fn gpu() -> Option<&'static GpuBackend> {
    gpu::testing::backend_for_tests()
}

/// A small deterministic generator (xorshift64*), so that the instances are the same on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }

    fn log_range(&mut self, lo: f64, hi: f64) -> f64 {
        (lo.ln() + (hi.ln() - lo.ln()) * self.next()).exp()
    }

    fn chance(&mut self, p: f64) -> bool {
        self.next() < p
    }
}

fn instance(id: u64, scenario: Scenario, controller: ControllerKind) -> Instance {
    let mut i = Instance::single(scenario, controller);
    i.id = id;
    i
}

/// `n` instances drawn across the sweep space around the paper case, shortened (approach of
/// 0.6 to 2 s, hold of 0.3 to 1 s): slider stiffness and damping, approach speed, target mass,
/// lateral offset (with and without contact), friction 0 or 0.3, target tumble, slider mass,
/// impedance scale, target on or off, both controllers.
fn random_instances(paper: &Scenario, n: usize, seed: u64) -> Vec<Instance> {
    let mut r = Rng(seed);
    (0..n)
        .map(|k| {
            let mut s = paper.clone();
            let travel = s.approach.gap + s.approach.overshoot;
            s.approach.speed = travel / r.range(0.6, 2.0);
            s.approach.hold_time = r.range(0.3, 1.0);
            s.slider.stiffness = r.log_range(10.0, 400.0);
            s.slider.damping = r.log_range(100.0, 1500.0);
            s.target.mass = r.log_range(50.0, 5000.0);
            if r.chance(0.6) {
                s.target.lateral_offset = [r.range(-0.08, 0.08), r.range(-0.08, 0.08)];
            }
            s.contact.friction = if r.chance(0.5) { 0.3 } else { 0.0 };
            if r.chance(0.3) {
                s.target.angular_velocity_deg_s =
                    [r.range(-3.0, 3.0), r.range(-3.0, 3.0), r.range(-3.0, 3.0)];
            }
            if r.chance(0.25) {
                s.slider.mass = Some(r.range(2.0, 8.0));
            }
            if r.chance(0.3) {
                s.model_based.stiffness_scale = r.range(0.5, 2.0);
                s.model_based.damping_scale = r.range(0.5, 2.0);
            }
            s.target.enabled = r.chance(0.85);
            let kind = if r.chance(0.5) {
                ControllerKind::ModelBased
            } else {
                ControllerKind::Prismatic
            };
            instance(k as u64, s, kind)
        })
        .collect()
}

/// Instances built to end otherwise or to reach the other options: two that diverge (a huge
/// stiffness at dt = 5e-3), one that drives the slider into its end stop, one in free space, one
/// passive drift with a tumbling base, one with a zero-order-hold control period, one with the
/// slider's axial force sensor, one with velocity feed-forward from a zero-momentum moving start,
/// one stopped as singular (its GJM's condition number, about 10.3 at contact, passes a bound of
/// 10.2).
fn special_instances(paper: &Scenario, first_id: u64) -> Vec<(Instance, Status)> {
    let mut short = paper.clone();
    let travel = short.approach.gap + short.approach.overshoot;
    short.approach.speed = travel / 1.0;
    short.approach.hold_time = 0.5;
    let mut out = Vec::new();
    let mut id = first_id;
    let mut push = |s: Scenario, kind, status| {
        out.push((instance(id, s, kind), status));
        id += 1;
    };
    let mut s = short.clone();
    s.integrator.dt = 5e-3;
    s.slider.stiffness = 1e7;
    push(s, ControllerKind::Prismatic, Status::Diverged);
    let mut s = short.clone();
    s.integrator.dt = 5e-3;
    s.model_based.stiffness_scale = 1e3;
    push(s, ControllerKind::ModelBased, Status::Diverged);
    let mut s = short.clone();
    s.approach.overshoot = 0.04;
    s.approach.speed = (s.approach.gap + s.approach.overshoot) / 1.5;
    s.slider.stiffness = 5.0;
    s.slider.damping = 200.0;
    push(s, ControllerKind::Prismatic, Status::StrokeLimit);
    let mut s = short.clone();
    s.target.enabled = false;
    push(s, ControllerKind::Prismatic, Status::Ok);
    let mut s = short.clone();
    s.robot.base_angular_rate_deg_s = [0.5, -1.0, 2.0];
    s.robot.base_velocity = [0.001, 0.0, -0.002];
    s.robot.joint_rates_deg_s = vec![1.0, -0.5, 0.3, 0.8, -1.0, 0.5, 2.0];
    push(s, ControllerKind::Passive, Status::Ok);
    let mut s = short.clone();
    s.control.period = Some(1e-3);
    push(s, ControllerKind::ModelBased, Status::Ok);
    let mut s = short.clone();
    s.slider.force_sensor = true;
    s.slider.mass = Some(8.0);
    push(s, ControllerKind::Prismatic, Status::Ok);
    let mut s = short.clone();
    s.tracking.velocity_feedforward = true;
    s.robot.zero_momentum = true;
    s.robot.joint_rates_deg_s = vec![0.5, -0.5, 0.2, 0.4, -0.3, 0.2, 1.0];
    push(s, ControllerKind::Prismatic, Status::Ok);
    let mut s = short.clone();
    s.limits.max_condition_number = 10.2;
    push(s, ControllerKind::Prismatic, Status::Singular);
    out
}

fn assert_report(report: &check::CheckReport) {
    eprintln!("{report}");
    assert_eq!(
        report.fallback_chunks, 0,
        "no chunk may fall back to the CPU in this test"
    );
    assert!(
        report.status_mismatches.is_empty(),
        "statuses differ: {:?}",
        report.status_mismatches
    );
    assert!(report.passed(), "a metric passed its budget (table above)");
}

#[test]
fn the_papers_two_cases_match_the_cpu_within_the_budget() {
    let Some(gpu) = gpu() else { return };
    let (model, paper) = common::paper();
    // The full cases: 20 s each, 200,000 steps.
    let instances = vec![
        instance(0, paper.clone(), ControllerKind::ModelBased),
        instance(1, paper.clone(), ControllerKind::Prismatic),
    ];
    let report = check::check(&model, &instances, gpu, &CpuBackend::new(0));
    assert_report(&report);
    assert_eq!(report.compared, 2);
}

#[test]
fn random_and_special_instances_match_the_cpu_within_the_budget() {
    let Some(gpu) = gpu() else { return };
    let (model, paper) = common::paper();
    let mut instances = random_instances(&paper, 102, 0x5eed_f00d);
    let specials = special_instances(&paper, instances.len() as u64);
    instances.extend(specials.iter().map(|(i, _)| i.clone()));
    assert_eq!(
        instances.len() % 2,
        1,
        "an odd count exercises a partial workgroup"
    );
    let cpu = CpuBackend::new(0);
    let before = gpu.fallback_chunks();
    let start = std::time::Instant::now();
    let gpu_rows = ffsweep::backend::Backend::run(gpu, &model, &instances);
    let gpu_seconds = start.elapsed().as_secs_f64();
    let start = std::time::Instant::now();
    let cpu_rows = ffsweep::backend::Backend::run(&cpu, &model, &instances);
    let cpu_seconds = start.elapsed().as_secs_f64();
    let mut report = check::compare(&instances, &gpu_rows, &cpu_rows, model.n_revolute);
    report.gpu = ffsweep::backend::Backend::name(gpu);
    report.cpu = ffsweep::backend::Backend::name(&cpu);
    report.fallback_chunks = gpu.fallback_chunks() - before;
    report.gpu_seconds = gpu_seconds;
    report.cpu_seconds = cpu_seconds;
    assert_report(&report);
    // The specials end as built (on both backends: the statuses agree, checked above).
    let n_random = instances.len() - specials.len();
    for ((inst, expected), row) in specials.iter().zip(&cpu_rows[n_random..]) {
        assert_eq!(
            row.status, *expected,
            "special instance {}: {}",
            inst.id, row.failure
        );
    }
    // The draw covers what it should.
    let ran = |r: &&ffsweep::sim::metrics::RunMetrics| {
        matches!(r.status, Status::Ok | Status::StrokeLimit)
    };
    let with_contact = cpu_rows
        .iter()
        .filter(ran)
        .filter(|r| r.contact_episodes > 0)
        .count();
    let without = cpu_rows
        .iter()
        .filter(ran)
        .filter(|r| r.contact_episodes == 0)
        .count();
    let steps: u64 = cpu_rows.iter().map(|r| r.steps).sum();
    eprintln!(
        "{} instances, {with_contact} with contact, {without} without, {steps} instance-steps",
        instances.len()
    );
    assert!(with_contact >= 40 && without >= 10);
    for kind in [ControllerKind::ModelBased, ControllerKind::Prismatic] {
        assert!(instances.iter().filter(|i| i.controller == kind).count() >= 40);
    }
    let count = |s: Status| {
        report
            .statuses
            .iter()
            .find(|(x, _)| *x == s)
            .map_or(0, |(_, n)| *n)
    };
    assert!(count(Status::Ok) > 80);
    assert!(count(Status::Diverged) >= 2);
    assert!(count(Status::StrokeLimit) >= 1);
    assert!(count(Status::Singular) >= 1);
}

#[test]
fn other_arms_match_the_cpu_within_the_budget() {
    let Some(gpu) = gpu() else { return };
    let (_, paper) = common::paper();
    for revolute in [6, 7, 9, ffsweep::model::MAX_REVOLUTE] {
        let angles = common::arm_angles(revolute);
        let model = std::sync::Arc::new(
            ffsweep::model::urdf::parse(&common::arm_urdf(revolute), "other_arm.urdf")
                .expect("the URDF loads"),
        );
        assert_eq!(model.n_revolute, revolute);
        let mut s = paper.clone();
        let travel = s.approach.gap + s.approach.overshoot;
        s.approach.speed = travel / 1.2;
        s.approach.hold_time = 0.5;
        s.robot.joint_angles_deg = angles;
        let mut instances = Vec::new();
        for (k, kind) in [
            ControllerKind::ModelBased,
            ControllerKind::Prismatic,
            ControllerKind::Passive,
        ]
        .into_iter()
        .enumerate()
        {
            let mut t = s.clone();
            t.robot.joint_rates_deg_s = vec![0.5; revolute];
            instances.push(instance(k as u64, t, kind));
        }
        eprintln!("{revolute} revolute joints:");
        let report = check::check(&model, &instances, gpu, &CpuBackend::new(0));
        assert_report(&report);
        assert_eq!(report.compared, 3, "the runs end normally");
    }
}
