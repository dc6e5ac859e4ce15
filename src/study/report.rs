//! The outputs of an optimisation: `history.parquet` (every evaluation), `runs.parquet` (every
//! instance), `best.toml` and `best_<controller>.toml` (plain scenarios of the optima),
//! `convergence.png`, with two objectives `pareto.png` and `pareto.parquet`, and `summary.md`.

use super::config::{Algorithm, OptimizeConfig, Variable};
use super::evaluate::{status_ok, Evaluation};
use super::optimize::{ControllerOutcome, OptimizeOutcome};
use super::store::{float_column, text_column, Store};
use crate::error::Error;
use crate::output::charts::{self, LineSeries, LineSpec, ScatterGroup, ScatterSpec};
use crate::output::parquet;
use crate::search::pareto::efficient;
use crate::sim::metrics::{CellValue, Column};
use crate::sim::scenario::{ControllerKind, Scenario};
use crate::sweep::chunk::ChunkSpec;
use std::collections::BTreeMap;
use std::fmt::Write;

fn runtime(e: impl std::fmt::Display) -> Error {
    Error::Runtime(e.to_string())
}

fn float(name: impl Into<String>, unit: &'static str, v: f64) -> Column {
    Column {
        name: name.into(),
        unit,
        value: CellValue::Float(v),
    }
}

fn int(name: &str, v: i64) -> Column {
    Column {
        name: name.into(),
        unit: "",
        value: CellValue::Int(v),
    }
}

/// Unique parameter paths of the decision variables, in config order.
fn variable_columns(config: &OptimizeConfig) -> Vec<&'static crate::sweep::params::Parameter> {
    let mut out: Vec<&'static crate::sweep::params::Parameter> = Vec::new();
    for p in &config.variable_params {
        if !out.iter().any(|q| q.path == p.path) {
            out.push(p);
        }
    }
    out
}

/// The value of variable path `path` in `e` (NaN when its controller does not tune it).
fn variable_value(config: &OptimizeConfig, e: &Evaluation, path: &str) -> f64 {
    let study = &config.studies[e.candidate.study];
    study
        .variables
        .iter()
        .position(|&v| config.variable_params[v].path == path)
        .map_or(f64::NAN, |k| e.candidate.values[k])
}

/// How near a bound of its box a value counts as on it: this share of the box's span, in the
/// variable's own spacing (of ln x for a log box).
pub const BOUND_TOLERANCE: f64 = 0.01;

/// A value of a decision variable on a face of its box.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoundSide {
    Lower,
    Upper,
}

impl BoundSide {
    pub fn name(self) -> &'static str {
        match self {
            BoundSide::Lower => "lower",
            BoundSide::Upper => "upper",
        }
    }
}

/// Which bound of `variable`'s box `value` lies on, within [`BOUND_TOLERANCE`] of the span in
/// the variable's spacing; None for an interior value (or NaN).
pub fn on_bound(variable: &Variable, value: f64) -> Option<BoundSide> {
    let u = variable.to_unit(value);
    if u.is_nan() {
        None
    } else if u <= BOUND_TOLERANCE {
        Some(BoundSide::Lower)
    } else if u >= 1.0 - BOUND_TOLERANCE {
        Some(BoundSide::Upper)
    } else {
        None
    }
}

/// The summary's flag for an optimum's `value` of `variable` on a bound of its box, e.g.
/// "`slider.stiffness` = 4.000e0 is on the lower bound of its box [4, 4000] (log): widen the
/// box or accept the physics' limit"; None where the value is interior.
pub fn bound_flag(variable: &Variable, value: f64) -> Option<String> {
    let side = on_bound(variable, value)?;
    Some(format!(
        "`{}` = {value:.4e} is on the {} bound of its box [{}, {}] ({}): widen the box or accept the physics' limit",
        variable.parameter,
        side.name(),
        variable.min,
        variable.max,
        match variable.spacing {
            crate::sweep::config::Spacing::Linear => "linear",
            crate::sweep::config::Spacing::Log => "log",
        }
    ))
}

/// The unit of metric `name` (from the schema of the runs table).
pub fn static_unit(name: &str) -> &'static str {
    crate::backend::cpu::invalid(String::new())
        .columns(crate::model::MAX_REVOLUTE)
        .into_iter()
        .find(|c| c.name == name)
        .map_or("", |c| c.unit)
}

/// The rows of history.parquet.
fn history_rows(config: &OptimizeConfig, outcome: &OptimizeOutcome) -> Vec<Vec<Column>> {
    let vars = variable_columns(config);
    let mut rows = Vec::new();
    for c in &outcome.controllers {
        let mut best = f64::NAN;
        for e in &c.evaluations {
            if e.feasible() && (best.is_nan() || e.fitness.objective < best) {
                best = e.fitness.objective;
            }
            let mut row = vec![
                Column {
                    name: "controller".into(),
                    unit: "",
                    value: CellValue::Text(c.controller.name().into()),
                },
                int("generation", e.candidate.generation as i64),
                int("evaluation", e.candidate.evaluation as i64),
                int("run", e.candidate.run as i64),
                int("candidate", e.candidate.index as i64),
            ];
            for p in &vars {
                row.push(float(p.path, p.unit, variable_value(config, e, p.path)));
            }
            for (o, v) in config.file.objectives.iter().zip(&e.objectives) {
                row.push(float(o.column(), static_unit(&o.metric), *v));
            }
            for (i, (con, (v, m))) in config
                .file
                .constraints
                .iter()
                .zip(e.constraint_values.iter().zip(&e.margins))
                .enumerate()
            {
                let unit = if con.aggregate.is_some() {
                    static_unit(&con.metric)
                } else {
                    ""
                };
                row.push(float(con.column(i), unit, *v));
                row.push(float(format!("c{i}_margin"), unit, *m));
            }
            row.push(float("violation", "", e.violation));
            row.push(Column {
                name: "feasible".into(),
                unit: "",
                value: CellValue::Bool(e.feasible()),
            });
            row.push(int("failed_replicates", e.failed_replicates as i64));
            if config.file.objectives.len() == 1 {
                row.push(float(
                    "best_so_far",
                    static_unit(&config.file.objectives[0].metric),
                    best,
                ));
            }
            rows.push(row);
        }
    }
    rows
}

/// (metric, mean over the replicates that ran) of every numeric column, the replicates that
/// ran to the end, and all of them.
type OptimumMetrics = (Vec<(String, f64)>, u64, u64);

/// The mean over a candidate's replicates of every numeric metric column, from its chunk.
fn optimum_metrics(
    store: &Store,
    chunk: &ChunkSpec,
    candidate: usize,
) -> Result<OptimumMetrics, Error> {
    let df = store.read(chunk)?;
    let index = float_column(&df, "candidate")?;
    let status = text_column(&df, "status")?;
    let rows: Vec<usize> = (0..df.height())
        .filter(|&i| index[i] as usize == candidate)
        .collect();
    let ok: Vec<usize> = rows
        .iter()
        .copied()
        .filter(|&i| status_ok(&status[i]))
        .collect();
    let mut out = Vec::new();
    for name in df.get_column_names() {
        let name = name.to_string();
        if matches!(
            name.as_str(),
            "instance_id"
                | "generation"
                | "evaluation"
                | "run"
                | "candidate"
                | "replicate"
                | "seed"
                | "steps"
        ) || crate::sweep::params::find(&name).is_some()
        {
            continue;
        }
        let numeric = df
            .column(&name)
            .is_ok_and(|c| c.dtype().is_primitive_numeric() || c.dtype().is_bool());
        if !numeric {
            continue;
        }
        let v = float_column(&df, &name)?;
        let values: Vec<f64> = ok.iter().map(|&i| v[i]).collect();
        out.push((name, crate::search::stats::mean(&values)));
    }
    Ok((out, ok.len() as u64, rows.len() as u64))
}

/// The chunk of the controller-generation that evaluated `e`.
fn chunk_of<'a>(
    config: &OptimizeConfig,
    outcome: &'a OptimizeOutcome,
    e: &Evaluation,
) -> Result<&'a ChunkSpec, Error> {
    let k = e.candidate.generation * config.studies.len() as u64 + e.candidate.study as u64;
    outcome.chunks.iter().find(|c| c.index == k).ok_or_else(|| {
        Error::Runtime(format!(
            "chunk {k} of evaluation {} is not among the chunks of this run",
            e.candidate.evaluation
        ))
    })
}

/// A plain scenario of `scenario` with `controllers`, named `name`, as TOML.
fn scenario_text(
    scenario: &Scenario,
    controllers: &[ControllerKind],
    name: &str,
    comment: &str,
) -> Result<String, Error> {
    let mut s = scenario.clone();
    s.run.controllers = controllers.to_vec();
    s.run.name = Some(name.to_string());
    if let Ok(abs) = std::fs::canonicalize(&s.robot.urdf) {
        s.robot.urdf = abs;
    }
    let body = toml::to_string(&s).map_err(runtime)?;
    Ok(format!("{comment}\n{body}"))
}

/// Write every output of a finished (or interrupted) optimisation; returns summary.md's text.
pub fn write_outputs(
    config: &OptimizeConfig,
    outcome: &OptimizeOutcome,
    store: &Store,
) -> Result<String, Error> {
    let out = &store.out;
    let mut chunks = outcome.chunks.clone();
    chunks.sort_by_key(|c| c.index);
    chunks.dedup();
    let mut outputs: Vec<String> = Vec::new();
    if !chunks.is_empty() {
        store.concat("runs.parquet", &chunks)?;
        outputs.push("runs.parquet".into());
    }
    parquet::write_runs(&out.join("history.parquet"), &history_rows(config, outcome))
        .map_err(runtime)?;
    store.write_text("config.toml", &config.text)?;
    store.write_text(
        "base_scenario.toml",
        &super::resolved_base_toml(&config.name, &config.base),
    )?;
    outputs.extend(["history.parquet", "config.toml", "base_scenario.toml"].map(String::from));

    // The optima as plain scenarios.
    let single = config.file.objectives.len() == 1;
    let mut best_files = Vec::new();
    if single {
        let mut combined = config.base.clone();
        let mut combined_controllers = Vec::new();
        let mut clash = false;
        let mut set_paths: BTreeMap<&str, f64> = BTreeMap::new();
        for c in &outcome.controllers {
            let Some(b) = c.best() else { continue };
            let study = &config.studies[b.candidate.study];
            let mut s = config.base.clone();
            for (k, &v) in study.variables.iter().enumerate() {
                let p = config.variable_params[v];
                (p.set)(&mut s, b.candidate.values[k]);
                (p.set)(&mut combined, b.candidate.values[k]);
                if let Some(old) = set_paths.insert(p.path, b.candidate.values[k]) {
                    clash |= old.to_bits() != b.candidate.values[k].to_bits();
                }
            }
            combined_controllers.push(c.controller);
            let file = format!("best_{}.toml", c.controller.name());
            let comment = format!(
                "# The optimum of `{}` for controller {} (evaluation {}), written by `ffsweep optimize`:\n# the base scenario with the overrides and the decision variables, without dispersions.\n# `ffsweep run {file}` runs and plots it.",
                config.name,
                c.controller.name(),
                b.candidate.evaluation
            );
            let text = scenario_text(
                &s,
                &[c.controller],
                &format!("{}_best_{}", config.name, c.controller.name()),
                &comment,
            )?;
            store.write_text(&file, &text)?;
            best_files.push(file);
        }
        if !combined_controllers.is_empty() && !clash {
            let comment = format!(
                "# The optima of `{}` (every controller's decision variables at its optimum; the\n# controllers tune disjoint parameters), written by `ffsweep optimize`, without dispersions.\n# `ffsweep run best.toml` runs and plots them side by side.",
                config.name
            );
            let text = scenario_text(
                &combined,
                &combined_controllers,
                &format!("{}_best", config.name),
                &comment,
            )?;
            store.write_text("best.toml", &text)?;
            best_files.insert(0, "best.toml".into());
        }
    }

    // Figures.
    let objective = &config.file.objectives[0];
    let unit = static_unit(&objective.metric);
    let mut figures = Vec::new();
    if single {
        let series = outcome
            .controllers
            .iter()
            .map(|c| {
                let mut best = f64::INFINITY;
                let mut points = Vec::new();
                let mut scatter = Vec::new();
                for (i, e) in c.evaluations.iter().enumerate() {
                    if e.feasible() {
                        scatter.push(((i + 1) as f64, e.fitness.objective));
                        if e.fitness.objective < best {
                            best = e.fitness.objective;
                        }
                    }
                    if best.is_finite() {
                        points.push(((i + 1) as f64, best));
                    }
                }
                LineSeries {
                    label: format!("{} (best feasible so far)", c.controller.name()),
                    points,
                    scatter,
                }
            })
            .collect();
        charts::lines(
            &out.join("convergence.png"),
            &LineSpec {
                title: format!(
                    "{}: {} {}, feasible evaluations",
                    config.name,
                    objective.aggregate.name(),
                    crate::output::labels::metric_name(&objective.metric)
                        .unwrap_or_else(|| objective.metric.clone())
                        .to_lowercase()
                ),
                x_label: "evaluations".into(),
                y_label: objective_label(objective, unit),
                y_log: false,
                series,
            },
        )
        .map_err(runtime)?;
        figures.push("convergence.png");
    } else {
        let second = &config.file.objectives[1];
        let mut rows = Vec::new();
        let vars = variable_columns(config);
        let groups: Vec<ScatterGroup> = outcome
            .controllers
            .iter()
            .map(|c| {
                let feasible: Vec<&Evaluation> =
                    c.evaluations.iter().filter(|e| e.feasible()).collect();
                let points: Vec<Vec<f64>> = feasible.iter().map(|e| e.objectives.clone()).collect();
                let eff = efficient(&points);
                for (e, &is) in feasible.iter().zip(&eff) {
                    if !is {
                        continue;
                    }
                    let mut row = vec![
                        Column {
                            name: "controller".into(),
                            unit: "",
                            value: CellValue::Text(c.controller.name().into()),
                        },
                        int("evaluation", e.candidate.evaluation as i64),
                        int("generation", e.candidate.generation as i64),
                    ];
                    for p in &vars {
                        row.push(float(p.path, p.unit, variable_value(config, e, p.path)));
                    }
                    for (o, v) in config.file.objectives.iter().zip(&e.objectives) {
                        row.push(float(o.column(), static_unit(&o.metric), *v));
                    }
                    for (i, m) in e.margins.iter().enumerate() {
                        row.push(float(format!("c{i}_margin"), "", *m));
                    }
                    rows.push(row);
                }
                ScatterGroup {
                    label: c.controller.name().into(),
                    points: points.iter().map(|p| (p[0], p[1])).collect(),
                    efficient: eff,
                    values: Vec::new(),
                }
            })
            .collect();
        // pareto.parquet: the front, sorted by the first objective within each controller.
        rows.sort_by(|a, b| {
            let key = |r: &Vec<Column>| match (&r[0].value, &r[3 + vars.len()].value) {
                (CellValue::Text(t), CellValue::Float(x)) => (t.clone(), *x),
                _ => (String::new(), f64::NAN),
            };
            let (ka, kb) = (key(a), key(b));
            ka.0.cmp(&kb.0).then(ka.1.total_cmp(&kb.1))
        });
        parquet::write_runs(&out.join("pareto.parquet"), &rows).map_err(runtime)?;
        outputs.push("pareto.parquet".into());
        charts::scatter(
            &out.join("pareto.png"),
            &ScatterSpec {
                title: format!(
                    "{}: feasible evaluations and their Pareto front",
                    config.name
                ),
                x_label: objective_label(objective, unit),
                y_label: objective_label(second, static_unit(&second.metric)),
                x_log: false,
                y_log: false,
                value_label: None,
                groups,
            },
        )
        .map_err(runtime)?;
        figures.push("pareto.png");
    }

    let text = summary(config, outcome, store, &best_files, &figures)?;
    store.write_text("summary.md", &text)?;
    outputs.extend(best_files);
    for f in &figures {
        outputs.extend(crate::output::plots::figure_files("", f));
    }
    outputs.push("summary.md".into());
    store.record_outputs(&outputs)?;
    Ok(text)
}

fn summary(
    config: &OptimizeConfig,
    outcome: &OptimizeOutcome,
    store: &Store,
    best_files: &[String],
    figures: &[&str],
) -> Result<String, Error> {
    let o = &config.file.optimize;
    let mut s = String::new();
    let _ = writeln!(s, "# ffsweep optimize: {}\n", config.name);
    let _ = writeln!(
        s,
        "Config `{}` (as it ran: `config.toml` beside this file).\n",
        config.path.display()
    );
    let objectives: Vec<String> = config
        .file
        .objectives
        .iter()
        .map(|ob| {
            format!(
                "minimise the {} of `{}` over the replicates",
                ob.aggregate.name(),
                ob.metric
            )
        })
        .collect();
    let _ = writeln!(
        s,
        "- objective{}: {}",
        if objectives.len() > 1 { "s" } else { "" },
        objectives.join("; ")
    );
    for c in &config.file.constraints {
        let _ = writeln!(s, "- constraint: {}", c.describe());
    }
    let _ = writeln!(
        s,
        "- {} replicate{} per candidate (common random numbers: replicate r has the same dispersion draws for every candidate){}",
        o.replicates,
        if o.replicates == 1 { "" } else { "s" },
        if config.file.dispersions.is_empty() {
            String::new()
        } else {
            format!(
                "; dispersed: {}",
                config
                    .file
                    .dispersions
                    .iter()
                    .map(|d| format!("`{}`", d.parameter))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    );
    if o.replicate_design == super::config::ReplicateDesign::CornersRandom {
        let d = config.file.dispersions.len();
        let at_extremes = crate::sweep::design::extreme_replicates(d, o.replicates);
        let _ = writeln!(
            s,
            "- replicate design corners+random: the first {at_extremes} replicates at the dispersions' extremes ({}; normal dispersions without bounds at mean +- {} std), the others random",
            if at_extremes == 1u64 << d.min(63) {
                "every corner"
            } else {
                "each dispersion low and high in turn, the others at their centre"
            },
            o.corner_sigmas
        );
    }
    let algorithm = match config.algorithm {
        Algorithm::Cmaes => format!(
            "CMA-ES with {} (sigma0 = {} of the box, population {}), seed {}",
            match o.restarts {
                crate::search::restarts::Restarts::None => "no restarts",
                crate::search::restarts::Restarts::Ipop => "IPOP restarts",
                crate::search::restarts::Restarts::Bipop => "BIPOP restarts",
            },
            o.sigma0,
            if o.population == 0 {
                "default".to_string()
            } else {
                o.population.to_string()
            },
            o.seed
        ),
        Algorithm::Nsga2 => format!(
            "NSGA-II (population {}), seed {}",
            if o.population == 0 { 40 } else { o.population },
            o.seed
        ),
    };
    let _ = writeln!(s, "- algorithm: {algorithm}");
    for st in &config.studies {
        let vars: Vec<String> = st
            .variables
            .iter()
            .map(|&v| {
                let var = &config.file.variables[v];
                format!(
                    "`{}` in [{}, {}] ({:?})",
                    var.parameter, var.min, var.max, var.spacing
                )
            })
            .collect();
        let _ = writeln!(s, "- {}: {}", st.controller.name(), vars.join(", "));
    }
    let sim = outcome.simulation_seconds.max(1e-12);
    if outcome.chunks_run == 0 {
        let _ = writeln!(
            s,
            "\nThis invocation ran nothing: all {} controller-generations were already done and were kept ({:.1} s to verify and replay them).\n",
            outcome.chunks_kept, outcome.seconds
        );
    } else {
        let _ = writeln!(
        s,
        "\nThis invocation ran {} controller-generations ({} instances, {} steps) in {:.1} s on {} ({:.2} candidate evaluations/s, {:.3e} instance-steps/s); {} were already done and were kept. Optimiser overhead (ask, tell, making instances and evaluations) in the generations that ran: {:.3} % of the simulation time in all, {:.3} % in the worst generation; writing chunks {:.2} s.\n",
        outcome.chunks_run,
        outcome.instances_run,
        outcome.steps_run,
        outcome.seconds,
        outcome.backend,
        outcome.instances_run as f64 / o.replicates as f64 / outcome.seconds.max(1e-9),
        outcome.steps_run as f64 / sim,
        outcome.chunks_kept,
        100.0 * outcome.optimizer_seconds / sim,
        100.0 * outcome.worst_overhead,
        outcome.io_seconds
    );
    }

    let _ = writeln!(s, "## By controller\n");
    let _ = writeln!(s, "| controller | evaluations | generations | feasible | stopped because | restarts |\n|---|---:|---:|---:|---|---|");
    for c in &outcome.controllers {
        let feasible = c.evaluations.iter().filter(|e| e.feasible()).count();
        let runs: Vec<String> = c
            .runs
            .iter()
            .map(|r| {
                format!(
                    "run {} (population {}): {} after {} evaluations",
                    r.run,
                    r.population,
                    r.termination.name(),
                    r.evaluations
                )
            })
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            c.controller.name(),
            c.evaluations.len(),
            c.generations,
            feasible,
            c.stop,
            if runs.is_empty() {
                "-".to_string()
            } else {
                runs.join("; ")
            }
        );
    }
    if config.file.objectives.len() == 1 {
        let _ = writeln!(s, "\n## Optima\n");
        let bests: Vec<(&ControllerOutcome, Option<&Evaluation>)> =
            outcome.controllers.iter().map(|c| (c, c.best())).collect();
        for (c, b) in &bests {
            match b {
                None => {
                    let _ = writeln!(
                        s,
                        "- {}: no feasible candidate was found, so there is no optimum to report.",
                        c.controller.name()
                    );
                }
                Some(b) => {
                    let study = &config.studies[b.candidate.study];
                    let vars: Vec<String> = study
                        .variables
                        .iter()
                        .zip(&b.candidate.values)
                        .map(|(&v, x)| format!("`{}` = {x:.6e}", config.variable_params[v].path))
                        .collect();
                    let _ = writeln!(
                        s,
                        "- {}: evaluation {} (generation {}): {}; {} = {:.6e}",
                        c.controller.name(),
                        b.candidate.evaluation,
                        b.candidate.generation,
                        vars.join(", "),
                        config.file.objectives[0].column(),
                        b.fitness.objective
                    );
                    for (&v, &x) in study.variables.iter().zip(&b.candidate.values) {
                        if let Some(flag) = bound_flag(&config.file.variables[v], x) {
                            let _ = writeln!(s, "  - bound: {flag}");
                        }
                    }
                }
            }
        }
        let found: Vec<(&ControllerOutcome, &Evaluation)> = bests
            .iter()
            .filter_map(|(c, b)| b.map(|b| (*c, b)))
            .collect();
        if !found.is_empty() {
            let _ = writeln!(
                s,
                "\nThe optima as a sweep's or a sensitivity file's `[[designs]]` (on this file's case, each controller with its own values):\n\n```toml\n{}```",
                designs_toml(config, &found)
            );
            let _ = writeln!(
                s,
                "\nConstraint margins at the optima (positive: inside the limit):\n"
            );
            let _ = writeln!(
                s,
                "| constraint | {} |\n|---|{}",
                found
                    .iter()
                    .map(|(c, _)| c.controller.name())
                    .collect::<Vec<_>>()
                    .join(" | "),
                "---:|".repeat(found.len())
            );
            for (i, con) in config.file.constraints.iter().enumerate() {
                let cells: Vec<String> = found
                    .iter()
                    .map(|(_, b)| {
                        format!(
                            "{:.4e} (value {:.4e})",
                            b.margins[i], b.constraint_values[i]
                        )
                    })
                    .collect();
                let _ = writeln!(s, "| {} | {} |", con.describe(), cells.join(" | "));
            }
            let mut metrics: Vec<(String, Vec<f64>)> = Vec::new();
            let mut counts = Vec::new();
            for (k, (_, b)) in found.iter().enumerate() {
                let (m, ok, all) =
                    optimum_metrics(store, chunk_of(config, outcome, b)?, b.candidate.index)?;
                counts.push(format!("{ok} of {all}"));
                for (name, v) in m {
                    match metrics.iter_mut().find(|(n, _)| *n == name) {
                        Some((_, vals)) => vals.push(v),
                        None => {
                            let mut vals = vec![f64::NAN; k];
                            vals.push(v);
                            metrics.push((name, vals));
                        }
                    }
                }
            }
            let _ = writeln!(
                s,
                "\nThe optima side by side: each metric's mean over the replicates that ran to the end ({}):\n",
                found
                    .iter()
                    .zip(&counts)
                    .map(|((c, _), n)| format!("{}: {n}", c.controller.name()))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            let _ = writeln!(
                s,
                "| metric | {} |\n|---|{}",
                found
                    .iter()
                    .map(|(c, _)| c.controller.name())
                    .collect::<Vec<_>>()
                    .join(" | "),
                "---:|".repeat(found.len())
            );
            for (name, vals) in &metrics {
                let unit = static_unit(name);
                let label = if unit.is_empty() {
                    name.clone()
                } else {
                    format!("{name} [{unit}]")
                };
                let cells: Vec<String> = vals.iter().map(|v| format!("{v:.4e}")).collect();
                let _ = writeln!(s, "| {label} | {} |", cells.join(" | "));
            }
        }
    } else {
        let _ = writeln!(s, "\n## Pareto fronts\n");
        for c in &outcome.controllers {
            let feasible: Vec<Vec<f64>> = c
                .evaluations
                .iter()
                .filter(|e| e.feasible())
                .map(|e| e.objectives.clone())
                .collect();
            let eff = efficient(&feasible);
            let n = eff.iter().filter(|&&e| e).count();
            let _ = writeln!(
                s,
                "- {}: {n} Pareto-efficient of {} feasible evaluations (in `pareto.parquet`)",
                c.controller.name(),
                feasible.len()
            );
            // The front's members on a bound of a variable's box, per variable and side.
            let front: Vec<&Evaluation> = c
                .evaluations
                .iter()
                .filter(|e| e.feasible())
                .zip(&eff)
                .filter_map(|(e, &is)| is.then_some(e))
                .collect();
            if let Some(first) = front.first() {
                let study = &config.studies[first.candidate.study];
                for (k, &v) in study.variables.iter().enumerate() {
                    let var = &config.file.variables[v];
                    for side in [BoundSide::Lower, BoundSide::Upper] {
                        let on = front
                            .iter()
                            .filter(|e| on_bound(var, e.candidate.values[k]) == Some(side))
                            .count();
                        if on > 0 {
                            let _ = writeln!(
                                s,
                                "  - bound: {on} of the {n} front points have `{}` on the {} bound of its box [{}, {}]: widen the box or accept the physics' limit",
                                var.parameter,
                                side.name(),
                                var.min,
                                var.max
                            );
                        }
                    }
                }
            }
        }
    }
    s.push_str(&captures_section(
        &store.out.join("runs.parquet"),
        &config.controllers(),
        &config.base,
    ));
    let _ = writeln!(s, "\n## Files\n");
    let _ = writeln!(s, "- `history.parquet`: every evaluation (controller, generation, variables, objectives, constraint values and margins, violation, feasibility)");
    let _ = writeln!(
        s,
        "- `runs.parquet`: every instance (one row per replicate of each candidate, every metric)"
    );
    for f in best_files {
        let _ = writeln!(
            s,
            "- `{f}`: a plain scenario of the optimum; `ffsweep run` runs and plots it"
        );
    }
    for f in figures {
        let _ = writeln!(s, "- `{f}`");
    }
    if config.file.objectives.len() == 2 {
        let _ = writeln!(
            s,
            "- `pareto.parquet`: the Pareto-efficient feasible evaluations"
        );
    }
    Ok(s)
}

/// A study's captures per controller, from its runs table at `runs` (every replicate or design
/// run): how many captured the target, of how many, and the median capture time. Empty where
/// capture is off in the base scenario and no run captured, or the table cannot be read.
pub fn captures_section(
    runs: &std::path::Path,
    controllers: &[crate::sim::scenario::ControllerKind],
    base: &crate::sim::scenario::Scenario,
) -> String {
    let Ok(df) = parquet::read_table(runs) else {
        return String::new();
    };
    let (Ok(controller), Ok(captured), Ok(time)) = (
        super::store::text_column(&df, "controller"),
        super::store::float_column(&df, "captured"),
        super::store::float_column(&df, "capture_time_s"),
    ) else {
        return String::new();
    };
    if !base.capture.enabled && !captured.contains(&1.0) {
        return String::new();
    }
    let rows: Vec<(&str, u64, u64, f64)> = controllers
        .iter()
        .map(|c| {
            let rows: Vec<usize> = (0..df.height())
                .filter(|&i| controller[i] == c.name())
                .collect();
            let hits: Vec<f64> = rows
                .iter()
                .filter(|&&i| captured[i] == 1.0)
                .map(|&i| time[i])
                .filter(|t| t.is_finite())
                .collect();
            let n = rows.iter().filter(|&&i| captured[i] == 1.0).count() as u64;
            (
                c.name(),
                n,
                rows.len() as u64,
                crate::search::stats::quantile(&hits, 0.5),
            )
        })
        .collect();
    format!(
        "\n{}",
        crate::sweep::merge::captures_table(rows.into_iter())
    )
}

/// A figure axis for an objective in words, its unit and its column, e.g. "max peak base
/// angular rate [deg/s] (max_peak_base_rate_degps)".
fn objective_label(objective: &super::config::Objective, unit: &str) -> String {
    let human = crate::output::labels::metric_name(&objective.metric)
        .unwrap_or_else(|| objective.metric.clone())
        .to_lowercase();
    format!(
        "{} ({})",
        crate::output::labels::with_unit(&format!("{} {human}", objective.aggregate.name()), unit),
        objective.column()
    )
}

/// The optima `found` as `[[designs]]` entries (every variable at its exact value), so that a
/// sweep or a sensitivity file runs each controller's optimum.
fn designs_toml(config: &OptimizeConfig, found: &[(&ControllerOutcome, &Evaluation)]) -> String {
    let mut t = String::new();
    for (k, (c, b)) in found.iter().enumerate() {
        let study = &config.studies[b.candidate.study];
        let values: Vec<String> = study
            .variables
            .iter()
            .zip(&b.candidate.values)
            .map(|(&v, x)| format!("\"{}\" = {x:e}", config.variable_params[v].path))
            .collect();
        let _ = writeln!(
            t,
            "{}[[designs]]\ncontroller = \"{}\"\nvalues = {{ {} }}",
            if k > 0 { "\n" } else { "" },
            c.controller.name(),
            values.join(", ")
        );
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::config::Spacing;

    fn variable(min: f64, max: f64, spacing: Spacing) -> Variable {
        Variable {
            parameter: "slider.stiffness".into(),
            min,
            max,
            spacing,
            controllers: None,
            start: None,
        }
    }

    #[test]
    fn an_optimum_on_a_bound_is_flagged_and_an_interior_one_is_not() {
        let log = variable(4.0, 4000.0, Spacing::Log);
        // 1 % of the log span of [4, 4000] is a factor 1000^0.01 = 1.0715 from each bound.
        for (x, side) in [
            (4.0, Some(BoundSide::Lower)),
            (4.0 * 1.07, Some(BoundSide::Lower)),
            (4.0 * 1.08, None),
            (40.0, None),
            (4000.0 / 1.08, None),
            (4000.0 / 1.07, Some(BoundSide::Upper)),
            (4000.0, Some(BoundSide::Upper)),
        ] {
            assert_eq!(on_bound(&log, x), side, "{x} in the log box");
            let flag = bound_flag(&log, x);
            match side {
                Some(side) => {
                    let flag = flag.unwrap_or_else(|| panic!("{x}: no flag"));
                    assert!(
                        flag.contains(&format!("on the {} bound of its box", side.name()))
                            && flag.contains("widen the box or accept the physics' limit"),
                        "{flag}"
                    );
                }
                None => assert!(flag.is_none(), "{x}: {flag:?}"),
            }
        }
        // Linear spacing: 1 % of the span [0, 10] is 0.1. 40 is 33 % of the log box above but
        // 0.9 % of the linear box [0, 4000]: the spacing decides.
        let linear = variable(0.0, 10.0, Spacing::Linear);
        assert_eq!(on_bound(&linear, 0.09), Some(BoundSide::Lower));
        assert_eq!(on_bound(&linear, 0.11), None);
        assert_eq!(on_bound(&linear, 9.95), Some(BoundSide::Upper));
        assert_eq!(
            on_bound(&variable(0.0, 4000.0, Spacing::Linear), 36.0),
            Some(BoundSide::Lower)
        );
        assert_eq!(on_bound(&log, 36.0), None);
        assert_eq!(on_bound(&log, f64::NAN), None);
    }
}
