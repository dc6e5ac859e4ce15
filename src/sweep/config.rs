//! Sweep configs (TOML): a base scenario, overrides, axes over parameters, Monte Carlo
//! dispersions and the heatmaps to draw. Everything is validated before anything runs, and
//! every problem of the file is reported at once with its line.
//!
//! ```toml
//! [sweep]
//! name = "impedance_map"
//! base = "paper.toml"          # a scenario file, relative to this one (default: SPEC defaults)
//! controllers = ["prismatic"]  # the controller axis: each runs on identical instances
//! sampling = "grid"            # grid | random | lhs | sobol
//! samples = 1000               # design points of random, lhs and sobol
//! replicates = 1               # Monte Carlo draws of the dispersions per design point
//! seed = 1
//! chunk_size = 64              # instances per chunk file
//!
//! [scenario.approach]          # overrides of the base scenario, same keys as a scenario file
//! hold_time = 2.0
//!
//! [[axes]]
//! parameter = "slider.stiffness"
//! min = 1.0                    # or: values = [...]
//! max = 1000.0
//! count = 32                   # grid only
//! spacing = "log"              # linear | log (log-uniform for random sampling)
//!
//! [[dispersions]]
//! parameter = "target.angular_velocity.x"
//! distribution = "normal"      # normal (mean, std) | uniform (min, max)
//! std = 0.5                    # added to the nominal value (relative = true: a fraction of it)
//! bounds = [-2.0, 2.0]         # the dispersed value stays inside (redrawn, then clamped)
//!
//! [[heatmaps]]
//! x = "slider.stiffness"
//! y = "slider.damping"
//! metric = "peak_contact_force_N"
//! aggregate = "mean"           # mean | max | p95
//! bins = 16                    # cells per axis where the sampling is not a grid
//! compare = "difference"       # optional: one panel, the second controller minus the first
//! controllers = ["model_based", "prismatic"]   # (or "ratio"); see `figures`
//!
//! [[scatter]]                  # one metric against another over every instance
//! x = "peak_torque_joint2_Nm"
//! y = "peak_base_rate_degps"
//! color = "controller"         # or a parameter or metric
//! pareto = true                # ring the Pareto-efficient instances
//! ```

use super::params;
use super::sobol;
use crate::error::{locate_key, InputError, InputErrors};
use crate::sim::scenario::{toml_error, ControllerKind, Scenario};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Largest number of design points of random, LHS and Sobol sampling, and of replicates (the
/// Latin hypercube keeps one permutation of the points per axis).
pub const MAX_SAMPLES: u64 = 100_000_000;
/// Largest number of values of one grid axis.
pub const MAX_AXIS_VALUES: u64 = 10_000_000;
/// Largest number of instances of one sweep.
pub const MAX_INSTANCES: u64 = 1_000_000_000_000;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Sampling {
    Grid,
    Random,
    Lhs,
    Sobol,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Spacing {
    #[default]
    Linear,
    Log,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Distribution {
    Normal,
    Uniform,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Aggregate {
    #[default]
    Mean,
    Max,
    P95,
}

impl Aggregate {
    pub fn name(self) -> &'static str {
        match self {
            Aggregate::Mean => "mean",
            Aggregate::Max => "max",
            Aggregate::P95 => "p95",
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    pub sweep: SweepSection,
    #[serde(default)]
    pub scenario: Option<toml::Table>,
    #[serde(default)]
    pub axes: Vec<Axis>,
    #[serde(default)]
    pub dispersions: Vec<Dispersion>,
    #[serde(default)]
    pub heatmaps: Vec<HeatmapConfig>,
    #[serde(default)]
    pub scatter: Vec<super::figures::ScatterConfig>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSection {
    pub name: Option<String>,
    pub base: Option<PathBuf>,
    pub controllers: Option<Vec<ControllerKind>>,
    #[serde(default = "default_sampling")]
    pub sampling: Sampling,
    pub samples: Option<u64>,
    #[serde(default = "one")]
    pub replicates: u64,
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "default_chunk")]
    pub chunk_size: u64,
}

fn default_sampling() -> Sampling {
    Sampling::Grid
}
fn one() -> u64 {
    1
}
fn default_chunk() -> u64 {
    64
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    pub parameter: String,
    pub values: Option<Vec<f64>>,
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub count: Option<u64>,
    #[serde(default)]
    pub spacing: Spacing,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Dispersion {
    pub parameter: String,
    pub distribution: Distribution,
    #[serde(default)]
    pub mean: f64,
    pub std: Option<f64>,
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub bounds: Option<[f64; 2]>,
    #[serde(default)]
    pub relative: bool,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct HeatmapConfig {
    pub x: String,
    pub y: String,
    pub metric: String,
    #[serde(default)]
    pub aggregate: Aggregate,
    pub bins: Option<usize>,
    /// Compare two controllers per cell instead of drawing each (see [`super::figures`]).
    pub compare: Option<super::figures::Compare>,
    /// The two controllers compared (default: the sweep's first two).
    pub controllers: Option<Vec<ControllerKind>>,
}

/// A validated sweep: the config, the base scenario with overrides, and where it came from.
#[derive(Clone, Debug)]
pub struct SweepConfig {
    pub file: SweepFile,
    pub name: String,
    pub base: Scenario,
    pub controllers: Vec<ControllerKind>,
    /// The sweep file's text, as it ran.
    pub text: String,
    /// The base scenario file's text (empty: defaults).
    pub base_text: String,
    pub path: PathBuf,
}

impl Axis {
    /// Grid values of the axis.
    pub fn grid_values(&self) -> Vec<f64> {
        if let Some(v) = &self.values {
            return v.clone();
        }
        let (min, max, n) = (
            self.min.unwrap_or(0.0),
            self.max.unwrap_or(0.0),
            self.count.unwrap_or(1),
        );
        (0..n)
            .map(|i| {
                let u = if n == 1 {
                    0.0
                } else {
                    i as f64 / (n - 1) as f64
                };
                match self.spacing {
                    Spacing::Linear => min + u * (max - min),
                    Spacing::Log => (min.ln() + u * (max.ln() - min.ln())).exp(),
                }
            })
            .collect()
    }

    /// The value at unit coordinate u in [0, 1) for random, LHS and Sobol sampling.
    pub fn at_unit(&self, u: f64) -> f64 {
        if let Some(v) = &self.values {
            return v[((u * v.len() as f64) as usize).min(v.len() - 1)];
        }
        let (min, max) = (self.min.unwrap_or(0.0), self.max.unwrap_or(0.0));
        match self.spacing {
            Spacing::Linear => min + u * (max - min),
            Spacing::Log => (min.ln() + u * (max.ln() - min.ln())).exp(),
        }
    }

    /// (min, max) of the values the axis can take.
    pub fn range(&self) -> (f64, f64) {
        match &self.values {
            Some(v) => v
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                    (a.min(x), b.max(x))
                }),
            None => (self.min.unwrap_or(0.0), self.max.unwrap_or(0.0)),
        }
    }
}

/// Deep-merge `overrides` into `base`.
fn merge(base: &mut toml::Table, overrides: &toml::Table) {
    for (k, v) in overrides {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// Line (1-based) of the `index`-th `[[name]]` header in `text`.
fn array_entry_line(text: &str, name: &str, index: usize) -> Option<usize> {
    let header = format!("[[{name}]]");
    text.lines()
        .enumerate()
        .filter(|(_, l)| l.trim() == header)
        .nth(index)
        .map(|(i, _)| i + 1)
}

/// Line of `key` inside the `index`-th `[[name]]` entry (or the entry's header).
pub fn locate_in_entry(text: &str, name: &str, index: usize, key: &str) -> Option<usize> {
    let start = array_entry_line(text, name, index)?;
    for (i, line) in text.lines().enumerate().skip(start) {
        let l = line.trim();
        if l.starts_with('[') {
            break;
        }
        if l.split_once('=').is_some_and(|(k, _)| k.trim() == key) {
            return Some(i + 1);
        }
    }
    Some(start)
}

/// The base scenario of a sweep-like config (`base`, relative to the config at `path`; None:
/// the defaults) with the `[scenario]` overrides merged in, validated, its paths resolved:
/// (scenario, the base file's text, the problems found). An unreadable or malformed base is
/// an error at once; `base_key` names the key that gave the base (e.g. `sweep.base`).
pub fn load_base(
    text: &str,
    path: &Path,
    base_key: &str,
    base_file: Option<&Path>,
    overrides: Option<&toml::Table>,
) -> Result<(Scenario, String, Vec<InputError>), InputErrors> {
    let file_name = path.display().to_string();
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut errors = Vec::new();
    let err_at = |line: Option<usize>, key: &str, message: String| InputError {
        file: file_name.clone(),
        line,
        column: line.map(|_| 1),
        key: Some(key.to_string()),
        message,
    };
    // The base scenario, with the overrides.
    let (mut table, base_text, base_name) = match base_file {
        Some(b) => {
            let base_path = dir.join(b);
            let base_name = base_path.display().to_string();
            let t = std::fs::read_to_string(&base_path).map_err(|e| {
                let line = locate_key(text, base_key).map(|(l, _)| l);
                InputErrors(vec![err_at(
                    line,
                    base_key,
                    format!("cannot read the base scenario {base_name}: {e}"),
                )])
            })?;
            let table: toml::Table =
                toml::from_str(&t).map_err(|e| toml_error(&e, &t, &base_name))?;
            (table, t, base_name)
        }
        None => (toml::Table::new(), String::new(), file_name.clone()),
    };
    if let Some(o) = overrides {
        merge(&mut table, o);
    }
    let mut base: Scenario = match Scenario::deserialize(toml::Value::Table(table)) {
        Ok(s) => s,
        Err(e) => {
            // Locate the offending key among the overrides or in the base file.
            let message = e.message().trim().to_string();
            return Err(InputErrors(vec![InputError {
                file: file_name.clone(),
                line: None,
                column: None,
                key: Some("scenario".into()),
                message: format!(
                    "{message} (in the [scenario] overrides or the base scenario {base_name})"
                ),
            }]));
        }
    };
    for mut e in base.validate("", &file_name) {
        let key = e.key.clone().unwrap_or_default();
        let in_overrides = locate_key(text, &format!("scenario.{key}"));
        match in_overrides.filter(|_| text.contains("[scenario")) {
            Some((line, column)) => {
                e.line = Some(line);
                e.column = Some(column);
                e.key = Some(format!("scenario.{key}"));
            }
            None => {
                e.file = base_name.clone();
                let (line, column) = locate_key(&base_text, &key).unzip();
                e.line = line;
                e.column = column;
            }
        }
        errors.push(e);
    }
    let base_dir = match base_file {
        Some(b) => dir
            .join(b)
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default(),
        None => dir.to_path_buf(),
    };
    base.resolve_paths(&base_dir);

    Ok((base, base_text, errors))
}

/// The problems of a list of `[[dispersions]]` entries of the config `text` (named `file_name`).
pub fn validate_dispersions(
    text: &str,
    file_name: &str,
    dispersions: &[Dispersion],
) -> Vec<InputError> {
    let mut errors = Vec::new();
    let err_at = |line: Option<usize>, key: &str, message: String| InputError {
        file: file_name.to_string(),
        line,
        column: line.map(|_| 1),
        key: Some(key.to_string()),
        message,
    };
    for (i, d) in dispersions.iter().enumerate() {
        let at = |key: &str| locate_in_entry(text, "dispersions", i, key);
        let key = |k: &str| format!("dispersions[{i}].{k}");
        if params::find(&d.parameter).is_none() {
            errors.push(err_at(
                at("parameter"),
                &key("parameter"),
                format!(
                    "unknown parameter `{}`; expected one of: {}",
                    d.parameter,
                    params::all_paths()
                ),
            ));
        }
        match d.distribution {
            Distribution::Normal => match d.std {
                Some(sd) if sd.is_finite() && sd >= 0.0 => {}
                Some(sd) => errors.push(err_at(
                    at("std"),
                    &key("std"),
                    format!("expected a spread std >= 0, got {sd}"),
                )),
                None => errors.push(err_at(
                    at("distribution"),
                    &key("std"),
                    "a normal dispersion needs `std`".into(),
                )),
            },
            Distribution::Uniform => match (d.min, d.max) {
                (Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() && lo <= hi => {}
                (Some(lo), Some(hi)) => errors.push(err_at(
                    at("max"),
                    &key("max"),
                    format!("expected min <= max (a non-negative spread), got {lo} and {hi}"),
                )),
                _ => errors.push(err_at(
                    at("distribution"),
                    &key("min"),
                    "a uniform dispersion needs `min` and `max`".into(),
                )),
            },
        }
        if let Some([lo, hi]) = d.bounds {
            if lo >= hi || lo.is_nan() || hi.is_nan() {
                errors.push(err_at(
                    at("bounds"),
                    &key("bounds"),
                    format!("expected bounds [low, high] with low < high, got [{lo}, {hi}]"),
                ));
            }
        }
    }
    errors
}

impl SweepConfig {
    /// Load and validate a sweep file. `metrics` lists the metric columns a heatmap may name.
    pub fn load(
        path: &Path,
        metrics: &dyn Fn(&Scenario) -> Result<Vec<String>, InputErrors>,
    ) -> Result<SweepConfig, InputErrors> {
        let file_name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| {
            InputErrors(vec![InputError {
                file: file_name.clone(),
                line: None,
                column: None,
                key: None,
                message: format!("cannot read the sweep file: {e}"),
            }])
        })?;
        Self::from_text(&text, path, metrics)
    }

    pub fn from_text(
        text: &str,
        path: &Path,
        metrics: &dyn Fn(&Scenario) -> Result<Vec<String>, InputErrors>,
    ) -> Result<SweepConfig, InputErrors> {
        let file_name = path.display().to_string();
        let table: toml::Table =
            toml::from_str(text).map_err(|e| toml_error(&e, text, &file_name))?;
        let plain_scenario = !table.contains_key("sweep");
        let file: SweepFile = if !plain_scenario {
            toml::from_str(text).map_err(|e| toml_error(&e, text, &file_name))?
        } else {
            // A plain scenario file: the sweep of its controllers, one instance each.
            SweepFile {
                sweep: SweepSection {
                    name: None,
                    base: path.file_name().map(PathBuf::from),
                    controllers: None,
                    sampling: Sampling::Grid,
                    samples: None,
                    replicates: 1,
                    seed: 0,
                    chunk_size: default_chunk(),
                },
                scenario: None,
                axes: Vec::new(),
                dispersions: Vec::new(),
                heatmaps: Vec::new(),
                scatter: Vec::new(),
            }
        };
        let mut errors = Vec::new();
        let err_at = |line: Option<usize>, key: &str, message: String| InputError {
            file: file_name.clone(),
            line,
            column: line.map(|_| 1),
            key: Some(key.to_string()),
            message,
        };

        // The base scenario, with the overrides.
        let (base, base_text) = match load_base(
            text,
            path,
            "sweep.base",
            file.sweep.base.as_deref(),
            file.scenario.as_ref(),
        ) {
            Ok((base, base_text, e)) => {
                errors.extend(e);
                (base, base_text)
            }
            Err(e) => return Err(e),
        };

        let s = &file.sweep;
        let line = |key: &str| locate_key(text, key).map(|(l, _)| l);
        let controllers = s
            .controllers
            .clone()
            .unwrap_or_else(|| base.run.controllers.clone());
        if controllers.is_empty() {
            errors.push(err_at(
                line("sweep.controllers"),
                "sweep.controllers",
                "expected at least one controller".into(),
            ));
        }
        if s.replicates == 0 {
            errors.push(err_at(
                line("sweep.replicates"),
                "sweep.replicates",
                "expected at least 1 replicate".into(),
            ));
        }
        if s.chunk_size == 0 {
            errors.push(err_at(
                line("sweep.chunk_size"),
                "sweep.chunk_size",
                "expected a chunk size of at least 1".into(),
            ));
        }
        if let Some(n) = s.samples {
            if n > MAX_SAMPLES {
                errors.push(err_at(
                    line("sweep.samples"),
                    "sweep.samples",
                    format!("expected at most {MAX_SAMPLES} samples"),
                ));
            }
        }
        if s.replicates > MAX_SAMPLES {
            errors.push(err_at(
                line("sweep.replicates"),
                "sweep.replicates",
                format!("expected at most {MAX_SAMPLES} replicates"),
            ));
        }
        match s.sampling {
            Sampling::Grid => {
                if s.samples.is_some() {
                    errors.push(err_at(line("sweep.samples"), "sweep.samples", "grid sampling takes its size from the axes; remove `samples` or choose random, lhs or sobol".into()));
                }
            }
            _ => {
                if s.samples.unwrap_or(0) == 0 {
                    errors.push(err_at(
                        line("sweep.samples"),
                        "sweep.samples",
                        "expected a number of samples >= 1 for random, lhs and sobol sampling"
                            .into(),
                    ));
                }
                if s.sampling == Sampling::Sobol && file.axes.len() > sobol::MAX_DIMENSIONS {
                    errors.push(err_at(
                        line("sweep.sampling"),
                        "sweep.sampling",
                        format!("sobol supports at most {} axes", sobol::MAX_DIMENSIONS),
                    ));
                }
            }
        }
        let mut swept: Vec<&str> = Vec::new();
        for (i, a) in file.axes.iter().enumerate() {
            let at = |key: &str| locate_in_entry(text, "axes", i, key);
            let key = |k: &str| format!("axes[{i}].{k}");
            if params::find(&a.parameter).is_none() {
                errors.push(err_at(
                    at("parameter"),
                    &key("parameter"),
                    format!(
                        "unknown parameter `{}`; expected one of: {}",
                        a.parameter,
                        params::all_paths()
                    ),
                ));
            }
            if swept.contains(&a.parameter.as_str()) {
                errors.push(err_at(
                    at("parameter"),
                    &key("parameter"),
                    format!("parameter `{}` has two axes", a.parameter),
                ));
            }
            swept.push(&a.parameter);
            match &a.values {
                Some(v) => {
                    if v.is_empty() {
                        errors.push(err_at(
                            at("values"),
                            &key("values"),
                            "expected at least one value: an axis with no samples".into(),
                        ));
                    }
                    if v.iter().any(|x| !x.is_finite()) {
                        errors.push(err_at(
                            at("values"),
                            &key("values"),
                            "expected finite values".into(),
                        ));
                    }
                    if a.min.is_some() || a.max.is_some() || a.count.is_some() {
                        errors.push(err_at(
                            at("values"),
                            &key("values"),
                            "give either `values` or `min`, `max` (and `count`), not both".into(),
                        ));
                    }
                    if a.spacing == Spacing::Log && v.iter().any(|&x| x <= 0.0) {
                        errors.push(err_at(
                            at("spacing"),
                            &key("spacing"),
                            "log spacing needs positive values".into(),
                        ));
                    }
                }
                None => {
                    match (a.min, a.max) {
                        (Some(lo), Some(hi)) => {
                            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                                errors.push(err_at(
                                    at("max"),
                                    &key("max"),
                                    format!(
                                        "expected finite min < max, got min = {lo}, max = {hi}"
                                    ),
                                ));
                            }
                            if a.spacing == Spacing::Log && lo <= 0.0 {
                                errors.push(err_at(
                                    at("min"),
                                    &key("min"),
                                    format!("log spacing needs min > 0, got {lo}"),
                                ));
                            }
                        }
                        _ => errors.push(err_at(
                            at("parameter"),
                            &key("min"),
                            "expected `values`, or `min` and `max`".into(),
                        )),
                    }
                    if a.count.is_some_and(|c| c > MAX_AXIS_VALUES) {
                        errors.push(err_at(
                            at("count"),
                            &key("count"),
                            format!("expected at most {MAX_AXIS_VALUES} values on one axis"),
                        ));
                    }
                    if s.sampling == Sampling::Grid && a.count.unwrap_or(0) == 0 {
                        errors.push(err_at(
                            at("count"),
                            &key("count"),
                            "a grid axis needs count >= 1: an axis with no samples".into(),
                        ));
                    }
                }
            }
        }
        errors.extend(validate_dispersions(text, &file_name, &file.dispersions));
        let metric_names = match metrics(&base) {
            Ok(m) => m,
            Err(e) => {
                errors.extend(e.0);
                Vec::new()
            }
        };
        let dispersed: Vec<&str> = file
            .dispersions
            .iter()
            .map(|d| d.parameter.as_str())
            .collect();
        for (i, h) in file.heatmaps.iter().enumerate() {
            let at = |key: &str| locate_in_entry(text, "heatmaps", i, key);
            let key = |k: &str| format!("heatmaps[{i}].{k}");
            for (k, v) in [("x", &h.x), ("y", &h.y)] {
                if !swept.contains(&v.as_str()) && !dispersed.contains(&v.as_str()) {
                    errors.push(err_at(
                        at(k),
                        &key(k),
                        format!(
                            "`{v}` is not an axis or dispersion of this sweep; expected one of: {}",
                            swept
                                .iter()
                                .chain(&dispersed)
                                .copied()
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    ));
                }
            }
            if !metric_names.is_empty() && !metric_names.contains(&h.metric) {
                errors.push(err_at(
                    at("metric"),
                    &key("metric"),
                    format!(
                        "unknown metric `{}`; expected one of: {}",
                        h.metric,
                        metric_names.join(", ")
                    ),
                ));
            }
            if h.bins == Some(0) {
                errors.push(err_at(
                    at("bins"),
                    &key("bins"),
                    "expected at least 1 bin".into(),
                ));
            }
            errors.extend(super::figures::validate_compare(
                h,
                &controllers,
                &|k: &str, m: String| err_at(at(k), &key(k), m),
            ));
        }
        let scatter_columns: Vec<String> = if metric_names.is_empty() {
            Vec::new()
        } else {
            metric_names
                .iter()
                .cloned()
                .chain(swept.iter().chain(&dispersed).map(|s| s.to_string()))
                .collect()
        };
        for (i, sc) in file.scatter.iter().enumerate() {
            let at = |key: &str| locate_in_entry(text, "scatter", i, key);
            let key = |k: &str| format!("scatter[{i}].{k}");
            errors.extend(super::figures::validate_scatter(
                sc,
                &scatter_columns,
                &|k: &str, m: String| err_at(at(k), &key(k), m),
            ));
        }
        if errors.is_empty() {
            let points: f64 = if s.sampling == Sampling::Grid {
                file.axes
                    .iter()
                    .map(|a| {
                        a.values
                            .as_ref()
                            .map_or(a.count.unwrap_or(1), |v| v.len() as u64)
                            as f64
                    })
                    .product()
            } else {
                s.samples.unwrap_or(0) as f64
            };
            let total = points * s.replicates as f64 * controllers.len() as f64;
            if total > MAX_INSTANCES as f64 {
                errors.push(err_at(
                    line("sweep.sampling"),
                    "sweep",
                    format!(
                        "the sweep has {total:.3e} instances; expected at most {MAX_INSTANCES:.0e}"
                    ),
                ));
            }
        }
        if !errors.is_empty() {
            return Err(InputErrors(errors));
        }
        let stem = path
            .file_stem()
            .map_or("sweep".into(), |x| x.to_string_lossy().into_owned());
        // A plain scenario swept gets its own folder name, apart from `ffsweep run`'s outputs.
        let name = s.name.clone().unwrap_or_else(|| {
            if plain_scenario {
                format!("{stem}_sweep")
            } else {
                stem
            }
        });
        Ok(SweepConfig {
            name,
            base,
            controllers,
            text: text.to_string(),
            base_text,
            path: path.to_path_buf(),
            file,
        })
    }

    /// Number of design points.
    pub fn points(&self) -> u64 {
        match self.file.sweep.sampling {
            Sampling::Grid => self
                .file
                .axes
                .iter()
                .map(|a| a.grid_values().len() as u64)
                .product(),
            _ => self.file.sweep.samples.unwrap_or(0),
        }
    }

    /// Number of instances: points x replicates x controllers.
    pub fn instances(&self) -> u64 {
        self.points() * self.file.sweep.replicates * self.controllers.len() as u64
    }
}
