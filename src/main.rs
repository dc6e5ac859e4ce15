//! The ffsweep command line: `run` (one scenario, every controller it lists), `sweep`,
//! `optimize`, `sensitivity`, `merge`, `status`, `slurm`, `bench`, `check`, `devices`.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "ffsweep",
    version,
    about = "Batch simulation of a free-floating space manipulator capturing a free-floating target"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one scenario under each of its controllers; write summary, traces, runs table and plots.
    Run {
        /// Scenario file (TOML), e.g. sweeps/paper.toml (default: the embedded paper case).
        scenario: Option<PathBuf>,
        /// Output folder (default: results/NAME, NAME from the file).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run (or resume) a sweep: every instance on all cores, streamed to disk in chunks.
    Sweep {
        /// Sweep config (TOML), e.g. sweeps/impedance_map.toml.
        config: PathBuf,
        /// Backend: cpu, gpu or auto (auto prefers a real GPU, else the CPU).
        #[arg(long, default_value = "cpu")]
        backend: String,
        /// GPU adapter whose name contains this text.
        #[arg(long)]
        adapter: Option<String>,
        /// Worker threads of the CPU backend (0: one per core).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Output folder (default: results/NAME).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run only the first N instances.
        #[arg(long)]
        limit: Option<u64>,
        /// Delete earlier results in the output folder and start over.
        #[arg(long)]
        restart: bool,
        /// Also write traces of these instance ids (comma-separated) to traces.parquet.
        #[arg(long, value_delimiter = ',')]
        trace: Vec<u64>,
        /// Run only shard K of N (e.g. 2/8) into the shared results folder; merge with `ffsweep merge`.
        #[arg(long)]
        shard: Option<String>,
    },
    /// Optimise each controller's parameters (CMA-ES with restarts, or NSGA-II for two
    /// objectives), one generation per batch; resumable.
    Optimize {
        /// Optimisation config (TOML), e.g. sweeps/optimize_paper.toml.
        config: PathBuf,
        /// Backend: cpu, gpu or auto (auto prefers a real GPU, else the CPU).
        #[arg(long, default_value = "cpu")]
        backend: String,
        /// GPU adapter whose name contains this text.
        #[arg(long)]
        adapter: Option<String>,
        /// Worker threads of the CPU backend (0: one per core).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Output folder (default: results/NAME).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Candidate evaluations per controller (default: the config's `budget`); a larger one
        /// continues an earlier run.
        #[arg(long)]
        budget: Option<u64>,
        /// Delete earlier results in the output folder and start over.
        #[arg(long)]
        restart: bool,
    },
    /// Global sensitivity of metrics to factors: Sobol indices (Saltelli design) or Morris
    /// screening, with bootstrap intervals; resumable.
    Sensitivity {
        /// Sensitivity config (TOML), e.g. sweeps/sensitivity.toml.
        config: PathBuf,
        /// Backend: cpu, gpu or auto.
        #[arg(long, default_value = "cpu")]
        backend: String,
        /// GPU adapter whose name contains this text.
        #[arg(long)]
        adapter: Option<String>,
        /// Worker threads of the CPU backend (0: one per core).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Output folder (default: results/NAME).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Delete earlier results in the output folder and start over.
        #[arg(long)]
        restart: bool,
    },
    /// Merge the chunk files of a (sharded) sweep: runs.parquet, heatmaps, summary.md.
    Merge {
        /// The results folder, e.g. results/impedance_map.
        dir: PathBuf,
    },
    /// Show which shards and chunks of a sweep are done, missing or failed (exit 1 if incomplete).
    Status {
        /// The results folder.
        dir: PathBuf,
    },
    /// Write (and with --submit, submit) a Slurm job array of shards plus a dependent merge job.
    Slurm {
        /// Sweep config (TOML).
        config: PathBuf,
        /// Number of shards (array tasks).
        #[arg(long)]
        shards: u64,
        /// Output folder, shared by all nodes (default: results/NAME).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Slurm partition.
        #[arg(long)]
        partition: Option<String>,
        /// GPUs per array task.
        #[arg(long)]
        gpus_per_task: Option<u32>,
        /// CPUs per array task (also the shard's thread count).
        #[arg(long)]
        cpus_per_task: Option<u32>,
        /// Time limit per task (Slurm syntax, e.g. 02:00:00).
        #[arg(long)]
        time: Option<String>,
        /// Backend of the shards: cpu, gpu or auto.
        #[arg(long, default_value = "cpu")]
        backend: String,
        /// Submit with sbatch.
        #[arg(long)]
        submit: bool,
    },
    /// Measure the step cost per controller (one thread) and the backends' instance-steps/s.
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
    },
    /// Run the same instances on the GPU and CPU backends and compare every metric with the
    /// precision budget (exit 1 where it is exceeded).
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
    },
    /// List the GPU adapters with their limits.
    Devices,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run { scenario, out } => ffsweep::cli::run(scenario.as_deref(), out.as_deref()),
        Command::Sweep {
            config,
            backend,
            adapter,
            threads,
            out,
            limit,
            restart,
            trace,
            shard,
        } => ffsweep::cli::sweep(&ffsweep::cli::SweepArgs {
            config,
            out,
            threads,
            limit,
            restart,
            trace,
            backend,
            adapter,
            shard,
        }),
        Command::Optimize {
            config,
            backend,
            adapter,
            threads,
            out,
            budget,
            restart,
        } => ffsweep::cli::optimize(&ffsweep::cli::StudyArgs {
            config,
            backend,
            adapter,
            threads,
            out,
            budget,
            restart,
        }),
        Command::Sensitivity {
            config,
            backend,
            adapter,
            threads,
            out,
            restart,
        } => ffsweep::cli::sensitivity(&ffsweep::cli::StudyArgs {
            config,
            backend,
            adapter,
            threads,
            out,
            budget: None,
            restart,
        }),
        Command::Merge { dir } => ffsweep::cli::merge_folder(&dir),
        Command::Status { dir } => match ffsweep::cli::status(&dir) {
            Ok(true) => Ok(()),
            Ok(false) => return ExitCode::from(1),
            Err(e) => Err(e),
        },
        Command::Slurm {
            config,
            shards,
            out,
            partition,
            gpus_per_task,
            cpus_per_task,
            time,
            backend,
            submit,
        } => ffsweep::cli::slurm(&ffsweep::cli::SlurmArgs {
            config,
            shards,
            out,
            partition,
            gpus_per_task,
            cpus_per_task,
            time,
            backend,
            submit,
        }),
        Command::Bench {
            scenario,
            steps,
            instances,
            adapter,
        } => ffsweep::cli::bench(scenario.as_deref(), steps, instances, adapter.as_deref()),
        Command::Check {
            config,
            instances,
            adapter,
            threads,
        } => match ffsweep::cli::check(&config, instances, adapter.as_deref(), threads) {
            Ok(true) => Ok(()),
            Ok(false) => return ExitCode::from(1),
            Err(e) => Err(e),
        },
        Command::Devices => ffsweep::cli::devices(),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
