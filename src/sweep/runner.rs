//! Running a sweep's chunks: instances in chunks on a backend, each chunk's rows written to its
//! own Parquet file with its provenance ([`super::chunk`]), so a crash or Ctrl-C loses at most
//! the chunk in flight. A chunk whose file is already there is verified against the config
//! and kept; a chunk file that is damaged or not of this sweep is reported and run again.
//! Progress goes to stderr: a bar on a terminal, a line per chunk (at most one per 10 s)
//! otherwise, so batch logs show it too.

use super::chunk::{self, ChunkProblem};
use super::config::SweepConfig;
use super::design::Design;
use super::instance::Instance;
use crate::backend::Backend;
use crate::error::Error;
use crate::model::RobotModel;
use crate::sim::metrics::{CellValue, Column, RunMetrics, Status};
use std::io::IsTerminal;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

// The chunk and manifest functions lived here before they got modules of their own; these
// names keep working for callers of the earlier paths.
pub use super::chunk::{chunk_dir, chunk_path, ENGINE_VERSION};
pub use super::manifest::{fnv1a, manifest_for, prepare_folder, Manifest};

/// Write `text` to `path` atomically (a hidden temporary name, then a rename; the temporary
/// file removed on failure). [`crate::output::parquet::write_atomically`] with an I/O error.
pub fn write_atomically(path: &Path, text: &str) -> std::io::Result<()> {
    crate::output::parquet::write_atomically(path, text.as_bytes()).map_err(|e| match e {
        crate::output::OutputError::Io { source, .. } => source,
        other => std::io::Error::other(other.to_string()),
    })
}

/// Metadata keys of a chunk file's timing (not part of its provenance: a rerun of the same
/// chunk takes another time).
pub const TIMING_SECONDS_KEY: &str = "ffsweep.run.seconds";
pub const TIMING_BACKEND_KEY: &str = "ffsweep.run.backend";
pub const TIMING_STEPS_KEY: &str = "ffsweep.run.steps";

/// The row's own columns (before the parameters and the metrics).
pub const INSTANCE_ID: &str = "instance_id";
pub const SEED: &str = "seed";
pub const SAMPLE: &str = "sample";
pub const REPLICATE: &str = "replicate";
pub const CONTROLLER: &str = "controller";

/// What one invocation did.
#[derive(Clone, Debug, Default)]
pub struct RunStats {
    pub chunks_run: u64,
    /// Chunks whose files were there and verified.
    pub chunks_skipped: u64,
    /// Chunks whose files were there but damaged or of another sweep, and that ran again:
    /// (chunk index, what was wrong).
    pub chunks_redone: Vec<(u64, String)>,
    pub instances_run: u64,
    pub steps_run: u64,
    /// Instances that ended diverged, singular or invalid.
    pub failures: u64,
    pub seconds: f64,
    pub backend: String,
}

/// The table row of one instance: ids, controller, parameters, metrics.
pub fn row(
    instance: &Instance,
    metrics: &RunMetrics,
    design: &Design,
    n_revolute: usize,
) -> Vec<Column> {
    let mut row = vec![
        Column {
            name: INSTANCE_ID.into(),
            unit: "",
            value: CellValue::Int(instance.id as i64),
        },
        Column {
            name: SEED.into(),
            unit: "",
            value: CellValue::UInt(instance.seed),
        },
        Column {
            name: SAMPLE.into(),
            unit: "",
            value: CellValue::Int(instance.sample as i64),
        },
        Column {
            name: REPLICATE.into(),
            unit: "",
            value: CellValue::Int(instance.replicate as i64),
        },
        Column {
            name: CONTROLLER.into(),
            unit: "",
            value: CellValue::Text(instance.controller.name().into()),
        },
    ];
    for (p, (_, v)) in design.columns().iter().zip(&instance.parameters) {
        row.push(Column {
            name: p.path.into(),
            unit: p.unit,
            value: CellValue::Float(*v),
        });
    }
    for (name, unit, v) in design.nominal_columns(instance) {
        row.push(Column {
            name,
            unit,
            value: CellValue::Float(v),
        });
    }
    row.extend(metrics.columns(n_revolute));
    row
}

/// The columns of the runs table of `design` (names and units, in order), from the one schema.
pub fn schema(design: &Design, n_revolute: usize) -> Vec<(String, &'static str)> {
    let blank = crate::backend::cpu::invalid(String::new());
    row(&design.instance(0), &blank, design, n_revolute)
        .into_iter()
        .map(|c| (c.name, c.unit))
        .collect()
}

/// A duration for a progress line: `42 s`, `3 min 12 s`, `1 h 02 min`.
pub fn duration_text(secs: f64) -> String {
    if !secs.is_finite() {
        return "?".into();
    }
    let s = secs.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600) / 60),
    }
}

/// `elapsed X, ETA Y` for a progress line: `done` of `done + left` units of work took
/// `elapsed` seconds, and the rest goes at the same pace (`?` before the first unit).
pub fn eta_text(elapsed: f64, done: f64, left: f64) -> String {
    let eta = if done > 0.0 {
        duration_text(elapsed / done * left)
    } else {
        "?".into()
    };
    format!("elapsed {}, ETA {eta}", duration_text(elapsed))
}

/// Progress of a run on stderr: an indicatif bar on a terminal, plain lines otherwise.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    lines: bool,
    total: u64,
    done: u64,
    steps: u64,
    failures: u64,
    chunks: u64,
    chunks_done: u64,
    start: Instant,
    last_line: Option<Instant>,
}

impl Progress {
    fn new(show: bool, total: u64, chunks: u64) -> Progress {
        let terminal = std::io::stderr().is_terminal();
        let bar = (show && terminal).then(|| {
            let bar = indicatif::ProgressBar::new(total);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] {pos}/{len} instances, {per_sec}, ETA {eta} {msg}",
                )
                .expect("a valid template"),
            );
            bar.enable_steady_tick(Duration::from_millis(500));
            bar
        });
        Progress {
            bar,
            lines: show && !terminal,
            total,
            done: 0,
            steps: 0,
            failures: 0,
            chunks,
            chunks_done: 0,
            start: Instant::now(),
            last_line: None,
        }
    }

    fn chunk_done(&mut self, instances: u64, steps: u64, failures: u64) {
        self.done += instances;
        self.steps += steps;
        self.failures += failures;
        self.chunks_done += 1;
        let secs = self.start.elapsed().as_secs_f64().max(1e-9);
        let rate = self.steps as f64 / secs;
        if let Some(bar) = &self.bar {
            bar.inc(instances);
            bar.set_message(format!(
                "{rate:.3e} instance-steps/s, {} failed",
                self.failures
            ));
        }
        let due = self
            .last_line
            .is_none_or(|t| t.elapsed() >= Duration::from_secs(10));
        if self.lines && (due || self.chunks_done == self.chunks) {
            let left = self.total.saturating_sub(self.done);
            let eta = eta_text(secs, self.done as f64, left as f64);
            eprintln!(
                "progress: {}/{} instances ({:.0} %), chunk {}/{}, {rate:.3e} instance-steps/s, {eta}, {} failed (diverged, singular or invalid)",
                self.done,
                self.total,
                100.0 * self.done as f64 / self.total.max(1) as f64,
                self.chunks_done,
                self.chunks,
                self.failures
            );
            self.last_line = Some(Instant::now());
        }
    }

    fn finish(self) {
        if let Some(bar) = self.bar {
            bar.finish_and_clear();
        }
    }
}

/// Run every chunk of `chunks` that has no verified file yet, on `backend`, into `out`: a
/// chunk file that is there and proves to be this chunk of this sweep is kept; one that is
/// damaged or of another sweep is reported (on stderr, and in the stats) and run again. The
/// caller holds the lock of these chunks ([`super::lock`]).
pub fn run_chunks(
    config: &SweepConfig,
    model: &Arc<RobotModel>,
    backend: &dyn Backend,
    out: &Path,
    manifest: &Manifest,
    chunks: &[u64],
    progress: bool,
) -> Result<RunStats, Error> {
    let design = Design::new(config);
    let start = Instant::now();
    let mut stats = RunStats {
        backend: backend.name(),
        ..RunStats::default()
    };
    // Temporary files of these chunks were left by a process that died (the lock is ours).
    let (_, temps) = chunk::list_chunk_files(out);
    for t in temps {
        let name = t
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned();
        let bare = name.trim_start_matches('.');
        if chunks
            .iter()
            .any(|&k| bare.starts_with(&format!("{}.", chunk::chunk_file_name(k))))
        {
            let _ = std::fs::remove_file(&t);
        }
    }
    let mut todo = Vec::new();
    for &k in chunks {
        let path = chunk::chunk_path(out, k);
        match chunk::verify_chunk(&path, &manifest.chunk_spec(k)) {
            Ok(_) => stats.chunks_skipped += 1,
            Err(ChunkProblem::Missing) => todo.push(k),
            Err(problem) => {
                eprintln!(
                    "warning: {} is {problem}: running chunk {k} again",
                    path.display()
                );
                stats.chunks_redone.push((k, problem.to_string()));
                todo.push(k);
            }
        }
    }
    let todo_instances: u64 = todo
        .iter()
        .map(|&k| manifest.chunk_range(k).count() as u64)
        .sum();
    let mut bar = Progress::new(progress, todo_instances, todo.len() as u64);
    for k in todo {
        let chunk_start = Instant::now();
        let ids = manifest.chunk_range(k);
        let instances: Vec<Instance> = ids.clone().map(|id| design.instance(id)).collect();
        let results = backend.run(model, &instances);
        let rows: Vec<Vec<Column>> = instances
            .iter()
            .zip(&results)
            .map(|(i, m)| row(i, m, &design, model.n_revolute))
            .collect();
        let steps: u64 = results.iter().map(|m| m.steps).sum();
        let failures = results
            .iter()
            .filter(|m| m.status.is_failure() || m.status == Status::Invalid)
            .count() as u64;
        let timing = [
            (
                TIMING_SECONDS_KEY.to_string(),
                format!("{}", chunk_start.elapsed().as_secs_f64()),
            ),
            (TIMING_BACKEND_KEY.to_string(), backend.name()),
            (TIMING_STEPS_KEY.to_string(), steps.to_string()),
        ];
        chunk::write_chunk_with(
            &chunk::chunk_path(out, k),
            &manifest.chunk_spec(k),
            &rows,
            &timing,
        )
        .map_err(|e| {
            if e.is_disk_full() {
                Error::Runtime(format!(
                    "{e}; the chunks written so far are kept: free some space, or copy the results folder {} to a roomier disk, and run the sweep again to resume",
                    out.display()
                ))
            } else {
                Error::Runtime(e.to_string())
            }
        })?;
        stats.chunks_run += 1;
        stats.instances_run += instances.len() as u64;
        stats.steps_run += steps;
        stats.failures += failures;
        bar.chunk_done(instances.len() as u64, steps, failures);
    }
    bar.finish();
    stats.seconds = start.elapsed().as_secs_f64();
    Ok(stats)
}
