//! The commands behind the CLI, as library functions (so tests can call them too).

use crate::error::{Error, InputError, InputErrors};
use crate::model::{urdf, RobotModel};
use crate::sim::metrics::RunMetrics;
use crate::sim::scenario::{ControllerKind, Scenario};
use crate::sim::trace::Trace;
use crate::sim::Simulation;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// A scenario with its robot model loaded.
pub struct Loaded {
    pub scenario: Scenario,
    pub model: Arc<RobotModel>,
    pub file: String,
}

/// The paper case and robot, compiled in so that `ffsweep run` works from any folder.
pub const EMBEDDED_SCENARIO: &str = include_str!("../sweeps/paper.toml");
pub const EMBEDDED_URDF: &str = include_str!("../sweeps/paper_arm.urdf");

/// Load a scenario file and its URDF (None: the embedded paper case), with every problem as an
/// input error.
pub fn load_or_embedded(path: Option<&Path>) -> Result<Loaded, Error> {
    let Some(path) = path else {
        let file = "<embedded sweeps/paper.toml>";
        let scenario = Scenario::from_toml(EMBEDDED_SCENARIO, file)?;
        let model = urdf::parse(EMBEDDED_URDF, "<embedded sweeps/paper_arm.urdf>")
            .map_err(|e| Error::Runtime(e.to_string()))?;
        return Ok(Loaded {
            scenario,
            model: Arc::new(model),
            file: file.into(),
        });
    };
    load(path)
}

/// Load a scenario file and its URDF, with every problem as an input error.
pub fn load(path: &Path) -> Result<Loaded, Error> {
    let scenario = Scenario::load(path)?;
    let model = urdf::load(&scenario.robot.urdf).map_err(|e| {
        Error::Input(InputErrors(vec![InputError {
            file: e.file.clone(),
            line: e.line.map(|l| l as usize),
            column: None,
            key: None,
            message: format!("{} (robot.urdf in {})", e.message, path.display()),
        }]))
    })?;
    Ok(Loaded {
        scenario,
        model: Arc::new(model),
        file: path.display().to_string(),
    })
}

/// Build one instance, mapping a setup problem to an input error naming the file.
pub fn instance(
    loaded: &Loaded,
    scenario: &Scenario,
    kind: ControllerKind,
) -> Result<Simulation, Error> {
    Simulation::new(&loaded.model, scenario, kind)
        .map_err(|e| Error::input(&loaded.file, Some(&e.key), e.message))
}

/// `ffsweep run`: every controller of the scenario, traces and metrics.
pub fn run(path: Option<&Path>, out: Option<&Path>) -> Result<(), Error> {
    let loaded = load_or_embedded(path)?;
    let scenario = &loaded.scenario;
    let name = scenario.run.name.clone().unwrap_or_else(|| {
        path.and_then(Path::file_stem)
            .map_or("run".into(), |s| s.to_string_lossy().into_owned())
    });
    let out: PathBuf = out.map_or_else(|| PathBuf::from("results").join(&name), Path::to_path_buf);
    std::fs::create_dir_all(&out).map_err(|e| {
        Error::input(
            out.display().to_string(),
            None,
            format!("cannot create the output folder: {e}"),
        )
    })?;
    let mut results: Vec<(ControllerKind, RunMetrics, Trace, f64)> = Vec::new();
    for &kind in &scenario.run.controllers {
        let mut sim = instance(&loaded, scenario, kind)?;
        let mut trace = Trace::new(
            scenario.run.trace_rate,
            scenario.integrator.dt,
            loaded.model.n_revolute,
        );
        let start = Instant::now();
        let metrics = sim.run(Some(&mut trace));
        let seconds = start.elapsed().as_secs_f64();
        results.push((kind, metrics, trace, seconds));
    }
    write_run_outputs(&out, &name, &loaded, &results)?;
    Ok(())
}

/// summary.md (also printed), traces.parquet, runs.parquet and the PNGs of `ffsweep run`.
fn write_run_outputs(
    out: &Path,
    name: &str,
    loaded: &Loaded,
    results: &[(ControllerKind, RunMetrics, Trace, f64)],
) -> Result<(), Error> {
    use crate::output::{parquet, plots, summary};
    use crate::sim::metrics::{CellValue, Column};
    let n_revolute = loaded.model.n_revolute;
    let runs: Vec<summary::RunResult> = results
        .iter()
        .map(|(kind, metrics, _, _)| summary::RunResult {
            controller: *kind,
            metrics,
        })
        .collect();
    let text = summary::run_summary(name, &loaded.file, &loaded.scenario, &runs, n_revolute);
    print!("{text}");
    for (kind, metrics, _, seconds) in results {
        eprintln!(
            "{}: {} steps in {:.2} s wall time ({:.2} us/step with traces)",
            kind.name(),
            metrics.steps,
            seconds,
            seconds / metrics.steps.max(1) as f64 * 1e6
        );
    }
    let runtime = |e: crate::output::OutputError| Error::Runtime(e.to_string());
    std::fs::write(out.join("summary.md"), &text)
        .map_err(|e| Error::Runtime(format!("{}: {e}", out.join("summary.md").display())))?;
    let traces: Vec<(&str, &Trace)> = results.iter().map(|(k, _, t, _)| (k.name(), t)).collect();
    parquet::write_traces(&out.join("traces.parquet"), &traces).map_err(runtime)?;
    let rows: Vec<Vec<Column>> = results
        .iter()
        .map(|(kind, metrics, _, _)| {
            let mut row = vec![Column {
                name: "controller".into(),
                unit: "",
                value: CellValue::Text(kind.name().into()),
            }];
            row.extend(metrics.columns(n_revolute));
            row
        })
        .collect();
    parquet::write_runs(&out.join("runs.parquet"), &rows).map_err(runtime)?;
    plots::joint_torques(&out.join("joint_torques.png"), &traces).map_err(runtime)?;
    plots::contact_force(&out.join("contact_force.png"), &traces).map_err(runtime)?;
    plots::base_rates(&out.join("base_rates.png"), &traces).map_err(runtime)?;
    eprintln!("wrote {}", out.display());
    Ok(())
}

/// `ffsweep bench`: microseconds per step on one thread per controller, then instance-steps
/// per second of the CPU backend on 1 thread and on all threads, over the same instances.
pub fn bench(
    path: Option<&Path>,
    steps: u64,
    instances: usize,
    adapter: Option<&str>,
) -> Result<(), Error> {
    use crate::backend::cpu::CpuBackend;
    let loaded = load_or_embedded(path)?;
    println!("one step of `{}`, one thread:", loaded.file);
    for kind in ControllerKind::all() {
        let mut sim = instance(&loaded, &loaded.scenario, kind)?;
        sim.total_steps = u64::MAX;
        for _ in 0..1000 {
            sim.step();
        }
        let start = Instant::now();
        for _ in 0..steps {
            sim.step();
        }
        let us = start.elapsed().as_secs_f64() / steps as f64 * 1e6;
        println!("  {:12} {:8.3} us/step", kind.name(), us);
    }
    // Batch throughput on one set of instances: `instances` copies of the case shortened to 2 s
    // of simulated time (approach in 1.5 s, then 0.5 s of hold), alternating the controllers;
    // the CPU backend on 1 thread and on all threads, then the GPU backend where there is one.
    let batch = crate::backend::gpu::bench::paper_instances(&loaded.scenario, instances, 2.0);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "backends, {} instances of {} steps (the paper case shortened to 2 s, both controllers):",
        batch.len(),
        batch[0].scenario.steps()
    );
    let one = CpuBackend::new(1);
    let all = CpuBackend::new(cores);
    let gpu = crate::backend::gpu::GpuBackend::new(adapter);
    let lines = crate::backend::gpu::bench::bench(&loaded.model, &batch, None, Some(&one));
    let one_rate = lines[0].instance_steps_per_second();
    println!("  {}", lines[0]);
    if cores > 1 {
        let line = &crate::backend::gpu::bench::bench(&loaded.model, &batch, None, Some(&all))[0];
        println!(
            "  {line} ({:.2} x one thread)",
            line.instance_steps_per_second() / one_rate
        );
    }
    match &gpu {
        Ok(g) => {
            let line = &crate::backend::gpu::bench::bench(&loaded.model, &batch, Some(g), None)[0];
            println!(
                "  {line} ({:.2} x one CPU thread)",
                line.instance_steps_per_second() / one_rate
            );
        }
        Err(e) => println!("  GPU backend not measured: {e}"),
    }
    Ok(())
}

/// The metric column names a heatmap may name, for the model of `scenario`.
pub fn metric_names(scenario: &Scenario) -> Result<Vec<String>, InputErrors> {
    let model = urdf::load(&scenario.robot.urdf).map_err(|e| {
        InputErrors(vec![InputError {
            file: e.file.clone(),
            line: e.line.map(|l| l as usize),
            column: None,
            key: Some("robot.urdf".into()),
            message: e.message.clone(),
        }])
    })?;
    let blank = crate::backend::cpu::invalid(String::new());
    Ok(blank
        .columns(model.n_revolute)
        .into_iter()
        .filter(|c| !matches!(c.value, crate::sim::metrics::CellValue::Text(_)))
        .map(|c| c.name)
        .collect())
}

/// Options of `ffsweep sweep`.
#[derive(Clone, Debug, Default)]
pub struct SweepArgs {
    pub config: PathBuf,
    pub out: Option<PathBuf>,
    pub threads: usize,
    pub limit: Option<u64>,
    pub restart: bool,
    pub trace: Vec<u64>,
    pub backend: String,
    pub adapter: Option<String>,
    /// Run only shard K of N (1-based), as "K/N".
    pub shard: Option<String>,
}

/// A loaded sweep: config, model, the URDF text (hashed into the manifest).
pub struct LoadedSweep {
    pub config: crate::sweep::config::SweepConfig,
    pub model: Arc<RobotModel>,
    pub urdf_text: String,
}

/// Load and validate a sweep config and its robot model.
pub fn load_sweep(path: &Path) -> Result<LoadedSweep, Error> {
    let config = crate::sweep::config::SweepConfig::load(path, &metric_names)?;
    let urdf_path = config.base.robot.urdf.clone();
    let urdf_text = std::fs::read_to_string(&urdf_path).map_err(|e| {
        Error::input(
            urdf_path.display().to_string(),
            Some("robot.urdf"),
            format!("cannot read the robot model: {e}"),
        )
    })?;
    let model = urdf::parse(&urdf_text, &urdf_path.display().to_string()).map_err(|e| {
        Error::Input(InputErrors(vec![InputError {
            file: e.file.clone(),
            line: e.line.map(|l| l as usize),
            column: None,
            key: None,
            message: e.message.clone(),
        }]))
    })?;
    Ok(LoadedSweep {
        config,
        model: Arc::new(model),
        urdf_text,
    })
}

/// `ffsweep sweep`: run (or resume) a sweep, or one shard of it, and (for a whole sweep) write
/// its tables, heatmaps and summary.
pub fn sweep(args: &SweepArgs) -> Result<(), Error> {
    use crate::sweep::{design::Design, merge, runner};
    let shard = match &args.shard {
        Some(text) => {
            Some(runner::parse_shard(text).map_err(|e| Error::input("--shard", None, e))?)
        }
        None => None,
    };
    if shard.is_some() && args.restart {
        return Err(Error::input("--restart", None, "a shard cannot restart the shared results folder: remove it, or restart without --shard"));
    }
    let LoadedSweep {
        config,
        model,
        urdf_text,
    } = load_sweep(&args.config)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results").join(&config.name));
    let manifest = runner::manifest_for(&config, &urdf_text, args.limit);
    runner::prepare_folder(&out, &manifest, args.restart)?;
    let write = |path: PathBuf, text: &str| {
        runner::write_atomically(&path, text)
            .map_err(|e| Error::Runtime(format!("{}: {e}", path.display())))
    };
    write(out.join("config.toml"), &config.text)?;
    if !config.base_text.is_empty() {
        write(out.join("base_scenario.toml"), &config.base_text)?;
    }
    let origin = runner::Origin {
        config: std::fs::canonicalize(&args.config).unwrap_or_else(|_| args.config.clone()),
        limit: args.limit,
    };
    write(
        out.join("origin.toml"),
        &toml::to_string(&origin).map_err(|e| Error::Runtime(e.to_string()))?,
    )?;
    let backend = make_backend(&args.backend, args.threads, args.adapter.as_deref())?;
    let (chunks, label) = match shard {
        Some((k, n)) => (
            runner::shard_chunks(&manifest, k, n),
            format!(" (shard {k}/{n})"),
        ),
        None => ((0..manifest.chunks).collect(), String::new()),
    };
    eprintln!(
        "sweep {}{label}: {} of {} chunks ({} instances in all) on {}",
        config.name,
        chunks.len(),
        manifest.chunks,
        manifest.instances,
        backend.backend().name()
    );
    let mut record = shard.map(|(k, n)| runner::ShardRecord {
        shard: k,
        shards: n,
        state: "running".into(),
        host: runner::hostname(),
        backend: backend.backend().name(),
        chunks: chunks.len() as u64,
        chunks_run: 0,
        instances_run: 0,
        steps_run: 0,
        seconds: 0.0,
    });
    if let (Some(r), Some((k, n))) = (&record, shard) {
        std::fs::create_dir_all(runner::shard_dir(&out))
            .map_err(|e| Error::Runtime(e.to_string()))?;
        write(
            runner::shard_path(&out, k, n),
            &toml::to_string(r).map_err(|e| Error::Runtime(e.to_string()))?,
        )?;
    }
    let mut stats = runner::run_chunks(
        &config,
        &model,
        backend.backend(),
        &out,
        &manifest,
        &chunks,
        true,
    )?;
    if backend.fallback_chunks() > 0 {
        let note = format!(
            " [{} GPU chunks failed and reran on the CPU backend]",
            backend.fallback_chunks()
        );
        eprintln!("warning:{note}");
        stats.backend.push_str(&note);
    }
    if let (Some(r), Some((k, n))) = (&mut record, shard) {
        r.state = "done".into();
        r.chunks_run = stats.chunks_run;
        r.instances_run = stats.instances_run;
        r.steps_run = stats.steps_run;
        r.seconds = stats.seconds;
        write(
            runner::shard_path(&out, k, n),
            &toml::to_string(r).map_err(|e| Error::Runtime(e.to_string()))?,
        )?;
        eprintln!(
            "shard {k}/{n} done: {} chunks run, {} kept, {:.1} s; `ffsweep merge {}` once every shard is done",
            stats.chunks_run,
            stats.chunks_skipped,
            stats.seconds,
            out.display()
        );
        return Ok(());
    }
    let units = crate::output::parquet::read_units(&runner::chunk_path(&out, 0))
        .map_err(|e| Error::Runtime(e.to_string()))?;
    let text = merge::merge(
        &config,
        &manifest,
        &out,
        model.n_revolute,
        &units,
        Some(&stats),
    )?;
    print!("{text}");
    if !args.trace.is_empty() {
        let design = Design::new(&config);
        let mut traces = Vec::new();
        for &id in &args.trace {
            if id >= manifest.instances {
                return Err(Error::input(
                    "--trace",
                    None,
                    format!(
                        "instance {id} does not exist: the sweep has {}",
                        manifest.instances
                    ),
                ));
            }
            let instance = design.instance(id);
            let mut sim = Simulation::new(&model, &instance.scenario, instance.controller)
                .map_err(|e| Error::Runtime(format!("instance {id}: {}: {}", e.key, e.message)))?;
            let mut trace = Trace::new(
                instance.scenario.run.trace_rate,
                instance.scenario.integrator.dt,
                model.n_revolute,
            );
            sim.run(Some(&mut trace));
            traces.push((
                format!("instance {id} ({})", instance.controller.name()),
                trace,
            ));
        }
        let refs: Vec<(&str, &Trace)> = traces.iter().map(|(l, t)| (l.as_str(), t)).collect();
        crate::output::parquet::write_traces(&out.join("traces.parquet"), &refs)
            .map_err(|e| Error::Runtime(e.to_string()))?;
    }
    eprintln!("wrote {}", out.display());
    Ok(())
}

/// The sweep behind a results folder, checked against its manifest.
fn reopen(
    out: &Path,
) -> Result<
    (
        LoadedSweep,
        crate::sweep::runner::Manifest,
        crate::sweep::runner::Origin,
    ),
    Error,
> {
    use crate::sweep::runner;
    let read = |name: &str| {
        std::fs::read_to_string(out.join(name)).map_err(|e| {
            Error::input(
                out.join(name).display().to_string(),
                None,
                format!("not an ffsweep results folder: {e}"),
            )
        })
    };
    let manifest: runner::Manifest = toml::from_str(&read("manifest.toml")?).map_err(|e| {
        Error::input(
            out.join("manifest.toml").display().to_string(),
            None,
            e.message().to_string(),
        )
    })?;
    let origin: runner::Origin = toml::from_str(&read("origin.toml")?).map_err(|e| {
        Error::input(
            out.join("origin.toml").display().to_string(),
            None,
            e.message().to_string(),
        )
    })?;
    let loaded = load_sweep(&origin.config)?;
    let now = runner::manifest_for(&loaded.config, &loaded.urdf_text, origin.limit);
    if now != manifest {
        return Err(Error::input(
            origin.config.display().to_string(),
            None,
            format!("the config (or its base scenario or URDF) changed since {} was made; refusing to merge", out.display()),
        ));
    }
    Ok((loaded, manifest, origin))
}

/// `ffsweep merge DIR`: check that every chunk is there, then write runs.parquet, the heatmaps
/// and summary.md exactly as a single-machine run does.
pub fn merge_folder(out: &Path) -> Result<(), Error> {
    use crate::sweep::{merge, runner};
    let (loaded, manifest, _) = reopen(out)?;
    let mut stats: Option<runner::RunStats> = None;
    if let Ok(entries) = std::fs::read_dir(runner::shard_dir(out)) {
        for entry in entries.flatten() {
            let Ok(text) = std::fs::read_to_string(entry.path()) else {
                continue;
            };
            let Ok(r) = toml::from_str::<runner::ShardRecord>(&text) else {
                continue;
            };
            let s = stats.get_or_insert_with(runner::RunStats::default);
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
    }
    if let Some(s) = &mut stats {
        s.backend = format!(
            "{} shards ({})",
            std::fs::read_dir(runner::shard_dir(out)).map_or(0, |d| d.count()),
            s.backend
        );
    }
    let units = crate::output::parquet::read_units(&runner::chunk_path(out, 0))
        .map_err(|e| Error::Runtime(e.to_string()))?;
    let text = merge::merge(
        &loaded.config,
        &manifest,
        out,
        loaded.model.n_revolute,
        &units,
        stats.as_ref(),
    )?;
    print!("{text}");
    eprintln!("wrote {}", out.display());
    Ok(())
}

/// `ffsweep status DIR`: which shards and chunks are done, missing or failed.
pub fn status(out: &Path) -> Result<bool, Error> {
    use crate::sweep::runner;
    let (loaded, manifest, _) = reopen(out)?;
    let done: Vec<bool> = (0..manifest.chunks)
        .map(|k| runner::chunk_path(out, k).exists())
        .collect();
    let n_done = done.iter().filter(|&&d| d).count();
    println!(
        "{}: sweep `{}`, {} instances in {} chunks",
        out.display(),
        loaded.config.name,
        manifest.instances,
        manifest.chunks
    );
    println!("chunks: {n_done} done, {} missing", done.len() - n_done);
    let mut records: Vec<runner::ShardRecord> = std::fs::read_dir(runner::shard_dir(out))
        .map(|d| {
            d.flatten()
                .filter_map(|e| toml::from_str(&std::fs::read_to_string(e.path()).ok()?).ok())
                .collect()
        })
        .unwrap_or_default();
    records.sort_by_key(|r| (r.shards, r.shard));
    for r in &records {
        let chunks = runner::shard_chunks(&manifest, r.shard, r.shards);
        let missing: Vec<u64> = chunks
            .iter()
            .copied()
            .filter(|&k| !done[k as usize])
            .collect();
        let state = match (r.state.as_str(), missing.is_empty()) {
            ("done", true) => "done".to_string(),
            ("done", false) => format!("failed: {} of its chunks are missing", missing.len()),
            (_, true) => "done (record not closed)".to_string(),
            (_, false) => format!(
                "running or stopped: {} of {} chunks missing",
                missing.len(),
                chunks.len()
            ),
        };
        println!(
            "shard {}/{} on {} ({}): {state}",
            r.shard, r.shards, r.host, r.backend
        );
    }
    let missing: Vec<String> = done
        .iter()
        .enumerate()
        .filter(|(_, d)| !**d)
        .map(|(k, _)| k.to_string())
        .take(20)
        .collect();
    if !missing.is_empty() {
        println!(
            "missing chunks: {}{}",
            missing.join(", "),
            if done.len() - n_done > 20 {
                ", ..."
            } else {
                ""
            }
        );
    }
    let merged = out.join("runs.parquet").exists();
    println!(
        "merged: {}",
        if merged { "yes (runs.parquet)" } else { "no" }
    );
    Ok(n_done == done.len())
}

/// Options of `ffsweep slurm`.
#[derive(Clone, Debug, Default)]
pub struct SlurmArgs {
    pub config: PathBuf,
    pub shards: u64,
    pub out: Option<PathBuf>,
    pub partition: Option<String>,
    pub gpus_per_task: Option<u32>,
    pub cpus_per_task: Option<u32>,
    pub time: Option<String>,
    pub backend: String,
    pub submit: bool,
}

/// `ffsweep slurm`: write (and with `--submit`, submit) a job array of one shard per task and
/// a merge job that depends on it.
pub fn slurm(args: &SlurmArgs) -> Result<(), Error> {
    if args.shards == 0 {
        return Err(Error::input("--shards", None, "expected at least 1 shard"));
    }
    let loaded = load_sweep(&args.config)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results").join(&loaded.config.name));
    std::fs::create_dir_all(out.join("slurm")).map_err(|e| {
        Error::input(
            out.display().to_string(),
            None,
            format!("cannot write the results folder: {e}"),
        )
    })?;
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (config, out_abs) = (abs(&args.config), abs(&out));
    let exe = std::env::current_exe().map_err(|e| Error::Runtime(e.to_string()))?;
    let quote = |p: &Path| format!("'{}'", p.display().to_string().replace('\'', "'\\''"));
    let mut options = String::new();
    if let Some(p) = &args.partition {
        options.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    if let Some(t) = &args.time {
        options.push_str(&format!("#SBATCH --time={t}\n"));
    }
    let mut shard_options = options.clone();
    if let Some(g) = args.gpus_per_task {
        shard_options.push_str(&format!("#SBATCH --gpus-per-task={g}\n"));
    }
    if let Some(c) = args.cpus_per_task {
        shard_options.push_str(&format!("#SBATCH --cpus-per-task={c}\n"));
    }
    let name = &loaded.config.name;
    let n = args.shards;
    let shards_script = format!(
        "#!/bin/bash\n\
         # One shard of sweep `{name}` per array task; written by `ffsweep slurm`.\n\
         #SBATCH --job-name=ffsweep-{name}\n\
         #SBATCH --array=1-{n}\n\
         #SBATCH --output={out}/slurm/shard-%a.log\n\
         {shard_options}\
         set -euo pipefail\n\
         # A rerun of a task resumes its shard: finished chunks are kept.\n\
         exec {exe} sweep {config} --shard \"${{SLURM_ARRAY_TASK_ID}}/{n}\" --out {out_q} --backend {backend}${{SLURM_CPUS_PER_TASK:+ --threads $SLURM_CPUS_PER_TASK}}\n",
        out = out_abs.display(),
        out_q = quote(&out_abs),
        exe = quote(&exe),
        config = quote(&config),
        backend = if args.backend.is_empty() { "cpu" } else { &args.backend },
    );
    let merge_script = format!(
        "#!/bin/bash\n\
         # Merge of sweep `{name}` once every shard is done; written by `ffsweep slurm`.\n\
         #SBATCH --job-name=ffsweep-{name}-merge\n\
         #SBATCH --output={out}/slurm/merge.log\n\
         {options}\
         set -euo pipefail\n\
         exec {exe} merge {out_q}\n",
        out = out_abs.display(),
        exe = quote(&exe),
        out_q = quote(&out_abs),
    );
    let shards_path = out.join("slurm").join("shards.sbatch");
    let merge_path = out.join("slurm").join("merge.sbatch");
    for (p, t) in [(&shards_path, &shards_script), (&merge_path, &merge_script)] {
        std::fs::write(p, t).map_err(|e| Error::Runtime(format!("{}: {e}", p.display())))?;
    }
    println!(
        "wrote {} and {}",
        shards_path.display(),
        merge_path.display()
    );
    if args.submit {
        let sbatch = |extra: &[String], script: &Path| -> Result<String, Error> {
            let output = std::process::Command::new("sbatch")
                .arg("--parsable")
                .args(extra)
                .arg(script)
                .output()
                .map_err(|e| Error::Runtime(format!("cannot run sbatch: {e}")))?;
            if !output.status.success() {
                return Err(Error::Runtime(format!(
                    "sbatch {} failed: {}",
                    script.display(),
                    String::from_utf8_lossy(&output.stderr).trim()
                )));
            }
            Ok(String::from_utf8_lossy(&output.stdout)
                .trim()
                .split(';')
                .next()
                .unwrap_or("")
                .to_string())
        };
        let array = sbatch(&[], &shards_path)?;
        let merge = sbatch(&[format!("--dependency=afterok:{array}")], &merge_path)?;
        println!("submitted job array {array} ({n} shards) and merge job {merge} (after the array succeeds)");
    }
    Ok(())
}

/// The backend named on the command line (`cpu`, `gpu`, `auto`), with its notice printed.
pub fn make_backend(
    name: &str,
    threads: usize,
    adapter: Option<&str>,
) -> Result<crate::backend::gpu::SelectedBackend, Error> {
    use crate::backend::gpu::{select_backend, BackendChoice};
    let choice: BackendChoice = name.parse().map_err(|_| {
        Error::input(
            "--backend",
            None,
            format!("unknown backend `{name}`; expected cpu, gpu or auto"),
        )
    })?;
    let (backend, notice) = select_backend(choice, adapter, threads)
        .map_err(|e| Error::Runtime(format!("the GPU backend is not available: {e}")))?;
    if let Some(n) = notice {
        eprintln!("{n}");
    }
    Ok(backend)
}

/// `ffsweep devices`: the adapters this machine offers, with the limits that matter.
pub fn devices() -> Result<(), Error> {
    let adapters = crate::backend::gpu::list_adapters();
    if adapters.is_empty() {
        println!("no GPU adapter found (the CPU backend is always available)");
    }
    for a in adapters {
        println!("{a}");
    }
    Ok(())
}

/// `ffsweep check`: the same instances on both backends, the largest relative difference per
/// metric against the SPEC section 9 budget; Ok(false) where it is exceeded.
pub fn check(
    path: &Path,
    instances: u64,
    adapter: Option<&str>,
    threads: usize,
) -> Result<bool, Error> {
    use crate::backend::{cpu::CpuBackend, gpu};
    use crate::sweep::design::Design;
    let loaded = load_sweep(path)?;
    let design = Design::new(&loaded.config);
    let total = design.len();
    let n = instances.min(total).max(1);
    // Spread the checked instances over the whole sweep.
    let chosen: Vec<_> = (0..n).map(|i| design.instance(i * total / n)).collect();
    let gpu = gpu::GpuBackend::new(adapter)
        .map_err(|e| Error::Runtime(format!("the GPU backend is not available: {e}")))?;
    let cpu = CpuBackend::new(threads);
    eprintln!(
        "checking {} of {} instances of `{}`: {} against {}",
        chosen.len(),
        total,
        loaded.config.name,
        crate::backend::Backend::name(&gpu),
        crate::backend::Backend::name(&cpu)
    );
    let report = gpu::check(&loaded.model, &chosen, &gpu, &cpu);
    println!("{report}");
    Ok(report.passed())
}

/// Options of `ffsweep optimize` and `ffsweep sensitivity`.
#[derive(Clone, Debug, Default)]
pub struct StudyArgs {
    pub config: PathBuf,
    pub backend: String,
    pub adapter: Option<String>,
    pub threads: usize,
    pub out: Option<PathBuf>,
    /// Evaluations per controller (optimize only; None: the config's).
    pub budget: Option<u64>,
    pub restart: bool,
}

/// `ffsweep optimize`: run (or resume) an optimisation and print its summary.
pub fn optimize(args: &StudyArgs) -> Result<(), Error> {
    let backend = make_backend(&args.backend, args.threads, args.adapter.as_deref())?;
    let text = crate::study::run_optimize(
        &args.config,
        args.out.as_deref(),
        args.budget,
        args.restart,
        backend.backend(),
        &metric_names,
    )?;
    print!("{text}");
    Ok(())
}

/// `ffsweep sensitivity`: run (or resume) a sensitivity study and print its summary.
pub fn sensitivity(args: &StudyArgs) -> Result<(), Error> {
    let backend = make_backend(&args.backend, args.threads, args.adapter.as_deref())?;
    let text = crate::study::run_sensitivity(
        &args.config,
        args.out.as_deref(),
        args.restart,
        backend.backend(),
        &metric_names,
    )?;
    print!("{text}");
    Ok(())
}
