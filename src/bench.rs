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
