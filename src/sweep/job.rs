//! The sweep commands as library functions: run (or resume) a sweep or one shard of it, merge
//! a results folder, report its status. Everything is checked before the first file is
//! written (the config, the options, the limits, the backend); then the folder is locked, its
//! manifest checked, the chunks run and verified, and (for a whole sweep) merged.

use super::chunk::{self, ChunkProblem};
use super::design::Design;
use super::limits;
use super::load::{load_sweep, LoadedSweep};
use super::lock::{lock_folder, LockPurpose};
use super::manifest::{
    manifest_for, prepare_folder, read_manifest, record_outputs, write_text, Manifest, Origin,
    ORIGIN_FILE,
};
use super::merge::{self, Merged};
use super::runner::{self, RunStats};
use super::shard::{self, ShardRecord};
use crate::backend::gpu::{select_backend, BackendChoice, SelectedBackend};
use crate::error::Error;
use crate::output::parquet;
use crate::sim::trace::Trace;
use crate::sim::Simulation;
use std::path::{Path, PathBuf};

/// Options of one `ffsweep sweep`.
#[derive(Clone, Debug)]
pub struct SweepRequest {
    pub config: PathBuf,
    /// Results folder (default: results/NAME).
    pub out: Option<PathBuf>,
    /// Worker threads of the CPU backend (0: one per core).
    pub threads: usize,
    /// Run only the first N instances.
    pub limit: Option<u64>,
    /// Remove what the engine wrote into the folder and start over.
    pub restart: bool,
    /// Also write the traces of these instances.
    pub trace: Vec<u64>,
    pub backend: BackendChoice,
    pub adapter: Option<String>,
    /// Run only shard K of N (1-based).
    pub shard: Option<(u64, u64)>,
    /// Show progress on stderr.
    pub progress: bool,
}

impl SweepRequest {
    /// A request for `config` with every option at its default (CPU backend, all cores).
    pub fn new(config: impl Into<PathBuf>) -> SweepRequest {
        SweepRequest {
            config: config.into(),
            out: None,
            threads: 0,
            limit: None,
            restart: false,
            trace: Vec::new(),
            backend: BackendChoice::Cpu,
            adapter: None,
            shard: None,
            progress: false,
        }
    }
}

/// What a sweep command did.
#[derive(Debug)]
pub struct SweepOutcome {
    pub out: PathBuf,
    pub name: String,
    pub manifest: Manifest,
    pub stats: RunStats,
    /// The merge of a whole sweep (None for a shard).
    pub merged: Option<Merged>,
    /// Notices for the user (a rebuilt manifest, a backend fallback, ...).
    pub notices: Vec<String>,
}

/// The results folder of a sweep named `name`: `out`, or results/NAME.
pub fn default_out(out: Option<&Path>, name: &str) -> PathBuf {
    out.map_or_else(|| PathBuf::from("results").join(name), Path::to_path_buf)
}

/// Check `--trace` ids (in range, each once) against a sweep of `instances` instances.
pub fn check_trace_ids(ids: &[u64], instances: u64) -> Result<(), Error> {
    for (i, &id) in ids.iter().enumerate() {
        if id >= instances {
            return Err(Error::input(
                "--trace",
                None,
                format!("instance {id} does not exist: the sweep has {instances} instances (ids 0 to {})", instances.saturating_sub(1)),
            ));
        }
        if ids[..i].contains(&id) {
            return Err(Error::input(
                "--trace",
                None,
                format!("instance {id} is listed twice"),
            ));
        }
    }
    Ok(())
}

/// Pick the backend of a request, with its notice.
pub fn make_backend(
    choice: BackendChoice,
    threads: usize,
    adapter: Option<&str>,
) -> Result<(SelectedBackend, Option<String>), Error> {
    select_backend(choice, adapter, threads)
        .map_err(|e| Error::Runtime(format!("the GPU backend is not available: {e}")))
}

/// `ffsweep sweep`: run (or resume) a sweep, or one shard of it, and (for a whole sweep) write
/// its tables, heatmaps and summary.
pub fn run_sweep(req: &SweepRequest) -> Result<SweepOutcome, Error> {
    // Everything that can be refused is refused before a file is written.
    if req.shard.is_some() && req.restart {
        return Err(Error::input("--restart", None, "a shard cannot restart the shared results folder: remove it, or restart without --shard"));
    }
    if req.limit == Some(0) {
        return Err(Error::input(
            "--limit",
            None,
            "expected at least 1 instance, got 0",
        ));
    }
    limits::check_threads(req.threads)?;
    let LoadedSweep {
        config,
        model,
        urdf_text,
    } = load_sweep(&req.config)?;
    let out = default_out(req.out.as_deref(), &config.name);
    let manifest = manifest_for(&config, &urdf_text, req.limit);
    check_trace_ids(&req.trace, manifest.instances)?;
    let threads = if req.threads == 0 {
        limits::cores()
    } else {
        req.threads
    };
    limits::check_memory(
        &req.config.display().to_string(),
        limits::memory_estimate(&config, &req.trace, threads),
    )?;
    let (backend, notice) = make_backend(req.backend, req.threads, req.adapter.as_deref())?;
    let mut notices: Vec<String> = notice.into_iter().collect();

    std::fs::create_dir_all(&out).map_err(|e| Error::cannot_write_folder(&out, &e))?;
    let purpose = match req.shard {
        Some((k, n)) => LockPurpose::Shard(k, n),
        None => LockPurpose::Sweep,
    };
    let _lock = lock_folder(&out, purpose)?;
    let prepared = prepare_folder(&out, &manifest, req.restart)?;
    if let Some(n) = prepared.rebuilt_from {
        notices.push(format!(
            "{} was missing: rebuilt it from {n} chunk files that proved to be of this sweep",
            super::manifest::MANIFEST_FILE
        ));
    }
    notices.extend(prepared.stray_notice());
    write_text(&out.join("config.toml"), &config.text)?;
    write_text(
        &out.join("base_scenario.toml"),
        &config.resolved_base_toml(),
    )?;
    let origin = Origin {
        config: std::fs::canonicalize(&req.config).unwrap_or_else(|_| req.config.clone()),
        limit: req.limit,
    };
    write_text(
        &out.join(ORIGIN_FILE),
        &toml::to_string(&origin).map_err(|e| Error::Runtime(e.to_string()))?,
    )?;
    let chunks: Vec<u64> = match req.shard {
        Some((k, n)) => shard::shard_chunks(&manifest, k, n),
        None => (0..manifest.chunks).collect(),
    };
    let label = req
        .shard
        .map_or(String::new(), |(k, n)| format!(" (shard {k}/{n})"));
    eprintln!(
        "sweep {}{label}: {} of {} chunks ({} instances in all) on {}",
        config.name,
        chunks.len(),
        manifest.chunks,
        manifest.instances,
        backend.backend().name()
    );
    for n in &notices {
        eprintln!("notice: {n}");
    }
    for w in &config.warnings {
        eprintln!("warning: {w}");
    }
    let mut record = req.shard.map(|(k, n)| ShardRecord {
        shard: k,
        shards: n,
        state: "running".into(),
        host: parquet::hostname(),
        backend: backend.backend().name(),
        chunks: chunks.len() as u64,
        chunks_run: 0,
        instances_run: 0,
        steps_run: 0,
        seconds: 0.0,
    });
    if let Some(r) = &record {
        shard::write_record(&out, r)?;
    }
    let mut stats = runner::run_chunks(
        &config,
        &model,
        backend.backend(),
        &out,
        &manifest,
        &chunks,
        req.progress,
    )?;
    if backend.fallback_chunks() > 0 {
        let note = format!(
            " [{} GPU chunks failed and reran on the CPU backend]",
            backend.fallback_chunks()
        );
        eprintln!("warning:{note}");
        notices.push(note.trim().to_string());
        stats.backend.push_str(&note);
    }
    if let Some(r) = &mut record {
        r.state = "done".into();
        r.chunks_run = stats.chunks_run;
        r.instances_run = stats.instances_run;
        r.steps_run = stats.steps_run;
        r.seconds = stats.seconds;
        shard::write_record(&out, r)?;
        return Ok(SweepOutcome {
            out,
            name: config.name.clone(),
            manifest,
            stats,
            merged: None,
            notices,
        });
    }
    let merged = merge::merge(&config, &manifest, &out, model.n_revolute, Some(&stats))?;
    let mut outputs = merged.outputs.clone();
    if !req.trace.is_empty() {
        outputs.extend(write_traces(
            &config,
            &model,
            &out,
            &req.trace,
            backend.gpu(),
        )?);
    }
    record_outputs(&out, &outputs)?;
    Ok(SweepOutcome {
        out,
        name: config.name.clone(),
        manifest,
        stats,
        merged: Some(Merged {
            summary: merged.summary,
            outputs,
        }),
        notices,
    })
}

/// A plot of traces: the file it is written to and the function that draws it.
pub type TracePlot = (
    &'static str,
    fn(&Path, &[(&str, &Trace)]) -> Result<(), crate::output::OutputError>,
);

/// The plots drawn from traces (by `ffsweep run` and `ffsweep sweep --trace`).
pub const TRACE_PLOTS: [TracePlot; 4] = [
    ("joint_torques.png", crate::output::plots::joint_torques),
    ("contact_force.png", crate::output::plots::contact_force),
    ("base_rates.png", crate::output::plots::base_rates),
    ("slider.png", crate::output::plots::slider),
];

/// Run instances `ids` of a sweep again with traces: `traces.parquet` (an integer
/// `instance_id` column, the controller, then the time histories) and the trace plots.
/// On the GPU where the sweep ran there (its samples read back at the trace rate), else on
/// the CPU; a GPU failure falls back to the CPU with a warning. Returns the files written
/// (relative to `out`).
pub fn write_traces(
    config: &super::config::SweepConfig,
    model: &std::sync::Arc<crate::model::RobotModel>,
    out: &Path,
    ids: &[u64],
    gpu: Option<&crate::backend::gpu::GpuBackend>,
) -> Result<Vec<String>, Error> {
    let design = Design::new(config);
    let instances: Vec<_> = ids.iter().map(|&id| design.instance(id)).collect();
    let traces = instance_traces(model, &instances, gpu)?;
    let runtime = |e: crate::output::OutputError| Error::Runtime(e.to_string());
    let ids: Vec<(u64, &str, &Trace)> = traces.iter().map(|(i, c, t)| (*i, *c, t)).collect();
    parquet::write_instance_traces(&out.join("traces.parquet"), &ids).map_err(runtime)?;
    let labelled: Vec<(String, &Trace)> = traces
        .iter()
        .map(|(id, c, t)| (format!("instance {id} ({c})"), t))
        .collect();
    let refs: Vec<(&str, &Trace)> = labelled.iter().map(|(l, t)| (l.as_str(), *t)).collect();
    let mut written = vec!["traces.parquet".to_string()];
    for (file, draw) in TRACE_PLOTS {
        draw(&out.join(file), &refs).map_err(runtime)?;
        written.extend(crate::output::plots::figure_files("", file));
    }
    Ok(written)
}

/// The traces of `instances` (id, controller, trace), on `gpu` where given and every instance
/// traces there, else on the CPU.
fn instance_traces(
    model: &std::sync::Arc<crate::model::RobotModel>,
    instances: &[crate::sweep::instance::Instance],
    gpu: Option<&crate::backend::gpu::GpuBackend>,
) -> Result<Vec<(u64, &'static str, Trace)>, Error> {
    if let Some(g) = gpu {
        match g.run_traced(model, instances) {
            Ok(rows) if rows.iter().all(|(_, t)| t.is_some()) => {
                return Ok(instances
                    .iter()
                    .zip(rows)
                    .filter_map(|(i, (_, t))| Some((i.id, i.controller.name(), t?)))
                    .collect());
            }
            Ok(_) => {
                eprintln!("warning: an instance could not be traced on the GPU; tracing on the CPU")
            }
            Err(e) => eprintln!("warning: tracing on the GPU failed ({e}); tracing on the CPU"),
        }
    }
    let mut traces = Vec::new();
    for instance in instances {
        let id = instance.id;
        let mut sim = Simulation::with_seed(
            model,
            &instance.scenario,
            instance.controller,
            instance.seed,
        )
        .map_err(|e| Error::Runtime(format!("instance {id}: {}: {}", e.key, e.message)))?;
        let mut trace = Trace::new(
            instance.scenario.run.trace_rate,
            instance.scenario.integrator.dt,
            model.n_revolute,
        );
        sim.run(Some(&mut trace));
        traces.push((id, instance.controller.name(), trace));
    }
    Ok(traces)
}

/// The sweep behind a results folder, checked against its manifest (when it has one).
fn reopen(out: &Path) -> Result<(LoadedSweep, Manifest, Origin, bool), Error> {
    let origin_path = out.join(ORIGIN_FILE);
    let origin_text = std::fs::read_to_string(&origin_path).map_err(|e| {
        let what = if out.join("slurm").is_dir() {
            "no shard of this sweep has started yet (the Slurm scripts are there, the results are not)".to_string()
        } else {
            format!("not an ffsweep results folder: {e}")
        };
        Error::input(origin_path.display().to_string(), None, what)
    })?;
    let origin: Origin = toml::from_str(&origin_text).map_err(|e| {
        Error::input(
            origin_path.display().to_string(),
            None,
            e.message().trim().to_string(),
        )
    })?;
    let loaded = load_sweep(&origin.config)?;
    let now = manifest_for(&loaded.config, &loaded.urdf_text, origin.limit);
    let on_disk = read_manifest(out)?;
    if let Some(m) = &on_disk {
        if !now.same_sweep(m) {
            return Err(Error::input(
                origin.config.display().to_string(),
                None,
                format!("the config (or its base scenario or URDF) changed since {} was made; refusing to use it", out.display()),
            ));
        }
    }
    Ok((loaded, now, origin, on_disk.is_some()))
}

/// `ffsweep merge DIR`: check that every chunk is there and proves to be of this sweep, then
/// write runs.parquet, the heatmaps and summary.md exactly as a single-machine run does.
pub fn merge_folder(out: &Path) -> Result<Merged, Error> {
    let _lock = lock_folder(out, LockPurpose::Merge)?;
    if !out.join(ORIGIN_FILE).exists() && read_manifest(out)?.is_some() {
        return Err(Error::input(
            out.display().to_string(),
            None,
            "a study's folder (optimize or sensitivity): its tables are written by the study command; run it again with this --out to rewrite them from the verified chunks (nothing runs again), and `ffsweep status` to check them".to_string(),
        ));
    }
    let (loaded, manifest, _, had_manifest) = reopen(out)?;
    let strays = chunk::stray_files(out, &|k| k < manifest.chunks);
    if !strays.is_empty() {
        return Err(Error::input(
            out.display().to_string(),
            None,
            format!(
                "chunks/ holds {} files that this sweep's {} chunks do not account for ({}); refusing to merge: remove them (or move them out of chunks/) first",
                strays.len(),
                manifest.chunks,
                strays
                    .iter()
                    .take(10)
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    if !had_manifest {
        // Chunks are verified one by one below; the manifest is written back from the config.
        write_text(
            &out.join(super::manifest::MANIFEST_FILE),
            &toml::to_string(&manifest).map_err(|e| Error::Runtime(e.to_string()))?,
        )?;
    }
    let mut stats: Option<RunStats> = None;
    let records = shard::read_records(out);
    for r in &records {
        let s = stats.get_or_insert_with(RunStats::default);
        s.chunks_run += r.chunks_run;
        s.instances_run += r.instances_run;
        s.steps_run += r.steps_run;
        s.seconds = s.seconds.max(r.seconds);
        if !s.backend.contains(&r.backend) {
            s.backend = if s.backend.is_empty() {
                r.backend.clone()
            } else {
                format!("{}, {}", s.backend, r.backend)
            };
        }
    }
    if let Some(s) = &mut stats {
        s.backend = format!("{} shards ({})", records.len(), s.backend);
    }
    let merged = merge::merge(
        &loaded.config,
        &manifest,
        out,
        loaded.model.n_revolute,
        stats.as_ref(),
    )?;
    record_outputs(out, &merged.outputs)?;
    Ok(merged)
}

/// One shard as `ffsweep status` sees it.
#[derive(Clone, Debug)]
pub struct ShardStatus {
    pub record: ShardRecord,
    /// Its chunks that are missing or unusable.
    pub missing: usize,
}

/// What `ffsweep status` found in a results folder.
#[derive(Clone, Debug)]
pub struct FolderStatus {
    pub out: PathBuf,
    /// What made the folder: `sweep`, or `study` (an optimisation or a sensitivity analysis,
    /// whose folder has a manifest but no origin.toml: checked against its manifest).
    pub kind: &'static str,
    pub name: String,
    pub instances: u64,
    /// Chunks the folder must hold (for an optimisation, whose chunks are known only as it
    /// runs: the chunk files found).
    pub chunks: u64,
    /// Files in chunks/ that the manifest does not account for (a chunk numbered past the
    /// last, any other file): a reader of chunks/ as one dataset would take them in.
    pub strays: Vec<PathBuf>,
    /// Chunks whose files verified.
    pub done: u64,
    /// Chunks with no file.
    pub missing: Vec<u64>,
    /// Chunks whose files are there but damaged or of another sweep.
    pub unusable: Vec<(u64, ChunkProblem)>,
    pub shards: Vec<ShardStatus>,
    pub had_manifest: bool,
    pub merged: bool,
}

impl FolderStatus {
    /// Whether every chunk is done and nothing else is in chunks/.
    pub fn complete(&self) -> bool {
        self.done == self.chunks && self.strays.is_empty()
    }
}

impl std::fmt::Display for FolderStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.instances == 0 && self.kind == "study" {
            writeln!(
                f,
                "{}: study `{}` (an optimisation), {} chunk files, each checked against its own provenance and the manifest's config hash",
                self.out.display(),
                self.name,
                self.chunks
            )?;
        } else {
            writeln!(
                f,
                "{}: {} `{}`, {} instances in {} chunks",
                self.out.display(),
                self.kind,
                self.name,
                self.instances,
                self.chunks
            )?;
        }
        let untouched = self.done == 0 && self.unusable.is_empty() && self.shards.is_empty();
        if !self.had_manifest && untouched {
            writeln!(
                f,
                "nothing has run yet: no shard (or sweep) has started in this folder"
            )?;
        } else if !self.had_manifest {
            writeln!(
                f,
                "manifest.toml is missing (chunks were checked against the config)"
            )?;
        }
        writeln!(
            f,
            "chunks: {} done, {} missing, {} damaged or not of this sweep",
            self.done,
            self.missing.len(),
            self.unusable.len()
        )?;
        if untouched && self.had_manifest {
            writeln!(f, "no chunk has been written yet")?;
        }
        for s in &self.shards {
            let r = &s.record;
            let state = match (r.state.as_str(), s.missing == 0) {
                ("done", true) => "done".to_string(),
                ("done", false) => format!(
                    "failed: {} of its chunks are missing or unusable",
                    s.missing
                ),
                (_, true) => "done (record not closed)".to_string(),
                (_, false) => format!(
                    "running or stopped: {} of {} chunks missing",
                    s.missing, r.chunks
                ),
            };
            writeln!(
                f,
                "shard {}/{} on {} ({}): {state}",
                r.shard, r.shards, r.host, r.backend
            )?;
        }
        for (k, problem) in self.unusable.iter().take(20) {
            writeln!(
                f,
                "chunk {k} ({}) is {problem}: it will run again on resume",
                chunk::chunk_file_name(*k)
            )?;
        }
        if !self.strays.is_empty() {
            let shown: Vec<String> = self
                .strays
                .iter()
                .take(20)
                .map(|p| p.display().to_string())
                .collect();
            writeln!(
                f,
                "{} files in chunks/ are not accounted for by the manifest (remove them before reading chunks/ as one dataset; merge refuses them): {}{}",
                self.strays.len(),
                shown.join(", "),
                if self.strays.len() > 20 { ", ..." } else { "" }
            )?;
        }
        if !self.missing.is_empty() {
            let shown: Vec<String> = self
                .missing
                .iter()
                .take(20)
                .map(|k| k.to_string())
                .collect();
            writeln!(
                f,
                "missing chunks: {}{}",
                shown.join(", "),
                if self.missing.len() > 20 { ", ..." } else { "" }
            )?;
        }
        write!(
            f,
            "merged: {}",
            if self.merged && self.complete() {
                "yes (runs.parquet)"
            } else if self.merged {
                "runs.parquet is there but the chunks are not all done: merge again when they are"
            } else {
                "no"
            }
        )
    }
}

/// `ffsweep status DIR`: which shards and chunks are done, missing or unusable (each chunk
/// file verified against the config).
pub fn folder_status(out: &Path) -> Result<FolderStatus, Error> {
    if !out.join(ORIGIN_FILE).exists() {
        if let Some(manifest) = read_manifest(out)? {
            return Ok(study_status(out, &manifest));
        }
    }
    let (loaded, manifest, _, had_manifest) = reopen(out)?;
    let mut done = 0;
    let mut missing = Vec::new();
    let mut unusable = Vec::new();
    let mut bad = vec![false; manifest.chunks as usize];
    for k in 0..manifest.chunks {
        match chunk::verify_chunk(&chunk::chunk_path(out, k), &manifest.chunk_spec(k)) {
            Ok(_) => done += 1,
            Err(ChunkProblem::Missing) => {
                missing.push(k);
                bad[k as usize] = true;
            }
            Err(p) => {
                unusable.push((k, p));
                bad[k as usize] = true;
            }
        }
    }
    let shards = shard::read_records(out)
        .into_iter()
        .map(|record| {
            let missing = shard::shard_chunks(&manifest, record.shard, record.shards)
                .iter()
                .filter(|&&k| bad[k as usize])
                .count();
            ShardStatus { record, missing }
        })
        .collect();
    Ok(FolderStatus {
        out: out.to_path_buf(),
        kind: "sweep",
        strays: chunk::stray_files(out, &|k| k < manifest.chunks),
        name: loaded.config.name.clone(),
        instances: manifest.instances,
        chunks: manifest.chunks,
        done,
        missing,
        unusable,
        shards,
        had_manifest,
        merged: out.join("runs.parquet").exists(),
    })
}

/// The status of a study's folder (an optimisation or a sensitivity analysis), from its
/// manifest alone: a sensitivity analysis's chunks are checked as a sweep's are (their count
/// and instance ids are fixed); an optimisation's, whose instance ids are known only as it
/// runs, each against its own provenance and the manifest's config hash.
fn study_status(out: &Path, manifest: &Manifest) -> FolderStatus {
    let open = manifest.chunks == 0;
    let (present, _) = chunk::list_chunk_files(out);
    let indices: Vec<u64> = if open {
        present.clone()
    } else {
        (0..manifest.chunks).collect()
    };
    let mut done = 0;
    let mut missing = Vec::new();
    let mut unusable = Vec::new();
    for &k in &indices {
        let path = chunk::chunk_path(out, k);
        let checked = if open {
            chunk::verify_self_consistent(&path, k, &manifest.config_hash).map(|_| ())
        } else {
            chunk::verify_chunk(&path, &manifest.chunk_spec(k)).map(|_| ())
        };
        match checked {
            Ok(()) => done += 1,
            Err(ChunkProblem::Missing) => missing.push(k),
            Err(p) => unusable.push((k, p)),
        }
    }
    FolderStatus {
        out: out.to_path_buf(),
        kind: "study",
        name: manifest.name.clone(),
        instances: manifest.instances,
        chunks: indices.len() as u64,
        strays: chunk::stray_files(out, &|k| open || k < manifest.chunks),
        done,
        missing,
        unusable,
        shards: Vec::new(),
        had_manifest: true,
        merged: out.join("runs.parquet").exists(),
    }
}
