//! The lane-batched CPU path: W instances stepped together, one per SIMD lane, by the same
//! generic step as the `f64` reference ([`crate::sim::integrator::step`] on
//! [`Lanes4`]/[`Lanes8`]), so each lane gives the reference's bits.
//!
//! A worker thread keeps one lane group. Each instance is resolved on the `f64` path
//! ([`Setup::new`]) and put into a free lane; when an instance ends (its last step, or stopped
//! early as diverged or singular) its lane is taken out, finished on the `f64` path, and
//! refilled from the shared queue at once, so that instances of different lengths do not stall
//! a group. Lanes left without work at the end of the queue idle on a copy of valid data.
//!
//! The width is chosen at run time from the CPU's features: 8 lanes where AVX-512 exists, 4
//! with AVX2, else one instance at a time. The generic step is inlined into one entry point per width
//! compiled with `#[target_feature]`, which is where the lane loops become vector instructions.

use crate::instance::Instance;
use crate::model::{Mechanism, RobotModel, Structure};
use crate::real::lanes::{Lanes4, Lanes8};
use crate::real::{Lanewise, Real};
use crate::sim::integrator::{advance_clocks, step, StepLanes};
use crate::sim::metrics::{Accumulator, RunMetrics};
use crate::sim::robot::{changes_robot, instance_model};
use crate::sim::{finish, Clock, Scratch, Setup, SimModel, SimState};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// The lane width of the batch path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LaneWidth {
    /// One instance at a time on the generic step (no SIMD): the fallback on CPUs without
    /// AVX2, and for comparisons.
    Scalar,
    /// Four lanes (AVX2).
    Avx2,
    /// Eight lanes (AVX-512F/DQ/VL).
    Avx512,
}

impl LaneWidth {
    /// The width to use: `FFSWEEP_LANES` (scalar, sse2, avx2 or avx512) where it is set to a
    /// width this CPU has, else the widest this CPU has.
    pub fn detect() -> LaneWidth {
        if let Some(w) = std::env::var("FFSWEEP_LANES")
            .ok()
            .and_then(|v| LaneWidth::parse(&v))
            .filter(|w| w.supported())
        {
            return w;
        }
        Self::widest()
    }

    /// The widest this CPU supports.
    pub fn widest() -> LaneWidth {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512dq")
                && std::arch::is_x86_feature_detected!("avx512vl")
            {
                return LaneWidth::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return LaneWidth::Avx2;
            }
            LaneWidth::Scalar
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            LaneWidth::Scalar
        }
    }

    /// Whether this CPU can run `self`.
    pub fn supported(self) -> bool {
        match self {
            LaneWidth::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            LaneWidth::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            LaneWidth::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512dq")
                    && std::arch::is_x86_feature_detected!("avx512vl")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// Instances per group.
    pub fn lanes(self) -> usize {
        match self {
            LaneWidth::Scalar => 1,
            LaneWidth::Avx2 => 4,
            LaneWidth::Avx512 => 8,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            LaneWidth::Scalar => "scalar",
            LaneWidth::Avx2 => "AVX2",
            LaneWidth::Avx512 => "AVX-512",
        }
    }

    /// From a name as `name` writes it (case-insensitive; "avx512" also).
    pub fn parse(s: &str) -> Option<LaneWidth> {
        match s.to_ascii_lowercase().replace('-', "").as_str() {
            "scalar" => Some(LaneWidth::Scalar),
            "avx2" => Some(LaneWidth::Avx2),
            "avx512" => Some(LaneWidth::Avx512),
            _ => None,
        }
    }
}

/// The chain's structure, which every lane of a group shares.
fn structure(model: &RobotModel) -> Structure {
    Mechanism::from_model(model).structure
}

/// One instance's slot in the queue: its setup (resolved lazily by the worker that takes it).
struct Work<'a> {
    instances: &'a [Instance],
    model: &'a Arc<RobotModel>,
    /// Indices into `instances`, in the order lanes take them.
    order: Vec<usize>,
    next: AtomicUsize,
    results: Mutex<Vec<Option<RunMetrics>>>,
    /// Whether any of these instances uses a capture-phase option (the step compiled with them).
    options: bool,
}

impl Work<'_> {
    /// The next instance that sets up: its index and setup. Instances that fail to set up get
    /// their `invalid` row here.
    fn take(&self) -> Option<(usize, Setup)> {
        loop {
            let k = self.next.fetch_add(1, Ordering::Relaxed);
            let &index = self.order.get(k)?;
            let instance = &self.instances[index];
            match Setup::with_seed(
                self.model,
                &instance.scenario,
                instance.controller,
                instance.seed,
            ) {
                Ok(setup) => return Some((index, setup)),
                Err(e) => self.store(
                    index,
                    RunMetrics::invalid(format!("{}: {}", e.key, e.message)),
                ),
            }
        }
    }

    fn store(&self, index: usize, row: RunMetrics) {
        self.results.lock().expect("results lock")[index] = Some(row);
    }
}

/// One lane group: W instances in the lanes of `S`.
struct Group<S: Real> {
    model: SimModel<S>,
    state: SimState<S>,
    metrics: Accumulator<S>,
    scratch: Scratch<S>,
    clocks: Vec<Clock>,
    /// Which instance each lane holds.
    slots: Vec<Option<usize>>,
    /// A valid instance to idle empty lanes on.
    filler: (SimModel, SimState, Accumulator),
    /// The queue had no more work the last time a lane asked.
    exhausted: bool,
}

impl<S: Real> Group<S> {
    fn new(first: &Setup) -> Self {
        let frozen = SimModel {
            dt: 0.0,
            ..first.model.clone()
        };
        Group {
            model: Lanewise::<S>::broadcast(&frozen),
            state: Lanewise::<S>::broadcast(&first.state),
            metrics: Lanewise::<S>::broadcast(&first.metrics),
            scratch: Scratch::default(),
            clocks: vec![Clock::idle(); S::LANES],
            slots: vec![None; S::LANES],
            filler: (
                first.model.clone(),
                first.state.clone(),
                first.metrics.clone(),
            ),
            exhausted: false,
        }
    }

    fn put(&mut self, lane: usize, index: usize, setup: Setup, options: bool) {
        assert!(
            options || !setup.model.uses_options(),
            "an instance with capture-phase options in a group compiled without them"
        );
        self.model.set_lane(lane, &setup.model);
        self.state.set_lane(lane, &setup.state);
        self.metrics.set_lane(lane, &setup.metrics);
        self.clocks[lane] = setup.clock;
        self.slots[lane] = Some(index);
    }

    /// Park `lane` on the filler instance with dt = 0, so that it stays as it is.
    fn idle(&mut self, lane: usize) {
        self.model.set_lane(lane, &self.filler.0);
        self.state.set_lane(lane, &self.filler.1);
        self.metrics.set_lane(lane, &self.filler.2);
        self.clocks[lane] = Clock::idle();
        self.slots[lane] = None;
    }

    /// The row of the instance in `lane` (which has finished).
    fn finish(&self, lane: usize) -> RunMetrics {
        let model = self.model.get_lane(lane);
        let state = self.state.get_lane(lane);
        let mut metrics = self.metrics.get_lane(lane);
        finish(&model, &state, &mut metrics, &self.clocks[lane])
    }

    /// Take out every finished instance and refill its lane. False once every lane idles.
    fn refill(&mut self, work: &Work) -> bool {
        let mut busy = false;
        for lane in 0..S::LANES {
            if self.clocks[lane].finished() {
                if let Some(index) = self.slots[lane] {
                    work.store(index, self.finish(lane));
                }
                let next = if self.exhausted { None } else { work.take() };
                match next {
                    Some((index, setup)) => self.put(lane, index, setup, work.options),
                    None => {
                        self.exhausted = true;
                        if self.slots[lane].is_some() {
                            self.idle(lane);
                        }
                    }
                }
            }
            busy |= self.slots[lane].is_some() && !self.clocks[lane].finished();
        }
        busy
    }
}

/// Run the instances of `work` on this thread in a group of `S` lanes, on the step with the
/// capture-phase options compiled in or out (`OPTIONS` = `work.options`).
#[inline(always)]
fn worker<S: Real, const OPTIONS: bool>(work: &Work) {
    let Some((index, setup)) = work.take() else {
        return;
    };
    let mut group = Group::<S>::new(&setup);
    group.put(0, index, setup, OPTIONS);
    while group.refill(work) {
        let lanes = StepLanes::from_clocks_with(&group.clocks, group.model.dt, OPTIONS);
        let outcome = step::<S, OPTIONS>(
            &group.model,
            &mut group.state,
            &mut group.scratch,
            &mut group.metrics,
            &lanes,
        );
        advance_clocks(
            &mut group.clocks,
            &outcome,
            &group.model,
            &group.state,
            &lanes,
        );
    }
}

/// The entry points, one per (width, options) pair, each a plain function in a module of its
/// own: the compiler gives each module its own codegen unit, so that the four large vector
/// entry points are optimised side by side on separate cores (in one module they made one unit,
/// about nine minutes of a clean build on one core).
macro_rules! entry_point {
    ($module:ident, $lanes:ty, $options:literal) => {
        mod $module {
            use super::*;
            pub(super) fn run(work: &Work) {
                worker::<$lanes, $options>(work)
            }
        }
    };
    ($module:ident, $lanes:ty, $options:literal, $features:literal) => {
        #[cfg(target_arch = "x86_64")]
        mod $module {
            use super::*;
            /// # Safety
            /// The CPU must have the features this function is compiled for.
            #[target_feature(enable = $features)]
            pub(super) unsafe fn run(work: &Work) {
                worker::<$lanes, $options>(work)
            }
        }
    };
}

entry_point!(scalar_plain, f64, false);
entry_point!(scalar_options, f64, true);
entry_point!(avx2_plain, Lanes4, false, "avx2,avx");
entry_point!(avx2_options, Lanes4, true, "avx2,avx");
entry_point!(
    avx512_plain,
    Lanes8,
    false,
    "avx512f,avx512dq,avx512vl,avx2,avx"
);
entry_point!(
    avx512_options,
    Lanes8,
    true,
    "avx512f,avx512dq,avx512vl,avx2,avx"
);

fn worker_at(width: LaneWidth, work: &Work) {
    assert!(
        width.supported(),
        "{} lanes on a CPU without them",
        width.name()
    );
    match (width, work.options) {
        (LaneWidth::Scalar, false) => scalar_plain::run(work),
        (LaneWidth::Scalar, true) => scalar_options::run(work),
        // SAFETY: `supported` checked the CPU features these entry points are compiled for.
        #[cfg(target_arch = "x86_64")]
        (LaneWidth::Avx2, false) => unsafe { avx2_plain::run(work) },
        #[cfg(target_arch = "x86_64")]
        (LaneWidth::Avx2, true) => unsafe { avx2_options::run(work) },
        #[cfg(target_arch = "x86_64")]
        (LaneWidth::Avx512, false) => unsafe { avx512_plain::run(work) },
        #[cfg(target_arch = "x86_64")]
        (LaneWidth::Avx512, true) => unsafe { avx512_options::run(work) },
        #[cfg(not(target_arch = "x86_64"))]
        (_, false) => scalar_plain::run(work),
        #[cfg(not(target_arch = "x86_64"))]
        (_, true) => scalar_options::run(work),
    }
}

/// Run `instances` on `threads` worker threads (of `pool`) in groups of `width` lanes; one row
/// per instance, in order. Invalid instances get their `invalid` row without running.
pub fn run(
    pool: &rayon::ThreadPool,
    width: LaneWidth,
    model: &Arc<RobotModel>,
    instances: &[Instance],
) -> Vec<RunMetrics> {
    let mut results: Vec<Option<RunMetrics>> = vec![None; instances.len()];
    // Group by the chain's structure (a group shares it), and within one by controller, so that
    // a group usually computes one controller.
    let shared = structure(model);
    // And apart from those with capture-phase options, which run on the step compiled with them.
    let mut keyed: Vec<(Structure, bool, u8, usize)> = Vec::with_capacity(instances.len());
    for (index, instance) in instances.iter().enumerate() {
        if let Some(reason) = instance.invalid_reason() {
            results[index] = Some(RunMetrics::invalid(reason));
            continue;
        }
        // An instance with its own mass properties may change the structure (a tilted base
        // inertia is no longer diagonal); one whose model is not physical gets its row from
        // the setup, in whichever group.
        let own = if changes_robot(&instance.scenario.robot) {
            instance_model(model, &instance.scenario)
                .map(|m| structure(&m))
                .unwrap_or(shared)
        } else {
            shared
        };
        let options = instance.scenario.uses_options();
        keyed.push((own, options, instance.controller as u8, index));
    }
    keyed.sort();
    let mut start = 0;
    while start < keyed.len() {
        let key = (keyed[start].0, keyed[start].1);
        let end = start
            + keyed[start..]
                .iter()
                .take_while(|k| (k.0, k.1) == key)
                .count();
        let work = Work {
            instances,
            model,
            options: key.1,
            order: keyed[start..end].iter().map(|k| k.3).collect(),
            next: AtomicUsize::new(0),
            results: Mutex::new(std::mem::take(&mut results)),
        };
        let workers = pool
            .current_num_threads()
            .min((end - start).div_ceil(width.lanes()))
            .max(1);
        pool.scope(|scope| {
            for _ in 0..workers {
                scope.spawn(|_| worker_at(width, &work));
            }
        });
        results = work.results.into_inner().expect("results lock");
        start = end;
    }
    results
        .into_iter()
        .map(|r| r.expect("every instance has a row"))
        .collect()
}
