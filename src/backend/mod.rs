//! The one seam between the sweep and the physics: a [`Backend`] takes a chunk of instances
//! and returns one [`RunMetrics`] per instance, in order. The CPU backend (rayon over the f64
//! reference path) and the GPU backend take the same instances and return the same rows.

pub mod cpu;
pub mod flops;
pub mod gpu;
pub mod lanes;

use crate::instance::Instance;
use crate::model::RobotModel;
use crate::sim::metrics::RunMetrics;
use std::sync::Arc;

pub trait Backend: Send + Sync {
    /// A name for summaries and progress output (e.g. "cpu (2 threads)").
    fn name(&self) -> String;
    /// Run every instance to its end; one result per instance, in the order given.
    fn run(&self, model: &Arc<RobotModel>, instances: &[Instance]) -> Vec<RunMetrics>;
}
