//! Running a sweep: instances in chunks on a backend, each chunk's rows written to its own
//! Parquet file (temporary name, then rename), so a crash or Ctrl-C loses at most the chunk in
//! flight; a manifest ties the results folder to the config and the engine version, and a
//! rerun on the same folder resumes, skipping the finished chunks. The merge (in
//! [`super::merge`]) then writes `runs.parquet`, the heatmaps and `summary.md` from the chunk
//! files alone, so an interrupted and resumed sweep gives the same outputs as an uninterrupted one.

use super::config::SweepConfig;
use super::design::Design;
use super::instance::Instance;
use crate::backend::Backend;
use crate::error::Error;
use crate::model::RobotModel;
use crate::output::parquet;
use crate::sim::metrics::{CellValue, Column, RunMetrics};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// The engine version written into the manifest: results of another version are not mixed in.
pub const ENGINE_VERSION: &str = env!("CARGO_PKG_VERSION");

/// What ties a results folder to the sweep that made it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub name: String,
    pub engine_version: String,
    /// FNV-1a hash of the sweep file, its base scenario, the URDF and the instance limit.
    pub config_hash: String,
    pub instances: u64,
    pub chunk_size: u64,
    pub chunks: u64,
}

/// Options of one `ffsweep sweep` invocation.
#[derive(Clone, Debug, Default)]
pub struct SweepOptions {
    pub out: PathBuf,
    /// Run only the first N instances.
    pub limit: Option<u64>,
    /// Delete earlier results in `out` and start over.
    pub restart: bool,
    /// Show a progress bar (it hides itself when stderr is not a terminal).
    pub progress: bool,
}

/// What one invocation did.
#[derive(Clone, Debug, Default)]
pub struct RunStats {
    pub chunks_run: u64,
    pub chunks_skipped: u64,
    pub instances_run: u64,
    pub steps_run: u64,
    pub seconds: f64,
    pub backend: String,
}

/// 64-bit FNV-1a.
pub fn fnv1a(parts: &[&[u8]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for part in parts {
        for &b in *part {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        h ^= 0xff;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The folder of chunk files.
pub fn chunk_dir(out: &Path) -> PathBuf {
    out.join("chunks")
}

/// The file of chunk `k`.
pub fn chunk_path(out: &Path, k: u64) -> PathBuf {
    chunk_dir(out).join(format!("chunk-{k:06}.parquet"))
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
            name: "instance_id".into(),
            unit: "",
            value: CellValue::Int(instance.id as i64),
        },
        Column {
            name: "seed".into(),
            unit: "",
            value: CellValue::Int((instance.seed >> 1) as i64),
        },
        Column {
            name: "sample".into(),
            unit: "",
            value: CellValue::Int(instance.sample as i64),
        },
        Column {
            name: "replicate".into(),
            unit: "",
            value: CellValue::Int(instance.replicate as i64),
        },
        Column {
            name: "controller".into(),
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
    row.extend(metrics.columns(n_revolute));
    row
}

fn runtime(e: impl std::fmt::Display) -> Error {
    Error::Runtime(e.to_string())
}

/// The manifest this config and limit make.
pub fn manifest_for(config: &SweepConfig, urdf_text: &str, limit: Option<u64>) -> Manifest {
    let instances = limit.map_or(config.instances(), |l| l.min(config.instances()));
    let chunk_size = config.file.sweep.chunk_size;
    let limit_text = format!("{limit:?}");
    let hash = fnv1a(&[
        config.text.as_bytes(),
        config.base_text.as_bytes(),
        urdf_text.as_bytes(),
        limit_text.as_bytes(),
    ]);
    Manifest {
        name: config.name.clone(),
        engine_version: ENGINE_VERSION.into(),
        config_hash: format!("{hash:016x}"),
        instances,
        chunk_size,
        chunks: instances.div_ceil(chunk_size),
    }
}

/// Check (or create) the manifest of `out`: a folder made by another config or engine version
/// is refused unless `restart`.
pub fn prepare_folder(out: &Path, manifest: &Manifest, restart: bool) -> Result<(), Error> {
    let path = out.join("manifest.toml");
    let cannot = |e: std::io::Error| {
        Error::input(
            out.display().to_string(),
            None,
            format!("cannot write the results folder: {e}"),
        )
    };
    std::fs::create_dir_all(chunk_dir(out)).map_err(cannot)?;
    if path.exists() && !restart {
        let text = std::fs::read_to_string(&path).map_err(runtime)?;
        let existing: Manifest = toml::from_str(&text).map_err(|e| {
            Error::input(
                path.display().to_string(),
                None,
                format!(
                    "not a manifest of this engine ({}); use --restart to start over",
                    e.message()
                ),
            )
        })?;
        if existing != *manifest {
            let what = if existing.engine_version != manifest.engine_version {
                format!(
                    "engine version {} (this is {})",
                    existing.engine_version, manifest.engine_version
                )
            } else {
                "a different config (or base scenario, URDF or --limit)".to_string()
            };
            return Err(Error::input(
                out.display().to_string(),
                None,
                format!("these results were made by {what}; refusing to mix them: use --restart to start over, or --out for another folder"),
            ));
        }
        return Ok(());
    }
    if restart {
        let _ = std::fs::remove_dir_all(chunk_dir(out));
        std::fs::create_dir_all(chunk_dir(out)).map_err(cannot)?;
    }
    let text = toml::to_string(manifest).map_err(runtime)?;
    write_atomically(&path, &text).map_err(cannot)
}

/// Write `text` to `path` through a temporary name unique to this process, then rename: shards
/// on several machines may write the same file at once.
pub fn write_atomically(path: &Path, text: &str) -> std::io::Result<()> {
    let tmp = path.with_extension(format!("tmp.{}.{}", std::process::id(), hostname()));
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)
}

/// This machine's name (for shard records and unique temporary names).
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "host".into())
}

/// Where the sweep came from, so that `ffsweep merge` and `ffsweep status` find the config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Origin {
    /// Absolute path of the sweep config.
    pub config: PathBuf,
    pub limit: Option<u64>,
}

/// One shard's record: what it ran, where, how long.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardRecord {
    pub shard: u64,
    pub shards: u64,
    /// "running" while it runs, "done" when all its chunks are written.
    pub state: String,
    pub host: String,
    pub backend: String,
    pub chunks: u64,
    pub chunks_run: u64,
    pub instances_run: u64,
    pub steps_run: u64,
    pub seconds: f64,
}

/// The folder of shard records.
pub fn shard_dir(out: &Path) -> PathBuf {
    out.join("shards")
}

pub fn shard_path(out: &Path, shard: u64, shards: u64) -> PathBuf {
    shard_dir(out).join(format!("shard-{shard:04}-of-{shards:04}.toml"))
}

/// The chunks of shard `shard` (1-based) of `shards`: every shards-th chunk, so that shards
/// are disjoint, cover every chunk, and each gets a similar mix of the design.
pub fn shard_chunks(manifest: &Manifest, shard: u64, shards: u64) -> Vec<u64> {
    (0..manifest.chunks)
        .filter(|k| k % shards == shard - 1)
        .collect()
}

/// Parse `K/N` (1 <= K <= N).
pub fn parse_shard(text: &str) -> Result<(u64, u64), String> {
    let (k, n) = text
        .split_once('/')
        .ok_or_else(|| format!("expected K/N, got `{text}`"))?;
    let k: u64 = k
        .trim()
        .parse()
        .map_err(|_| format!("expected a shard number K in K/N, got `{k}`"))?;
    let n: u64 = n
        .trim()
        .parse()
        .map_err(|_| format!("expected a shard count N in K/N, got `{n}`"))?;
    if n == 0 || k == 0 || k > n {
        return Err(format!("expected 1 <= K <= N in K/N, got {k}/{n}"));
    }
    Ok((k, n))
}

/// Run every chunk of `chunks` that has no file yet.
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
    let todo: Vec<u64> = chunks
        .iter()
        .copied()
        .filter(|&k| !chunk_path(out, k).exists())
        .collect();
    stats.chunks_skipped = chunks.len() as u64 - todo.len() as u64;
    let todo_instances: u64 = todo
        .iter()
        .map(|&k| chunk_range(manifest, k).count() as u64)
        .sum();
    let bar = if progress {
        let bar = indicatif::ProgressBar::new(todo_instances);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} instances, {per_sec}, ETA {eta} {msg}",
            )
            .expect("a valid template"),
        );
        Some(bar)
    } else {
        None
    };
    for k in todo {
        let instances: Vec<Instance> = chunk_range(manifest, k)
            .map(|id| design.instance(id))
            .collect();
        let results = backend.run(model, &instances);
        let rows: Vec<Vec<Column>> = instances
            .iter()
            .zip(&results)
            .map(|(i, m)| row(i, m, &design, model.n_revolute))
            .collect();
        parquet::write_runs(&chunk_path(out, k), &rows).map_err(runtime)?;
        stats.chunks_run += 1;
        stats.instances_run += instances.len() as u64;
        stats.steps_run += results.iter().map(|m| m.steps).sum::<u64>();
        if let Some(bar) = &bar {
            bar.inc(instances.len() as u64);
            let secs = start.elapsed().as_secs_f64().max(1e-9);
            bar.set_message(format!(
                "{:.3e} instance-steps/s",
                stats.steps_run as f64 / secs
            ));
        }
    }
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    stats.seconds = start.elapsed().as_secs_f64();
    Ok(stats)
}

/// Instance ids of chunk `k`.
pub fn chunk_range(manifest: &Manifest, k: u64) -> std::ops::Range<u64> {
    let start = k * manifest.chunk_size;
    start..(start + manifest.chunk_size).min(manifest.instances)
}
