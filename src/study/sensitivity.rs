//! `ffsweep sensitivity`: global sensitivity of metrics to factors. The factors are uniform
//! (log-uniform on log spacing) on their ranges; the design is Saltelli's for Sobol indices
//! (N (d + 2) runs per controller) or Morris trajectories (r (d + 1) runs per controller), see
//! [`crate::search::sobol_indices`] and [`crate::search::morris`]. Every controller runs the
//! same design rows (instance id = row * controllers + controller); the rows are run in chunks
//! of `chunk_size` instances on the backend, each stored as it completes, so a rerun resumes.
//! Then, per controller and metric: first-order and total indices with bootstrap intervals (or
//! mu, mu*, sigma and mu*'s interval), in `sensitivity.parquet`, one bar chart per metric
//! (`sensitivity_<metric>.png`) and a table in `summary.md`.
//!
//! Instances that stop early (diverged, singular, invalid) give no value: for Sobol indices
//! their base sample (all d + 2 runs of it) is left out, for Morris the effects that need them;
//! the summary says how many.

use super::config::{Method, SensitivityConfig};
use super::evaluate::status_ok;
use super::report::static_unit;
use super::store::{float_column, text_column, Layout, Store};
use crate::backend::Backend;
use crate::error::Error;
use crate::model::RobotModel;
use crate::output::charts::{self, BarPanel, BarSpec};
use crate::output::parquet;
use crate::search::morris::{self, MorrisDesign};
use crate::search::sobol_indices::{self, Block, SaltelliDesign};
use crate::sim::metrics::{CellValue, Column};
use crate::sweep::instance::Instance;
use std::fmt::Write;
use std::sync::Arc;
use std::time::Instant;

/// Options of one `ffsweep sensitivity` invocation.
#[derive(Clone, Debug, Default)]
pub struct SensitivityOptions {
    /// Print a line per chunk on stderr.
    pub progress: bool,
}

/// The design rows.
pub enum Design {
    Sobol(SaltelliDesign),
    Morris(MorrisDesign),
}

impl Design {
    pub fn new(config: &SensitivityConfig) -> Self {
        let s = &config.file.sensitivity;
        let d = config.file.factors.len();
        match s.method {
            Method::Sobol => Design::Sobol(SaltelliDesign::new(d, s.samples, s.seed)),
            Method::Morris => Design::Morris(MorrisDesign::new(d, s.samples, s.levels, s.seed)),
        }
    }

    pub fn rows(&self) -> u64 {
        match self {
            Design::Sobol(d) => d.rows(),
            Design::Morris(d) => d.rows(),
        }
    }

    /// Unit-cube coordinates of row `r` and a label of its place in the design.
    pub fn row(&self, r: u64) -> (Vec<f64>, String) {
        match self {
            Design::Sobol(d) => {
                let (x, block) = d.row(r);
                let label = match block {
                    Block::A => "A".to_string(),
                    Block::B => "B".to_string(),
                    Block::AB(j) => format!("AB{}", j + 1),
                };
                (x, label)
            }
            Design::Morris(d) => {
                let k = d.factors as u64 + 1;
                (d.row(r), format!("trajectory {} point {}", r / k, r % k))
            }
        }
    }
}

/// Total instances: rows x controllers.
pub fn instance_count(config: &SensitivityConfig) -> u64 {
    Design::new(config).rows() * config.controllers.len() as u64
}

/// The folder's identity: config, base scenario, URDF.
pub fn store_for(
    config: &SensitivityConfig,
    urdf_text: &str,
    out: &std::path::Path,
    restart: bool,
) -> Result<Store, Error> {
    Store::open(
        out,
        "sensitivity",
        &config.name,
        &[
            b"sensitivity",
            config.text.as_bytes(),
            config.base_text.as_bytes(),
            urdf_text.as_bytes(),
        ],
        Layout::Fixed {
            instances: instance_count(config),
            chunk_size: config.file.sensitivity.chunk_size,
        },
        restart,
    )
}

/// Instance `id`.
pub fn instance(config: &SensitivityConfig, design: &Design, id: u64) -> (Instance, String) {
    let c = config.controllers.len() as u64;
    let (r, k) = (id / c, (id % c) as usize);
    let (u, label) = design.row(r);
    let controller = config.controllers[k];
    let mut scenario =
        crate::sweep::config::designed_scenario(&config.file.designs, controller, &config.base);
    let mut parameters = Vec::new();
    for ((f, p), &x) in config
        .file
        .factors
        .iter()
        .zip(&config.factor_params)
        .zip(&u)
    {
        let v = f.at_unit(x);
        (p.set)(&mut scenario, v);
        parameters.push((p.path.to_string(), (p.get)(&scenario)));
    }
    (
        Instance {
            id,
            seed: 0,
            sample: r,
            replicate: 0,
            controller,
            scenario,
            parameters,
        },
        label,
    )
}

/// What the runs did.
#[derive(Clone, Debug, Default)]
pub struct SensitivityStats {
    pub chunks_run: u64,
    pub chunks_kept: u64,
    pub instances_run: u64,
    pub steps_run: u64,
    pub seconds: f64,
    pub backend: String,
}

/// Run every chunk not yet on disk.
pub fn run(
    config: &SensitivityConfig,
    model: &Arc<RobotModel>,
    backend: &dyn Backend,
    store: &Store,
    options: &SensitivityOptions,
) -> Result<SensitivityStats, Error> {
    let start = Instant::now();
    let design = Design::new(config);
    let total = instance_count(config);
    let size = config.file.sensitivity.chunk_size;
    let chunks = total.div_ceil(size);
    let mut stats = SensitivityStats {
        backend: backend.name(),
        ..SensitivityStats::default()
    };
    // The chunks kept (verified on disk; a damaged one is named and run again), and so the
    // ones to run, for the ETA.
    let kept: Vec<bool> = (0..chunks)
        .map(|k| store.keep(&store.fixed_spec(k)))
        .collect();
    let to_run = kept.iter().filter(|&&k| !k).count() as u64;
    let run_start = Instant::now();
    for k in 0..chunks {
        let spec = store.fixed_spec(k);
        if kept[k as usize] {
            stats.chunks_kept += 1;
            continue;
        }
        let ids = k * size..((k + 1) * size).min(total);
        let made: Vec<(Instance, String)> = ids.map(|id| instance(config, &design, id)).collect();
        let batch: Vec<Instance> = made.iter().map(|(i, _)| i.clone()).collect();
        let results = backend.run(model, &batch);
        let rows: Vec<Vec<Column>> = made
            .iter()
            .zip(&results)
            .map(|((inst, label), m)| {
                let mut row = vec![
                    Column {
                        name: "instance_id".into(),
                        unit: "",
                        value: CellValue::Int(inst.id as i64),
                    },
                    Column {
                        name: "row".into(),
                        unit: "",
                        value: CellValue::Int(inst.sample as i64),
                    },
                    Column {
                        name: "design".into(),
                        unit: "",
                        value: CellValue::Text(label.clone()),
                    },
                    Column {
                        name: "controller".into(),
                        unit: "",
                        value: CellValue::Text(inst.controller.name().into()),
                    },
                ];
                for (p, (_, v)) in config.factor_params.iter().zip(&inst.parameters) {
                    row.push(Column {
                        name: p.path.into(),
                        unit: p.unit,
                        value: CellValue::Float(*v),
                    });
                }
                row.extend(m.columns(model.n_revolute));
                row
            })
            .collect();
        store.write(&spec, &rows)?;
        stats.chunks_run += 1;
        stats.instances_run += batch.len() as u64;
        stats.steps_run += results.iter().map(|m| m.steps).sum::<u64>();
        if options.progress {
            eprintln!(
                "chunk {} of {chunks}: {} instances, {}/{to_run} chunks of this run done, {}",
                k + 1,
                batch.len(),
                stats.chunks_run,
                crate::sweep::runner::eta_text(
                    run_start.elapsed().as_secs_f64(),
                    stats.chunks_run as f64,
                    to_run.saturating_sub(stats.chunks_run) as f64
                )
            );
        }
    }
    stats.seconds = start.elapsed().as_secs_f64();
    Ok(stats)
}

/// One row of the results: the indices of one factor for one controller and metric.
#[derive(Clone, Debug, PartialEq)]
pub struct IndexRow {
    pub controller: String,
    pub metric: String,
    pub factor: String,
    /// Sobol: S1, S1 half-width, ST, ST half-width; Morris: mu, sigma, mu*, mu* half-width.
    pub values: [f64; 4],
    /// Base samples (Sobol) or effects (Morris) used, and left out.
    pub used: u64,
    pub dropped: u64,
}

/// The indices of every controller, metric and factor from the stored chunks.
pub fn indices(config: &SensitivityConfig, store: &Store) -> Result<Vec<IndexRow>, Error> {
    indices_and_outputs(config, store).map(|(rows, _)| rows)
}

/// Per controller and metric, one output value per design row.
pub type Outputs = Vec<Vec<Vec<f64>>>;

/// [`indices`], and the outputs they were computed on: `outputs[c][m]`, one value per design
/// row (transformed; NaN where the run stopped early).
fn indices_and_outputs(
    config: &SensitivityConfig,
    store: &Store,
) -> Result<(Vec<IndexRow>, Outputs), Error> {
    let s = &config.file.sensitivity;
    let design = Design::new(config);
    let rows = design.rows() as usize;
    let total = instance_count(config);
    let chunks = total.div_ceil(s.chunk_size);
    let n_c = config.controllers.len();
    // values[c][m][row]
    let mut values = vec![vec![vec![f64::NAN; rows]; s.metrics.len()]; n_c];
    for k in 0..chunks {
        let spec = store.fixed_spec(k);
        if !store.chunk_path(k).exists() {
            return Err(Error::Runtime(format!(
                "{} is missing; run the study again to finish it",
                store.chunk_path(k).display()
            )));
        }
        let df = store.read(&spec)?;
        let ids = float_column(&df, "instance_id")?;
        let status = text_column(&df, "status")?;
        let mut columns: Vec<Vec<f64>> = Vec::new();
        for m in &s.metrics {
            columns.push(float_column(&df, m)?);
        }
        for i in 0..df.height() {
            let id = ids[i] as u64;
            let (r, c) = ((id / n_c as u64) as usize, (id % n_c as u64) as usize);
            if !status_ok(&status[i]) || r >= rows {
                continue;
            }
            for (m, col) in columns.iter().enumerate() {
                values[c][m][r] = col[i];
            }
        }
    }
    for per_metric in &mut values {
        for y in per_metric.iter_mut() {
            *y = s.transform.apply(y);
        }
    }
    let mut out = Vec::new();
    let d = config.file.factors.len();
    for (c, controller) in config.controllers.iter().enumerate() {
        for (m, metric) in s.metrics.iter().enumerate() {
            let y = &values[c][m];
            match &design {
                Design::Sobol(_) => {
                    let (kept, dropped) = sobol_indices::complete_samples(y, d);
                    let used = (kept.len() / (d + 2)) as u64;
                    let r = if kept.is_empty() {
                        None
                    } else {
                        sobol_indices::analyze(&kept, d, s.resamples, s.confidence, s.seed ^ 0x5EED)
                            .ok()
                    };
                    for (j, f) in config.file.factors.iter().enumerate() {
                        let v = match &r {
                            Some(r) => [r.first[j], r.first_conf[j], r.total[j], r.total_conf[j]],
                            None => [f64::NAN; 4],
                        };
                        out.push(IndexRow {
                            controller: controller.name().into(),
                            metric: metric.clone(),
                            factor: f.parameter.clone(),
                            values: v,
                            used,
                            dropped: dropped as u64,
                        });
                    }
                }
                Design::Morris(md) => {
                    let x: Vec<Vec<f64>> = (0..rows as u64).map(|r| md.row(r)).collect();
                    let r = morris::analyze(
                        &x,
                        y,
                        md.levels,
                        s.resamples,
                        s.confidence,
                        s.seed ^ 0x5EED,
                    )
                    .map_err(Error::Runtime)?;
                    for (j, f) in config.file.factors.iter().enumerate() {
                        out.push(IndexRow {
                            controller: controller.name().into(),
                            metric: metric.clone(),
                            factor: f.parameter.clone(),
                            values: [r.mu[j], r.sigma[j], r.mu_star[j], r.mu_star_conf[j]],
                            used: r.effects[j] as u64,
                            dropped: md.trajectories - r.effects[j] as u64,
                        });
                    }
                }
            }
        }
    }
    Ok((out, values))
}

/// Indices whose bootstrap intervals exceed them, at least this large, are flagged.
const FLAGGED_INDEX: f64 = 0.05;
/// Excess kurtosis past which an output counts as heavy-tailed (a normal has 0, a Student t of
/// 5 degrees of freedom 6).
const HEAVY_TAIL_KURTOSIS: f64 = 6.0;

/// Warnings on indices that mean little: per controller and metric, where the output is
/// heavy-tailed (its excess kurtosis past [`HEAVY_TAIL_KURTOSIS`]: a few runs decide the
/// variance, and the indices with it) and where a bootstrap interval is wider than an index
/// of at least [`FLAGGED_INDEX`]; each says which statistic tripped it.
pub fn warnings(
    config: &SensitivityConfig,
    rows: &[IndexRow],
    outputs: &[Vec<Vec<f64>>],
) -> Vec<String> {
    let s = &config.file.sensitivity;
    let sobol = s.method == Method::Sobol;
    let mut out = Vec::new();
    for (c, controller) in config.controllers.iter().enumerate() {
        for (m, metric) in s.metrics.iter().enumerate() {
            let y: Vec<f64> = outputs[c][m]
                .iter()
                .copied()
                .filter(|x| x.is_finite())
                .collect();
            if let Some(k) = excess_kurtosis(&y) {
                if k > HEAVY_TAIL_KURTOSIS {
                    let p99 = crate::search::stats::quantile(&y, 0.99);
                    let max = y.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    out.push(format!(
                        "{}: `{metric}`{} is heavy-tailed (excess kurtosis {k:.1} > {HEAVY_TAIL_KURTOSIS}; max {max:.4e}, p99 {p99:.4e}): a few runs decide its variance and the indices with it; consider transform = \"rank\"",
                        controller.name(),
                        if s.transform == super::config::Transform::None { String::new() } else { format!(" ({})", s.transform.name()) }
                    ));
                }
            }
            let wide: Vec<String> = rows
                .iter()
                .filter(|r| r.controller == controller.name() && &r.metric == metric)
                .filter_map(|r| {
                    let v = r.values;
                    let pairs = if sobol {
                        vec![("S1", v[0], v[1]), ("ST", v[2], v[3])]
                    } else {
                        vec![("mu*", v[2], v[3])]
                    };
                    let tripped: Vec<String> = pairs
                        .into_iter()
                        .filter(|(_, x, h)| x.abs() >= FLAGGED_INDEX && *h > x.abs())
                        .map(|(n, x, h)| format!("{n} {x:.3} +- {h:.3}"))
                        .collect();
                    (!tripped.is_empty()).then(|| format!("`{}` {}", r.factor, tripped.join(", ")))
                })
                .collect();
            if !wide.is_empty() {
                out.push(format!(
                    "{}: `{metric}`: bootstrap intervals wider than the indices ({}): more samples are needed to tell these from 0",
                    controller.name(),
                    wide.join("; ")
                ));
            }
        }
    }
    out
}

/// The sample excess kurtosis of `y` (None for fewer than 4 values or no spread).
fn excess_kurtosis(y: &[f64]) -> Option<f64> {
    let n = y.len() as f64;
    if y.len() < 4 {
        return None;
    }
    let mean = y.iter().sum::<f64>() / n;
    let m2 = y.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    let m4 = y.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / n;
    (m2 > 0.0).then(|| m4 / (m2 * m2) - 3.0)
}

/// Write runs.parquet, sensitivity.parquet, the bar charts and summary.md; returns the summary.
pub fn write_outputs(
    config: &SensitivityConfig,
    store: &Store,
    stats: &SensitivityStats,
) -> Result<String, Error> {
    let s = &config.file.sensitivity;
    let runtime = |e: crate::output::OutputError| Error::Runtime(e.to_string());
    let total = instance_count(config);
    let chunks: Vec<_> = (0..total.div_ceil(s.chunk_size))
        .map(|k| store.fixed_spec(k))
        .collect();
    let (rows, outputs) = indices_and_outputs(config, store)?;
    let warnings = warnings(config, &rows, &outputs);
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    store.concat("runs.parquet", &chunks)?;
    store.write_text("config.toml", &config.text)?;
    store.write_text(
        "base_scenario.toml",
        &super::resolved_base_toml(&config.name, &config.base),
    )?;
    let mut outputs: Vec<String> = ["runs.parquet", "config.toml", "base_scenario.toml"]
        .map(String::from)
        .to_vec();
    let sobol = s.method == Method::Sobol;
    let names: [&str; 4] = if sobol {
        ["S1", "S1_conf", "ST", "ST_conf"]
    } else {
        ["mu", "sigma", "mu_star", "mu_star_conf"]
    };
    let table: Vec<Vec<Column>> = rows
        .iter()
        .map(|r| {
            let text = |name: &str, v: &str| Column {
                name: name.into(),
                unit: "",
                value: CellValue::Text(v.into()),
            };
            let mut row = vec![
                text("controller", &r.controller),
                text("metric", &r.metric),
                text("factor", &r.factor),
            ];
            for (n, v) in names.iter().zip(r.values) {
                row.push(Column {
                    name: n.to_string(),
                    unit: "",
                    value: CellValue::Float(v),
                });
            }
            row.push(Column {
                name: if sobol { "base_samples" } else { "effects" }.into(),
                unit: "",
                value: CellValue::Int(r.used as i64),
            });
            row.push(Column {
                name: "left_out".into(),
                unit: "",
                value: CellValue::Int(r.dropped as i64),
            });
            row
        })
        .collect();
    parquet::write_runs(&store.out.join("sensitivity.parquet"), &table).map_err(runtime)?;
    outputs.push("sensitivity.parquet".into());
    let factors: Vec<String> = config
        .file
        .factors
        .iter()
        .map(|f| f.parameter.clone())
        .collect();
    let mut figures = Vec::new();
    for metric in &s.metrics {
        let panels: Vec<BarPanel> = config
            .controllers
            .iter()
            .map(|c| {
                let of = |k: usize| -> Vec<f64> {
                    factors
                        .iter()
                        .map(|f| {
                            rows.iter()
                                .find(|r| {
                                    r.controller == c.name()
                                        && &r.metric == metric
                                        && &r.factor == f
                                })
                                .map_or(f64::NAN, |r| r.values[k])
                        })
                        .collect()
                };
                if sobol {
                    BarPanel {
                        title: c.name().into(),
                        values: vec![of(0), of(2)],
                        errors: vec![of(1), of(3)],
                    }
                } else {
                    BarPanel {
                        title: c.name().into(),
                        values: vec![of(2), of(1)],
                        errors: vec![of(3), vec![f64::NAN; factors.len()]],
                    }
                }
            })
            .collect();
        let file = format!("sensitivity_{metric}.png").replace(['/', ' '], "_");
        let unit = static_unit(metric);
        charts::bars(
            &store.out.join(&file),
            &BarSpec {
                title: if sobol {
                    format!(
                        "Sobol indices of {metric} ({} % intervals)",
                        100.0 * s.confidence
                    )
                } else {
                    format!(
                        "Morris screening of {metric} ({} % intervals of mu*)",
                        100.0 * s.confidence
                    )
                },
                y_label: if sobol {
                    "index".into()
                } else if unit.is_empty() {
                    "effect per unit range".into()
                } else {
                    format!("effect per unit range [{unit}]")
                },
                categories: factors.clone(),
                series: if sobol {
                    vec!["first order S1".into(), "total ST".into()]
                } else {
                    vec!["mu*".into(), "sigma".into()]
                },
                panels,
            },
        )
        .map_err(runtime)?;
        figures.push(file);
    }
    let captures = super::report::captures_section(
        &store.out.join("runs.parquet"),
        &config.controllers,
        &config.base,
    );
    let text = summary(config, stats, &rows, &warnings, &captures, &figures);
    store.write_text("summary.md", &text)?;
    for f in &figures {
        outputs.extend(crate::output::plots::figure_files("", f));
    }
    outputs.push("summary.md".into());
    store.record_outputs(&outputs)?;
    Ok(text)
}

fn summary(
    config: &SensitivityConfig,
    stats: &SensitivityStats,
    rows: &[IndexRow],
    warnings: &[String],
    captures: &str,
    figures: &[String],
) -> String {
    let s = &config.file.sensitivity;
    let sobol = s.method == Method::Sobol;
    let d = config.file.factors.len();
    let mut t = String::new();
    let _ = writeln!(t, "# ffsweep sensitivity: {}\n", config.name);
    let _ = writeln!(
        t,
        "Config `{}` (as it ran: `config.toml` beside this file).\n",
        config.path.display()
    );
    let design = Design::new(config);
    let runs = design.rows();
    if sobol {
        let quasi = matches!(&design, Design::Sobol(d) if d.is_quasi_random());
        let _ = writeln!(
            t,
            "- method: Sobol indices (Saltelli design, {} base samples x ({d} + 2) = {runs} runs per controller, A and B from {}); first order by Saltelli 2010, total by Jansen 1999, as SALib 1.6 computes them; {} bootstrap resamples, {} % intervals",
            s.samples,
            if quasi { "a digitally shifted Sobol sequence" } else { "uniform pseudo-random numbers" },
            s.resamples,
            100.0 * s.confidence
        );
    } else {
        let _ = writeln!(
            t,
            "- method: Morris screening ({} trajectories x ({d} + 1) = {runs} runs per controller, {} levels); effects per unit range of a factor (Delta in unit-cube units, as SALib 1.6); {} bootstrap resamples of mu*, {} % intervals",
            s.samples, s.levels, s.resamples, 100.0 * s.confidence
        );
    }
    for d in &config.file.designs {
        let values: Vec<String> = d
            .values
            .iter()
            .map(|(path, v)| format!("`{path}` = {v:.6e}"))
            .collect();
        let _ = writeln!(
            t,
            "- design of {}: {} (held while the factors vary)",
            d.controller.name(),
            values.join(", ")
        );
    }
    if s.transform != super::config::Transform::None {
        let _ = writeln!(
            t,
            "- output transform: {} (the indices are of the {} of each metric)",
            s.transform.name(),
            match s.transform {
                super::config::Transform::Rank => "ranks",
                _ => "natural logarithm",
            }
        );
    }
    let _ = writeln!(
        t,
        "- controllers: {}; seed {}",
        config
            .controllers
            .iter()
            .map(|c| c.name())
            .collect::<Vec<_>>()
            .join(", "),
        s.seed
    );
    for f in &config.file.factors {
        let _ = writeln!(
            t,
            "- factor `{}`: {} on [{}, {}]",
            f.parameter,
            if f.spacing == crate::sweep::config::Spacing::Log {
                "log-uniform"
            } else {
                "uniform"
            },
            f.min,
            f.max
        );
    }
    let _ = writeln!(
        t,
        "\nThis invocation ran {} chunks ({} instances, {} steps) in {:.1} s on {}: {:.3e} instance-steps/s{}.\n",
        stats.chunks_run,
        stats.instances_run,
        stats.steps_run,
        stats.seconds,
        stats.backend,
        stats.steps_run as f64 / stats.seconds.max(1e-9),
        if stats.chunks_kept > 0 { format!("; {} chunks were already done and were kept", stats.chunks_kept) } else { String::new() }
    );
    for metric in &s.metrics {
        let unit = static_unit(metric);
        let _ = writeln!(
            t,
            "## {metric}{}\n",
            if unit.is_empty() || sobol {
                String::new()
            } else {
                format!(" [{unit}]")
            }
        );
        let header = if sobol {
            "| controller | factor | S1 | +- | ST | +- |\n|---|---|---:|---:|---:|---:|"
        } else {
            "| controller | factor | mu* | +- | mu | sigma |\n|---|---|---:|---:|---:|---:|"
        };
        let _ = writeln!(t, "{header}");
        for r in rows.iter().filter(|r| &r.metric == metric) {
            let v = r.values;
            let cells = if sobol {
                [v[0], v[1], v[2], v[3]]
            } else {
                [v[2], v[3], v[0], v[1]]
            };
            let _ = if sobol {
                writeln!(
                    t,
                    "| {} | `{}` | {:.4} | {:.4} | {:.4} | {:.4} |",
                    r.controller, r.factor, cells[0], cells[1], cells[2], cells[3]
                )
            } else {
                writeln!(
                    t,
                    "| {} | `{}` | {:.4e} | {:.4e} | {:.4e} | {:.4e} |",
                    r.controller, r.factor, cells[0], cells[1], cells[2], cells[3]
                )
            };
        }
        let _ = writeln!(t);
    }
    // What was left out, once per controller (the same runs stopped early for every metric;
    // a metric that is NaN on a run adds its own).
    let mut notes: Vec<String> = Vec::new();
    for controller in config.controllers.iter().map(|c| c.name()) {
        let mut parts: Vec<String> = Vec::new();
        for metric in &s.metrics {
            let of: Vec<&IndexRow> = rows
                .iter()
                .filter(|r| r.controller == controller && &r.metric == metric && r.dropped > 0)
                .collect();
            let part = if sobol {
                of.first()
                    .map(|r| format!("{} of {} base samples", r.dropped, r.dropped + r.used))
            } else if of.is_empty() {
                None
            } else {
                Some(
                    of.iter()
                        .map(|r| {
                            format!(
                                "`{}` {} of {} effects",
                                r.factor,
                                r.dropped,
                                r.dropped + r.used
                            )
                        })
                        .collect::<Vec<_>>()
                        .join(", "),
                )
            };
            if let Some(p) = part {
                let entry = format!("{p} (`{metric}`)");
                parts.push(entry);
            }
        }
        if parts.is_empty() {
            continue;
        }
        // One line when every metric lost the same.
        let bare: Vec<String> = parts
            .iter()
            .map(|p| {
                p.rsplit_once(" (`")
                    .map_or(p.clone(), |(a, _)| a.to_string())
            })
            .collect();
        let line = if bare.iter().all(|b| b == &bare[0]) && parts.len() == s.metrics.len() {
            format!(
                "{controller}: {} left out, for every metric (instances that stopped early)",
                bare[0]
            )
        } else {
            format!("{controller}: left out (instances that stopped early, or a metric without a value): {}", parts.join("; "))
        };
        notes.push(line);
    }
    if !notes.is_empty() || !warnings.is_empty() {
        let _ = writeln!(t, "## Warnings\n");
        for n in notes.iter().chain(warnings) {
            let _ = writeln!(t, "- {n}");
        }
        let _ = writeln!(t);
    }
    if !captures.is_empty() {
        let _ = writeln!(t, "{}", captures.trim_start());
    }
    let _ = writeln!(t, "## Files\n");
    let _ = writeln!(
        t,
        "- `sensitivity.parquet`: the table above, one row per controller, metric and factor"
    );
    let _ = writeln!(
        t,
        "- `runs.parquet`: every instance (its design row and block, factor values, every metric)"
    );
    for f in figures {
        let _ = writeln!(t, "- `{f}`");
    }
    t
}
