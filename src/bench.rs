//! What `ffsweep bench` measures, as data for the command line to print: the machine, the
//! step's operation counts, and the batches it times (the paper case shortened, and a batch of
//! mixed lengths and early stops that shows what refilling lanes costs).

use crate::backend::flops::{ops_per_step, StepOps};
use crate::backend::lanes::LaneWidth;
use crate::model::RobotModel;
use crate::sim::scenario::{ControllerKind, Scenario};
use crate::sim::SetupError;
use crate::sweep::instance::Instance;
use std::sync::Arc;

/// The CPU the figures come from.
#[derive(Clone, Debug)]
pub struct Machine {
    /// `model name` of /proc/cpuinfo.
    pub cpu: String,
    /// Logical cores.
    pub cores: usize,
    /// The lane width the batch path uses here.
    pub lanes: LaneWidth,
    /// Nominal clock [GHz] and where it was read ("cpu MHz", or BogoMIPS / 2 where the
    /// hypervisor hides the frequency).
    pub clock_ghz: Option<(f64, &'static str)>,
}

impl Machine {
    pub fn detect() -> Machine {
        let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let field = |name: &str| {
            info.lines()
                .find(|l| l.starts_with(name))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        };
        let clock_ghz = field("cpu MHz")
            .and_then(|v| v.parse::<f64>().ok())
            .map(|mhz| (mhz / 1000.0, "cpu MHz"))
            .or_else(|| {
                field("bogomips")
                    .and_then(|v| v.parse::<f64>().ok())
                    .map(|b| (b / 2000.0, "BogoMIPS / 2"))
            });
        Machine {
            cpu: field("model name").unwrap_or_else(|| std::env::consts::ARCH.to_string()),
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            lanes: LaneWidth::detect(),
            clock_ghz,
        }
    }

    /// Peak double-precision rate of one core [Gflop/s] without fused multiply-adds (the step
    /// uses none): lanes x 2 vector units x clock. Twice that with FMA counted as two.
    pub fn peak_gflops_per_core(&self) -> Option<f64> {
        self.clock_ghz
            .map(|(ghz, _)| self.lanes.lanes() as f64 * 2.0 * ghz)
    }
}

/// The operations per step of each controller on `scenario` (averaged over its whole run).
pub fn op_counts(
    model: &Arc<RobotModel>,
    scenario: &Scenario,
) -> Result<Vec<(ControllerKind, StepOps)>, SetupError> {
    ControllerKind::all()
        .into_iter()
        .map(|kind| Ok((kind, ops_per_step(model, scenario, kind, u64::MAX)?)))
        .collect()
}

/// `n` instances of `scenario` of mixed lengths (the approach in 0.3 to 1.5 s, a hold of 0.1
/// to 0.5 s), one in eight stopped at its first step (a condition-number bound below the
/// pose's), alternating model_based and prismatic: lanes must be refilled as they end.
pub fn mixed_instances(scenario: &Scenario, n: usize) -> Vec<Instance> {
    (0..n)
        .map(|i| {
            let mut s = scenario.clone();
            let travel = s.approach.gap + s.approach.overshoot;
            let k = (i * 37) % 13;
            s.approach.speed = travel / (0.3 + 0.1 * k as f64);
            s.approach.hold_time = 0.1 + 0.1 * ((i * 11) % 5) as f64;
            if i % 8 == 5 {
                s.limits.max_condition_number = 2.0;
            }
            let kind = if i % 2 == 0 {
                ControllerKind::ModelBased
            } else {
                ControllerKind::Prismatic
            };
            let mut inst = Instance::single(s, kind);
            inst.id = i as u64;
            inst
        })
        .collect()
}

/// `scenario` shortened to `duration` [s]: the approach in three quarters of it (so that the
/// contact happens), then the hold.
pub fn shortened(scenario: &Scenario, duration: f64) -> Scenario {
    let mut s = scenario.clone();
    let travel = s.approach.gap + s.approach.overshoot;
    s.approach.speed = travel / (0.75 * duration);
    s.approach.hold_time = 0.25 * duration;
    s
}

/// `n` instances of `scenario`, alternating the controllers model_based and prismatic, with
/// ids and seeds 0 to n - 1 (so that noisy sensors draw other noise in each instance).
pub fn alternating_instances(scenario: &Scenario, n: usize) -> Vec<Instance> {
    (0..n)
        .map(|i| {
            let kind = if i % 2 == 0 {
                ControllerKind::ModelBased
            } else {
                ControllerKind::Prismatic
            };
            let mut inst = Instance::single(scenario.clone(), kind);
            inst.id = i as u64;
            inst.seed = i as u64;
            inst
        })
        .collect()
}

/// An option of the capture physics whose cost `ffsweep bench` measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CaptureOption {
    /// `[capture]` with the grasp, the closing time a tenth of the run.
    Capture,
    /// Three `[[schedule]]` phases: a `time` trigger that stiffens, a `gap` trigger that
    /// softens again before contact, a `time` trigger that rigidises during the hold.
    Schedule,
    /// `[sensors]`: encoder and slider position noise, rates by filtered differences (by a
    /// noisy rate sensor where the control period is longer than the step:
    /// [`differences_are_stable`]), the force/torque sensor's noise, bias and low-pass.
    Sensors,
    /// `[actuators]`: a torque limit on every revolute joint at half the smaller of the two
    /// controllers' unsaturated peaks (so that it binds), and a delay of one control period.
    Actuators,
}

impl CaptureOption {
    pub const ALL: [CaptureOption; 4] = [
        CaptureOption::Capture,
        CaptureOption::Schedule,
        CaptureOption::Sensors,
        CaptureOption::Actuators,
    ];

    /// A short label for the bench's lines.
    pub fn name(self) -> &'static str {
        match self {
            CaptureOption::Capture => "capture with grasp",
            CaptureOption::Schedule => "schedule (time, gap, time)",
            CaptureOption::Sensors => "sensors (noise, rates, F/T)",
            CaptureOption::Actuators => "actuators (torque limit, delay 1)",
        }
    }

    /// Whether `row` shows the option at work: captured, every phase fired, some joint held
    /// at its limit. None for the sensors, which no single row shows (their effect is a
    /// difference from the ideal run).
    pub fn engaged(self, row: &crate::sim::metrics::RunMetrics) -> Option<bool> {
        match self {
            CaptureOption::Capture => Some(row.captured),
            CaptureOption::Schedule => Some(
                row.phase_time[..SCHEDULE_PHASES]
                    .iter()
                    .all(|t| t.is_finite()),
            ),
            CaptureOption::Sensors => None,
            CaptureOption::Actuators => Some(row.saturation_time > 0.0),
        }
    }

    /// What the option is said to show in the bench's check (e.g. "captured").
    pub fn engaged_word(self) -> &'static str {
        match self {
            CaptureOption::Capture => "captured",
            CaptureOption::Schedule => "every phase fired",
            CaptureOption::Sensors => "",
            CaptureOption::Actuators => "saturated",
        }
    }

    /// Turn the option on in `s`, a scenario of `base`'s timing; `torque_limit` [N m] is the
    /// actuators' limit.
    fn apply(self, s: &mut Scenario, base: &Scenario, torque_limit: f64) {
        use crate::sim::scenario_capture::{Phase, Trigger, VelocityMode};
        let duration = base.duration();
        match self {
            CaptureOption::Capture => {
                s.capture.enabled = true;
                s.capture.grasp = true;
                s.capture.closing_time = 0.1 * duration;
            }
            CaptureOption::Schedule => {
                let (e, d) = (base.slider.stiffness, base.slider.damping);
                let (es, ds) = (
                    base.model_based.stiffness_scale,
                    base.model_based.damping_scale,
                );
                let mut stiffen = Phase::new(Trigger::Time);
                stiffen.at = Some(0.1 * duration);
                stiffen.ramp = 0.2 * duration;
                stiffen.stiffness = Some(2.0 * e);
                stiffen.stiffness_scale = Some(2.0 * es);
                let mut soften = Phase::new(Trigger::Gap);
                soften.gap = Some(0.2 * base.approach.gap);
                soften.ramp = 0.05 * duration;
                soften.stiffness = Some(e);
                soften.stiffness_scale = Some(es);
                let mut rigidise = Phase::new(Trigger::Time);
                rigidise.at = Some(0.9 * duration);
                rigidise.ramp = 0.05 * duration;
                rigidise.stiffness = Some(4.0 * e);
                rigidise.damping = Some(2.0 * d);
                rigidise.stiffness_scale = Some(2.0 * es);
                rigidise.damping_scale = Some(2.0 * ds);
                s.schedule = vec![stiffen, soften, rigidise];
            }
            CaptureOption::Sensors => {
                let n = &mut s.sensors;
                n.joint_noise_deg = 0.001;
                n.slider_noise = 1e-6;
                if differences_are_stable(base) {
                    n.velocity = VelocityMode::Difference;
                    n.rate_cutoff_hz = 100.0;
                } else {
                    n.velocity = VelocityMode::Noisy;
                    n.joint_rate_noise_deg_s = 0.05;
                    n.slider_rate_noise = 1e-5;
                }
                n.force_noise = 0.05;
                n.torque_noise = 0.005;
                n.force_bias = [0.05, -0.03, 0.02];
                n.torque_bias = [0.005, 0.0, -0.005];
                n.force_cutoff_hz = 100.0;
            }
            CaptureOption::Actuators => {
                s.actuators.torque_limit = Some(torque_limit);
                s.actuators.delay_periods = 1;
            }
        }
    }
}

/// Whether the bench's sensors difference the rates under `base`'s control period: at every
/// step, where the paper's velocity gains on low-passed differences run; at a longer period
/// they diverge (the explicit loop of [`crate::sim::rate_loop`]: at 1 kHz within 3 ms), so
/// there the sensors measure the rates with noise instead (the true part implicit).
pub fn differences_are_stable(base: &Scenario) -> bool {
    base.control
        .period
        .is_none_or(|t| t <= 1.5 * base.integrator.dt)
}

/// Phases of the schedule option.
const SCHEDULE_PHASES: usize = 3;

/// A scenario with some capture options on.
#[derive(Clone, Debug)]
pub struct OptionVariant {
    /// The options on (none: the base scenario).
    pub options: Vec<CaptureOption>,
    pub scenario: Scenario,
}

impl OptionVariant {
    /// "all off", the one option's name, or "all together".
    pub fn label(&self) -> &'static str {
        match self.options.as_slice() {
            [] => "all off",
            [one] => one.name(),
            _ => "all together",
        }
    }

    /// The check printed beside a timing: for each option that a row can show, in how many of
    /// `rows` it was at work ("captured 64/64, saturated 64/64"), and how many rows ended
    /// before their last step.
    pub fn check(&self, rows: &[crate::sim::metrics::RunMetrics]) -> String {
        let mut parts: Vec<String> = self
            .options
            .iter()
            .filter(|o| o.engaged_word() != "")
            .map(|o| {
                let n = rows.iter().filter(|r| o.engaged(r) == Some(true)).count();
                format!("{} {n}/{}", o.engaged_word(), rows.len())
            })
            .collect();
        let early = rows
            .iter()
            .filter(|r| r.steps < self.scenario.steps())
            .count();
        if early > 0 {
            parts.push(format!("{early} ended early"));
        }
        parts.join(", ")
    }
}

/// The scenarios of the options' costs, built from `base` (the paper case shortened): all off
/// (`base` itself), each option of [`CaptureOption::ALL`] on alone, and all of them together.
/// The actuators' torque limit is half the smaller of the largest peak joint torques of `base`
/// under model_based and prismatic (two runs of `base` on the scalar path), so that it binds
/// under both.
pub fn option_variants(
    model: &Arc<RobotModel>,
    base: &Scenario,
) -> Result<Vec<OptionVariant>, SetupError> {
    let mut smallest_peak = f64::INFINITY;
    for kind in [ControllerKind::ModelBased, ControllerKind::Prismatic] {
        let row = crate::sim::Simulation::new(model, base, kind)?.run(None);
        smallest_peak = smallest_peak.min(row.largest_joint_torque(model.n_revolute));
    }
    let torque_limit = 0.5 * smallest_peak;
    let with = |options: &[CaptureOption]| {
        let mut scenario = base.clone();
        for o in options {
            o.apply(&mut scenario, base, torque_limit);
        }
        OptionVariant {
            options: options.to_vec(),
            scenario,
        }
    };
    let mut variants = vec![with(&[])];
    variants.extend(CaptureOption::ALL.iter().map(|o| with(&[*o])));
    variants.push(with(&CaptureOption::ALL));
    Ok(variants)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::metrics::{RunMetrics, Status};
    use crate::sim::Simulation;

    /// The embedded paper case shortened to 2 s, as `ffsweep bench` runs it, and its model.
    fn bench_case() -> (Arc<RobotModel>, Scenario) {
        let loaded = crate::inputs::load(None).expect("the embedded paper case");
        (loaded.model, shortened(&loaded.scenario, 2.0))
    }

    fn run(model: &Arc<RobotModel>, s: &Scenario, kind: ControllerKind, seed: u64) -> RunMetrics {
        Simulation::with_seed(model, s, kind, seed)
            .expect("a valid scenario")
            .run(None)
    }

    #[test]
    fn each_bench_variant_turns_its_option_on_and_runs_to_its_end() {
        let (model, base) = bench_case();
        assert!(differences_are_stable(&base));
        variants_turn_their_option_on_and_run_to_their_end(&model, &base);
    }

    /// The regression of the 1 kHz bench line whose sensed prismatic runs diverged at 2.6 ms
    /// (difference rates held over 1 ms): there the sensors measure the rates with noise.
    #[test]
    fn each_bench_variant_runs_to_its_end_under_a_1_khz_control() {
        let (model, mut base) = bench_case();
        base.control.period = Some(1e-3);
        assert!(!differences_are_stable(&base));
        variants_turn_their_option_on_and_run_to_their_end(&model, &base);
    }

    fn variants_turn_their_option_on_and_run_to_their_end(
        model: &Arc<RobotModel>,
        base: &Scenario,
    ) {
        let base = base.clone();
        let variants = option_variants(model, &base).unwrap();
        let labels: Vec<&str> = variants.iter().map(|v| v.label()).collect();
        assert_eq!(labels.len(), 6, "{labels:?}");
        assert_eq!(labels[0], "all off");
        assert_eq!(labels[5], "all together");
        assert_eq!(variants[0].scenario, base);
        assert_eq!(variants[5].options, CaptureOption::ALL);
        for kind in [ControllerKind::ModelBased, ControllerKind::Prismatic] {
            let ideal = run(model, &base, kind, 3);
            assert!(!ideal.captured && ideal.saturation_time == 0.0);
            assert!(ideal.phase_time.iter().all(|t| t.is_nan()));
            for v in &variants {
                let what = format!("{} under {kind:?}", v.label());
                assert!(v.scenario.validate("", "").is_empty(), "{what}");
                assert_eq!(v.scenario.steps(), base.steps(), "{what}");
                let row = run(model, &v.scenario, kind, 3);
                // Timed over the whole run: no variant may stop early.
                assert_eq!(row.status, Status::Ok, "{what}: {}", row.failure);
                assert_eq!(row.steps, base.steps(), "{what}");
                for o in CaptureOption::ALL {
                    let on = v.options.contains(&o);
                    match o.engaged(&row) {
                        Some(at_work) => assert_eq!(at_work, on, "{what}: {o:?}"),
                        // The sensors show as a difference from the ideal run.
                        None if on => assert_ne!(
                            row.peak_joint_torque, ideal.peak_joint_torque,
                            "{what}: the sensors changed nothing"
                        ),
                        None => {}
                    }
                }
                let sim = Simulation::with_seed(model, &v.scenario, kind, 3).unwrap();
                let on = |o| v.options.contains(&o);
                assert_eq!(
                    sim.model.sensors.on > 0.5,
                    on(CaptureOption::Sensors),
                    "{what}"
                );
                assert_eq!(
                    sim.model.actuators.limited > 0.5 && sim.model.actuators.delay == 1.0,
                    on(CaptureOption::Actuators),
                    "{what}"
                );
            }
        }
    }

    #[test]
    fn the_bench_capture_closes_within_the_benched_run() {
        let (model, base) = bench_case();
        let variants = option_variants(&model, &base).unwrap();
        let capture = &variants[1];
        assert_eq!(capture.options, [CaptureOption::Capture]);
        for kind in [ControllerKind::ModelBased, ControllerKind::Prismatic] {
            let row = run(&model, &capture.scenario, kind, 0);
            let closing = capture.scenario.capture.closing_time;
            // Captured one closing time after the first contact (to a step), before the end.
            assert!(
                (row.capture_time - (row.first_contact_time + closing)).abs()
                    <= 1.5 * base.integrator.dt,
                "{kind:?}: first contact {} s, capture {} s, closing {closing} s",
                row.first_contact_time,
                row.capture_time
            );
            assert!(row.capture_time < base.duration(), "{kind:?}");
            assert!(row.peak_grasp_force > 0.0, "{kind:?}");
        }
    }

    #[test]
    fn the_bench_actuator_limit_holds_the_torque_at_the_limit() {
        let (model, base) = bench_case();
        let variants = option_variants(&model, &base).unwrap();
        let actuators = &variants[4];
        assert_eq!(actuators.options, [CaptureOption::Actuators]);
        let limit = actuators.scenario.actuators.torque_limit.unwrap();
        for kind in [ControllerKind::ModelBased, ControllerKind::Prismatic] {
            let free = run(&model, &base, kind, 0);
            assert!(free.largest_joint_torque(model.n_revolute) >= 2.0 * limit);
            let row = run(&model, &actuators.scenario, kind, 0);
            let peak = row.largest_joint_torque(model.n_revolute);
            assert!(
                (peak / limit - 1.0).abs() < 1e-12,
                "{kind:?}: applied peak {peak} N m, limit {limit} N m"
            );
            assert!(row.saturation_time > 0.0, "{kind:?}");
        }
    }

    #[test]
    fn the_bench_check_counts_what_each_row_shows() {
        let (model, base) = bench_case();
        let variants = option_variants(&model, &base).unwrap();
        let all = &variants[5];
        let mut rows: Vec<RunMetrics> = [ControllerKind::ModelBased, ControllerKind::Prismatic]
            .into_iter()
            .map(|k| run(&model, &all.scenario, k, 1))
            .collect();
        assert_eq!(
            all.check(&rows),
            "captured 2/2, every phase fired 2/2, saturated 2/2"
        );
        rows[1].steps -= 1;
        rows[1].captured = false;
        assert_eq!(
            all.check(&rows),
            "captured 1/2, every phase fired 2/2, saturated 2/2, 1 ended early"
        );
        assert_eq!(variants[0].check(&rows[..1]), "");
    }
}
