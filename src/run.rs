//! The single-run commands as library functions: `ffsweep run` (one scenario under each of its
//! controllers, with traces, tables and plots), the traced run of chosen instances of a sweep,
//! `ffsweep show` (the fully resolved scenario), the step benchmark and the GPU check.

use crate::error::Error;
use crate::inputs::{self, Loaded};
use crate::output::{parquet, summary, OutputError};
use crate::sim::metrics::{CellValue, Column, RunMetrics};
use crate::sim::scenario::{ControllerKind, Scenario};
use crate::sim::trace::Trace;
use crate::sim::Simulation;
use crate::sweep::config::{resolved_toml, steps_f64};
use crate::sweep::load::load_sweep;
use crate::sweep::{job, limits};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Bytes of one trace sample held in memory (the row and its copy in the table).
const TRACE_SAMPLE_BYTES: f64 = 2.0 * 52.0 * 8.0;

/// Build one instance, mapping a setup problem to an input error naming the file.
pub fn instance(
    loaded: &Loaded,
    scenario: &Scenario,
    kind: ControllerKind,
) -> Result<Simulation, Error> {
    Simulation::new(&loaded.model, scenario, kind)
        .map_err(|e| Error::input_in(&loaded.file, &loaded.text, &e.key, e.message))
}

/// What `ffsweep run` did.
pub struct RunOutcome {
    pub out: PathBuf,
    /// summary.md's text.
    pub summary: String,
    /// (controller, steps, wall seconds) of each run.
    pub timings: Vec<(ControllerKind, u64, f64)>,
    /// What the user should know before trusting the runs (e.g. an unstable rate loop).
    pub warnings: Vec<String>,
}

/// Samples of a trace of `scenario` at its trace rate.
fn trace_samples(s: &Scenario) -> f64 {
    let every = (1.0 / (s.run.trace_rate * s.integrator.dt))
        .round()
        .max(1.0);
    steps_f64(s) / every + 1.0
}

/// Refuse traces that would not fit in memory.
fn check_trace_memory(file: &str, samples: f64) -> Result<(), Error> {
    limits::check_memory(file, (150e6 + samples * TRACE_SAMPLE_BYTES) as u64)
}

/// `ffsweep run`: every controller of the scenario (None: the embedded paper case), with
/// traces; writes summary.md, traces.parquet, runs.parquet and the plots into `out` (default
/// results/NAME).
pub fn run_scenario(path: Option<&Path>, out: Option<&Path>) -> Result<RunOutcome, Error> {
    let loaded = inputs::load(path)?;
    let scenario = &loaded.scenario;
    let name = scenario
        .run
        .name
        .clone()
        .unwrap_or_else(|| path.map_or("run".into(), |p| inputs::name_from_stem(p, "run")));
    check_trace_memory(
        &loaded.file,
        trace_samples(scenario) * scenario.run.controllers.len() as f64,
    )?;
    let out = job::default_out(out, &name);
    let mut results: Vec<(ControllerKind, RunMetrics, Trace, f64)> = Vec::new();
    let mut warnings = Vec::new();
    for &kind in &scenario.run.controllers {
        let mut sim = instance(&loaded, scenario, kind)?;
        warnings.extend(crate::sim::rate_loop::warning(&sim));
        let mut trace = Trace::new(
            scenario.run.trace_rate,
            scenario.integrator.dt,
            loaded.model.n_revolute,
        );
        let start = Instant::now();
        let metrics = sim.run(Some(&mut trace));
        results.push((kind, metrics, trace, start.elapsed().as_secs_f64()));
    }
    create_out(&out)?;
    let n_revolute = loaded.model.n_revolute;
    let runs: Vec<summary::RunResult> = results
        .iter()
        .map(|(kind, metrics, _, _)| summary::RunResult {
            controller: *kind,
            metrics,
        })
        .collect();
    let text = summary::run_summary(&name, &loaded.file, scenario, &runs, n_revolute);
    let runtime = |e: OutputError| Error::Runtime(e.to_string());
    parquet::write_atomically(&out.join("summary.md"), text.as_bytes()).map_err(runtime)?;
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
    for (file, draw) in job::TRACE_PLOTS {
        draw(&out.join(file), &traces).map_err(runtime)?;
    }
    Ok(RunOutcome {
        out,
        summary: text,
        timings: results
            .iter()
            .map(|(k, m, _, s)| (*k, m.steps, *s))
            .collect(),
        warnings,
    })
}

fn create_out(out: &Path) -> Result<(), Error> {
    std::fs::create_dir_all(out).map_err(|e| {
        Error::input(
            out.display().to_string(),
            None,
            format!(
                "cannot create the output folder: {}",
                parquet::describe_io(&e)
            ),
        )
    })
}

/// What a traced run of sweep instances did.
pub struct TracedInstances {
    pub out: PathBuf,
    /// (instance id, controller, status, steps) of each.
    pub instances: Vec<(u64, ControllerKind, String, u64)>,
    /// The files written, relative to `out`.
    pub files: Vec<String>,
}

/// `ffsweep run SWEEP --trace ID,...`: run only instances `ids` of a sweep, with traces, into
/// `out` (default results/NAME_instances): traces.parquet (with an integer `instance_id`
/// column), runs.parquet (their rows, the sweep's schema) and the trace plots. The sweep's
/// own results folder is not touched.
pub fn run_sweep_instances(
    path: &Path,
    ids: &[u64],
    out: Option<&Path>,
) -> Result<TracedInstances, Error> {
    use crate::sweep::design::Design;
    let loaded = load_sweep(path)?;
    let config = &loaded.config;
    let design = Design::new(config);
    job::check_trace_ids(ids, design.len())?;
    let samples: f64 = ids
        .iter()
        .map(|&id| trace_samples(&design.instance(id).scenario))
        .sum();
    check_trace_memory(&path.display().to_string(), samples)?;
    let out = job::default_out(out, &format!("{}_instances", config.name));
    create_out(&out)?;
    let mut files = job::write_traces(config, &loaded.model, &out, ids, None)?;
    let mut rows = Vec::new();
    let mut instances = Vec::new();
    for &id in ids {
        let instance = design.instance(id);
        let metrics = crate::backend::cpu::run_one(&loaded.model, &instance);
        instances.push((
            id,
            instance.controller,
            metrics.status.name().to_string(),
            metrics.steps,
        ));
        rows.push(crate::sweep::runner::row(
            &instance,
            &metrics,
            &design,
            loaded.model.n_revolute,
        ));
    }
    parquet::write_runs(&out.join("runs.parquet"), &rows)
        .map_err(|e| Error::Runtime(e.to_string()))?;
    files.push("runs.parquet".into());
    Ok(TracedInstances {
        out,
        instances,
        files,
    })
}

/// `ffsweep show CONFIG`: the fully resolved scenario as TOML (every default written out):
/// of a scenario file, or the base scenario of a sweep with its overrides applied, with the
/// sweep's axes and dispersions named in a comment.
pub fn show(path: &Path) -> Result<String, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        Error::input(
            path.display().to_string(),
            None,
            format!("cannot read the file: {e}"),
        )
    })?;
    let is_sweep = toml::from_str::<toml::Table>(&text)
        .map(|t| t.contains_key("sweep"))
        .unwrap_or(false);
    if is_sweep {
        let loaded = load_sweep(path)?;
        let c = &loaded.config;
        let mut head = format!(
            "# The base scenario of sweep `{}` ({}), resolved: every value it runs with.\n",
            c.name,
            path.display()
        );
        for a in &c.file.axes {
            head.push_str(&format!("# swept: {}\n", a.parameter));
        }
        for d in &c.file.dispersions {
            head.push_str(&format!("# dispersed: {}\n", d.parameter));
        }
        Ok(format!("{head}\n{}", resolved_toml(&c.base)))
    } else {
        let loaded = inputs::load(Some(path))?;
        Ok(format!(
            "# The scenario {}, resolved: every value it runs with.\n\n{}",
            path.display(),
            resolved_toml(&loaded.scenario)
        ))
    }
}

/// `ffsweep bench`, step part: microseconds per step on one thread for each controller.
pub fn bench_steps(loaded: &Loaded, steps: u64) -> Result<Vec<(ControllerKind, f64)>, Error> {
    let mut lines = Vec::new();
    for kind in ControllerKind::all() {
        let mut sim = instance(loaded, &loaded.scenario, kind)?;
        sim.clock.total_steps = u64::MAX;
        for _ in 0..1000 {
            sim.step();
        }
        let start = Instant::now();
        for _ in 0..steps {
            sim.step();
        }
        lines.push((kind, start.elapsed().as_secs_f64() / steps as f64 * 1e6));
    }
    Ok(lines)
}

/// `ffsweep check`: the same instances (spread over the sweep) on the GPU and the CPU backend;
/// the report compares every metric with the precision budget.
pub fn check_backends(
    path: &Path,
    instances: u64,
    adapter: Option<&str>,
    threads: usize,
) -> Result<(String, crate::backend::gpu::check::CheckReport), Error> {
    use crate::backend::{cpu::CpuBackend, gpu};
    use crate::sweep::design::Design;
    limits::check_threads(threads)?;
    let loaded = load_sweep(path)?;
    let design = Design::new(&loaded.config);
    let total = design.len();
    let n = instances.min(total).max(1);
    let chosen: Vec<_> = (0..n).map(|i| design.instance(i * total / n)).collect();
    let gpu = gpu::GpuBackend::new(adapter)
        .map_err(|e| Error::Runtime(format!("the GPU backend is not available: {e}")))?;
    let cpu = CpuBackend::new(threads);
    let header = format!(
        "checking {} of {} instances of `{}`: {} against {}",
        chosen.len(),
        total,
        loaded.config.name,
        crate::backend::Backend::name(&gpu),
        crate::backend::Backend::name(&cpu)
    );
    let report = gpu::check(&loaded.model, &chosen, &gpu, &cpu);
    Ok((header, report))
}

/// `ffsweep check --dump-shader FILE`: write the generated kernel for the sweep's robot model;
/// the joint count it was generated for, and the file.
pub fn dump_shader(path: &Path, file: &Path) -> Result<(usize, std::path::PathBuf), Error> {
    use crate::backend::gpu::shader;
    let loaded = load_sweep(path)?;
    let shape = shader::KernelShape::new(loaded.model.n_revolute)
        .map_err(|e| Error::input(path.display().to_string(), Some("robot.urdf"), e.0))?;
    let source = shader::kernel_source(shape).map_err(|e| Error::Runtime(e.0))?;
    std::fs::write(file, source).map_err(|e| Error::Runtime(format!("{}: {e}", file.display())))?;
    Ok((shape.n_revolute, file.to_path_buf()))
}
