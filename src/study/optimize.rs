//! `ffsweep optimize`: each controller's decision variables optimised on the physics, one
//! generation at a time. Every controller has its own optimiser (CMA-ES with restarts for one
//! objective, NSGA-II for two); a generation asks each for its population, runs all their
//! candidates' replicates as ONE batch on the backend, stores each controller's part as one
//! chunk file (chunk g * C + c), and tells the optimisers the evaluations.
//!
//! Bounds: the optimisers work in the unit box of the variables (log or linear). NSGA-II
//! searches the box itself; CMA-ES searches R^n and a point is evaluated at its reflection into
//! the box ([`reflect`](super::evaluate::reflect)), so no candidate leaves the box and no penalty
//! is needed.
//!
//! Budget: a controller runs a generation only when its whole population fits in what is left
//! of its budget; it stops when the next one does not (or when CMA-ES without restarts ends).
//! The budget is not part of the folder's identity: a rerun with a larger `--budget` continues.
//!
//! Resume: the optimisers are deterministic in the seed, so a rerun replays the stored
//! generations: it asks again, checks that the stored candidates are the ones asked (bit for
//! bit: anything else means the folder belongs to another state, and it is refused), and tells
//! the stored evaluations; then it goes on where the last run stopped. An interrupted and
//! resumed optimisation therefore has the same history as an uninterrupted one.

use super::config::{Algorithm, OptimizeConfig};
use super::evaluate::{
    evaluate, instances, needed_metrics, reflect, replicate_result, row, status_ok, Candidate,
    Evaluation, ReplicateResult,
};
use super::store::{float_column, text_column, Layout, Store};
use crate::backend::Backend;
use crate::error::Error;
use crate::model::RobotModel;
use crate::search::cmaes::Tolerances;
use crate::search::constraints::rank;
use crate::search::nsga2::{Nsga2, Settings};
use crate::search::pareto::Point;
use crate::search::restarts::{RestartCmaEs, RunRecord};
use crate::sim::metrics::Column;
use crate::sweep::chunk::ChunkSpec;
use crate::sweep::instance::Instance;
use crate::sweep::rng::derive;
use std::sync::Arc;
use std::time::Instant;

/// Options of one `ffsweep optimize` invocation.
#[derive(Clone, Debug, Default)]
pub struct OptimizeOptions {
    /// Evaluations per controller (None: the config's).
    pub budget: Option<u64>,
    /// Print a line per generation on stderr.
    pub progress: bool,
}

/// One controller's optimiser.
enum Optimizer {
    Cma(Box<RestartCmaEs>),
    Nsga(Box<Nsga2>),
}

impl Optimizer {
    fn population(&self) -> usize {
        match self {
            Optimizer::Cma(c) => c.population(),
            Optimizer::Nsga(n) => n.population(),
        }
    }

    fn exhausted(&self) -> bool {
        match self {
            Optimizer::Cma(c) => c.exhausted(),
            Optimizer::Nsga(_) => false,
        }
    }

    fn run(&self) -> u32 {
        match self {
            Optimizer::Cma(c) => c.run(),
            Optimizer::Nsga(_) => 0,
        }
    }

    /// The population in the unit box.
    fn ask(&mut self) -> Vec<Vec<f64>> {
        match self {
            Optimizer::Cma(c) => c
                .ask()
                .into_iter()
                .map(|y| y.into_iter().map(reflect).collect())
                .collect(),
            Optimizer::Nsga(n) => n.ask(),
        }
    }

    fn tell(&mut self, evaluations: &[Evaluation]) {
        match self {
            Optimizer::Cma(c) => {
                let fitness: Vec<_> = evaluations.iter().map(|e| e.fitness).collect();
                let values: Vec<f64> = fitness.iter().map(|f| f.criterion_value()).collect();
                c.tell(&rank(&fitness), &values);
            }
            Optimizer::Nsga(n) => {
                let points: Vec<Point> = evaluations
                    .iter()
                    .map(|e| {
                        let finite = e.objectives.iter().all(|x| x.is_finite());
                        Point {
                            objectives: e.objectives.clone(),
                            violation: if finite { e.violation } else { f64::INFINITY },
                        }
                    })
                    .collect();
                n.tell(&points);
            }
        }
    }

    fn finished_runs(&self) -> Vec<RunRecord> {
        match self {
            Optimizer::Cma(c) => c.finished_runs().to_vec(),
            Optimizer::Nsga(_) => Vec::new(),
        }
    }
}

/// One controller's results.
#[derive(Clone, Debug)]
pub struct ControllerOutcome {
    pub controller: crate::sim::scenario::ControllerKind,
    pub evaluations: Vec<Evaluation>,
    pub generations: u64,
    /// CMA-ES runs that ended (restarts), in order.
    pub runs: Vec<RunRecord>,
    /// Why the optimisation stopped.
    pub stop: String,
}

impl ControllerOutcome {
    /// The best feasible evaluation (one objective), none if nothing feasible was found.
    pub fn best(&self) -> Option<&Evaluation> {
        self.evaluations
            .iter()
            .filter(|e| e.feasible())
            .min_by(|a, b| {
                a.fitness
                    .objective
                    .total_cmp(&b.fitness.objective)
                    .then(a.candidate.evaluation.cmp(&b.candidate.evaluation))
            })
    }
}

/// What an optimisation did.
#[derive(Clone, Debug)]
pub struct OptimizeOutcome {
    pub controllers: Vec<ControllerOutcome>,
    /// Chunks (controller-generations) run in this invocation and kept from earlier ones.
    pub chunks_run: u64,
    pub chunks_kept: u64,
    pub instances_run: u64,
    pub steps_run: u64,
    /// Wall time of the backend's batches, of the optimisers (ask, tell, making instances and
    /// evaluations; in the generations that ran a batch) and of writing chunks, in this
    /// invocation [s].
    pub simulation_seconds: f64,
    pub optimizer_seconds: f64,
    pub io_seconds: f64,
    pub seconds: f64,
    /// Largest optimiser time of one generation over its simulation time.
    pub worst_overhead: f64,
    pub backend: String,
    /// Every chunk on disk, in order: chunk g * C + c holds controller c's generation g, its
    /// instance ids those of the controller's evaluations (evaluation * replicates +
    /// replicate), so (controller, instance_id) names a row.
    pub chunks: Vec<ChunkSpec>,
}

/// The folder's identity: the config, its base scenario and the URDF (not the budget).
pub fn store_for(
    config: &OptimizeConfig,
    urdf_text: &str,
    out: &std::path::Path,
    restart: bool,
) -> Result<Store, Error> {
    Store::open(
        out,
        "optimize",
        &config.name,
        &[
            b"optimize",
            config.text.as_bytes(),
            config.base_text.as_bytes(),
            urdf_text.as_bytes(),
        ],
        Layout::Open,
        restart,
    )
}

/// Run (or resume) the optimisation of `config` into `store`.
pub fn optimize(
    config: &OptimizeConfig,
    model: &Arc<RobotModel>,
    backend: &dyn Backend,
    store: &Store,
    options: &OptimizeOptions,
) -> Result<OptimizeOutcome, Error> {
    let start = Instant::now();
    let o = &config.file.optimize;
    let budget = options.budget.unwrap_or(o.budget);
    let n_controllers = config.studies.len() as u64;
    let needed = needed_metrics(config);
    let mut optimizers: Vec<Optimizer> = config
        .studies
        .iter()
        .enumerate()
        .map(|(s, study)| {
            let n = study.variables.len();
            let seed = derive(o.seed, 7, s as u64);
            match config.algorithm {
                Algorithm::Cmaes => {
                    let start: Vec<f64> = study
                        .variables
                        .iter()
                        .map(|&v| {
                            let var = &config.file.variables[v];
                            var.start.map_or(0.5, |x| var.to_unit(x))
                        })
                        .collect();
                    Optimizer::Cma(Box::new(RestartCmaEs::new(
                        o.restarts,
                        &start,
                        (vec![0.0; n], vec![1.0; n]),
                        o.sigma0,
                        o.population,
                        seed,
                        Tolerances {
                            x: o.tol_x,
                            fun: o.tol_fun,
                            ..Tolerances::default()
                        },
                    )))
                }
                Algorithm::Nsga2 => Optimizer::Nsga(Box::new(Nsga2::new(
                    n,
                    Settings {
                        population: if o.population == 0 { 40 } else { o.population },
                        ..Settings::default()
                    },
                    seed,
                ))),
            }
        })
        .collect();
    let mut outcomes: Vec<ControllerOutcome> = config
        .studies
        .iter()
        .map(|s| ControllerOutcome {
            controller: s.controller,
            evaluations: Vec::new(),
            generations: 0,
            runs: Vec::new(),
            stop: String::new(),
        })
        .collect();
    let mut done = vec![false; optimizers.len()];
    let mut out = OptimizeOutcome {
        controllers: Vec::new(),
        chunks_run: 0,
        chunks_kept: 0,
        instances_run: 0,
        steps_run: 0,
        simulation_seconds: 0.0,
        optimizer_seconds: 0.0,
        io_seconds: 0.0,
        seconds: 0.0,
        worst_overhead: 0.0,
        backend: backend.name(),
        chunks: Vec::new(),
    };
    for generation in 0u64.. {
        let t_ask = Instant::now();
        // Ask every controller that goes on.
        let mut asked: Vec<(usize, Vec<Candidate>)> = Vec::new();
        for (s, opt) in optimizers.iter_mut().enumerate() {
            if done[s] {
                continue;
            }
            let used = outcomes[s].evaluations.len() as u64;
            if opt.exhausted() {
                done[s] = true;
                outcomes[s].stop = "the CMA-ES run ended (no restarts)".into();
                continue;
            }
            let batch = opt.population() as u64 * o.replicates;
            if batch > crate::sweep::config::MAX_CHUNK_SIZE {
                // A restart's doubled population past what one batch may hold.
                done[s] = true;
                outcomes[s].stop = format!(
                    "the next population ({} candidates x {} replicates) is more than the {} instances one batch may hold",
                    opt.population(),
                    o.replicates,
                    crate::sweep::config::MAX_CHUNK_SIZE
                );
                continue;
            }
            if used + opt.population() as u64 > budget {
                done[s] = true;
                outcomes[s].stop = format!(
                    "budget: {used} of {budget} evaluations used, the next population has {}",
                    opt.population()
                );
                continue;
            }
            let run = opt.run();
            let study = &config.studies[s];
            let candidates = opt
                .ask()
                .into_iter()
                .enumerate()
                .map(|(index, unit)| Candidate {
                    controller: study.controller,
                    study: s,
                    generation,
                    evaluation: used + index as u64,
                    run,
                    index,
                    values: study
                        .variables
                        .iter()
                        .zip(&unit)
                        .map(|(&v, &u)| config.file.variables[v].at_unit(u))
                        .collect(),
                    unit,
                })
                .collect();
            asked.push((s, candidates));
        }
        if asked.is_empty() {
            break;
        }
        // What each controller's chunk of this generation must hold, and whether a verified
        // one is on disk.
        let replicates = o.replicates;
        let specs: Vec<ChunkSpec> = asked
            .iter()
            .map(|(s, candidates)| {
                let first = candidates.first().map_or(0, |c| c.evaluation);
                let end = candidates.last().map_or(0, |c| c.evaluation + 1);
                store.spec(
                    generation * n_controllers + *s as u64,
                    first * replicates..end * replicates,
                )
            })
            .collect();
        let kept: Vec<bool> = specs.iter().map(|spec| store.keep(spec)).collect();
        // Make the instances of every controller's candidates that are not on disk.
        let mut batch: Vec<Instance> = Vec::new();
        let mut owners: Vec<(usize, usize)> = Vec::new(); // (index into asked, candidate)
        for (a, (_, candidates)) in asked.iter().enumerate() {
            if kept[a] {
                continue;
            }
            for (k, c) in candidates.iter().enumerate() {
                for i in instances(config, c) {
                    batch.push(i);
                    owners.push((a, k));
                }
            }
        }
        let mut optimizer_time = t_ask.elapsed().as_secs_f64();
        // One batch on the backend.
        let mut sim_time = 0.0;
        let results = if batch.is_empty() {
            Vec::new()
        } else {
            let t = Instant::now();
            let r = backend.run(model, &batch);
            sim_time = t.elapsed().as_secs_f64();
            r
        };
        out.simulation_seconds += sim_time;
        // Store the new chunks; read the kept ones.
        let t_io = Instant::now();
        let mut per_asked: Vec<Vec<Vec<ReplicateResult>>> = asked
            .iter()
            .map(|(_, c)| vec![Vec::new(); c.len()])
            .collect();
        let mut rows: Vec<Vec<Vec<Column>>> = vec![Vec::new(); asked.len()];
        for ((instance, metrics), &(a, k)) in batch.iter().zip(&results).zip(&owners) {
            per_asked[a][k].push(replicate_result(metrics, model.n_revolute, &needed));
            rows[a].push(row(&asked[a].1[k], instance, metrics, model.n_revolute));
            out.steps_run += metrics.steps;
        }
        out.instances_run += batch.len() as u64;
        for (a, (_, candidates)) in asked.iter().enumerate() {
            let spec = &specs[a];
            if kept[a] {
                per_asked[a] = read_chunk(store, spec, candidates, config, &needed)?;
                out.chunks_kept += 1;
            } else {
                store.write(spec, &rows[a])?;
                out.chunks_run += 1;
            }
            out.chunks.push(spec.clone());
        }
        out.io_seconds += t_io.elapsed().as_secs_f64();
        // Evaluate and tell.
        let t_tell = Instant::now();
        for ((s, candidates), replicates) in asked.into_iter().zip(per_asked) {
            let evaluations: Vec<Evaluation> = candidates
                .into_iter()
                .zip(&replicates)
                .map(|(c, r)| evaluate(config, c, r))
                .collect();
            optimizers[s].tell(&evaluations);
            outcomes[s].generations += 1;
            outcomes[s].evaluations.extend(evaluations);
        }
        optimizer_time += t_tell.elapsed().as_secs_f64();
        if sim_time > 0.0 {
            // The overhead of the generations that ran: a kept generation replays the
            // optimiser without a simulation to compare it with.
            out.optimizer_seconds += optimizer_time;
            out.worst_overhead = out.worst_overhead.max(optimizer_time / sim_time);
        }
        if options.progress {
            let line: Vec<String> = outcomes
                .iter()
                .filter(|c| !c.evaluations.is_empty())
                .map(|c| match c.best() {
                    Some(b) => format!(
                        "{} {} evaluations, best {:.6e}",
                        c.controller.name(),
                        c.evaluations.len(),
                        b.fitness.objective
                    ),
                    None => format!(
                        "{} {} evaluations, none feasible yet",
                        c.controller.name(),
                        c.evaluations.len()
                    ),
                })
                .collect();
            // The ETA from the pace of the generations run so far in this invocation, over
            // the evaluations left in the budgets (an upper bound: CMA-ES without restarts
            // may stop earlier).
            let left: u64 = outcomes
                .iter()
                .zip(&done)
                .filter(|(_, &stopped)| !stopped)
                .map(|(c, _)| budget.saturating_sub(c.evaluations.len() as u64))
                .sum();
            let eta = crate::sweep::runner::eta_text(
                start.elapsed().as_secs_f64(),
                (out.instances_run / o.replicates.max(1)) as f64,
                if out.instances_run == 0 {
                    0.0
                } else {
                    left as f64
                },
            );
            eprintln!(
                "generation {generation}{}: {}; {eta} (at most {left} evaluations left)",
                if sim_time > 0.0 {
                    format!(" ({:.1} s)", sim_time)
                } else {
                    " (kept)".to_string()
                },
                line.join("; ")
            );
        }
    }
    refuse_strays(store, &out.chunks, budget, o.replicates)?;
    for (s, opt) in optimizers.iter().enumerate() {
        outcomes[s].runs = opt.finished_runs();
        if outcomes[s].stop.is_empty() {
            outcomes[s].stop = "stopped before its budget (interrupted)".into();
        }
    }
    out.controllers = outcomes;
    out.seconds = start.elapsed().as_secs_f64();
    Ok(out)
}

/// Refuse a folder whose chunks/ holds files this run did not account for, before any output
/// is written: chunks of generations past the end of this run (a `--budget` smaller than the
/// stored history: a study never shrinks, and its best.toml is never rewritten to a worse
/// optimum) or files copied in.
fn refuse_strays(
    store: &Store,
    used: &[ChunkSpec],
    budget: u64,
    replicates: u64,
) -> Result<(), Error> {
    let strays = store.strays(used);
    if strays.is_empty() {
        return Ok(());
    }
    let last = used.iter().map(|s| s.index).max();
    let stored_evaluations = strays
        .iter()
        .filter(|p| {
            crate::sweep::chunk::parse_chunk_file_name(
                &p.file_name().unwrap_or_default().to_string_lossy(),
            )
            .is_some_and(|k| last.is_none_or(|l| k > l))
        })
        .filter_map(|p| crate::sweep::chunk::provenance_of(p))
        .filter(|p| p.config_hash == store.manifest.config_hash)
        .map(|p| p.ids.end.div_ceil(replicates.max(1)))
        .max();
    let names = strays
        .iter()
        .take(10)
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ");
    let message = match stored_evaluations {
        Some(n) if n > budget => format!(
            "the folder holds a longer history than a budget of {budget} evaluations per controller gives (up to {n} evaluations stored; {} chunk files past this run's last, e.g. {names}): a smaller budget never shrinks a study. Give --budget {n} or more (or leave it out to use the config's), --restart to start over, or another --out",
            strays.len()
        ),
        _ => format!(
            "chunks/ holds {} files that this optimisation does not account for ({names}); refusing to write tables that would disagree with chunks/: remove them, --restart to start over, or another --out",
            strays.len()
        ),
    };
    Err(Error::input(store.out.display().to_string(), None, message))
}

/// The replicate results of stored chunk `k`, checked against the candidates asked now.
fn read_chunk(
    store: &Store,
    spec: &ChunkSpec,
    candidates: &[Candidate],
    config: &OptimizeConfig,
    needed: &[String],
) -> Result<Vec<Vec<ReplicateResult>>, Error> {
    let k = spec.index;
    let df = store.read(spec)?;
    let replicates = config.file.optimize.replicates as usize;
    let refuse = |why: String| {
        Error::Runtime(format!(
            "{}: {why}; this folder was made by another optimisation state: use --restart or another --out",
            store.chunk_path(k).display()
        ))
    };
    if df.height() != candidates.len() * replicates {
        return Err(refuse(format!(
            "{} rows, expected {} candidates x {replicates} replicates",
            df.height(),
            candidates.len()
        )));
    }
    let controller = text_column(&df, "controller")?;
    let candidate_index = float_column(&df, "candidate")?;
    let status = text_column(&df, "status")?;
    let study = &config.studies[candidates[0].study];
    let variables: Vec<Vec<f64>> = study
        .variables
        .iter()
        .map(|&v| float_column(&df, config.variable_params[v].path))
        .collect::<Result<_, _>>()?;
    let metrics: Vec<Vec<f64>> = needed
        .iter()
        .map(|m| float_column(&df, m))
        .collect::<Result<_, Error>>()?;
    let mut out = vec![Vec::new(); candidates.len()];
    for i in 0..df.height() {
        let (c, r) = (i / replicates, i % replicates);
        let cand = &candidates[c];
        if controller[i] != cand.controller.name() || candidate_index[i] as usize != cand.index {
            return Err(refuse(format!(
                "row {i} is not candidate {c} of {}",
                cand.controller.name()
            )));
        }
        // The variables as the instance had them (a dispersion of a variable changes them per
        // replicate, so compare on replicate 0 only when no dispersion touches them).
        for (k, &v) in study.variables.iter().enumerate() {
            let path = config.variable_params[v].path;
            let dispersed = config.dispersion_params.iter().any(|p| p.path == path);
            if !dispersed && variables[k][i].to_bits() != cand.values[k].to_bits() {
                return Err(refuse(format!(
                    "row {i} (replicate {r}) has {path} = {}, the optimiser asks {}",
                    variables[k][i], cand.values[k]
                )));
            }
        }
        out[c].push(ReplicateResult {
            ok: status_ok(&status[i]),
            values: metrics.iter().map(|m| m[i]).collect(),
        });
    }
    Ok(out)
}
