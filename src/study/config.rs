//! Optimisation and sensitivity configs (TOML). Both name a base scenario and overrides as a
//! sweep does (the same `base` and `[scenario]` keys, loaded by the sweep engine's
//! [`load_base`]), address parameters by the dotted paths of the sweep registry
//! ([`crate::sweep::params`]) and are validated before anything runs, every problem at once,
//! each with its file, line, key and what was expected.
//!
//! An optimisation config:
//!
//! ```toml
//! [optimize]
//! name = "slider_opt"          # results/NAME (default: the file's stem)
//! base = "paper.toml"          # a scenario file, relative to this one
//! controllers = ["prismatic"]  # each controller is optimised on its own (default: the base's)
//! replicates = 4               # dispersion draws per candidate, the same for every candidate
//! seed = 1
//! budget = 200                 # candidate evaluations per controller (whole generations)
//! algorithm = "cmaes"          # cmaes (one objective) | nsga2 (two); default by objectives
//! restarts = "ipop"            # ipop | bipop | none (cmaes)
//! population = 0               # 0: cmaes 4 + 3 ln n, nsga2 40
//! sigma0 = 0.25                # cmaes initial step, in units of the normalised box
//! tol_x = 1e-6                 # cmaes TolX in the normalised box (a run ends, a restart begins)
//! tol_fun = 1e-12              # cmaes TolFun, in the objective's unit
//!
//! [scenario.approach]          # overrides of the base scenario
//! gap = 0.001
//!
//! [[variables]]                # decision variables: a box, linear or log
//! parameter = "slider.stiffness"
//! min = 4.0
//! max = 4000.0
//! spacing = "log"
//! controllers = ["prismatic"]  # which controllers' optimisations it belongs to (default: all)
//! start = 40.0                 # the first run's start (default: the box centre)
//!
//! [[objectives]]               # one (CMA-ES) or two (NSGA-II, a Pareto front); minimised
//! metric = "peak_base_rate_degps"
//! aggregate = "mean"           # over the replicates: mean | median | p95 | max | min
//!
//! [[constraints]]              # metric at_most / at_least / equals a limit
//! metric = "peak_contact_force_N"
//! aggregate = "max"            # the aggregate over the replicates must hold, or:
//! at_most = 1.0
//!
//! [[constraints]]
//! metric = "contact_episodes"  # any metric column, numeric or boolean
//! equals = 1                   # without `aggregate`: per replicate,
//! fraction = 0.9               # on at least this fraction of them (default 1: every one)
//!
//! [[dispersions]]              # as in sweeps: replicate r draws the same for every candidate
//! parameter = "approach.speed"
//! distribution = "normal"
//! std = 0.2
//! relative = true
//! ```
//!
//! A sensitivity config:
//!
//! ```toml
//! [sensitivity]
//! name = "sens"
//! base = "paper.toml"
//! controllers = ["prismatic"]
//! method = "sobol"             # sobol (first-order and total indices) | morris (screening)
//! samples = 256                # sobol: base samples N, N (d + 2) runs; morris: trajectories
//! levels = 4                   # morris grid levels (even)
//! seed = 1
//! resamples = 1000             # bootstrap resamples of the confidence intervals
//! confidence = 0.95
//! chunk_size = 64
//! metrics = ["peak_base_rate_degps", "largest_peak_joint_torque_Nm"]
//!
//! [[factors]]                  # uniform (log-uniform with spacing = "log") on [min, max]
//! parameter = "approach.speed"
//! min = 2.0e-4
//! max = 8.0e-4
//! ```
//!
//! Metrics are the columns of the runs table that are numbers or booleans (a boolean reads as
//! 0 or 1), `largest_peak_joint_torque_Nm` (the largest peak torque over the revolute joints)
//! among them.

use crate::error::{locate_key, parse_toml, InputError, InputErrors};
use crate::inputs::{check_output_name, name_from_stem, Source};
use crate::search::restarts::Restarts;
use crate::sim::scenario::{ControllerKind, Scenario};
use crate::sweep::config::{
    known_parameter, load_base, locate_in_entry, validate_dispersions, Axis, BaseScenario,
    Dispersion, ModelFacts, ModelProbe, Spacing,
};
use crate::sweep::params::{self, Parameter};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Largest evaluation budget per controller and largest number of replicates.
pub const MAX_BUDGET: u64 = 100_000_000;
/// Largest population.
pub const MAX_POPULATION: usize = 1_000_000;
/// Largest initial CMA-ES step, in units of the normalised box.
pub const MAX_SIGMA0: f64 = 1.0;
/// Fewest bootstrap resamples of a sensitivity analysis's confidence intervals.
pub const MIN_RESAMPLES: usize = 10;
/// Fewest base samples (Sobol) or trajectories (Morris): fewer give indices that are noise
/// (one Sobol sample gave S1 = 1.87 with a half-width of 7e-15) or no spread of the effects.
pub const MIN_SOBOL_SAMPLES: u64 = 8;
pub const MIN_MORRIS_TRAJECTORIES: u64 = 2;

/// An aggregate over the replicates of a candidate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Aggregate {
    #[default]
    Mean,
    Median,
    P95,
    Max,
    Min,
}

impl Aggregate {
    pub fn name(self) -> &'static str {
        match self {
            Aggregate::Mean => "mean",
            Aggregate::Median => "median",
            Aggregate::P95 => "p95",
            Aggregate::Max => "max",
            Aggregate::Min => "min",
        }
    }

    /// The aggregate of `values`: NaN for none, and NaN when any value is NaN, whatever the
    /// aggregate (a replicate without a value, e.g. `capture_time_s` of a run that did not
    /// capture, makes its candidate's aggregate unknown, never a pass: the one NaN policy of
    /// [`crate::study::evaluate`]).
    pub fn of(self, values: &[f64]) -> f64 {
        use crate::search::stats::{mean, quantile};
        if values.is_empty() || values.iter().any(|x| x.is_nan()) {
            return f64::NAN;
        }
        match self {
            Aggregate::Mean => mean(values),
            Aggregate::Median => quantile(values, 0.5),
            Aggregate::P95 => quantile(values, 0.95),
            Aggregate::Max => values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            Aggregate::Min => values.iter().copied().fold(f64::INFINITY, f64::min),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Algorithm {
    Cmaes,
    Nsga2,
}

impl Algorithm {
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Cmaes => "cmaes",
            Algorithm::Nsga2 => "nsga2",
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizeFile {
    pub optimize: OptimizeSection,
    #[serde(default)]
    pub scenario: Option<toml::Table>,
    #[serde(default)]
    pub variables: Vec<Variable>,
    #[serde(default)]
    pub objectives: Vec<Objective>,
    #[serde(default)]
    pub constraints: Vec<Constraint>,
    #[serde(default)]
    pub dispersions: Vec<Dispersion>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizeSection {
    pub name: Option<String>,
    pub base: Option<PathBuf>,
    pub controllers: Option<Vec<ControllerKind>>,
    #[serde(default = "one")]
    pub replicates: u64,
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "default_budget")]
    pub budget: u64,
    pub algorithm: Option<Algorithm>,
    #[serde(default)]
    pub restarts: Restarts,
    #[serde(default)]
    pub population: usize,
    #[serde(default = "default_sigma0")]
    pub sigma0: f64,
    #[serde(default = "default_tol_x")]
    pub tol_x: f64,
    #[serde(default = "default_tol_fun")]
    pub tol_fun: f64,
    /// How the replicates' dispersions are drawn ([`ReplicateDesign`]).
    #[serde(default, skip_serializing_if = "ReplicateDesign::is_random")]
    pub replicate_design: ReplicateDesign,
    /// Where a normal dispersion without bounds has its extremes: mean +- this many standard
    /// deviations.
    #[serde(
        default = "default_corner_sigmas",
        skip_serializing_if = "is_default_corner_sigmas"
    )]
    pub corner_sigmas: f64,
}

pub use crate::sweep::config::ReplicateDesign;

use crate::sweep::config::{default_corner_sigmas, is_default_corner_sigmas};

fn one() -> u64 {
    1
}
fn default_budget() -> u64 {
    200
}
fn default_sigma0() -> f64 {
    0.25
}
fn default_tol_x() -> f64 {
    1e-6
}
fn default_tol_fun() -> f64 {
    1e-12
}

/// A decision variable (or a sensitivity factor): a parameter on a box, linear or log.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Variable {
    pub parameter: String,
    pub min: f64,
    pub max: f64,
    #[serde(default)]
    pub spacing: Spacing,
    /// The controllers whose optimisation it belongs to (None: all).
    pub controllers: Option<Vec<ControllerKind>>,
    /// The first run's start (None: the box centre, in the spacing's coordinate).
    pub start: Option<f64>,
}

impl Variable {
    /// The value at unit coordinate `u` in [0, 1], inside [min, max] exactly
    /// ([`box_value`]).
    pub fn at_unit(&self, u: f64) -> f64 {
        box_value(self.min, self.max, self.spacing, u)
    }

    /// The unit coordinate of `value`.
    pub fn to_unit(&self, value: f64) -> f64 {
        match self.spacing {
            Spacing::Linear => (value - self.min) / (self.max - self.min),
            Spacing::Log => (value.ln() - self.min.ln()) / (self.max.ln() - self.min.ln()),
        }
    }

    pub fn applies_to(&self, controller: ControllerKind) -> bool {
        self.controllers
            .as_ref()
            .is_none_or(|c| c.contains(&controller))
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Objective {
    pub metric: String,
    #[serde(default)]
    pub aggregate: Aggregate,
}

impl Objective {
    /// The history column of this objective's value, e.g. `mean_peak_base_rate_degps`.
    pub fn column(&self) -> String {
        format!("{}_{}", self.aggregate.name(), self.metric)
    }
}

/// A constraint limit: a number, or a boolean for `equals` on a boolean metric.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(untagged)]
pub enum Limit {
    Bool(bool),
    Number(f64),
}

impl Limit {
    pub fn value(self) -> f64 {
        match self {
            Limit::Bool(b) => b as u8 as f64,
            Limit::Number(x) => x,
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Constraint {
    pub metric: String,
    /// Aggregate over the replicates that must satisfy the limit (None: per replicate).
    pub aggregate: Option<Aggregate>,
    pub at_most: Option<Limit>,
    pub at_least: Option<Limit>,
    pub equals: Option<Limit>,
    /// Per replicate: the fraction of replicates that must satisfy it (default 1).
    pub fraction: Option<f64>,
}

/// How a constraint compares.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Relation {
    AtMost,
    AtLeast,
    Equals,
}

impl Constraint {
    /// The relation and the limit (validated: exactly one is given).
    pub fn relation(&self) -> (Relation, f64) {
        match (self.at_most, self.at_least, self.equals) {
            (Some(l), _, _) => (Relation::AtMost, l.value()),
            (_, Some(l), _) => (Relation::AtLeast, l.value()),
            (_, _, Some(l)) => (Relation::Equals, l.value()),
            _ => (Relation::AtMost, f64::NAN),
        }
    }

    /// A short description, e.g. `max contact_time_s >= 1.8` or `contact_episodes == 1 on 90 % of replicates`.
    pub fn describe(&self) -> String {
        let (rel, limit) = self.relation();
        let op = match rel {
            Relation::AtMost => "<=",
            Relation::AtLeast => ">=",
            Relation::Equals => "==",
        };
        let limit = match (self.equals, rel) {
            (Some(Limit::Bool(b)), Relation::Equals) => b.to_string(),
            _ => format!("{limit}"),
        };
        match self.aggregate {
            Some(a) => format!("{} {} {op} {limit}", a.name(), self.metric),
            None => {
                let f = self.fraction.unwrap_or(1.0);
                if f >= 1.0 {
                    format!("{} {op} {limit} on every replicate", self.metric)
                } else {
                    format!(
                        "{} {op} {limit} on at least {:.0} % of replicates",
                        self.metric,
                        100.0 * f
                    )
                }
            }
        }
    }

    /// The history column of this constraint's value.
    pub fn column(&self, index: usize) -> String {
        match self.aggregate {
            Some(a) => format!("c{index}_{}_{}", a.name(), self.metric),
            None => format!("c{index}_fraction_{}", self.metric),
        }
    }
}

/// One controller's optimisation: which variables (indices into the config's list) it tunes.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerStudy {
    pub controller: ControllerKind,
    pub variables: Vec<usize>,
}

/// A validated optimisation config.
#[derive(Clone)]
pub struct OptimizeConfig {
    pub file: OptimizeFile,
    pub name: String,
    pub base: Scenario,
    pub algorithm: Algorithm,
    pub studies: Vec<ControllerStudy>,
    pub variable_params: Vec<&'static Parameter>,
    pub dispersion_params: Vec<&'static Parameter>,
    /// The config file's text, as it ran, and the base scenario's.
    pub text: String,
    pub base_text: String,
    pub path: PathBuf,
    /// Where `robot.urdf` was named (for errors about the robot model).
    pub urdf_source: Source,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    #[default]
    Sobol,
    Morris,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Sobol => "sobol",
            Method::Morris => "morris",
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SensitivityFile {
    pub sensitivity: SensitivitySection,
    #[serde(default)]
    pub scenario: Option<toml::Table>,
    #[serde(default)]
    pub factors: Vec<Factor>,
    /// Each controller's own parameter values, as a sweep's `[[designs]]`.
    #[serde(default)]
    pub designs: Vec<crate::sweep::config::ControllerDesign>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SensitivitySection {
    pub name: Option<String>,
    pub base: Option<PathBuf>,
    pub controllers: Option<Vec<ControllerKind>>,
    #[serde(default)]
    pub method: Method,
    pub samples: u64,
    #[serde(default = "default_levels")]
    pub levels: u32,
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "default_resamples")]
    pub resamples: usize,
    #[serde(default = "default_confidence")]
    pub confidence: f64,
    #[serde(default = "default_chunk")]
    pub chunk_size: u64,
    pub metrics: Vec<String>,
    /// What the indices are computed on: the metric itself, its ranks, or its logarithm.
    #[serde(default)]
    pub transform: Transform,
}

/// A transform of a sensitivity analysis's output before its indices are computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Transform {
    /// The metric as it is.
    #[default]
    None,
    /// Its ranks over the runs (1 for the smallest; ties share their mean rank): the indices
    /// of a heavy-tailed metric, robust to its few largest values.
    Rank,
    /// Its natural logarithm (a value <= 0 is left out, as a run that stopped early).
    Log,
}

impl Transform {
    pub fn name(self) -> &'static str {
        match self {
            Transform::None => "none",
            Transform::Rank => "rank",
            Transform::Log => "log",
        }
    }

    /// `values` transformed (NaN stays NaN and is left out of the ranks).
    pub fn apply(self, values: &[f64]) -> Vec<f64> {
        match self {
            Transform::None => values.to_vec(),
            Transform::Log => values
                .iter()
                .map(|&x| if x > 0.0 { x.ln() } else { f64::NAN })
                .collect(),
            Transform::Rank => {
                let mut order: Vec<usize> =
                    (0..values.len()).filter(|&i| !values[i].is_nan()).collect();
                order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
                let mut ranks = vec![f64::NAN; values.len()];
                let mut i = 0;
                while i < order.len() {
                    let mut j = i;
                    while j + 1 < order.len() && values[order[j + 1]] == values[order[i]] {
                        j += 1;
                    }
                    let mean_rank = (i + j) as f64 / 2.0 + 1.0;
                    for &k in &order[i..=j] {
                        ranks[k] = mean_rank;
                    }
                    i = j + 1;
                }
                ranks
            }
        }
    }
}

fn default_levels() -> u32 {
    4
}
fn default_resamples() -> usize {
    1000
}
fn default_confidence() -> f64 {
    0.95
}
fn default_chunk() -> u64 {
    64
}

/// A sensitivity factor: uniform (or log-uniform) on [min, max].
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Factor {
    pub parameter: String,
    pub min: f64,
    pub max: f64,
    #[serde(default)]
    pub spacing: Spacing,
}

impl Factor {
    /// The value at unit coordinate `u` in [0, 1], inside [min, max] exactly.
    pub fn at_unit(&self, u: f64) -> f64 {
        box_value(self.min, self.max, self.spacing, u)
    }
}

/// The value at unit coordinate `u` in [0, 1] of the box [min, max] (linear or log): min at
/// u = 0 and max at u = 1 exactly, and never outside the box (exp(ln 20) is
/// 19.999999999999996: without the clamp a candidate on the box's face landed outside it).
pub fn box_value(min: f64, max: f64, spacing: Spacing, u: f64) -> f64 {
    if u <= 0.0 {
        return min;
    }
    if u >= 1.0 {
        return max;
    }
    let x = match spacing {
        Spacing::Linear => min + u * (max - min),
        Spacing::Log => (min.ln() + u * (max.ln() - min.ln())).exp(),
    };
    x.clamp(min, max)
}

/// A validated sensitivity config.
#[derive(Clone)]
pub struct SensitivityConfig {
    pub file: SensitivityFile,
    pub name: String,
    pub base: Scenario,
    pub controllers: Vec<ControllerKind>,
    pub factor_params: Vec<&'static Parameter>,
    pub text: String,
    pub base_text: String,
    pub path: PathBuf,
    /// Where `robot.urdf` was named (for errors about the robot model).
    pub urdf_source: Source,
}

fn read(path: &Path) -> Result<String, InputErrors> {
    std::fs::read_to_string(path)
        .map_err(|e| InputErrors::cannot_read(path.display().to_string(), "the config", &e))
}

/// Problems with a box [min, max] of `parameter` at entry `i` of `[[list]]`: an unknown
/// parameter, an empty or infinite box, a log box that reaches 0, a box outside the
/// parameter's domain, a joint the robot model (`facts`) does not have, a phase of the schedule
/// the base scenario lacks.
#[allow(clippy::too_many_arguments)]
fn check_box(
    text: &str,
    file: &str,
    list: &str,
    i: usize,
    parameter: &str,
    (min, max): (f64, f64),
    spacing: Spacing,
    facts: Option<&ModelFacts>,
    base: &Scenario,
) -> Vec<InputError> {
    let mut errors = Vec::new();
    let at = |key: &str| locate_in_entry(text, list, i, key);
    let err = |key: &str, message: String| InputError {
        file: file.to_string(),
        line: at(key),
        column: at(key).map(|_| 1),
        key: Some(format!("{list}[{i}].{key}")),
        message,
    };
    let key = format!("{list}[{i}].parameter");
    if let Some(p) = known_parameter(
        parameter,
        facts,
        base,
        file,
        at("parameter"),
        &key,
        &mut errors,
    ) {
        for (key, x) in [("min", min), ("max", max)] {
            if x.is_finite() && !p.domain.contains(x) {
                errors.push(err(
                    key,
                    format!("`{}` must be {}, got {x}", p.path, p.domain.describe()),
                ));
            }
        }
    }
    if !(min.is_finite() && max.is_finite() && min < max) {
        errors.push(err(
            "max",
            format!("expected finite min < max, got min = {min}, max = {max}"),
        ));
    }
    if spacing == Spacing::Log && min <= 0.0 {
        errors.push(err("min", format!("log spacing needs min > 0, got {min}")));
    }
    errors
}

fn error_at(text: &str, file: &str, key: &str, message: String) -> InputError {
    let line = locate_key(text, key).map(|(l, _)| l);
    InputError {
        file: file.to_string(),
        line,
        column: line.map(|_| 1),
        key: Some(key.to_string()),
        message,
    }
}

fn check_metric(
    known: &[String],
    metric: &str,
    err: impl Fn(String) -> InputError,
) -> Option<InputError> {
    (!known.is_empty() && !known.iter().any(|m| m == metric)).then(|| {
        err(format!(
            "unknown metric `{metric}`; expected one of: {}",
            known.join(", ")
        ))
    })
}

/// What the study needs of the robot model of `base` (None where it cannot be read: the
/// errors say why).
fn probe_model(
    base: &BaseScenario,
    model: ModelProbe,
    errors: &mut Vec<InputError>,
) -> Option<ModelFacts> {
    match model(&base.scenario, &base.urdf_source) {
        Ok(facts) => Some(facts),
        Err(e) => {
            errors.extend(e.0);
            None
        }
    }
}

/// The study's name: `name` (checked to be a plain folder name) or the file's stem.
fn study_name(
    text: &str,
    file: &str,
    path: &Path,
    key: &str,
    name: Option<&String>,
    errors: &mut Vec<InputError>,
) -> String {
    if let Some(name) = name {
        if let Err(message) = check_output_name(name) {
            errors.push(error_at(text, file, key, message));
        }
        return name.clone();
    }
    name_from_stem(path, "study")
}

/// A decision variable's or a factor's box as a sweep axis (what the dispersion and limit
/// checks of sweeps read).
fn box_axis(parameter: &str, min: f64, max: f64, spacing: Spacing) -> Axis {
    Axis {
        parameter: parameter.to_string(),
        values: None,
        min: Some(min),
        max: Some(max),
        count: None,
        spacing,
    }
}

/// Refuse a study past the limits a sweep has: the steps of its longest instance (the
/// parameters that set the duration and the time step at the worst corner of the `boxes` and
/// the dispersions), its instances in all, its instance-steps in all (every instance taken at
/// that worst corner: where an optimiser goes is not known before it runs) and the instances
/// one batch holds in memory at once.
#[allow(clippy::too_many_arguments)]
fn check_study_size(
    top: &dyn Fn(&str, String) -> InputError,
    key: &str,
    base: &Scenario,
    boxes: &[Axis],
    dispersions: &[Dispersion],
    instances: f64,
    batch: (f64, &str),
    errors: &mut Vec<InputError>,
) {
    use crate::sim::scenario::MAX_STEPS;
    use crate::sweep::config::{longest_steps, MAX_CHUNK_SIZE, MAX_INSTANCES, MAX_TOTAL_STEPS};
    let longest = longest_steps(base, boxes, dispersions);
    if longest > MAX_STEPS as f64 {
        errors.push(top(
            key,
            format!("an instance of this study runs up to {longest:.3e} steps (duration / integrator.dt at the extremes of the boxes and dispersions); expected at most {MAX_STEPS:.0e} steps per instance"),
        ));
        return;
    }
    if instances > MAX_INSTANCES as f64 {
        errors.push(top(
            key,
            format!("the study runs up to {instances:.3e} instances; expected at most {MAX_INSTANCES:.0e}"),
        ));
        return;
    }
    let total = longest * instances;
    if total > MAX_TOTAL_STEPS {
        errors.push(top(
            key,
            format!("the study runs up to {total:.3e} instance-steps in all ({instances:.3e} instances of up to {longest:.3e} steps); expected at most {MAX_TOTAL_STEPS:.0e}"),
        ));
    }
    let (held, what) = batch;
    if held > MAX_CHUNK_SIZE as f64 {
        errors.push(top(
            key,
            format!("one batch of this study holds {held:.3e} instances in memory ({what}); expected at most {MAX_CHUNK_SIZE}"),
        ));
    }
}

/// Parse a study file's structure: every unknown key, wrong type and missing key at once.
fn parse_structure<T: serde::de::DeserializeOwned>(
    text: &str,
    file: &str,
) -> Result<(T, Vec<InputError>), InputErrors> {
    let parsed = parse_toml::<T>(text, file, None)?;
    match parsed.value {
        Some(v) => Ok((v, parsed.errors)),
        None => Err(InputErrors(parsed.errors)),
    }
}

/// What the optimisation and sensitivity loaders share first: the file's structure, its base
/// scenario with the overrides (key `base_key`, the file given by `base_file`) and the URDF's
/// mass properties where the scenario leaves them open, as a sweep has it, and the robot
/// model's facts.
struct StudyBase<F> {
    file: F,
    /// Every problem found so far.
    errors: Vec<InputError>,
    facts: Option<ModelFacts>,
    base: Scenario,
    base_text: String,
    urdf_source: Source,
}

fn load_study_base<F: serde::de::DeserializeOwned>(
    text: &str,
    path: &Path,
    base_key: &str,
    base_file: fn(&F) -> Option<&Path>,
    model: ModelProbe,
) -> Result<StudyBase<F>, InputErrors> {
    let file_name = path.display().to_string();
    let (file, mut errors) = parse_structure::<F>(text, &file_name)?;
    let Some(loaded) = load_base(text, path, base_key, base_file(&file), true, &mut errors) else {
        return Err(InputErrors(errors));
    };
    let facts = probe_model(&loaded, model, &mut errors);
    let BaseScenario {
        scenario: mut base,
        text: base_text,
        urdf_source,
        ..
    } = loaded;
    // The URDF's mass properties where the scenario leaves them open (as a sweep does).
    if let Some(m) = facts.as_ref().and_then(|f| f.model.as_ref()) {
        crate::sim::robot::fill_from_model(&mut base.robot, m);
    }
    Ok(StudyBase {
        file,
        errors,
        facts,
        base,
        base_text,
        urdf_source,
    })
}

/// The controllers a study runs: `given` (key `key`), else the base scenario's; at least one,
/// each once.
fn study_controllers(
    given: Option<&Vec<ControllerKind>>,
    base: &Scenario,
    key: &str,
    top: &dyn Fn(&str, String) -> InputError,
    errors: &mut Vec<InputError>,
) -> Vec<ControllerKind> {
    let controllers = given
        .cloned()
        .unwrap_or_else(|| base.run.controllers.clone());
    if controllers.is_empty() {
        errors.push(top(key, "expected at least one controller".into()));
    }
    let mut unique = controllers.clone();
    unique.sort();
    unique.dedup();
    if unique.len() != controllers.len() {
        errors.push(top(key, "each controller may be named once".into()));
    }
    controllers
}

impl OptimizeConfig {
    /// Load and validate an optimisation config; `model` reads the robot model of the base
    /// scenario.
    pub fn load(path: &Path, model: ModelProbe) -> Result<OptimizeConfig, InputErrors> {
        let text = read(path)?;
        Self::from_text(&text, path, model)
    }

    /// Validate an optimisation config's text: every problem of the file at once, each
    /// naming the file, the line and the key.
    pub fn from_text(
        text: &str,
        path: &Path,
        model: ModelProbe,
    ) -> Result<OptimizeConfig, InputErrors> {
        let file_name = path.display().to_string();
        let StudyBase {
            mut file,
            mut errors,
            facts,
            base,
            base_text,
            urdf_source,
        } = load_study_base::<OptimizeFile>(
            text,
            path,
            "optimize.base",
            |f| f.optimize.base.as_deref(),
            model,
        )?;
        // Phases named by name are addressed by their index from here on.
        for v in &mut file.variables {
            params::name_phases(&mut v.parameter, &base);
        }
        for d in &mut file.dispersions {
            params::name_phases(&mut d.parameter, &base);
        }
        let o = &file.optimize;
        let top = |key: &str, message: String| error_at(text, &file_name, key, message);
        let controllers = study_controllers(
            o.controllers.as_ref(),
            &base,
            "optimize.controllers",
            &top,
            &mut errors,
        );
        if o.replicates == 0 || o.replicates > MAX_BUDGET {
            errors.push(top(
                "optimize.replicates",
                format!(
                    "expected 1 to {MAX_BUDGET} replicates, got {}",
                    o.replicates
                ),
            ));
        }
        for (key, message) in crate::sweep::config::replicate_design_problems(
            o.replicate_design,
            o.corner_sigmas,
            file.dispersions.len(),
            o.replicates,
        ) {
            errors.push(top(&format!("optimize.{key}"), message));
        }
        if o.budget == 0 || o.budget > MAX_BUDGET {
            errors.push(top(
                "optimize.budget",
                format!(
                    "expected a budget of 1 to {MAX_BUDGET} evaluations, got {}",
                    o.budget
                ),
            ));
        }
        if o.population > MAX_POPULATION || o.population == 1 {
            errors.push(top(
                "optimize.population",
                format!(
                    "expected 0 (the default) or 2 to {MAX_POPULATION}, got {}",
                    o.population
                ),
            ));
        }
        for (key, v) in [
            ("optimize.sigma0", o.sigma0),
            ("optimize.tol_x", o.tol_x),
            ("optimize.tol_fun", o.tol_fun),
        ] {
            if !(v.is_finite() && v > 0.0) {
                errors.push(top(key, format!("expected a positive number, got {v}")));
            }
        }
        if o.sigma0 > MAX_SIGMA0 {
            errors.push(top(
                "optimize.sigma0",
                format!("expected at most {MAX_SIGMA0}: the step is in units of the normalised box [0, 1], and a step wider than the box only scatters candidates over it by reflection (about 0.25 is usual); got {}", o.sigma0),
            ));
        }
        let objectives = file.objectives.len();
        let algorithm = match (o.algorithm, objectives) {
            (Some(Algorithm::Cmaes), 2) => {
                errors.push(top(
                    "optimize.algorithm",
                    "two objectives make a Pareto front: use algorithm = \"nsga2\" (or one objective)".into(),
                ));
                Algorithm::Cmaes
            }
            (Some(a), _) => a,
            (None, 2) => Algorithm::Nsga2,
            (None, _) => Algorithm::Cmaes,
        };
        if !(1..=2).contains(&objectives) {
            errors.push(top(
                "objectives",
                format!("expected one or two [[objectives]], got {objectives}"),
            ));
        }
        let mut variable_params = Vec::new();
        for (i, v) in file.variables.iter().enumerate() {
            errors.extend(check_box(
                text,
                &file_name,
                "variables",
                i,
                &v.parameter,
                (v.min, v.max),
                v.spacing,
                facts.as_ref(),
                &base,
            ));
            let at = |key: &str| locate_in_entry(text, "variables", i, key);
            let err = |key: &str, message: String| InputError {
                file: file_name.clone(),
                line: at(key),
                column: at(key).map(|_| 1),
                key: Some(format!("variables[{i}].{key}")),
                message,
            };
            if let Some(s) = v.start {
                if !(s >= v.min && s <= v.max) {
                    errors.push(err(
                        "start",
                        format!("expected a start inside [{}, {}], got {s}", v.min, v.max),
                    ));
                }
            }
            if let Some(cs) = &v.controllers {
                if let Some(c) = cs.iter().find(|c| !controllers.contains(c)) {
                    errors.push(err(
                        "controllers",
                        format!(
                            "controller `{}` is not optimised here (optimize.controllers: {})",
                            c.name(),
                            controllers
                                .iter()
                                .map(|c| c.name())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    ));
                }
            }
            for (j, w) in file.variables[..i].iter().enumerate() {
                let overlap = controllers
                    .iter()
                    .any(|&c| v.applies_to(c) && w.applies_to(c));
                if w.parameter == v.parameter && overlap {
                    errors.push(err(
                        "parameter",
                        format!(
                            "parameter `{}` is already variable {j} for the same controller",
                            v.parameter
                        ),
                    ));
                }
            }
            if let Some(p) = params::find(&v.parameter) {
                variable_params.push(p);
            }
        }
        let studies: Vec<ControllerStudy> = controllers
            .iter()
            .map(|&c| ControllerStudy {
                controller: c,
                variables: (0..file.variables.len())
                    .filter(|&i| file.variables[i].applies_to(c))
                    .collect(),
            })
            .collect();
        for s in &studies {
            if s.variables.is_empty() {
                errors.push(top(
                    "variables",
                    format!(
                        "controller `{}` has no decision variables: add [[variables]] for it",
                        s.controller.name()
                    ),
                ));
            }
        }
        // A dispersion of a decision variable reaches around every value of its box.
        let boxes: Vec<Axis> = file
            .variables
            .iter()
            .map(|v| box_axis(&v.parameter, v.min, v.max, v.spacing))
            .collect();
        validate_dispersions(
            text,
            &file_name,
            &file.dispersions,
            &boxes,
            &base,
            facts.as_ref(),
            &mut errors,
        );
        let varied: Vec<(&str, &str, usize)> = file
            .variables
            .iter()
            .enumerate()
            .map(|(i, v)| ("variables", v.parameter.as_str(), i))
            .chain(
                file.dispersions
                    .iter()
                    .enumerate()
                    .map(|(i, d)| ("dispersions", d.parameter.as_str(), i)),
            )
            .collect();
        if let Some(k) = params::mixed_velocity_forms(varied.iter().map(|v| v.1), &base) {
            let (table, _, i) = varied[k];
            let line = locate_in_entry(text, table, i, "parameter");
            errors.push(InputError {
                file: file_name.clone(),
                line,
                column: line.map(|_| 1),
                key: Some(format!("{table}[{i}].parameter")),
                message: params::MIXED_VELOCITY.into(),
            });
        }
        let dispersion_params: Vec<&'static Parameter> = file
            .dispersions
            .iter()
            .filter_map(|d| params::find(&d.parameter))
            .collect();
        if errors.is_empty() {
            let n = controllers.len() as f64;
            let first_population = studies
                .iter()
                .map(|s| match algorithm {
                    _ if o.population > 0 => o.population as f64,
                    Algorithm::Cmaes => 4.0 + (3.0 * (s.variables.len() as f64).ln()).floor(),
                    Algorithm::Nsga2 => 40.0,
                })
                .fold(0.0, f64::max)
                .min(o.budget as f64);
            check_study_size(
                &top,
                "optimize",
                &base,
                &boxes,
                &file.dispersions,
                o.budget as f64 * o.replicates as f64 * n,
                (
                    first_population * o.replicates as f64 * n,
                    "population x replicates x controllers",
                ),
                &mut errors,
            );
        }
        let known = facts.map(|f| f.metrics).unwrap_or_default();
        for (i, ob) in file.objectives.iter().enumerate() {
            let at = locate_in_entry(text, "objectives", i, "metric");
            if let Some(e) = check_metric(&known, &ob.metric, |message| InputError {
                file: file_name.clone(),
                line: at,
                column: at.map(|_| 1),
                key: Some(format!("objectives[{i}].metric")),
                message,
            }) {
                errors.push(e);
            }
        }
        for (i, c) in file.constraints.iter().enumerate() {
            let at = |key: &str| locate_in_entry(text, "constraints", i, key);
            let err = |key: &str, message: String| InputError {
                file: file_name.clone(),
                line: at(key),
                column: at(key).map(|_| 1),
                key: Some(format!("constraints[{i}].{key}")),
                message,
            };
            if let Some(e) = check_metric(&known, &c.metric, |m| err("metric", m)) {
                errors.push(e);
            }
            let given = [c.at_most, c.at_least, c.equals]
                .iter()
                .filter(|l| l.is_some())
                .count();
            if given != 1 {
                errors.push(err(
                    "metric",
                    format!("expected exactly one of `at_most`, `at_least`, `equals`; got {given}"),
                ));
            }
            for (key, l) in [
                ("at_most", c.at_most),
                ("at_least", c.at_least),
                ("equals", c.equals),
            ] {
                match l {
                    Some(Limit::Bool(_)) if key != "equals" => errors.push(err(
                        key,
                        "a boolean limit only makes sense with `equals`".into(),
                    )),
                    Some(Limit::Number(x)) if !x.is_finite() => {
                        errors.push(err(key, format!("expected a finite limit, got {x}")))
                    }
                    _ => {}
                }
            }
            if c.equals.is_some() && c.aggregate.is_some() {
                errors.push(err(
                    "aggregate",
                    "`equals` is checked per replicate: remove `aggregate` (use `fraction`)".into(),
                ));
            }
            if let Some(f) = c.fraction {
                if c.aggregate.is_some() {
                    errors.push(err(
                        "fraction",
                        "give either `aggregate` (the aggregate must hold) or `fraction` (that fraction of replicates must satisfy it), not both".into(),
                    ));
                }
                if !(f > 0.0 && f <= 1.0) {
                    errors.push(err(
                        "fraction",
                        format!("expected a fraction in (0, 1], got {f}"),
                    ));
                }
            }
        }
        let name = study_name(
            text,
            &file_name,
            path,
            "optimize.name",
            o.name.as_ref(),
            &mut errors,
        );
        if !errors.is_empty() {
            return Err(InputErrors(errors));
        }
        Ok(OptimizeConfig {
            name,
            base,
            algorithm,
            studies,
            variable_params,
            dispersion_params,
            text: text.to_string(),
            base_text,
            path: path.to_path_buf(),
            urdf_source,
            file,
        })
    }

    pub fn controllers(&self) -> Vec<ControllerKind> {
        self.studies.iter().map(|s| s.controller).collect()
    }
}

impl SensitivityConfig {
    /// Load and validate a sensitivity config; `model` reads the robot model of the base
    /// scenario.
    pub fn load(path: &Path, model: ModelProbe) -> Result<SensitivityConfig, InputErrors> {
        let text = read(path)?;
        Self::from_text(&text, path, model)
    }

    /// Validate a sensitivity config's text: every problem of the file at once, each naming
    /// the file, the line and the key.
    pub fn from_text(
        text: &str,
        path: &Path,
        model: ModelProbe,
    ) -> Result<SensitivityConfig, InputErrors> {
        let file_name = path.display().to_string();
        let StudyBase {
            mut file,
            mut errors,
            facts,
            base,
            base_text,
            urdf_source,
        } = load_study_base::<SensitivityFile>(
            text,
            path,
            "sensitivity.base",
            |f| f.sensitivity.base.as_deref(),
            model,
        )?;
        for f in &mut file.factors {
            params::name_phases(&mut f.parameter, &base);
        }
        crate::sweep::config::name_design_phases(
            &mut file.designs,
            &base,
            text,
            &file_name,
            &mut errors,
        );
        let s = &file.sensitivity;
        let top = |key: &str, message: String| error_at(text, &file_name, key, message);
        let controllers = study_controllers(
            s.controllers.as_ref(),
            &base,
            "sensitivity.controllers",
            &top,
            &mut errors,
        );
        let fewest = match s.method {
            Method::Sobol => MIN_SOBOL_SAMPLES,
            Method::Morris => MIN_MORRIS_TRAJECTORIES,
        };
        if s.samples < fewest || s.samples > crate::sweep::config::MAX_SAMPLES {
            errors.push(top(
                "sensitivity.samples",
                format!(
                    "expected {fewest} to {} {} for {}, got {}",
                    crate::sweep::config::MAX_SAMPLES,
                    match s.method {
                        Method::Sobol => "base samples",
                        Method::Morris => "trajectories",
                    },
                    s.method.name(),
                    s.samples
                ),
            ));
        }
        if s.method == Method::Morris && (s.levels < 2 || s.levels % 2 == 1) {
            errors.push(top(
                "sensitivity.levels",
                format!("expected an even number of levels >= 2, got {}", s.levels),
            ));
        }
        if !(s.confidence > 0.0 && s.confidence < 1.0) {
            errors.push(top(
                "sensitivity.confidence",
                format!(
                    "expected a confidence level in (0, 1), got {}",
                    s.confidence
                ),
            ));
        }
        if s.resamples < MIN_RESAMPLES || s.resamples > 1_000_000 {
            errors.push(top(
                "sensitivity.resamples",
                format!(
                    "expected {MIN_RESAMPLES} to 1000000 bootstrap resamples (fewer give confidence intervals of width 0 or noise), got {}",
                    s.resamples
                ),
            ));
        }
        if s.chunk_size == 0 || s.chunk_size > crate::sweep::config::MAX_CHUNK_SIZE {
            errors.push(top(
                "sensitivity.chunk_size",
                format!(
                    "expected a chunk size from 1 to {} instances, got {}",
                    crate::sweep::config::MAX_CHUNK_SIZE,
                    s.chunk_size
                ),
            ));
        }
        if file.factors.is_empty() {
            errors.push(top(
                "factors",
                "expected at least one [[factors]] entry".into(),
            ));
        }
        let mut factor_params = Vec::new();
        for (i, f) in file.factors.iter().enumerate() {
            errors.extend(check_box(
                text,
                &file_name,
                "factors",
                i,
                &f.parameter,
                (f.min, f.max),
                f.spacing,
                facts.as_ref(),
                &base,
            ));
            if file.factors[..i].iter().any(|g| g.parameter == f.parameter) {
                let at = locate_in_entry(text, "factors", i, "parameter");
                errors.push(InputError {
                    file: file_name.clone(),
                    line: at,
                    column: at.map(|_| 1),
                    key: Some(format!("factors[{i}].parameter")),
                    message: format!("parameter `{}` is a factor twice", f.parameter),
                });
            }
            if let Some(p) = params::find(&f.parameter) {
                factor_params.push(p);
            }
        }
        let factor_paths: Vec<&str> = file.factors.iter().map(|f| f.parameter.as_str()).collect();
        crate::sweep::config::check_designs(
            text,
            &file_name,
            &file.designs,
            &base,
            facts.as_ref(),
            &controllers,
            (&factor_paths, "a factor"),
            &mut errors,
        );
        if s.metrics.is_empty() {
            errors.push(top(
                "sensitivity.metrics",
                "expected at least one metric".into(),
            ));
        }
        if errors.is_empty() {
            let boxes: Vec<Axis> = file
                .factors
                .iter()
                .map(|f| box_axis(&f.parameter, f.min, f.max, f.spacing))
                .collect();
            let d = file.factors.len() as f64;
            let rows = match s.method {
                Method::Sobol => s.samples as f64 * (d + 2.0),
                Method::Morris => s.samples as f64 * (d + 1.0),
            };
            check_study_size(
                &top,
                "sensitivity",
                &base,
                &boxes,
                &[],
                rows * controllers.len() as f64,
                (s.chunk_size as f64, "sensitivity.chunk_size"),
                &mut errors,
            );
        }
        let known = facts.map(|f| f.metrics).unwrap_or_default();
        for m in &s.metrics {
            if let Some(e) = check_metric(&known, m, |message| top("sensitivity.metrics", message))
            {
                errors.push(e);
            }
        }
        let name = study_name(
            text,
            &file_name,
            path,
            "sensitivity.name",
            s.name.as_ref(),
            &mut errors,
        );
        if !errors.is_empty() {
            return Err(InputErrors(errors));
        }
        Ok(SensitivityConfig {
            name,
            base,
            controllers,
            factor_params,
            text: text.to_string(),
            base_text,
            path: path.to_path_buf(),
            urdf_source,
            file,
        })
    }
}

impl std::fmt::Debug for OptimizeConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "OptimizeConfig({}, {})", self.name, self.path.display())
    }
}

impl std::fmt::Debug for SensitivityConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "SensitivityConfig({}, {})",
            self.name,
            self.path.display()
        )
    }
}
