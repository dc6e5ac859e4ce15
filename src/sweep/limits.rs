//! Limits checked before anything runs, so that a typo fails at once with the number and the
//! limit (exit code 2) instead of running for days, exhausting memory or aborting: worker
//! threads, and a memory estimate of the run against what the machine allows. The limits of
//! the config itself (steps per instance and in all, heatmap bins and cells, chunk size) are
//! checked with the config ([`super::config`]).

use super::config::{Sampling, SweepConfig};
use crate::error::Error;

/// Largest number of worker threads per core.
pub const MAX_THREADS_PER_CORE: usize = 8;

/// The cores of this machine.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Check `--threads` (0: one per core) against [`MAX_THREADS_PER_CORE`] x the cores.
pub fn check_threads(threads: usize) -> Result<(), Error> {
    let cores = cores();
    let limit = MAX_THREADS_PER_CORE * cores;
    if threads > limit {
        return Err(Error::input(
            "--threads",
            None,
            format!("{threads} worker threads; expected at most {limit} ({MAX_THREADS_PER_CORE} per core on this machine's {cores} cores)"),
        ));
    }
    Ok(())
}

/// Bytes of memory the machine allows this process, and what sets it: the smallest of the
/// physical memory, the cgroup's limit and the address-space limit (`ulimit -v`).
pub fn memory_limit() -> Option<(u64, &'static str)> {
    let mut best: Option<(u64, &'static str)> = None;
    let mut consider = |bytes: Option<u64>, what: &'static str| {
        if let Some(b) = bytes {
            if best.is_none_or(|(x, _)| b < x) {
                best = Some((b, what));
            }
        }
    };
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok();
    consider(
        meminfo.as_deref().and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("MemTotal:"))?
                .split_whitespace()
                .nth(1)?
                .parse::<u64>()
                .ok()
                .map(|kb| kb * 1024)
        }),
        "the machine's memory",
    );
    consider(
        std::fs::read_to_string("/sys/fs/cgroup/memory.max")
            .ok()
            .and_then(|t| t.trim().parse::<u64>().ok()),
        "the cgroup memory limit",
    );
    consider(
        std::fs::read_to_string("/proc/self/limits")
            .ok()
            .and_then(|t| {
                let line = t.lines().find(|l| l.starts_with("Max address space"))?;
                line.split_whitespace().nth(3)?.parse::<u64>().ok()
            }),
        "the address-space limit (ulimit -v)",
    );
    best
}

/// A rough upper estimate of the memory a sweep run needs [bytes]: the process itself, the
/// rows of one chunk in flight (held as rows, then as a table, then encoded), the heatmap
/// cells of the merge, the Latin hypercube's permutations, and the traces asked for.
pub fn memory_estimate(config: &SweepConfig, traced: &[u64], threads: usize) -> u64 {
    const BASE: u64 = 150 << 20;
    const PER_THREAD: u64 = 8 << 20;
    const PER_INSTANCE: u64 = 8 << 10;
    const PER_CELL: u64 = 200;
    const PER_TRACE_SAMPLE: u64 = 2 * 52 * 8;
    let file = &config.file;
    let chunk = file.sweep.chunk_size.min(config.instances());
    let mut bytes = BASE + PER_THREAD * threads.max(1) as u64;
    bytes = bytes.saturating_add(chunk.saturating_mul(PER_INSTANCE));
    for h in &file.heatmaps {
        let cells = |p: &str| -> u64 {
            match file
                .axes
                .iter()
                .find(|a| a.parameter == p && file.sweep.sampling == Sampling::Grid)
            {
                Some(a) => a.grid_values().len() as u64,
                None => h.bins.unwrap_or(super::config::DEFAULT_BINS) as u64,
            }
        };
        let n = cells(&h.x)
            .saturating_mul(cells(&h.y))
            .saturating_mul(super::config::facet_count(file, h) as u64)
            .saturating_mul(config.controllers.len() as u64);
        bytes = bytes.saturating_add(n.saturating_mul(PER_CELL));
    }
    if file.sweep.sampling == Sampling::Lhs {
        bytes = bytes.saturating_add(
            config
                .points()
                .saturating_mul(file.axes.len() as u64)
                .saturating_mul(4),
        );
    }
    if !traced.is_empty() {
        let design = super::design::Design::new(config);
        for &id in traced {
            let s = design.instance(id).scenario;
            let every = (1.0 / (s.run.trace_rate * s.integrator.dt))
                .round()
                .max(1.0);
            let samples = super::config::steps_f64(&s) / every + 1.0;
            bytes = bytes.saturating_add((samples * PER_TRACE_SAMPLE as f64) as u64);
        }
    }
    bytes
}

/// A rough upper estimate of the memory a study needs [bytes]: the process, one batch of
/// `batch` instances in flight (as a sweep's chunk: rows, table, encoding) and `kept` bytes the
/// study holds for the whole run (an optimisation's history, a sensitivity design's outputs).
pub fn study_memory_estimate(batch: u64, kept: u64) -> u64 {
    const BASE: u64 = 150 << 20;
    const PER_INSTANCE: u64 = 8 << 10;
    BASE.saturating_add(batch.saturating_mul(PER_INSTANCE))
        .saturating_add(kept)
}

/// Refuse a run whose memory estimate is more than the machine allows.
pub fn check_memory(file: &str, estimate: u64) -> Result<(), Error> {
    if let Some((limit, what)) = memory_limit() {
        if estimate > limit {
            return Err(Error::input(
                file,
                None,
                format!(
                    "the run needs an estimated {:.2} GB of memory; {what} is {:.2} GB (smaller chunks, fewer heatmap bins or traces)",
                    estimate as f64 / 1e9,
                    limit as f64 / 1e9
                ),
            ));
        }
    }
    Ok(())
}
