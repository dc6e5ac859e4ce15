//! The CPU backend: rayon over the f64 reference simulator, one instance per task. Every
//! instance is computed alone from its own parameters, so results are bit-identical for any
//! thread count or chunking.

use super::Backend;
use crate::model::RobotModel;
use crate::sim::metrics::RunMetrics;
use crate::sim::Simulation;
use crate::sweep::instance::Instance;
use rayon::prelude::*;
use std::sync::Arc;

pub struct CpuBackend {
    pool: rayon::ThreadPool,
}

impl CpuBackend {
    /// A backend on `threads` worker threads (0: one per core).
    pub fn new(threads: usize) -> Self {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a rayon thread pool");
        CpuBackend { pool }
    }

    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }
}

/// Run one instance on the calling thread. An instance whose parameters make no valid
/// scenario gets status `invalid` with the reason, so the sweep goes on.
pub fn run_one(model: &Arc<RobotModel>, instance: &Instance) -> RunMetrics {
    if let Some(reason) = instance.invalid_reason() {
        return invalid(reason);
    }
    match Simulation::new(model, &instance.scenario, instance.controller) {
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
        format!("cpu ({n} thread{})", if n == 1 { "" } else { "s" })
    }

    fn run(&self, model: &Arc<RobotModel>, instances: &[Instance]) -> Vec<RunMetrics> {
        self.pool
            .install(|| instances.par_iter().map(|i| run_one(model, i)).collect())
    }
}
