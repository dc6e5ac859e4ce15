//! Sweep configs (TOML): a base scenario, overrides, axes over parameters, Monte Carlo
//! dispersions and the heatmaps to draw. Everything is validated before anything runs, and
//! every problem of the file is reported at once with its line.
//!
//! ```toml
//! [sweep]
//! name = "impedance_map"
//! base = "paper.toml"          # a scenario file, relative to this one (default: every default)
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
//! facet = "approach.speed"     # optional: a row of panels per value (or bin) of a third one
//! slice = { "target.mass" = 500.0 }   # optional: only the rows where grid axes take these values
//! scale = "auto"               # auto | linear | log (auto: log past two decades)
//! cell_values = true           # print the values (default: up to 12 x 12 cells per panel)
//! compare = "difference"       # optional: one panel, the second controller minus the first
//! controllers = ["model_based", "prismatic"]   # (or "ratio"); see `figures`
//!
//! [[scatter]]                  # one metric against another over every instance
//! x = "peak_torque_joint2_Nm"
//! y = "peak_base_rate_degps"
//! color = "controller"         # or a parameter or metric
//! pareto = true                # ring the Pareto-efficient instances
//! ```
//!
//! The base scenario and its overrides ([`load_base`]) and the dispersions
//! ([`validate_dispersions`]) are checked by functions of their own, which the design-study
//! configs (`crate::study::config`) share.

use super::params;
use super::sobol;
use crate::error::{locate_key, parse_toml, toml_error, InputError, InputErrors};
use crate::inputs::{check_output_name, name_from_stem, names_urdf, resolve_urdf, Source};
use crate::sim::scenario::{ControllerKind, Scenario, MAX_STEPS};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Largest number of design points of random, LHS and Sobol sampling, and of replicates (the
/// Latin hypercube keeps one permutation of the points per axis).
pub const MAX_SAMPLES: u64 = 100_000_000;
/// Largest number of values of one grid axis.
pub const MAX_AXIS_VALUES: u64 = 10_000_000;
/// Largest number of instances of one sweep.
pub const MAX_INSTANCES: u64 = 1_000_000_000_000;
/// Largest number of instances of one chunk (the rows of a chunk are held in memory).
pub const MAX_CHUNK_SIZE: u64 = 1_000_000;
/// Largest number of bins per heatmap axis.
pub const MAX_HEATMAP_BINS: usize = 1000;
/// Largest number of cells of one heatmap panel.
pub const MAX_HEATMAP_CELLS: u64 = 1_000_000;
/// Bins per axis of a heatmap that names none (where the sampling is not a grid).
pub const DEFAULT_BINS: usize = 16;
/// Panels of a facet that is not a grid axis and names no `facet_bins`.
pub const DEFAULT_FACET_BINS: usize = 4;
/// Largest number of panels of one heatmap.
pub const MAX_HEATMAP_PANELS: usize = 64;
/// Largest number of cells per panel with their values printed by default (and per axis).
pub const CELL_VALUES_UP_TO: usize = 12;
/// Largest number of instance-steps of one sweep (about 12 days at 1e8 instance-steps/s).
pub const MAX_TOTAL_STEPS: f64 = 1e14;
/// Largest number of entries of the Latin hypercube's permutations (design points x axes;
/// 4 bytes each).
pub const MAX_LHS_ENTRIES: u64 = 250_000_000;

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
    /// The share of a cell's runs (those that stopped early included) where the metric, a
    /// boolean or a number, is true or not 0: e.g. the captured fraction.
    Share,
}

impl Aggregate {
    pub fn name(self) -> &'static str {
        match self {
            Aggregate::Mean => "mean",
            Aggregate::Max => "max",
            Aggregate::P95 => "p95",
            Aggregate::Share => "share",
        }
    }
}

/// A heatmap's condition on its rows (`where`): a boolean column (`captured`, `not captured`)
/// or a comparison of a column with a number (`peak_contact_force_N < 5`).
#[derive(Clone, Debug, PartialEq)]
pub struct Condition {
    pub column: String,
    /// `<`, `<=`, `>`, `>=`, `==`, `!=`; a bare column is `!= 0`, `not column` is `== 0`.
    pub op: &'static str,
    pub value: f64,
}

impl Condition {
    /// Parse `where` (Err says what is expected).
    pub fn parse(text: &str) -> Result<Condition, String> {
        let t = text.trim();
        for op in ["<=", ">=", "==", "!=", "<", ">"] {
            if let Some((c, v)) = t.split_once(op) {
                let value: f64 = v.trim().parse().map_err(|_| {
                    format!(
                        "expected a number after `{op}` in `{t}`, got `{}`",
                        v.trim()
                    )
                })?;
                if !value.is_finite() {
                    return Err(format!("expected a finite number after `{op}` in `{t}`"));
                }
                return Ok(Condition {
                    column: c.trim().to_string(),
                    op,
                    value,
                });
            }
        }
        let (column, op) = match t.strip_prefix("not ") {
            Some(c) => (c.trim(), "=="),
            None => (t, "!="),
        };
        if column.is_empty() || column.contains(char::is_whitespace) {
            return Err(format!(
                "expected a column (e.g. `captured`), `not COLUMN` or `COLUMN < NUMBER` (<, <=, >, >=, ==, !=), got `{t}`"
            ));
        }
        Ok(Condition {
            column: column.to_string(),
            op,
            value: 0.0,
        })
    }

    /// Whether a row whose column holds `x` meets it (NaN never does).
    pub fn holds(&self, x: f64) -> bool {
        match self.op {
            "<" => x < self.value,
            "<=" => x <= self.value,
            ">" => x > self.value,
            ">=" => x >= self.value,
            "==" => x == self.value,
            _ => !x.is_nan() && x != self.value,
        }
    }

    /// Parse `text` and check that its column is among `known` (None: any column goes),
    /// the message of a problem saying what is expected and the closest known column.
    pub fn check(text: &str, known: Option<&[String]>) -> Result<Condition, String> {
        let c = Condition::parse(text)?;
        match known {
            Some(columns) if !columns.contains(&c.column) => Err(format!(
                "unknown column `{}` in the condition{}; expected a metric or a parameter of this sweep",
                c.column,
                crate::error::did_you_mean(&c.column, columns.iter().map(String::as_str))
                    .map_or(String::new(), |m| format!(" (did you mean `{m}`?)"))
            )),
            _ => Ok(c),
        }
    }

    /// The part of a figure's file name that says the condition, e.g. `__where_captured`,
    /// `__where_peak_contact_force_N_lt_5`.
    pub fn file_suffix(&self) -> String {
        format!("__where_{}", self.describe())
            .replace("<=", "le")
            .replace(">=", "ge")
            .replace("==", "eq")
            .replace("!=", "ne")
            .replace('<', "lt")
            .replace('>', "gt")
    }

    /// In words, for a title: `captured`, `not captured`, `peak_contact_force_N < 5`.
    pub fn describe(&self) -> String {
        match (self.op, self.value == 0.0) {
            ("!=", true) => self.column.clone(),
            ("==", true) => format!("not {}", self.column),
            (op, _) => format!("{} {op} {}", self.column, self.value),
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
    pub scatter: Vec<ScatterConfig>,
    #[serde(default)]
    pub designs: Vec<ControllerDesign>,
}

/// The replicates of a design point (or of a study's candidate): random draws only, or the
/// extremes of the dispersions first (see [`super::design::replicate_levels`]), then random draws.
#[derive(Clone, Copy, Debug, Default, serde::Deserialize, serde::Serialize, PartialEq, Eq)]
pub enum ReplicateDesign {
    #[default]
    #[serde(rename = "random")]
    Random,
    #[serde(rename = "corners+random")]
    CornersRandom,
}

impl ReplicateDesign {
    pub fn is_random(&self) -> bool {
        *self == ReplicateDesign::Random
    }
}

/// Where a normal dispersion without bounds has its extremes by default [standard deviations].
pub fn default_corner_sigmas() -> f64 {
    2.0
}

pub fn is_default_corner_sigmas(x: &f64) -> bool {
    *x == default_corner_sigmas()
}

/// What is wrong with a replicate design of `replicates` replicates over `dispersions`
/// dispersions and its `corner_sigmas` (a sweep's or a study's): (key, message) pairs, the key
/// within the file's section.
pub fn replicate_design_problems(
    design: ReplicateDesign,
    corner_sigmas: f64,
    dispersions: usize,
    replicates: u64,
) -> Vec<(&'static str, String)> {
    let mut problems = Vec::new();
    let d = dispersions as u64;
    if design == ReplicateDesign::CornersRandom {
        if d == 0 {
            problems.push((
                "replicate_design",
                "\"corners+random\" needs at least one [[dispersions]] entry".into(),
            ));
        } else if replicates < 2 * d {
            problems.push((
                "replicate_design",
                format!(
                    "\"corners+random\" with {d} dispersions needs at least {} replicates (each dispersion's two extremes), got {replicates}",
                    2 * d
                ),
            ));
        }
    }
    if !(corner_sigmas.is_finite() && corner_sigmas > 0.0) {
        problems.push((
            "corner_sigmas",
            format!("expected a positive number of standard deviations, got {corner_sigmas}"),
        ));
    }
    problems
}

/// One controller's own parameter values (`[[designs]]`), e.g. its tuned design from
/// `ffsweep optimize`: set on every instance of that controller before the axes and the
/// dispersions apply (no axis may sweep them; a dispersion disperses around them), so that
/// each controller runs the sweep with its own design.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerDesign {
    pub controller: ControllerKind,
    /// Dotted parameter path (a phase by index or by name) -> value, in the parameter's unit.
    pub values: std::collections::BTreeMap<String, f64>,
}

impl ControllerDesign {
    /// The parameters it sets, with their values (validated: every path is a parameter).
    pub fn parameters(&self) -> impl Iterator<Item = (&'static params::Parameter, f64)> + '_ {
        self.values
            .iter()
            .filter_map(|(path, &v)| params::find(path).map(|p| (p, v)))
    }

    /// `scenario` with this design's values set.
    pub fn applied_to(&self, scenario: &Scenario) -> Scenario {
        let mut s = scenario.clone();
        for (p, v) in self.parameters() {
            (p.set)(&mut s, v);
        }
        s
    }
}

/// `base` as `controller` runs it: with its entry of `designs` applied, if it has one.
pub fn designed_scenario(
    designs: &[ControllerDesign],
    controller: ControllerKind,
    base: &Scenario,
) -> Scenario {
    match designs.iter().find(|d| d.controller == controller) {
        Some(d) => d.applied_to(base),
        None => base.clone(),
    }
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
    /// How each design point's replicates are drawn.
    #[serde(default, skip_serializing_if = "ReplicateDesign::is_random")]
    pub replicate_design: ReplicateDesign,
    /// Where a normal dispersion without bounds has its extremes in a corners design [std].
    #[serde(
        default = "default_corner_sigmas",
        skip_serializing_if = "is_default_corner_sigmas"
    )]
    pub corner_sigmas: f64,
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
    /// Compare two controllers per cell instead of drawing each (drawn by `sweep::figures`).
    pub compare: Option<Compare>,
    /// The two controllers compared (default: the sweep's first two).
    pub controllers: Option<Vec<ControllerKind>>,
    /// One row of panels (or, for a comparison, one panel) per value of this parameter (a
    /// grid axis) or per bin of its range (otherwise), all on one colour scale.
    pub facet: Option<String>,
    /// Panels of a facet that is not a grid axis: equal bins of its range (default
    /// [`DEFAULT_FACET_BINS`]).
    pub facet_bins: Option<usize>,
    /// Only the instances where these grid axes take these values, e.g.
    /// `slice = { "approach.speed" = 5.0e-3 }` (a dotted key without quotes works too).
    pub slice: Option<toml::Table>,
    /// The colour scale: `auto` (default: log where every value is positive and they span
    /// more than two decades), `linear` or `log`.
    #[serde(default)]
    pub scale: crate::output::heatmap::ColorScale,
    /// Print each cell's value in it (default: where a panel has at most
    /// [`CELL_VALUES_UP_TO`] cells per axis).
    pub cell_values: Option<bool>,
    /// Only the rows that meet this condition ([`Condition`]), e.g. `where = "captured"`.
    #[serde(rename = "where")]
    pub condition: Option<String>,
    /// One colour scale for every panel (`shared`, the default) or one per facet value
    /// (`per_facet`: each row of panels its own scale and bar).
    #[serde(default)]
    pub facet_scale: FacetScale,
}

/// How the panels of a faceted heatmap share their colour scale.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FacetScale {
    #[default]
    Shared,
    PerFacet,
}

impl HeatmapConfig {
    /// The parsed `where` (validated with the config).
    pub fn condition(&self) -> Option<Condition> {
        self.condition
            .as_deref()
            .and_then(|t| Condition::parse(t).ok())
    }
}

impl HeatmapConfig {
    /// The `slice` entries as (dotted parameter path, value), in order; the keys of nested
    /// tables are joined with dots. Err names an entry that is not a number.
    pub fn slice_entries(&self) -> Result<Vec<(String, f64)>, String> {
        fn walk(
            table: &toml::Table,
            prefix: &str,
            out: &mut Vec<(String, f64)>,
        ) -> Result<(), String> {
            for (k, v) in table {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                match v {
                    toml::Value::Table(t) => walk(t, &path, out)?,
                    toml::Value::Float(x) => out.push((path, *x)),
                    toml::Value::Integer(i) => out.push((path, *i as f64)),
                    other => {
                        return Err(format!(
                            "`{path}`: expected a number, got {}",
                            other.type_str()
                        ))
                    }
                }
            }
            Ok(())
        }
        let mut out = Vec::new();
        if let Some(t) = &self.slice {
            walk(t, "", &mut out)?;
        }
        Ok(out)
    }
}

/// How a comparison heatmap compares its two controllers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Compare {
    Difference,
    Ratio,
}

/// One `[[scatter]]` entry.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ScatterConfig {
    pub x: String,
    pub y: String,
    /// "controller" (default) or a parameter or metric.
    pub color: Option<String>,
    #[serde(default = "yes")]
    pub pareto: bool,
    #[serde(default)]
    pub x_log: bool,
    #[serde(default)]
    pub y_log: bool,
    /// Only the instances that meet this condition, as a heatmap's `where`.
    #[serde(rename = "where")]
    pub condition: Option<String>,
}

impl ScatterConfig {
    /// The parsed `where` (validated with the config).
    pub fn condition(&self) -> Option<Condition> {
        self.condition
            .as_deref()
            .and_then(|t| Condition::parse(t).ok())
    }
}

fn yes() -> bool {
    true
}

/// Problems of the comparison settings of heatmap `i`.
pub fn validate_compare(
    h: &HeatmapConfig,
    controllers: &[ControllerKind],
    err: &dyn Fn(&str, String) -> InputError,
) -> Vec<InputError> {
    let mut errors = Vec::new();
    match (&h.compare, &h.controllers) {
        (None, Some(_)) => errors.push(err(
            "controllers",
            "`controllers` picks the two controllers of a comparison: add `compare`".into(),
        )),
        (Some(_), Some(pair)) => {
            if pair.len() != 2 || pair[0] == pair[1] {
                errors.push(err(
                    "controllers",
                    "expected two different controllers, e.g. [\"model_based\", \"prismatic\"]"
                        .into(),
                ));
            } else if let Some(c) = pair.iter().find(|c| !controllers.contains(c)) {
                errors.push(err(
                    "controllers",
                    format!("controller `{}` is not in this sweep", c.name()),
                ));
            }
        }
        (Some(_), None) if controllers.len() < 2 => errors.push(err(
            "compare",
            "a comparison needs two controllers in sweep.controllers".into(),
        )),
        _ => {}
    }
    errors
}

/// The file name of heatmap `h`.
pub fn heatmap_file(h: &HeatmapConfig) -> String {
    let compare = match h.compare {
        None => "",
        Some(Compare::Difference) => "__difference",
        Some(Compare::Ratio) => "__ratio",
    };
    let facet = h
        .facet
        .as_ref()
        .map_or(String::new(), |f| format!("__by_{f}"));
    let slice: String = h
        .slice_entries()
        .unwrap_or_default()
        .iter()
        .map(|(p, v)| format!("__at_{p}={v}"))
        .collect();
    let scale = match h.scale {
        crate::output::heatmap::ColorScale::Auto => "",
        crate::output::heatmap::ColorScale::Linear => "__linear",
        crate::output::heatmap::ColorScale::Log => "__log",
    };
    let condition = h.condition().map_or(String::new(), |c| c.file_suffix());
    format!(
        "{}__{}_vs_{}__{}{facet}{slice}{condition}{compare}{scale}.png",
        h.metric,
        h.y,
        h.x,
        h.aggregate.name()
    )
    .replace(['/', ' '], "_")
}

/// The file name of scatter plot `s`.
pub fn scatter_file(s: &ScatterConfig) -> String {
    let condition = s.condition().map_or(String::new(), |c| c.file_suffix());
    format!(
        "{}_vs_{}__by_{}{condition}.png",
        s.y,
        s.x,
        s.color.as_deref().unwrap_or("controller")
    )
    .replace(['/', ' '], "_")
}

/// Problems of scatter entry `s`, given the columns it may name.
pub fn validate_scatter(
    s: &ScatterConfig,
    columns: &[String],
    err: &dyn Fn(&str, String) -> InputError,
) -> Vec<InputError> {
    let mut errors = Vec::new();
    let known = |v: &str| columns.is_empty() || columns.iter().any(|c| c == v);
    for (key, v) in [
        ("x", Some(&s.x)),
        ("y", Some(&s.y)),
        ("color", s.color.as_ref()),
    ] {
        let Some(v) = v else { continue };
        if key == "color" && v == "controller" {
            continue;
        }
        if !known(v) {
            errors.push(err(
                key,
                format!(
                    "unknown column `{v}`; expected a metric or a parameter of this sweep: {}",
                    columns.join(", ")
                ),
            ));
        }
    }
    if let Some(w) = &s.condition {
        let known = (!columns.is_empty()).then_some(columns);
        if let Err(m) = Condition::check(w, known) {
            errors.push(err("where", m));
        }
    }
    errors
}

/// The facet panels of heatmap `h` of sweep `file`: one per value of a grid axis, else its
/// `facet_bins`; 1 without a facet.
pub fn facet_count(file: &SweepFile, h: &HeatmapConfig) -> usize {
    let Some(f) = &h.facet else { return 1 };
    match file
        .axes
        .iter()
        .find(|a| &a.parameter == f && file.sweep.sampling == Sampling::Grid)
    {
        Some(a) => a
            .values
            .as_ref()
            .map_or(a.count.unwrap_or(1) as usize, Vec::len),
        None => h.facet_bins.unwrap_or(DEFAULT_FACET_BINS),
    }
    .max(1)
}

/// Whether two parameter values are the same grid value (to 1e-9 relative).
pub fn same_value(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-300)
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
    /// Where `robot.urdf` was named (for errors about the robot model).
    pub urdf_source: Source,
    /// Revolute joints of the robot model (0 where the model was not read).
    pub n_revolute: usize,
    /// What is legal but probably not meant (a swept parameter that a controller of the
    /// sweep cannot feel), to tell the user once.
    pub warnings: Vec<String>,
}

/// Values at least this far apart (largest / smallest) may be taken as geometric.
pub const GEOMETRIC_MIN_SPAN: f64 = 10.0;
/// How far a ratio of consecutive values may stray from their common ratio (a factor) for
/// the values to count as geometric: the 1-2-5 series passes, 1, 2, 3, ... does not.
pub const GEOMETRIC_TOLERANCE: f64 = 1.25;

/// The common ratio of `values` (in any order) where they are geometric: at least three
/// distinct positive finite values spanning a factor of [`GEOMETRIC_MIN_SPAN`] or more, each
/// consecutive ratio within a factor [`GEOMETRIC_TOLERANCE`] of the common one (the span's
/// (n-1)-th root). None otherwise.
pub fn geometric_ratio(values: &[f64]) -> Option<f64> {
    let mut v: Vec<f64> = values.to_vec();
    if v.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return None;
    }
    v.sort_by(f64::total_cmp);
    v.dedup();
    let (lo, hi) = (*v.first()?, *v.last()?);
    if v.len() < 3 || hi / lo < GEOMETRIC_MIN_SPAN {
        return None;
    }
    let common = (hi / lo).powf(1.0 / (v.len() - 1) as f64);
    v.windows(2)
        .all(|w| {
            let r = w[1] / w[0] / common;
            (1.0 / GEOMETRIC_TOLERANCE..=GEOMETRIC_TOLERANCE).contains(&r)
        })
        .then_some(common)
}

/// A ratio as a message shows it: three significant digits.
fn compact_ratio(r: f64) -> String {
    let digits = (2 - r.log10().floor() as i32).max(0) as usize;
    format!("{r:.digits$}")
}

/// `errors` without those about an entry (`axes[1]`, ...) that already has one of the first
/// `structural` errors (a dropped key makes misleading follow-on errors).
fn drop_follow_on(errors: Vec<InputError>, structural: usize) -> Vec<InputError> {
    let entry = |e: &InputError| -> Option<String> {
        let key = e.key.as_deref()?;
        let end = key.find(']')?;
        Some(key[..=end].to_string())
    };
    let broken: Vec<String> = errors[..structural].iter().filter_map(entry).collect();
    errors
        .into_iter()
        .enumerate()
        .filter(|(i, e)| *i < structural || entry(e).is_none_or(|k| !broken.contains(&k)))
        .map(|(_, e)| e)
        .collect()
}

/// A scenario with every value written out, as TOML (what `ffsweep show` prints).
pub fn resolved_toml(s: &Scenario) -> String {
    toml::to_string(s)
        .unwrap_or_else(|e| format!("# the scenario cannot be written as TOML: {e}\n"))
}

/// Integration steps of a scenario, as a real number (no overflow for absurd durations).
pub fn steps_f64(s: &Scenario) -> f64 {
    s.duration() / s.integrator.dt
}

/// The range of values dispersion `d` can give around nominal values in `nominal` (the
/// parameter's range over the axes): its bounds where it has them, else the nominal range plus
/// the draw's range (mean +- 6 std for a normal).
fn dispersion_reach(d: &Dispersion, nominal: (f64, f64)) -> Option<(f64, f64)> {
    if let Some([lo, hi]) = d.bounds {
        return Some((lo, hi));
    }
    let (a, b) = match d.distribution {
        Distribution::Normal => {
            let sd = d.std?;
            (d.mean - 6.0 * sd, d.mean + 6.0 * sd)
        }
        Distribution::Uniform => (d.min?, d.max?),
    };
    let corners = [nominal.0, nominal.1].into_iter().flat_map(|n| {
        [a, b].map(|draw| {
            if d.relative {
                n * (1.0 + draw)
            } else {
                n + draw
            }
        })
    });
    let (lo, hi) = corners.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
        (l.min(x), h.max(x))
    });
    Some((lo, hi))
}

/// The steps of the longest instance a sweep (or a study) can make: the parameters that set
/// the duration and the time step at their extremes over `axes` (a sweep's axes, a study's
/// boxes) and `dispersions`.
pub fn longest_steps(base: &Scenario, axes: &[Axis], dispersions: &[Dispersion]) -> f64 {
    let range = |path: &str| -> Option<(f64, f64)> {
        let p = params::find(path)?;
        let v = (p.get)(base);
        let mut r = match axes.iter().find(|a| a.parameter == path) {
            Some(a) => a.range(),
            None => (v, v),
        };
        if let Some(d) = dispersions.iter().find(|d| d.parameter == path) {
            if let Some((lo, hi)) = dispersion_reach(d, r) {
                r = (r.0.min(lo), r.1.max(hi));
            }
        }
        Some(r)
    };
    let mut s = base.clone();
    // Longest: the largest gap, overshoot and hold time, the slowest approach, the finest step.
    for (path, largest) in [
        ("approach.gap", true),
        ("approach.overshoot", true),
        ("approach.hold_time", true),
        ("approach.speed", false),
        ("integrator.dt", false),
    ] {
        if let (Some((lo, hi)), Some(p)) = (range(path), params::find(path)) {
            let domain_lo = if p.domain == params::Domain::Finite {
                lo
            } else {
                lo.max(f64::MIN_POSITIVE)
            };
            (p.set)(&mut s, if largest { hi } else { domain_lo });
        }
    }
    steps_f64(&s)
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

/// What the sweep needs to know of its robot model while it is checked.
#[derive(Clone, Debug, Default)]
pub struct ModelFacts {
    /// Revolute joints of the model.
    pub n_revolute: usize,
    /// The metric columns a heatmap may name.
    pub metrics: Vec<String>,
    /// The model itself, whose mass properties fill those the base scenario leaves open.
    pub model: Option<std::sync::Arc<crate::model::RobotModel>>,
}

/// How a sweep config learns about its robot model: called with the base scenario and where
/// its `robot.urdf` was named.
pub type ModelProbe<'a> = &'a dyn Fn(&Scenario, &Source) -> Result<ModelFacts, InputErrors>;

/// The base scenario of a config, as [`load_base`] read it.
#[derive(Clone, Debug)]
pub struct BaseScenario {
    /// The base scenario with the overrides applied, its paths resolved.
    pub scenario: Scenario,
    /// The base file's text (empty where the config names none: the defaults).
    pub text: String,
    /// The base file as errors name it (the config's name where there is none).
    pub file: String,
    /// Where `robot.urdf` was named.
    pub urdf_source: Source,
}

/// The base scenario of a sweep-like config at `path` with text `text`: the scenario file
/// `base_file` (relative to the config; None: the defaults) given by key `base_key` (e.g.
/// `sweep.base`), with the config's `[scenario]` overrides merged in where `with_overrides`.
/// The base file and the overrides are each checked against the scenario's keys in their own
/// file, so an error names the file and line where it is written; every problem found is
/// pushed to `errors`. None where no scenario could be made (an unreadable base, a syntax
/// error, a value of the wrong type): the caller reports `errors`.
pub fn load_base(
    text: &str,
    path: &Path,
    base_key: &str,
    base_file: Option<&Path>,
    with_overrides: bool,
    errors: &mut Vec<InputError>,
) -> Option<BaseScenario> {
    let file_name = path.display().to_string();
    let dir = path.parent().unwrap_or(Path::new("."));
    let err_at = |line: Option<usize>, key: &str, message: String| InputError {
        file: file_name.clone(),
        line,
        column: line.map(|_| 1),
        key: Some(key.to_string()),
        message,
    };
    // The base scenario and the overrides, each checked against the scenario's keys in
    // its own file, so an error names the file and line where it is written.
    let (base_table, base_text, base_name) = match base_file {
        Some(b) => {
            let base_path = dir.join(b);
            let base_name = base_path.display().to_string();
            let t = match std::fs::read_to_string(&base_path) {
                Ok(t) => t,
                Err(e) => {
                    let line = locate_key(text, base_key).map(|(l, _)| l);
                    let mut all = std::mem::take(errors);
                    all.push(err_at(
                        line,
                        base_key,
                        format!("cannot read the base scenario {base_name}: {e}"),
                    ));
                    *errors = all;
                    return None;
                }
            };
            let parsed = match parse_toml::<Scenario>(&t, &base_name, None) {
                Ok(p) => p,
                Err(e) => {
                    errors.extend(e.0);
                    return None;
                }
            };
            errors.extend(parsed.errors);
            (parsed.table, t, base_name)
        }
        None => (toml::Table::new(), String::new(), file_name.clone()),
    };
    let mut table = base_table.clone();
    let mut overrides = toml::Table::new();
    if with_overrides {
        let parsed = match parse_toml::<Scenario>(text, &file_name, Some("scenario")) {
            Ok(p) => p,
            Err(e) => {
                errors.extend(e.0);
                return None;
            }
        };
        errors.extend(parsed.errors);
        overrides = parsed.table;
        merge(&mut table, &overrides);
    }
    let mut base: Scenario = match Scenario::deserialize(toml::Value::Table(table)) {
        Ok(s) => s,
        Err(e) => {
            errors.push(InputError {
                file: file_name.clone(),
                line: None,
                column: None,
                key: Some("scenario".into()),
                message: format!(
                    "{} (in the [scenario] overrides or the base scenario {base_name})",
                    e.message().trim()
                ),
            });
            return None;
        }
    };
    let mut problems = base.validate("", &file_name);
    if problems.is_empty() {
        problems = base.unintended("", &file_name);
    }
    for mut e in problems {
        let key = e.key.clone().unwrap_or_default();
        let in_overrides = locate_key(text, &format!("scenario.{key}"));
        match in_overrides.filter(|_| with_overrides && text.contains("[scenario")) {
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
    // Where robot.urdf was named: the overrides, the base scenario, or nowhere (the
    // built-in arm).
    let urdf_source = if names_urdf(&overrides) {
        Source {
            file: file_name.clone(),
            line: locate_key(text, "scenario.robot.urdf").map(|(l, _)| l),
            key: "scenario.robot.urdf".into(),
        }
    } else {
        Source {
            file: base_name.clone(),
            line: locate_key(&base_text, "robot.urdf").map(|(l, _)| l),
            key: "robot.urdf".into(),
        }
    };
    if names_urdf(&overrides) {
        // A path in the overrides is relative to the sweep file.
        base.resolve_paths(dir);
    } else {
        resolve_urdf(&mut base, &base_dir, names_urdf(&base_table));
    }
    Some(BaseScenario {
        scenario: base,
        text: base_text,
        file: base_name,
        urdf_source,
    })
}

/// The registry's parameter `name`, given at line `at` under key `key` of `file`: None with an
/// error where the registry does not know it; errors where it names a joint the robot model
/// (`facts`) lacks or a phase of the schedule the base scenario lacks.
pub fn known_parameter(
    name: &str,
    facts: Option<&ModelFacts>,
    base: &Scenario,
    file: &str,
    at: Option<usize>,
    key: &str,
    errors: &mut Vec<InputError>,
) -> Option<&'static params::Parameter> {
    let Some(p) = params::find(name) else {
        errors.push(InputError {
            file: file.to_string(),
            line: at,
            column: at.map(|_| 1),
            key: Some(key.to_string()),
            message: match crate::error::did_you_mean(name, params::all().map(|p| p.path)) {
                Some(m) => {
                    let family = m.split('.').next().unwrap_or(m);
                    let kin: Vec<&str> = params::all()
                        .map(|p| p.path)
                        .filter(|p| p.split('.').next() == Some(family))
                        .collect();
                    format!(
                        "unknown parameter `{name}`; did you mean `{m}`? (the `{family}` parameters: {})",
                        kin.join(", ")
                    )
                }
                None => format!(
                    "unknown parameter `{name}`; expected one of: {}",
                    params::all_paths()
                ),
            },
        });
        return None;
    };
    errors.extend(joint_error(p, facts, file, at, key));
    errors.extend(phase_error(p, base, file, at, key));
    Some(p)
}

/// The error of a parameter that names a joint the robot model does not have (None where the
/// model is unknown or has it).
pub fn joint_error(
    p: &params::Parameter,
    facts: Option<&ModelFacts>,
    file: &str,
    at: Option<usize>,
    key: &str,
) -> Option<InputError> {
    let (k, f) = (params::joint_index(p.path)?, facts?);
    (k > f.n_revolute).then(|| InputError {
        file: file.to_string(),
        line: at,
        column: at.map(|_| 1),
        key: Some(key.to_string()),
        message: format!(
            "`{}` names joint {k}, but the robot model has {} revolute joints",
            p.path, f.n_revolute
        ),
    })
}

/// The error for a `schedule[K].*` parameter where the base scenario has no phase K.
pub fn phase_error(
    p: &params::Parameter,
    base: &Scenario,
    file: &str,
    at: Option<usize>,
    key: &str,
) -> Option<InputError> {
    let k = params::phase_index(p.path)?;
    (k >= base.schedule.len()).then(|| InputError {
        file: file.to_string(),
        line: at,
        column: at.map(|_| 1),
        key: Some(key.to_string()),
        message: format!(
            "`{}` names phase {k} of the schedule (counted from 0), but the base scenario has {} phases",
            p.path,
            base.schedule.len()
        ),
    })
}

/// Check the `[[dispersions]]` entries of the config `text` (named `file_name`): known
/// parameters, each dispersed once, finite spreads and bounds, and the values a dispersion can
/// give (around the base scenario's value, or over the range of `axes` where one sweeps the
/// same parameter) inside the parameter's domain; a joint angle against the model in `facts`.
/// Pushes every problem to `errors`; returns the dispersed parameters.
pub fn validate_dispersions<'a>(
    text: &str,
    file_name: &str,
    dispersions: &'a [Dispersion],
    axes: &[Axis],
    base: &Scenario,
    facts: Option<&ModelFacts>,
    errors: &mut Vec<InputError>,
) -> Vec<&'a str> {
    let err_at = |line: Option<usize>, key: &str, message: String| InputError {
        file: file_name.to_string(),
        line,
        column: line.map(|_| 1),
        key: Some(key.to_string()),
        message,
    };
    let mut dispersed: Vec<&'a str> = Vec::new();
    for (i, d) in dispersions.iter().enumerate() {
        let at = |key: &str| locate_in_entry(text, "dispersions", i, key);
        let key = |k: &str| format!("dispersions[{i}].{k}");
        let parameter = known_parameter(
            &d.parameter,
            facts,
            base,
            file_name,
            at("parameter"),
            &key("parameter"),
            errors,
        );
        if dispersed.contains(&d.parameter.as_str()) {
            errors.push(err_at(
                at("parameter"),
                &key("parameter"),
                format!("parameter `{}` has two dispersions", d.parameter),
            ));
        }
        dispersed.push(&d.parameter);
        let mut finite = true;
        for (k, v) in [
            ("mean", Some(d.mean)),
            ("std", d.std),
            ("min", d.min),
            ("max", d.max),
        ] {
            if let Some(x) = v.filter(|x| !x.is_finite()) {
                finite = false;
                errors.push(err_at(
                    at(k),
                    &key(k),
                    format!("expected a finite number, got {x}"),
                ));
            }
        }
        match d.distribution {
            Distribution::Normal => match d.std {
                Some(sd) if sd.is_finite() && sd >= 0.0 => {}
                Some(sd) if sd.is_finite() => errors.push(err_at(
                    at("std"),
                    &key("std"),
                    format!("expected a spread std >= 0, got {sd}"),
                )),
                Some(_) => {}
                None => errors.push(err_at(
                    at("distribution"),
                    &key("std"),
                    "a normal dispersion needs `std`".into(),
                )),
            },
            Distribution::Uniform => match (d.min, d.max) {
                (Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() && lo <= hi => {}
                (Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() => errors.push(err_at(
                    at("max"),
                    &key("max"),
                    format!("expected min <= max (a non-negative spread), got {lo} and {hi}"),
                )),
                (Some(_), Some(_)) => {}
                _ => errors.push(err_at(
                    at("distribution"),
                    &key("min"),
                    "a uniform dispersion needs `min` and `max`".into(),
                )),
            },
        }
        if let Some([lo, hi]) = d.bounds {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                finite = false;
                errors.push(err_at(
                    at("bounds"),
                    &key("bounds"),
                    format!("expected finite bounds [low, high] with low < high, got [{lo}, {hi}]"),
                ));
            }
        }
        // The values the dispersion can give, against the parameter's domain.
        if let (Some(p), true) = (parameter, finite) {
            let nominal = match axes.iter().find(|a| a.parameter == d.parameter) {
                Some(a) => a.range(),
                None => {
                    let v = (p.get)(base);
                    (v, v)
                }
            };
            if !nominal.0.is_finite() || !nominal.1.is_finite() {
                errors.push(err_at(
                    at("parameter"),
                    &key("parameter"),
                    format!("`{}` has no value in the base scenario to disperse around: set it in the scenario", p.path),
                ));
            } else if let Some((lo, hi)) = dispersion_reach(d, nominal) {
                if !p.domain.contains(lo) || !p.domain.contains(hi) {
                    let (k, how) = if d.bounds.is_some() {
                        ("bounds", "its bounds are".to_string())
                    } else {
                        (
                            if d.distribution == Distribution::Normal {
                                "std"
                            } else {
                                "min"
                            },
                            format!(
                                "it can reach [{lo:e}, {hi:e}]{}",
                                if d.distribution == Distribution::Normal {
                                    " (mean +- 6 std)"
                                } else {
                                    ""
                                }
                            ),
                        )
                    };
                    errors.push(err_at(
                        at(k),
                        &key(k),
                        format!(
                            "`{}` must be {}, but {how}{}; give `bounds` inside that range",
                            p.path,
                            p.domain.describe(),
                            if d.bounds.is_some() {
                                format!(" [{lo:e}, {hi:e}]")
                            } else {
                                String::new()
                            }
                        ),
                    ));
                }
            }
        }
    }
    dispersed
}

impl SweepConfig {
    /// Validate a sweep file's text: every problem of the file at once (unknown keys, wrong
    /// types, bad ranges, values outside a parameter's domain, limits), each naming the file,
    /// the line and the key. All but one check: the instance-steps in all are estimated from
    /// the instances themselves, which the design makes from this config, so that check is
    /// [`SweepConfig::from_text`]'s (in `sweep::load`), which runs this first.
    pub(super) fn validate_text(
        text: &str,
        path: &Path,
        model: ModelProbe,
    ) -> Result<SweepConfig, InputErrors> {
        let file_name = path.display().to_string();
        let root: toml::Table =
            toml::from_str(text).map_err(|e| toml_error(&e, text, &file_name))?;
        let plain_scenario = !root.contains_key("sweep");
        let mut errors = Vec::new();
        let mut file = parse_sweep_file(text, path, &file_name, plain_scenario, &mut errors)?;
        // Errors of the file's structure; an entry that had one gets no further checks.
        let parse_errors = errors.len();

        let Some(BaseScenario {
            scenario: mut base,
            text: base_text,
            urdf_source,
            ..
        }) = load_base(
            text,
            path,
            "sweep.base",
            file.sweep.base.as_deref(),
            !plain_scenario,
            &mut errors,
        )
        else {
            return Err(InputErrors(errors));
        };

        // Phases named by name are addressed by their index from here on.
        for a in &mut file.axes {
            params::name_phases(&mut a.parameter, &base);
        }
        for d in &mut file.dispersions {
            params::name_phases(&mut d.parameter, &base);
        }
        name_design_phases(&mut file.designs, &base, text, &file_name, &mut errors);
        let t = SweepText {
            file_name: &file_name,
            text,
        };
        let controllers = check_sweep_section(&t, &file, &base, &mut errors);
        let facts = match model(&base, &urdf_source) {
            Ok(m) => Some(m),
            Err(e) => {
                errors.extend(e.0);
                None
            }
        };
        // The URDF's mass properties where the scenario leaves them open, so that they are
        // nominal values like any other (relative dispersions, the resolved scenario).
        if let Some(m) = facts.as_ref().and_then(|f| f.model.as_ref()) {
            crate::sim::robot::fill_from_model(&mut base.robot, m);
        }
        let swept = check_axes(&t, &file, &base, &facts, &mut errors);
        check_designs(
            text,
            &file_name,
            &file.designs,
            &base,
            facts.as_ref(),
            &controllers,
            (&swept, "an axis"),
            &mut errors,
        );
        let dispersed = validate_dispersions(
            text,
            &file_name,
            &file.dispersions,
            &file.axes,
            &base,
            facts.as_ref(),
            &mut errors,
        );
        check_velocity_forms(&t, &file, &base, &mut errors);
        let metric_names = facts
            .as_ref()
            .map(|f| f.metrics.clone())
            .unwrap_or_default();
        check_heatmaps(
            &t,
            &file,
            &controllers,
            &swept,
            &dispersed,
            &metric_names,
            &mut errors,
        );
        check_scatters(&t, &file, &swept, &dispersed, &metric_names, &mut errors);
        check_size(&t, &file, &base, &controllers, &mut errors);
        if !errors.is_empty() {
            return Err(InputErrors(drop_follow_on(errors, parse_errors)));
        }
        let (warnings, geometric) = sweep_warnings(&file, &root, &controllers, &swept, &dispersed);
        for i in geometric {
            file.axes[i].spacing = Spacing::Log;
        }
        let s = &file.sweep;
        // A plain scenario swept gets its own folder name, apart from `ffsweep run`'s outputs.
        let name = s.name.clone().unwrap_or_else(|| {
            let stem = name_from_stem(path, "sweep");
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
            urdf_source,
            n_revolute: facts.map_or(0, |f| f.n_revolute),
            warnings,
            file,
        })
    }

    /// The base scenario as the sweep resolved it (overrides applied, every default written
    /// out), as TOML.
    pub fn resolved_base_toml(&self) -> String {
        format!(
            "# The base scenario of sweep `{}` as it ran: overrides applied, every value written out.\n# Scenario hash {} (also in runs.parquet's metadata).\n\n{}",
            self.name,
            self.scenario_hash(),
            resolved_toml(&self.base)
        )
    }

    /// The FNV-1a hash of the resolved base scenario's TOML, as 16 hex digits.
    pub fn scenario_hash(&self) -> String {
        format!(
            "{:016x}",
            crate::hash::fnv1a(&[resolved_toml(&self.base).as_bytes()])
        )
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

/// Where a check of a sweep file points: the file's name, and its text to find a key's line.
struct SweepText<'a> {
    file_name: &'a str,
    text: &'a str,
}

impl SweepText<'_> {
    /// An error of `key`, at `line` where known.
    fn err_at(&self, line: Option<usize>, key: &str, message: String) -> InputError {
        InputError {
            file: self.file_name.to_string(),
            line,
            column: line.map(|_| 1),
            key: Some(key.to_string()),
            message,
        }
    }

    /// The line of the dotted key `key`, where the file has it.
    fn line(&self, key: &str) -> Option<usize> {
        locate_key(self.text, key).map(|(l, _)| l)
    }
}

/// The sweep file's structure (unknown keys and wrong types into `errors`; Err where nothing
/// could be read), or, for a plain scenario file, the sweep of its controllers, one instance
/// each.
fn parse_sweep_file(
    text: &str,
    path: &Path,
    file_name: &str,
    plain_scenario: bool,
    errors: &mut Vec<InputError>,
) -> Result<SweepFile, InputErrors> {
    Ok(if !plain_scenario {
        let parsed = parse_toml::<SweepFile>(text, file_name, None)?;
        errors.extend(parsed.errors);
        match parsed.value {
            Some(f) => f,
            None => return Err(InputErrors(std::mem::take(errors))),
        }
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
                replicate_design: ReplicateDesign::Random,
                corner_sigmas: default_corner_sigmas(),
            },
            scenario: None,
            axes: Vec::new(),
            dispersions: Vec::new(),
            heatmaps: Vec::new(),
            scatter: Vec::new(),
            designs: Vec::new(),
        }
    })
}

/// The checks of `[sweep]`: its name, the controllers (the base scenario's where it names
/// none), replicates, chunk size, samples and sampling. Returns the controllers.
fn check_sweep_section(
    t: &SweepText,
    file: &SweepFile,
    base: &Scenario,
    errors: &mut Vec<InputError>,
) -> Vec<ControllerKind> {
    let s = &file.sweep;
    if let Some(name) = &s.name {
        if let Err(message) = check_output_name(name) {
            errors.push(t.err_at(t.line("sweep.name"), "sweep.name", message));
        }
    }
    let controllers = s
        .controllers
        .clone()
        .unwrap_or_else(|| base.run.controllers.clone());
    if controllers.is_empty() {
        errors.push(t.err_at(
            t.line("sweep.controllers"),
            "sweep.controllers",
            "expected at least one controller".into(),
        ));
    }
    for (i, c) in controllers.iter().enumerate() {
        if controllers[..i].contains(c) {
            errors.push(t.err_at(
                t.line("sweep.controllers"),
                "sweep.controllers",
                format!("controller `{}` is listed twice", c.name()),
            ));
        }
    }
    if s.replicates == 0 {
        errors.push(t.err_at(
            t.line("sweep.replicates"),
            "sweep.replicates",
            "expected at least 1 replicate".into(),
        ));
    }
    if s.chunk_size == 0 || s.chunk_size > MAX_CHUNK_SIZE {
        errors.push(t.err_at(
            t.line("sweep.chunk_size"),
            "sweep.chunk_size",
            format!(
                "expected a chunk size from 1 to {MAX_CHUNK_SIZE} instances, got {}",
                s.chunk_size
            ),
        ));
    }
    if let Some(n) = s.samples {
        if n > MAX_SAMPLES {
            errors.push(t.err_at(
                t.line("sweep.samples"),
                "sweep.samples",
                format!("expected at most {MAX_SAMPLES} samples, got {n}"),
            ));
        }
    }
    if s.replicates > MAX_SAMPLES {
        errors.push(t.err_at(
            t.line("sweep.replicates"),
            "sweep.replicates",
            format!(
                "expected at most {MAX_SAMPLES} replicates, got {}",
                s.replicates
            ),
        ));
    }
    for (key, message) in replicate_design_problems(
        s.replicate_design,
        s.corner_sigmas,
        file.dispersions.len(),
        s.replicates,
    ) {
        let key = format!("sweep.{key}");
        errors.push(t.err_at(t.line(&key), &key, message));
    }
    match s.sampling {
        Sampling::Grid => {
            if s.samples.is_some() {
                errors.push(t.err_at(t.line("sweep.samples"), "sweep.samples", "grid sampling takes its size from the axes; remove `samples` or choose random, lhs or sobol".into()));
            }
        }
        _ => {
            if s.samples.unwrap_or(0) == 0 {
                errors.push(t.err_at(
                    t.line("sweep.samples"),
                    "sweep.samples",
                    "expected a number of samples >= 1 for random, lhs and sobol sampling".into(),
                ));
            }
            if s.sampling == Sampling::Sobol && file.axes.len() > sobol::MAX_DIMENSIONS {
                errors.push(t.err_at(
                    t.line("sweep.sampling"),
                    "sweep.sampling",
                    format!("sobol supports at most {} axes", sobol::MAX_DIMENSIONS),
                ));
            }
        }
    }
    controllers
}

/// The checks of `[[axes]]`: each a known parameter, swept once, by values or a range inside
/// its domain. Returns the swept parameters, in order.
/// The phases that `[[designs]]` keys name by name, addressed by index (an error where two
/// keys of a design name the same parameter).
pub fn name_design_phases(
    designs: &mut [ControllerDesign],
    base: &Scenario,
    text: &str,
    file_name: &str,
    errors: &mut Vec<InputError>,
) {
    for (i, d) in designs.iter_mut().enumerate() {
        let mut by_index = std::collections::BTreeMap::new();
        for (mut path, v) in std::mem::take(&mut d.values) {
            let written = path.clone();
            params::name_phases(&mut path, base);
            if by_index.insert(path.clone(), v).is_some() {
                let at = locate_in_entry(text, "designs", i, "values");
                errors.push(InputError {
                    file: file_name.to_string(),
                    line: at,
                    column: at.map(|_| 1),
                    key: Some(format!("designs[{i}].values")),
                    message: format!(
                        "`{written}` and another key name the same parameter `{path}`"
                    ),
                });
            }
        }
        d.values = by_index;
    }
}

/// The checks of `[[designs]]` (of a sweep, or a study with `what` naming its own varied
/// parameters: "an axis", "a factor"): each names one of the `controllers`, once; each key is
/// a sweepable parameter that is not among `varied`, its value finite and in its domain.
#[allow(clippy::too_many_arguments)]
pub fn check_designs(
    text: &str,
    file_name: &str,
    designs: &[ControllerDesign],
    base: &Scenario,
    facts: Option<&ModelFacts>,
    controllers: &[ControllerKind],
    (varied, what): (&[&str], &str),
    errors: &mut Vec<InputError>,
) {
    let t = SweepText { file_name, text };
    for (i, d) in designs.iter().enumerate() {
        let key = |k: &str| format!("designs[{i}].{k}");
        let at = |k: &str| locate_in_entry(t.text, "designs", i, k);
        if !controllers.contains(&d.controller) {
            errors.push(t.err_at(
                at("controller"),
                &key("controller"),
                format!(
                    "`{}` is not one of the sweep's controllers ({}): add it to sweep.controllers or drop this design",
                    d.controller.name(),
                    controllers.iter().map(|c| c.name()).collect::<Vec<_>>().join(", ")
                ),
            ));
        }
        if designs[..i].iter().any(|e| e.controller == d.controller) {
            errors.push(t.err_at(
                at("controller"),
                &key("controller"),
                format!(
                    "controller `{}` has two designs; give each controller one `[[designs]]` entry",
                    d.controller.name()
                ),
            ));
        }
        if d.values.is_empty() {
            errors.push(t.err_at(
                at("values"),
                &key("values"),
                "expected at least one parameter value, e.g. values = { \"slider.stiffness\" = 10.0 }".into(),
            ));
        }
        for (path, &v) in &d.values {
            let Some(p) = known_parameter(
                path,
                facts,
                base,
                t.file_name,
                at("values"),
                &key("values"),
                errors,
            ) else {
                continue;
            };
            if varied.contains(&path.as_str()) {
                errors.push(t.err_at(
                    at("values"),
                    &key("values"),
                    format!("`{path}` is varied by {what}; a design may not also set it"),
                ));
            }
            if !v.is_finite() || !p.domain.contains(v) {
                errors.push(t.err_at(
                    at("values"),
                    &key("values"),
                    format!("`{path}` must be {}, got {v}", p.domain.describe()),
                ));
            }
        }
    }
}

fn check_axes<'a>(
    t: &SweepText,
    file: &'a SweepFile,
    base: &Scenario,
    facts: &Option<ModelFacts>,
    errors: &mut Vec<InputError>,
) -> Vec<&'a str> {
    let s = &file.sweep;
    let mut swept: Vec<&str> = Vec::new();
    for (i, a) in file.axes.iter().enumerate() {
        let at = |key: &str| locate_in_entry(t.text, "axes", i, key);
        let key = |k: &str| format!("axes[{i}].{k}");
        let parameter = known_parameter(
            &a.parameter,
            facts.as_ref(),
            base,
            t.file_name,
            at("parameter"),
            &key("parameter"),
            errors,
        );
        if swept.contains(&a.parameter.as_str()) {
            errors.push(t.err_at(
                at("parameter"),
                &key("parameter"),
                format!("parameter `{}` has two axes", a.parameter),
            ));
        }
        swept.push(&a.parameter);
        let domain_check = |errors: &mut Vec<InputError>, k: &str, x: f64| {
            if let Some(p) = parameter {
                if x.is_finite() && !p.domain.contains(x) {
                    errors.push(t.err_at(
                        at(k),
                        &key(k),
                        format!("`{}` must be {}, got {x}", p.path, p.domain.describe()),
                    ));
                }
            }
        };
        match &a.values {
            Some(v) => {
                if v.is_empty() {
                    errors.push(t.err_at(
                        at("values"),
                        &key("values"),
                        "expected at least one value: an axis with no samples".into(),
                    ));
                }
                if v.iter().any(|x| !x.is_finite()) {
                    errors.push(t.err_at(
                        at("values"),
                        &key("values"),
                        "expected finite values (no nan or inf)".into(),
                    ));
                }
                if let Some(x) = v
                    .iter()
                    .find(|&&x| x.is_finite() && parameter.is_some_and(|p| !p.domain.contains(x)))
                {
                    domain_check(errors, "values", *x);
                }
                let mut sorted: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
                sorted.sort_by(f64::total_cmp);
                if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
                    errors.push(t.err_at(
                        at("values"),
                        &key("values"),
                        format!("the value {} is listed twice", w[0]),
                    ));
                }
                if v.len() as u64 > MAX_AXIS_VALUES {
                    errors.push(t.err_at(
                        at("values"),
                        &key("values"),
                        format!(
                            "expected at most {MAX_AXIS_VALUES} values on one axis, got {}",
                            v.len()
                        ),
                    ));
                }
                if a.min.is_some() || a.max.is_some() || a.count.is_some() {
                    errors.push(t.err_at(
                        at("values"),
                        &key("values"),
                        "give either `values` or `min`, `max` (and `count`), not both".into(),
                    ));
                }
                if a.spacing == Spacing::Log && v.iter().any(|&x| x <= 0.0) {
                    errors.push(t.err_at(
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
                            errors.push(t.err_at(
                                at("max"),
                                &key("max"),
                                format!("expected finite min < max, got min = {lo}, max = {hi}"),
                            ));
                        }
                        if a.spacing == Spacing::Log && lo <= 0.0 {
                            errors.push(t.err_at(
                                at("min"),
                                &key("min"),
                                format!("log spacing needs min > 0, got {lo}"),
                            ));
                        }
                        domain_check(errors, "min", lo);
                        domain_check(errors, "max", hi);
                    }
                    _ => errors.push(t.err_at(
                        at("parameter"),
                        &key("min"),
                        "expected `values`, or `min` and `max`".into(),
                    )),
                }
                if a.count.is_some_and(|c| c > MAX_AXIS_VALUES) {
                    errors.push(t.err_at(
                        at("count"),
                        &key("count"),
                        format!(
                            "expected at most {MAX_AXIS_VALUES} values on one axis, got {}",
                            a.count.unwrap_or(0)
                        ),
                    ));
                }
                if s.sampling == Sampling::Grid && a.count.unwrap_or(0) == 0 {
                    errors.push(t.err_at(
                        at("count"),
                        &key("count"),
                        "a grid axis needs count >= 1: an axis with no samples".into(),
                    ));
                }
            }
        }
    }
    swept
}

/// One velocity varied in two forms (by axes or dispersions) is refused.
fn check_velocity_forms(
    t: &SweepText,
    file: &SweepFile,
    base: &Scenario,
    errors: &mut Vec<InputError>,
) {
    let varied: Vec<(&str, &str, usize)> = file
        .axes
        .iter()
        .enumerate()
        .map(|(i, a)| ("axes", a.parameter.as_str(), i))
        .chain(
            file.dispersions
                .iter()
                .enumerate()
                .map(|(i, d)| ("dispersions", d.parameter.as_str(), i)),
        )
        .collect();
    if let Some(k) = params::mixed_velocity_forms(varied.iter().map(|v| v.1), base) {
        let (table, _, i) = varied[k];
        errors.push(t.err_at(
            locate_in_entry(t.text, table, i, "parameter"),
            &format!("{table}[{i}].parameter"),
            params::MIXED_VELOCITY.into(),
        ));
    }
}

/// The checks of `[[heatmaps]]`: x, y, facet and slice among the swept and dispersed
/// parameters, a known metric, bins, cells and panels within their limits, no two of one file.
fn check_heatmaps(
    t: &SweepText,
    file: &SweepFile,
    controllers: &[ControllerKind],
    swept: &[&str],
    dispersed: &[&str],
    metric_names: &[String],
    errors: &mut Vec<InputError>,
) {
    let s = &file.sweep;
    let mut heatmap_files: Vec<String> = Vec::new();
    for (i, h) in file.heatmaps.iter().enumerate() {
        let at = |key: &str| locate_in_entry(t.text, "heatmaps", i, key);
        let key = |k: &str| format!("heatmaps[{i}].{k}");
        for (k, v) in [("x", &h.x), ("y", &h.y)] {
            if !swept.contains(&v.as_str()) && !dispersed.contains(&v.as_str()) {
                errors.push(t.err_at(
                    at(k),
                    &key(k),
                    format!(
                        "`{v}` is not an axis or dispersion of this sweep; expected one of: {}",
                        swept
                            .iter()
                            .chain(dispersed)
                            .copied()
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
        if h.x == h.y {
            errors.push(t.err_at(
                at("y"),
                &key("y"),
                format!("x and y are both `{}`: a heatmap needs two parameters", h.x),
            ));
        }
        if !metric_names.is_empty() && !metric_names.contains(&h.metric) {
            errors.push(t.err_at(
                at("metric"),
                &key("metric"),
                format!(
                    "unknown metric `{}`; expected one of: {}",
                    h.metric,
                    metric_names.join(", ")
                ),
            ));
        }
        if h.facet_scale == FacetScale::PerFacet && (h.facet.is_none() || h.compare.is_some()) {
            errors.push(t.err_at(
                at("facet_scale"),
                &key("facet_scale"),
                "a colour scale per facet needs `facet` and no `compare` (a comparison draws one panel per facet in a row)".into(),
            ));
        }
        if let Some(w) = &h.condition {
            let columns: Vec<String> = metric_names
                .iter()
                .cloned()
                .chain(swept.iter().chain(dispersed).map(|p| p.to_string()))
                .collect();
            let known = (!metric_names.is_empty()).then_some(columns.as_slice());
            if let Err(message) = Condition::check(w, known) {
                errors.push(t.err_at(at("where"), &key("where"), message));
            }
        }
        match h.bins {
            Some(0) => {
                errors.push(t.err_at(at("bins"), &key("bins"), "expected at least 1 bin".into()))
            }
            Some(b) if b > MAX_HEATMAP_BINS => errors.push(t.err_at(
                at("bins"),
                &key("bins"),
                format!("expected at most {MAX_HEATMAP_BINS} bins per axis, got {b}"),
            )),
            _ => {}
        }
        // Grid axes are drawn one cell per value.
        let cells = |p: &str| -> u64 {
            let grid_axis = file
                .axes
                .iter()
                .find(|a| a.parameter == p && s.sampling == Sampling::Grid);
            match grid_axis {
                Some(a) => a
                    .values
                    .as_ref()
                    .map_or(a.count.unwrap_or(1), |v| v.len() as u64),
                None => h.bins.unwrap_or(DEFAULT_BINS) as u64,
            }
        };
        let (cx, cy) = (cells(&h.x), cells(&h.y));
        let facets = facet_count(file, h) as u64;
        if cx.saturating_mul(cy).saturating_mul(facets) > MAX_HEATMAP_CELLS {
            let per = if facets > 1 {
                format!(" in each of {facets} facet panels")
            } else {
                String::new()
            };
            errors.push(t.err_at(
                at("x"),
                &key("x"),
                format!("the heatmap has {cx} x {cy} cells{per}; expected at most {MAX_HEATMAP_CELLS} in all (fewer grid values or bins)"),
            ));
        }
        errors.extend(validate_compare(h, controllers, &|k: &str, m: String| {
            t.err_at(at(k), &key(k), m)
        }));
        // A facet, a slice: parameters of the sweep other than x and y.
        let grid_axis = |p: &str| {
            file.axes
                .iter()
                .find(|a| a.parameter == p && s.sampling == Sampling::Grid)
        };
        let mut facet_panels = 1;
        if let Some(f) = &h.facet {
            if !swept.contains(&f.as_str()) && !dispersed.contains(&f.as_str()) {
                errors.push(t.err_at(
                    at("facet"),
                    &key("facet"),
                    format!(
                        "`{f}` is not an axis or dispersion of this sweep; expected one of: {}",
                        swept
                            .iter()
                            .chain(dispersed)
                            .copied()
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            } else if f == &h.x || f == &h.y {
                errors.push(t.err_at(
                    at("facet"),
                    &key("facet"),
                    format!(
                        "`{f}` is already the heatmap's x or y; a facet needs a third parameter"
                    ),
                ));
            }
            if grid_axis(f).is_some() && h.facet_bins.is_some() {
                errors.push(t.err_at(
                    at("facet_bins"),
                    &key("facet_bins"),
                    format!("`{f}` is a grid axis: its facet has one panel per value; remove `facet_bins`"),
                ));
            }
            facet_panels = facet_count(file, h);
        } else if h.facet_bins.is_some() {
            errors.push(t.err_at(
                at("facet_bins"),
                &key("facet_bins"),
                "`facet_bins` sets the panels of a facet: add `facet`".into(),
            ));
        }
        if h.facet_bins == Some(0) {
            errors.push(t.err_at(
                at("facet_bins"),
                &key("facet_bins"),
                "expected at least 1 bin".into(),
            ));
        }
        let panels = facet_panels.saturating_mul(if h.compare.is_some() {
            1
        } else {
            controllers.len()
        });
        if panels > MAX_HEATMAP_PANELS {
            errors.push(t.err_at(
                at("facet"),
                &key("facet"),
                format!("the heatmap would have {panels} panels; expected at most {MAX_HEATMAP_PANELS} (a facet with fewer values or bins)"),
            ));
        }
        match h.slice_entries() {
            Err(message) => errors.push(t.err_at(at("slice"), &key("slice"), message)),
            Ok(entries) => {
                for (p, v) in entries {
                    let key_p = format!("slice.{p}");
                    if [&h.x, &h.y].contains(&&p) || h.facet.as_ref() == Some(&p) {
                        errors.push(t.err_at(
                            at("slice"),
                            &key(&key_p),
                            format!("`{p}` is already the heatmap's x, y or facet; a slice fixes another parameter"),
                        ));
                        continue;
                    }
                    match grid_axis(&p) {
                        Some(a) => {
                            let values = a.grid_values();
                            if !values.iter().any(|&g| same_value(g, v)) {
                                errors.push(t.err_at(
                                    at("slice"),
                                    &key(&key_p),
                                    format!(
                                        "{v} is not a value of axis `{p}`; expected one of: {}",
                                        values
                                            .iter()
                                            .map(|g| format!("{g}"))
                                            .collect::<Vec<_>>()
                                            .join(", ")
                                    ),
                                ));
                            }
                        }
                        None if swept.contains(&p.as_str()) || dispersed.contains(&p.as_str()) => {
                            errors.push(t.err_at(
                                at("slice"),
                                &key(&key_p),
                                format!("`{p}` is not an axis of a grid sweep (it is sampled, or dispersed): its values do not repeat, so a slice would be empty; use `facet` to split by it"),
                            ));
                        }
                        None => errors.push(t.err_at(
                            at("slice"),
                            &key(&key_p),
                            format!(
                                "`{p}` is not an axis of this sweep; expected one of: {}",
                                swept.join(", ")
                            ),
                        )),
                    }
                }
            }
        }
        let file = heatmap_file(h);
        if heatmap_files.contains(&file) {
            errors.push(t.err_at(
                at("metric"),
                &key("metric"),
                "the same heatmap is listed twice".into(),
            ));
        }
        heatmap_files.push(file);
    }
}

/// The checks of `[[scatter]]`: known columns, no two of one file.
fn check_scatters(
    t: &SweepText,
    file: &SweepFile,
    swept: &[&str],
    dispersed: &[&str],
    metric_names: &[String],
    errors: &mut Vec<InputError>,
) {
    let scatter_columns: Vec<String> = if metric_names.is_empty() {
        Vec::new()
    } else {
        metric_names
            .iter()
            .cloned()
            .chain(swept.iter().chain(dispersed).map(|s| s.to_string()))
            .collect()
    };
    let mut scatter_files: Vec<String> = Vec::new();
    for (i, sc) in file.scatter.iter().enumerate() {
        let at = |key: &str| locate_in_entry(t.text, "scatter", i, key);
        let key = |k: &str| format!("scatter[{i}].{k}");
        errors.extend(validate_scatter(
            sc,
            &scatter_columns,
            &|k: &str, m: String| t.err_at(at(k), &key(k), m),
        ));
        let file = scatter_file(sc);
        if scatter_files.contains(&file) {
            errors.push(t.err_at(
                at("x"),
                &key("x"),
                "the same scatter plot is listed twice".into(),
            ));
        }
        scatter_files.push(file);
    }
}

/// The size of the sweep as a whole: the Latin hypercube's permutations, the instances, and
/// the steps of its longest instance (the last two only where nothing else is wrong).
fn check_size(
    t: &SweepText,
    file: &SweepFile,
    base: &Scenario,
    controllers: &[ControllerKind],
    errors: &mut Vec<InputError>,
) {
    let s = &file.sweep;
    if s.sampling == Sampling::Lhs
        && s.samples
            .unwrap_or(0)
            .saturating_mul(file.axes.len() as u64)
            > MAX_LHS_ENTRIES
    {
        errors.push(t.err_at(
            t.line("sweep.samples"),
            "sweep.samples",
            format!(
                "a Latin hypercube keeps one permutation of its points per axis: {} points x {} axes is more than {MAX_LHS_ENTRIES} entries (1 GB); use fewer samples, or random or sobol sampling",
                s.samples.unwrap_or(0),
                file.axes.len()
            ),
        ));
    }
    if errors.is_empty() {
        let points: f64 = if s.sampling == Sampling::Grid {
            file.axes
                .iter()
                .map(|a| {
                    a.values
                        .as_ref()
                        .map_or(a.count.unwrap_or(1), |v| v.len() as u64) as f64
                })
                .product()
        } else {
            s.samples.unwrap_or(0) as f64
        };
        let total = points * s.replicates as f64 * controllers.len() as f64;
        if total > MAX_INSTANCES as f64 {
            errors.push(t.err_at(
                t.line("sweep.sampling"),
                "sweep",
                format!(
                    "the sweep has {total:.3e} instances; expected at most {MAX_INSTANCES:.0e}"
                ),
            ));
        }
    }
    if errors.is_empty() {
        // Steps: the longest instance, from the extremes of the parameters that set the
        // duration and the step, and the total.
        let longest = file
            .designs
            .iter()
            .map(|d| longest_steps(&d.applied_to(base), &file.axes, &file.dispersions))
            .fold(longest_steps(base, &file.axes, &file.dispersions), f64::max);
        if longest > MAX_STEPS as f64 {
            errors.push(t.err_at(
                t.line("sweep"),
                "sweep",
                format!(
                    "an instance of this sweep runs up to {longest:.3e} steps (duration / integrator.dt at the extremes of the axes and dispersions); expected at most {MAX_STEPS:.0e} steps per instance"
                ),
            ));
        } else if longest < 1.0 {
            errors.push(t.err_at(
                t.line("sweep"),
                "sweep",
                "an instance of this sweep runs 0 steps (duration shorter than half a time step)".into(),
            ));
        }
    }
}

/// The warnings of a valid sweep file, and the axes whose explicit values are geometric with
/// no spacing written (taken as log-spaced).
fn sweep_warnings(
    file: &SweepFile,
    root: &toml::Table,
    controllers: &[ControllerKind],
    swept: &[&str],
    dispersed: &[&str],
) -> (Vec<String>, Vec<usize>) {
    let mut warnings = Vec::new();
    // Explicit values that are geometric, with no spacing written: a log axis (heatmap
    // cells, the summary), said once so that `spacing = "linear"` can undo it.
    let axis_entries = root.get("axes").and_then(toml::Value::as_array);
    let mut geometric = Vec::new();
    for (i, a) in file.axes.iter().enumerate() {
        let written = axis_entries
            .and_then(|v| v.get(i))
            .and_then(toml::Value::as_table)
            .is_some_and(|t| t.contains_key("spacing"));
        let ratio = a.values.as_deref().and_then(geometric_ratio);
        if let (Some(r), false) = (ratio, written) {
            geometric.push(i);
            warnings.push(format!(
                "the values of axis `{}` (axes[{i}]) are geometric (about x{} apart), so it is taken as spacing = \"log\" (log-spaced heatmap cells); write spacing = \"linear\" to keep it linear",
                a.parameter,
                compact_ratio(r)
            ));
        }
    }
    for p in swept.iter().chain(dispersed.iter()) {
        let (inert, why) = params::inert_under(p);
        let blind: Vec<&str> = controllers
            .iter()
            .filter(|c| inert.contains(c))
            .map(|c| c.name())
            .collect();
        if !blind.is_empty() {
            warnings.push(format!(
                "`{p}` cannot affect controller {}: {why}; its rows of that controller differ only by the other parameters",
                blind.join(" and ")
            ));
        }
    }
    (warnings, geometric)
}
