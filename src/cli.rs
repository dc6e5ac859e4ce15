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
pub fn bench(path: Option<&Path>, steps: u64, instances: usize) -> Result<(), Error> {
    use crate::backend::{cpu::CpuBackend, Backend};
    use crate::sweep::instance::Instance;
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
    // Batch throughput: `instances` copies of the case, shortened to 2 s of simulated time
    // (the approach starts 0.5 mm from the target), alternating the two controllers.
    let mut short = loaded.scenario.clone();
    short.approach.gap = 0.0005;
    short.approach.speed = 2e-3;
    short.approach.hold_time = 2.0 - short.approach_duration();
    let batch: Vec<Instance> = (0..instances)
        .map(|i| {
            let kind = if i % 2 == 0 {
                ControllerKind::Prismatic
            } else {
                ControllerKind::ModelBased
            };
            let mut inst = Instance::single(short.clone(), kind);
            inst.id = i as u64;
            inst
        })
        .collect();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut one_thread = 0.0;
    println!(
        "CPU backend, {instances} instances of {} steps (both controllers):",
        short.steps()
    );
    for threads in [1, cores] {
        let backend = CpuBackend::new(threads);
        let start = Instant::now();
        let results = backend.run(&loaded.model, &batch);
        let seconds = start.elapsed().as_secs_f64();
        let total: u64 = results.iter().map(|m| m.steps).sum();
        let rate = total as f64 / seconds;
        if threads == 1 {
            one_thread = rate;
        }
        println!(
            "  {:10} {:.3e} instance-steps/s ({:.2} x one thread)",
            format!("{threads} thread{}", if threads == 1 { "" } else { "s" }),
            rate,
            rate / one_thread
        );
        if threads == cores && cores == 1 {
            break;
        }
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
}

/// `ffsweep sweep`: run (or resume) a sweep and write its tables, heatmaps and summary.
pub fn sweep(args: &SweepArgs) -> Result<(), Error> {
    use crate::sweep::{config::SweepConfig, design::Design, merge, runner};
    let config = SweepConfig::load(&args.config, &metric_names)?;
    let urdf_path = config.base.robot.urdf.clone();
    let urdf_text = std::fs::read_to_string(&urdf_path).map_err(|e| {
        Error::input(
            urdf_path.display().to_string(),
            Some("robot.urdf"),
            format!("cannot read the robot model: {e}"),
        )
    })?;
    let model = Arc::new(
        urdf::parse(&urdf_text, &urdf_path.display().to_string()).map_err(|e| {
            Error::Input(InputErrors(vec![InputError {
                file: e.file.clone(),
                line: e.line.map(|l| l as usize),
                column: None,
                key: None,
                message: e.message.clone(),
            }]))
        })?,
    );
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results").join(&config.name));
    let manifest = runner::manifest_for(&config, &urdf_text, args.limit);
    runner::prepare_folder(&out, &manifest, args.restart)?;
    let write = |name: &str, text: &str| {
        std::fs::write(out.join(name), text)
            .map_err(|e| Error::Runtime(format!("{}: {e}", out.join(name).display())))
    };
    write("config.toml", &config.text)?;
    if !config.base_text.is_empty() {
        write("base_scenario.toml", &config.base_text)?;
    }
    let backend = make_backend(&args.backend, args.threads, args.adapter.as_deref())?;
    eprintln!(
        "sweep {}: {} instances in {} chunks on {}",
        config.name,
        manifest.instances,
        manifest.chunks,
        backend.name()
    );
    let chunks: Vec<u64> = (0..manifest.chunks).collect();
    let stats = runner::run_chunks(
        &config,
        &model,
        backend.as_ref(),
        &out,
        &manifest,
        &chunks,
        true,
    )?;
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

/// The backend named on the command line.
pub fn make_backend(
    name: &str,
    threads: usize,
    _adapter: Option<&str>,
) -> Result<Box<dyn crate::backend::Backend>, Error> {
    match name {
        "cpu" | "" => Ok(Box::new(crate::backend::cpu::CpuBackend::new(threads))),
        "auto" => {
            eprintln!("notice: no GPU backend in this build; running on the CPU");
            Ok(Box::new(crate::backend::cpu::CpuBackend::new(threads)))
        }
        other => Err(Error::input(
            "--backend",
            None,
            format!("unknown backend `{other}`; expected cpu, gpu or auto"),
        )),
    }
}
