//! The CPU backend: rayon over worker threads, each running lane groups of the batch path
//! ([`super::lanes`]: W instances per SIMD lane group, the width chosen at run time), or, as
//! the reference, one instance at a time on the scalar `f64` path. Every instance is computed
//! from its own parameters alone and a lane gives the scalar path's bits, so results are
//! bit-identical for any thread count, chunking or lane width.

use super::lanes::{self, LaneWidth};
use super::Backend;
use crate::instance::Instance;
use crate::model::RobotModel;
use crate::sim::metrics::RunMetrics;
use crate::sim::Simulation;
use rayon::prelude::*;
use std::sync::Arc;

pub struct CpuBackend {
    pool: rayon::ThreadPool,
    /// The lane width of the batch path; None: one instance at a time on the scalar path.
    width: Option<LaneWidth>,
}

impl CpuBackend {
    /// The batch backend on `threads` worker threads (0: one per core), at the widest lanes
    /// this CPU has.
    pub fn new(threads: usize) -> Self {
        Self::with_width(threads, Some(LaneWidth::detect()))
    }

    /// The reference path: one instance per task on the scalar `f64` simulator.
    pub fn scalar(threads: usize) -> Self {
        Self::with_width(threads, None)
    }

    /// A given lane width (None: the scalar reference path). Panics where the CPU lacks it.
    pub fn with_width(threads: usize, width: Option<LaneWidth>) -> Self {
        if let Some(w) = width {
            assert!(w.supported(), "this CPU has no {} lanes", w.name());
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a rayon thread pool");
        CpuBackend { pool, width }
    }

    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// The lane width in use (None: the scalar reference path).
    pub fn width(&self) -> Option<LaneWidth> {
        self.width
    }
}

/// Run one instance on the calling thread on the scalar path. An instance whose parameters
/// make no valid scenario gets status `invalid` with the reason, so the sweep goes on.
pub fn run_one(model: &Arc<RobotModel>, instance: &Instance) -> RunMetrics {
    if let Some(reason) = instance.invalid_reason() {
        return invalid(reason);
    }
    match Simulation::with_seed(
        model,
        &instance.scenario,
        instance.controller,
        instance.seed,
    ) {
        Ok(mut sim) => sim.run(None),
        Err(e) => invalid(format!("{}: {}", e.key, e.message)),
    }
}

/// The row of an instance that cannot run.
pub fn invalid(reason: String) -> RunMetrics {
    RunMetrics::invalid(reason)
}

impl Backend for CpuBackend {
    fn name(&self) -> String {
        let n = self.threads();
        let threads = format!("{n} thread{}", if n == 1 { "" } else { "s" });
        match self.width {
            Some(w) => format!("cpu ({threads}, {} x{} lanes)", w.name(), w.lanes()),
            None => format!("cpu ({threads}, scalar reference)"),
        }
    }

    fn run(&self, model: &Arc<RobotModel>, instances: &[Instance]) -> Vec<RunMetrics> {
        match self.width {
            Some(w) => lanes::run(&self.pool, w, model, instances),
            None => self
                .pool
                .install(|| instances.par_iter().map(|i| run_one(model, i)).collect()),
        }
    }
}
