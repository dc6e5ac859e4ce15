//! The command line: parses the arguments (clap), calls the library functions that do the
//! work ([`crate::run`], [`crate::sweep::job`], [`crate::sweep::slurm`], [`crate::study`]) and
//! prints what they return. Errors map to exit codes: 2 for bad input, 1 for anything else.

use crate::backend::gpu::BackendChoice;
use crate::error::Error;
use crate::sweep::{job, shard, slurm};
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;

// Standard output written without panicking when it is closed (`ffsweep sweep ... | head`):
// a failed write is dropped, so the command ends normally with its results written (the
// outputs are written before anything is printed). `println!` panics on a broken pipe.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout().lock(), $($arg)*);
    }};
}
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

#[derive(Parser)]
#[command(
    name = "ffsweep",
    version,
    about = "Batch simulation of a free-floating space manipulator capturing a free-floating target",
    after_help = "Example: ffsweep run sweeps/paper.toml    (the paper's case, into results/paper/)\n\
                  Reference: README.md, docs/config.md (every key), docs/tables.md (every column)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Where a sweep, an optimisation or a sensitivity study runs and writes. (A plain comment:
// clap would make a doc comment here the `about` of each subcommand that flattens it.)
#[derive(clap::Args)]
struct RunnerArgs {
    /// Backend.
    #[arg(long, value_enum, default_value_t = BackendArg::Cpu)]
    backend: BackendArg,
    /// GPU adapter whose name contains this text.
    #[arg(long)]
    adapter: Option<String>,
    /// Worker threads of the CPU backend (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Output folder (default: results/NAME).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// `--backend`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum BackendArg {
    /// The CPU backend (rayon over the f64 reference).
    Cpu,
    /// The GPU backend (WGSL through wgpu).
    Gpu,
    /// A real GPU when there is one, else the CPU backend (with a notice).
    Auto,
}

impl From<BackendArg> for BackendChoice {
    fn from(b: BackendArg) -> BackendChoice {
        match b {
            BackendArg::Cpu => BackendChoice::Cpu,
            BackendArg::Gpu => BackendChoice::Gpu,
            BackendArg::Auto => BackendChoice::Auto,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run one scenario under each of its controllers; write summary, traces, runs table and
    /// plots. With a sweep config and --trace, run only those instances of the sweep, traced.
    #[command(after_help = "Example: ffsweep run sweeps/paper.toml")]
    Run {
        /// Scenario file (TOML), e.g. sweeps/paper.toml (default: the embedded paper case), or
        /// a sweep config with --trace.
        scenario: Option<PathBuf>,
        /// Output folder (default: results/NAME, NAME from the file; results/NAME_instances
        /// for instances of a sweep).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Instance ids of the sweep config to run with traces (comma-separated).
        #[arg(long, value_delimiter = ',')]
        trace: Vec<u64>,
    },
    /// Print the fully resolved scenario (every default written out) as TOML: of a scenario
    /// file, or the base scenario of a sweep config with its overrides.
    #[command(after_help = "Example: ffsweep show sweeps/capture_map.toml")]
    Show {
        /// Scenario file or sweep config (TOML).
        config: PathBuf,
    },
    /// Run (or resume) a sweep: every instance on all cores, streamed to disk in chunks.
    #[command(after_help = "Example: ffsweep sweep sweeps/approach_vs_mass.toml --limit 20")]
    Sweep {
        /// Sweep config (TOML), e.g. sweeps/impedance_map.toml.
        config: PathBuf,
        #[command(flatten)]
        runner: RunnerArgs,
        /// Run only the first N instances.
        #[arg(long)]
        limit: Option<u64>,
        /// Remove the files ffsweep wrote into the output folder and start over.
        #[arg(long)]
        restart: bool,
        /// Also write traces of these instance ids (comma-separated) to traces.parquet, and
        /// their plots.
        #[arg(long, value_delimiter = ',')]
        trace: Vec<u64>,
        /// Run only shard K of N (e.g. 2/8) into the shared results folder; merge with `ffsweep merge`.
        #[arg(long)]
        shard: Option<String>,
    },
    /// Optimise each controller's parameters (CMA-ES with restarts, or NSGA-II for two
    /// objectives), one generation per batch; resumable.
    #[command(after_help = "Example: ffsweep optimize sweeps/optimize_paper.toml --budget 24")]
    Optimize {
        /// Optimisation config (TOML), e.g. sweeps/optimize_paper.toml.
        config: PathBuf,
        #[command(flatten)]
        runner: RunnerArgs,
        /// Candidate evaluations per controller (default: the config's `budget`); a larger one
        /// continues an earlier run.
        #[arg(long)]
        budget: Option<u64>,
        /// Remove the files ffsweep wrote into the output folder and start over.
        #[arg(long)]
        restart: bool,
    },
    /// Global sensitivity of metrics to factors: Sobol indices (Saltelli design) or Morris
    /// screening, with bootstrap intervals; resumable.
    #[command(after_help = "Example: ffsweep sensitivity sweeps/sensitivity.toml --threads 2")]
    Sensitivity {
        /// Sensitivity config (TOML), e.g. sweeps/sensitivity.toml.
        config: PathBuf,
        #[command(flatten)]
        runner: RunnerArgs,
        /// Remove the files ffsweep wrote into the output folder and start over.
        #[arg(long)]
        restart: bool,
    },
    /// Merge the chunk files of a (sharded) sweep: runs.parquet, heatmaps, summary.md.
    #[command(after_help = "Example: ffsweep merge results/monte_carlo")]
    Merge {
        /// The results folder, e.g. results/impedance_map.
        dir: PathBuf,
    },
    /// Show which shards and chunks of a sweep are done, missing or damaged (exit 1 if
    /// incomplete).
    #[command(after_help = "Example: ffsweep status results/monte_carlo")]
    Status {
        /// The results folder.
        dir: PathBuf,
    },
    /// Write (and with --submit, submit) a Slurm job array of shards plus a dependent merge job.
    #[command(
        after_help = "Example: ffsweep slurm sweeps/monte_carlo.toml --shards 8 --time 01:00:00"
    )]
    Slurm {
        /// Sweep config (TOML).
        config: PathBuf,
        /// Number of shards (array tasks).
        #[arg(long)]
        shards: u64,
        /// Output folder, shared by all nodes (default: results/NAME).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Slurm partition of the shards.
        #[arg(long)]
        partition: Option<String>,
        /// GPUs per array task.
        #[arg(long)]
        gpus_per_task: Option<u32>,
        /// CPUs per array task (also the shard's thread count).
        #[arg(long)]
        cpus_per_task: Option<u32>,
        /// Time limit per array task (Slurm syntax, e.g. 02:00:00).
        #[arg(long)]
        time: Option<String>,
        /// Slurm account of both jobs.
        #[arg(long)]
        account: Option<String>,
        /// Memory per task of both jobs (Slurm syntax, e.g. 4G).
        #[arg(long)]
        mem: Option<String>,
        /// Partition of the merge job (default: the cluster's default partition).
        #[arg(long)]
        merge_partition: Option<String>,
        /// Time limit of the merge job (default: 01:00:00).
        #[arg(long)]
        merge_time: Option<String>,
        /// Backend of the shards.
        #[arg(long, value_enum, default_value_t = BackendArg::Cpu)]
        backend: BackendArg,
        /// Submit with sbatch (otherwise print the commands that would).
        #[arg(long)]
        submit: bool,
    },
    /// Measure the step cost per controller (one thread) and the backends' instance-steps/s.
    #[command(after_help = "Example: ffsweep bench --steps 20000")]
    Bench {
        /// Scenario file (default: the embedded paper case).
        scenario: Option<PathBuf>,
        /// Steps to time per controller.
        #[arg(long, default_value_t = 50_000)]
        steps: u64,
        /// Instances of the batch throughput measurement.
        #[arg(long, default_value_t = 64)]
        instances: usize,
        /// GPU adapter whose name contains this text.
        #[arg(long)]
        adapter: Option<String>,
        /// Measure the GPU backend only (for batches too large for one CPU thread).
        #[arg(long)]
        gpu_only: bool,
        /// Instances of each capture option's line (default: 32, at most --instances; with
        /// --gpu-only, --instances).
        #[arg(long)]
        option_instances: Option<usize>,
        /// Measure only the GPU's throughput at each of these batch sizes (comma-separated
        /// instance counts, e.g. 1000,10000,100000,1000000) and how it grows between them.
        #[arg(long, value_delimiter = ',')]
        sizes: Vec<usize>,
        /// Simulated seconds of each instance of the --sizes batches [s] (default 2).
        #[arg(long, default_value_t = 2.0)]
        sim_seconds: f64,
    },
    /// Run the same instances on the GPU and CPU backends and compare every metric with the
    /// precision budget (exit 1 where it is exceeded).
    #[command(after_help = "Example: ffsweep check sweeps/approach_vs_mass.toml --instances 11")]
    Check {
        /// Sweep config (TOML).
        config: PathBuf,
        /// Instances to compare, spread over the sweep.
        #[arg(long, default_value_t = 101)]
        instances: u64,
        /// GPU adapter whose name contains this text.
        #[arg(long)]
        adapter: Option<String>,
        /// Worker threads of the CPU backend (0: one per core).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Write the generated WGSL kernel for the sweep's robot model to this file and stop.
        #[arg(long, value_name = "FILE")]
        dump_shader: Option<PathBuf>,
    },
    /// List the GPU adapters with their limits, and the kernel's memory per invocation.
    #[command(after_help = "Example: ffsweep devices")]
    Devices,
    /// Write the generated reference (config.md: every config key; tables.md: every output
    /// column; metrics.md: the runs table's metrics) into a folder.
    #[command(after_help = "Example: ffsweep docs --out docs")]
    Docs {
        /// Folder to write into.
        #[arg(long, default_value = "docs")]
        out: PathBuf,
    },
}

/// Run the command line; the process exit code.
pub fn main() -> ExitCode {
    // Before any thread starts: the Vulkan loader wants a runtime directory.
    crate::backend::gpu::ensure_runtime_dir();
    let cli = Cli::parse();
    match dispatch(cli.command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("{e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

fn dispatch(command: Command) -> Result<ExitCode, Error> {
    match command {
        Command::Run {
            scenario,
            out,
            trace,
        } => {
            if !trace.is_empty() {
                let Some(path) = scenario else {
                    return Err(Error::input(
                        "--trace",
                        None,
                        "name the sweep config whose instances to trace",
                    ));
                };
                let done = crate::run::run_sweep_instances(&path, &trace, out.as_deref())?;
                for (id, controller, status, steps) in &done.instances {
                    outln!(
                        "instance {id} ({}): {status}, {steps} steps",
                        controller.name()
                    );
                }
                eprintln!("wrote {} ({})", done.out.display(), done.files.join(", "));
                return Ok(ExitCode::SUCCESS);
            }
            let done = crate::run::run_scenario(scenario.as_deref(), out.as_deref())?;
            for w in &done.warnings {
                eprintln!("warning: {w}");
            }
            out!("{}", done.summary);
            for (kind, steps, seconds) in &done.timings {
                eprintln!(
                    "{}: {steps} steps in {seconds:.2} s wall time ({:.2} us/step with traces)",
                    kind.name(),
                    seconds / (*steps).max(1) as f64 * 1e6
                );
            }
            eprintln!("wrote {}", done.out.display());
        }
        Command::Show { config } => out!("{}", crate::run::show(&config)?),
        Command::Sweep {
            config,
            runner:
                RunnerArgs {
                    backend,
                    adapter,
                    threads,
                    out,
                },
            limit,
            restart,
            trace,
            shard,
        } => {
            let shard = match &shard {
                Some(text) => {
                    Some(shard::parse_shard(text).map_err(|e| Error::input("--shard", None, e))?)
                }
                None => None,
            };
            let request = job::SweepRequest {
                config,
                out,
                threads,
                limit,
                restart,
                trace,
                backend: backend.into(),
                adapter,
                shard,
                progress: true,
            };
            let done = job::run_sweep(&request)?;
            match &done.merged {
                Some(m) => out!("{}", m.summary),
                None => {
                    let (k, n) = request.shard.unwrap_or((1, 1));
                    eprintln!(
                        "shard {k}/{n} done: {} chunks run, {} kept, {:.1} s; `ffsweep merge {}` once every shard is done",
                        done.stats.chunks_run,
                        done.stats.chunks_skipped,
                        done.stats.seconds,
                        done.out.display()
                    );
                }
            }
            eprintln!("wrote {}", done.out.display());
        }
        Command::Optimize {
            config,
            runner:
                RunnerArgs {
                    backend,
                    adapter,
                    threads,
                    out,
                },
            budget,
            restart,
        } => {
            let done = crate::study::run_optimize(&crate::study::StudyRequest {
                config,
                out,
                threads,
                budget,
                restart,
                backend: backend.into(),
                adapter,
                progress: true,
            })?;
            out!("{}", done.summary);
            eprintln!("wrote {}", done.out.display());
        }
        Command::Sensitivity {
            config,
            runner:
                RunnerArgs {
                    backend,
                    adapter,
                    threads,
                    out,
                },
            restart,
        } => {
            let done = crate::study::run_sensitivity(&crate::study::StudyRequest {
                config,
                out,
                threads,
                budget: None,
                restart,
                backend: backend.into(),
                adapter,
                progress: true,
            })?;
            out!("{}", done.summary);
            eprintln!("wrote {}", done.out.display());
        }
        Command::Merge { dir } => {
            let merged = job::merge_folder(&dir)?;
            out!("{}", merged.summary);
            eprintln!("wrote {}", dir.display());
        }
        Command::Status { dir } => {
            let status = job::folder_status(&dir)?;
            outln!("{status}");
            if !status.complete() {
                return Ok(ExitCode::from(1));
            }
        }
        Command::Slurm {
            config,
            shards,
            out,
            partition,
            gpus_per_task,
            cpus_per_task,
            time,
            account,
            mem,
            merge_partition,
            merge_time,
            backend,
            submit,
        } => {
            let request = slurm::SlurmRequest {
                config,
                shards,
                out,
                partition,
                gpus_per_task,
                cpus_per_task,
                time,
                account,
                mem,
                merge_partition,
                merge_time,
                backend: backend.into(),
                exe: None,
            };
            let scripts = slurm::write_scripts(&request)?;
            for w in &scripts.warnings {
                eprintln!("warning: {w}");
            }
            outln!(
                "wrote {} and {}",
                scripts.shards_script.display(),
                scripts.merge_script.display()
            );
            if submit {
                let (array, merge) = slurm::submit(&scripts)?;
                outln!("submitted job array {array} ({shards} shards) and merge job {merge} (after the array succeeds)");
            } else {
                outln!("submit them with:");
                for c in &scripts.commands {
                    outln!("    {c}");
                }
                outln!("(or run `ffsweep slurm` again with --submit)");
            }
        }
        Command::Bench {
            scenario,
            steps,
            instances,
            adapter,
            gpu_only,
            option_instances,
            sizes,
            sim_seconds,
        } if !sizes.is_empty() => {
            let _ = (steps, instances, gpu_only, option_instances);
            bench_sizes(scenario, &sizes, sim_seconds, adapter.as_deref())?
        }
        Command::Bench {
            scenario,
            steps,
            instances,
            adapter,
            gpu_only,
            option_instances,
            ..
        } => {
            let sizes = BenchSizes {
                steps,
                instances,
                option_instances: option_instances.unwrap_or(if gpu_only {
                    instances
                } else {
                    instances.min(32)
                }),
            };
            bench(scenario, sizes, adapter.as_deref(), gpu_only)?
        }
        Command::Check {
            config,
            dump_shader: Some(file),
            ..
        } => {
            let (n_revolute, written) = crate::run::dump_shader(&config, &file)?;
            eprintln!(
                "wrote the kernel for {n_revolute} revolute joints to {}",
                written.display()
            );
        }
        Command::Check {
            config,
            instances,
            adapter,
            threads,
            dump_shader: None,
        } => {
            let (header, report) =
                crate::run::check_backends(&config, instances, adapter.as_deref(), threads)?;
            eprintln!("{header}");
            outln!("{report}");
            if !report.passed() {
                return Ok(ExitCode::from(1));
            }
        }
        Command::Devices => {
            let adapters = crate::backend::gpu::list_adapters();
            if adapters.is_empty() {
                outln!("no GPU adapter found (the CPU backend is always available)");
            }
            for a in adapters {
                outln!("{a}");
            }
            devices_kernel();
        }
        Command::Docs { out } => {
            let written = crate::docs::write(&out).map_err(|e| {
                Error::input(
                    "--out",
                    None,
                    format!("cannot write the reference into {}: {e}", out.display()),
                )
            })?;
            for path in written {
                eprintln!("wrote {}", path.display());
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The kernel's memory per invocation for each supported joint count, and its operations per
/// step (the second half of `ffsweep devices`).
fn devices_kernel() {
    outln!("kernel memory per invocation on a GPU (private + function, from naga's IR; an upper bound):");
    for n in crate::model::MIN_REVOLUTE..=crate::model::MAX_REVOLUTE {
        match crate::backend::gpu::memory::kernel_memory(n) {
            Ok(r) => outln!(
                "  {n:2} revolute joints: {:5} bytes ({} private, {} function)",
                r.total(),
                r.private_bytes,
                r.function_bytes
            ),
            Err(e) => outln!("  {n:2} revolute joints: the kernel does not generate: {e}"),
        }
    }
    // The shipped arm's kernel of each optional feature alone and of all of them (a batch runs
    // the kernel of the features its instances use).
    use crate::backend::gpu::shader::Features;
    let alone = Features::names().map(|(_, f)| f);
    for features in alone.chain([Features::ALL]) {
        if let Ok(r) = crate::backend::gpu::memory::kernel_memory_with(7, features) {
            outln!("   7 revolute joints, {features}: {:5} bytes", r.total());
        }
    }
    // A CPU driver's kernels copy the robot model into the invocation (ModelReads::Copied).
    if let Ok(r) = crate::backend::gpu::memory::kernel_memory_of(
        crate::backend::gpu::shader::KernelShape::with_features(7, Features::NONE)
            .map(|s| s.reading_model(crate::backend::gpu::shader::ModelReads::Copied)),
    ) {
        outln!(
            "   7 revolute joints on a CPU driver (the robot model copied): {:5} bytes",
            r.total()
        );
    }
    if let Ok([mb, pr, pa]) = crate::backend::gpu::memory::step_flops(7, 100, 1000) {
        outln!(
            "floating-point operations per step, 7 revolute joints (counted from naga's IR): model_based {mb}, prismatic {pr}, passive {pa}"
        );
    }
}

/// `ffsweep bench`: microseconds per step on one thread per controller, then instance-steps
/// per second of the CPU backend on 1 thread and on all threads, and of the GPU backend (also
/// with a robot model per instance), over the same instances (printed as each is measured);
/// with `gpu_only` the machine, the operation counts and the GPU alone; then the capture
/// options' costs.
fn bench(
    path: Option<PathBuf>,
    sizes: BenchSizes,
    adapter: Option<&str>,
    gpu_only: bool,
) -> Result<(), Error> {
    let BenchSizes {
        steps,
        instances,
        option_instances,
    } = sizes;
    use crate::backend::cpu::CpuBackend;
    use crate::backend::gpu::{self, bench};
    let loaded = crate::inputs::load(path.as_deref())?;
    let machine = crate::bench::Machine::detect();
    let clock = machine
        .clock_ghz
        .map_or("clock unknown".to_string(), |(g, from)| {
            format!("{g:.2} GHz ({from})")
        });
    outln!(
        "machine: {}, {} cores, {clock}, lanes: {} x{}",
        machine.cpu,
        machine.cores,
        machine.lanes.name(),
        machine.lanes.lanes()
    );
    if !gpu_only {
        outln!(
            "one step of `{}`, one thread, scalar reference path:",
            loaded.file
        );
        for (kind, us) in crate::run::bench_steps(&loaded, steps)? {
            outln!("  {:12} {us:8.3} us/step", kind.name());
        }
    }
    // Batch throughput on one set of instances: `instances` copies of the case shortened to 2 s
    // of simulated time, alternating the controllers.
    let batch = bench::paper_instances(&loaded.scenario, instances, 2.0);
    let ops = crate::bench::op_counts(&loaded.model, &batch[0].scenario)
        .map_err(|e| Error::Runtime(format!("{}: {}", e.key, e.message)))?;
    outln!("operations per step (counted exactly, averaged over the 2 s case below):");
    for (kind, o) in &ops {
        let c = o.per_step;
        outln!(
            "  {:12} {:6} flops (add/sub {}, mul {}, div {}, sqrt {}), {} compares/selects, {} other",
            kind.name(),
            c.flops(),
            c.add,
            c.mul,
            c.div,
            c.sqrt,
            c.compare_select,
            c.other
        );
    }
    outln!("  flops by stage:        model_based  prismatic  passive");
    for (k, (name, _)) in ops[0].1.by_stage.iter().enumerate() {
        let cell = |c: usize| {
            ops[c]
                .1
                .by_stage
                .get(k)
                .map_or(String::new(), |(_, s)| s.flops().to_string())
        };
        outln!(
            "    {name:22} {:>9} {:>10} {:>8}",
            cell(0),
            cell(1),
            cell(2)
        );
    }
    // The batch alternates model_based and prismatic.
    let batch_flops = (ops[0].1.per_step.flops() + ops[1].1.per_step.flops()) as f64 / 2.0;
    outln!(
        "backends, {} instances of {} steps (the paper case shortened to 2 s, both controllers):",
        batch.len(),
        batch[0].scenario.steps()
    );
    let scalar = CpuBackend::scalar(1);
    // The lanes' rate on one thread, the reference of the GPU's and the mixed batch's ratios.
    let mut one_lanes = None;
    if !gpu_only {
        one_lanes = Some(bench_cpu(&loaded, &batch, batch_flops, &machine, &scalar));
    }
    let gpu = gpu::GpuBackend::new(adapter);
    match &gpu {
        Ok(g) => {
            let line = &bench::bench(&loaded.model, &batch, Some(g), None)[0];
            match one_lanes {
                Some(r) => outln!(
                    "  {line} ({:.2} x one CPU thread)",
                    line.instance_steps_per_second() / r
                ),
                None => outln!("  {line}"),
            }
            let models = bench::bench_models(&loaded.model, &batch, g);
            for l in &models {
                outln!("  {l}");
            }
            outln!(
                "  a model per instance: {:.3} x the instance-steps/s of one shared model",
                models[1].instance_steps_per_second() / models[0].instance_steps_per_second()
            );
        }
        Err(e) => outln!("  GPU backend not measured: {e}"),
    }
    if let Some(one_lanes) = one_lanes {
        bench_mixed(&loaded, instances, &scalar, one_lanes);
    }
    bench_options(
        &loaded,
        &batch[0].scenario,
        option_instances,
        gpu.as_ref().ok(),
        gpu_only,
    )
}

/// `ffsweep bench --sizes`: the GPU backend's instance-steps/s on batches of each size (the
/// paper case shortened to `sim_seconds` [s], both controllers; the kernel compiled and one small
/// batch run before the first), each against the previous size. The time is the whole `Backend::run`: host setup,
/// packing, transfers and the dispatches. Fails where there is no GPU adapter.
fn bench_sizes(
    path: Option<PathBuf>,
    sizes: &[usize],
    sim_seconds: f64,
    adapter: Option<&str>,
) -> Result<(), Error> {
    use crate::backend::gpu::{self, bench};
    if sim_seconds.is_nan() || sim_seconds <= 0.0 {
        return Err(Error::Runtime(format!(
            "--sim-seconds must be positive, not {sim_seconds}"
        )));
    }
    let loaded = crate::inputs::load(path.as_deref())?;
    let g = gpu::GpuBackend::new(adapter)
        .map_err(|e| Error::Runtime(format!("no GPU backend for --sizes: {e}")))?;
    let steps = crate::bench::shortened(&loaded.scenario, sim_seconds).steps();
    outln!(
        "GPU throughput by batch size on {} (the paper case shortened to {sim_seconds} s, {steps} steps, both controllers):",
        crate::backend::Backend::name(&g)
    );
    // One untimed run first: the first dispatch after the compile carries the driver's setup.
    let warm = bench::paper_instances(&loaded.scenario, sizes[0].min(64), sim_seconds);
    let _ = bench::bench(&loaded.model, &warm, Some(&g), None);
    let mut previous: Option<(usize, f64)> = None;
    for &n in sizes {
        let batch = bench::paper_instances(&loaded.scenario, n, sim_seconds);
        let line = &bench::bench(&loaded.model, &batch, Some(&g), None)[0];
        let rate = line.instance_steps_per_second();
        let growth = match previous {
            Some((m, r)) => format!(
                "; x{:.2} the rate of {m} for x{:.1} the instances",
                rate / r,
                n as f64 / m as f64
            ),
            None => String::new(),
        };
        outln!(
            "  size {n:8}: {rate:12.0} instance-steps/s, {:8.3} ns per instance-step{growth}",
            1e9 / rate
        );
        outln!("    {line}");
        previous = Some((n, rate));
    }
    Ok(())
}

/// How much `ffsweep bench` runs: steps per controller of the step timing, instances of the
/// batch (and the mixed batch) and of each capture option's line.
struct BenchSizes {
    steps: u64,
    instances: usize,
    option_instances: usize,
}

/// The mixed batch of `ffsweep bench` on the scalar path and the lanes, one thread each.
fn bench_mixed(
    loaded: &crate::inputs::Loaded,
    instances: usize,
    scalar: &crate::backend::cpu::CpuBackend,
    one_lanes: f64,
) {
    use crate::backend::cpu::CpuBackend;
    use crate::backend::gpu::bench;
    let mixed = crate::bench::mixed_instances(&loaded.scenario, instances);
    outln!(
        "mixed lengths, {} instances of {} to {} steps, one in eight stopped at its first step:",
        mixed.len(),
        mixed.iter().map(|i| i.scenario.steps()).min().unwrap_or(0),
        mixed.iter().map(|i| i.scenario.steps()).max().unwrap_or(0),
    );
    let lanes = CpuBackend::new(1);
    let scalar_mixed = bench::bench(&loaded.model, &mixed, None, Some(scalar))[0].clone();
    let lanes_mixed = bench::bench(&loaded.model, &mixed, None, Some(&lanes))[0].clone();
    outln!("  {scalar_mixed}");
    outln!(
        "  {lanes_mixed} ({:.2} x the scalar path; {:.2} x the lanes' rate on equal lengths)",
        lanes_mixed.instance_steps_per_second() / scalar_mixed.instance_steps_per_second(),
        lanes_mixed.instance_steps_per_second() / one_lanes
    );
}

/// The capture options' lines of `ffsweep bench`: `n` instances of the batch's case `base`
/// with each option on alone and all together ([`crate::bench::option_variants`]), on the
/// scalar path and the lanes on one thread (not with `gpu_only`) and on the GPU, each line's
/// rate against the all-off line of the same backend in this run.
fn bench_options(
    loaded: &crate::inputs::Loaded,
    base: &crate::sim::scenario::Scenario,
    n: usize,
    gpu: Option<&crate::backend::gpu::GpuBackend>,
    gpu_only: bool,
) -> Result<(), Error> {
    use crate::backend::cpu::CpuBackend;
    use crate::backend::gpu::bench::{self, OptionBackend};
    let variants = crate::bench::option_variants(&loaded.model, base)
        .map_err(|e| Error::Runtime(format!("{}: {}", e.key, e.message)))?;
    outln!(
        "capture options, each on alone and all together, {n} instances of {} steps (the same case, both controllers):",
        base.steps()
    );
    outln!(
        "  capture closing in {} s with the grasp; schedule of 3 phases; encoder, slider and F/T noise, F/T bias, {} and low-passes at 100 Hz; torque limit {:.3} N m on every joint, delay 1 control period",
        variants[1].scenario.capture.closing_time,
        if crate::bench::differences_are_stable(base) {
            "rates by differences"
        } else {
            "noisy rates (differences diverge at this control period)"
        },
        variants[4]
            .scenario
            .actuators
            .torque_limit
            .unwrap_or(f64::NAN)
    );
    let (scalar, lanes) = (CpuBackend::scalar(1), CpuBackend::new(1));
    let mut backends = Vec::new();
    if !gpu_only {
        backends.push(OptionBackend::Cpu(&scalar));
        backends.push(OptionBackend::Cpu(&lanes));
    }
    if let Some(g) = gpu {
        backends.push(OptionBackend::Gpu(g));
    }
    for on in backends {
        let name = match &on {
            OptionBackend::Cpu(c) => crate::backend::Backend::name(*c),
            OptionBackend::Gpu(g) => crate::backend::Backend::name(*g),
        };
        outln!("  on {name}:");
        let lines = bench::bench_options(&loaded.model, &variants, n, on);
        let all_off = match &lines[0].result {
            Ok((line, _)) => Some(line.instance_steps_per_second()),
            Err(_) => None,
        };
        for l in &lines {
            match &l.result {
                Ok((line, check)) => {
                    let rate = line.instance_steps_per_second();
                    let mut notes = vec![format!("{:.2} s", line.seconds)];
                    if !check.is_empty() {
                        notes.push(check.clone());
                    }
                    if line.fallback_chunks > 0 {
                        notes.push(format!(
                            "{} chunk(s) fell back to the CPU",
                            line.fallback_chunks
                        ));
                    }
                    let ratio =
                        all_off.map_or(String::new(), |r| format!("{:6.3} x all off", rate / r));
                    outln!(
                        "    {:34} {rate:>10.0} instance-steps/s {ratio} ({})",
                        l.label,
                        notes.join(", ")
                    );
                }
                Err(why) => outln!("    {:34} runs on the CPU instead: {why}", l.label),
            }
        }
    }
    Ok(())
}

/// The CPU lines of `ffsweep bench`: the scalar path and each lane width on one thread, the
/// lanes' share of the core's peak, and all threads; the lanes' rate on one thread.
fn bench_cpu(
    loaded: &crate::inputs::Loaded,
    batch: &[crate::sweep::instance::Instance],
    batch_flops: f64,
    machine: &crate::bench::Machine,
    scalar: &crate::backend::cpu::CpuBackend,
) -> f64 {
    use crate::backend::cpu::CpuBackend;
    use crate::backend::gpu::bench;
    use crate::backend::lanes::LaneWidth;
    let cores = crate::sweep::limits::cores();
    let lines = bench::bench(&loaded.model, batch, None, Some(scalar));
    let one_rate = lines[0].instance_steps_per_second();
    outln!("  {}", lines[0]);
    let mut widths = vec![LaneWidth::detect()];
    for w in [LaneWidth::Avx2, LaneWidth::Scalar] {
        if w.supported() && !widths.contains(&w) {
            widths.push(w);
        }
    }
    let mut one_lanes = 0.0;
    for w in widths {
        let lanes = CpuBackend::with_width(1, Some(w));
        let line = &bench::bench(&loaded.model, batch, None, Some(&lanes))[0];
        let rate = line.instance_steps_per_second();
        if one_lanes == 0.0 {
            one_lanes = rate;
        }
        outln!("  {line} ({:.2} x the scalar path)", rate / one_rate);
    }
    let gflops = one_lanes * batch_flops / 1e9;
    match machine.peak_gflops_per_core() {
        Some(peak) => outln!(
            "  the lanes on one thread: {gflops:.1} Gflop/s, {:.0} % of this core's {peak:.1} Gflop/s without FMA ({} x{} x 2 units x clock)",
            100.0 * gflops / peak,
            machine.lanes.name(),
            machine.lanes.lanes()
        ),
        None => outln!("  the lanes on one thread: {gflops:.1} Gflop/s"),
    }
    if cores > 1 {
        let all = CpuBackend::new(cores);
        let line = &bench::bench(&loaded.model, batch, None, Some(&all))[0];
        outln!(
            "  {line} ({:.2} x one thread)",
            line.instance_steps_per_second() / one_lanes
        );
    }
    one_lanes
}

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::CommandFactory;

    #[test]
    fn the_help_of_every_command_has_an_example() {
        let mut cli = Cli::command();
        let top = cli.render_long_help().to_string();
        assert!(top.contains("Example: ffsweep "), "{top}");
        for sub in cli.get_subcommands_mut() {
            let name = sub.get_name().to_string();
            if name == "help" {
                continue;
            }
            let help = sub.render_long_help().to_string();
            let example = format!("Example: ffsweep {name}");
            assert!(
                help.contains(&example),
                "`ffsweep {name} --help` has no `{example}`: {help}"
            );
        }
    }
}
