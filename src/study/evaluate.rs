//! From a candidate to instances and back: a candidate (one controller's decision-variable
//! values) becomes one instance per replicate, replicate r with the same dispersion draws for
//! every candidate and controller (common random numbers: the stream `derive(seed, 5, r)`),
//! and the replicates' metric rows become the candidate's [`Evaluation`]: its objectives (an
//! aggregate over the replicates that ran to the end), each constraint's value and margin, and
//! the total violation that the optimisers rank by (see [`crate::search::constraints`]).
//!
//! Violations: a constraint on an aggregate contributes how far the aggregate lies past the
//! limit relative to |limit| (absolute when the limit is 0); a per-replicate constraint that
//! holds on fewer than the required fraction of replicates contributes the shortfall in
//! fraction plus the mean per-replicate violation (so that the optimiser is led towards it);
//! replicates that stopped early (diverged, singular, invalid) contribute their fraction and
//! make the candidate infeasible, and so does an objective that is not a finite number (it
//! adds 1: e.g. `first_contact_time_s` of a run without contact). A candidate is feasible when
//! the total is 0.
//!
//! NaN, one policy everywhere: a metric that is NaN on a replicate that ran (e.g.
//! `capture_time_s` when nothing was captured) makes every aggregate over it NaN
//! ([`Aggregate::of`](super::config::Aggregate::of)); a NaN objective makes the candidate
//! infeasible, a NaN aggregate violates its constraint (an infinite violation), and a NaN
//! value violates a per-replicate constraint on that replicate. A NaN never passes.

use super::config::{Constraint, OptimizeConfig, Relation, ReplicateDesign};
use crate::search::constraints::{violation, Fitness};
use crate::sim::metrics::{CellValue, Column, RunMetrics, Status};
use crate::sim::scenario::ControllerKind;
use crate::sweep::design::{disperse, disperse_at_levels, replicate_levels};
use crate::sweep::instance::Instance;
use crate::sweep::rng::{derive, Rng};

/// The purpose tag of the replicates' dispersion streams.
const PURPOSE_REPLICATE: u64 = 5;

/// One candidate of one controller's optimisation.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    pub controller: ControllerKind,
    /// Index into the config's studies.
    pub study: usize,
    pub generation: u64,
    /// 0-based count of this controller's evaluations before this one.
    pub evaluation: u64,
    /// The restart run that proposed it (0 for NSGA-II).
    pub run: u32,
    /// Its index in the population.
    pub index: usize,
    /// Unit-box coordinates of its variables.
    pub unit: Vec<f64>,
    /// The variables' values (indices of the study's variables, in order).
    pub values: Vec<f64>,
}

/// What one replicate gives the evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplicateResult {
    /// Ran to the end (status ok or stroke_limit).
    pub ok: bool,
    /// The values of [`needed_metrics`], in order.
    pub values: Vec<f64>,
}

/// A candidate's evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    pub candidate: Candidate,
    pub objectives: Vec<f64>,
    /// Per constraint: the aggregate value (or the fraction of replicates satisfying it).
    pub constraint_values: Vec<f64>,
    /// Per constraint: how far inside its limit (negative: violated), in the metric's unit:
    /// for a per-replicate constraint, the margin of the replicate that decides it (sorted
    /// best first, the ceil(fraction R)-th); for `equals`, the fraction above the one required.
    pub margins: Vec<f64>,
    pub violation: f64,
    pub failed_replicates: u64,
    pub fitness: Fitness,
}

impl Evaluation {
    pub fn feasible(&self) -> bool {
        self.fitness.feasible()
    }
}

/// The metrics the objectives and constraints read, without repeats: objectives first.
pub fn needed_metrics(config: &OptimizeConfig) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for m in config
        .file
        .objectives
        .iter()
        .map(|o| &o.metric)
        .chain(config.file.constraints.iter().map(|c| &c.metric))
    {
        if !names.contains(m) {
            names.push(m.clone());
        }
    }
    names
}

/// The value of metric `name` in a row of columns (numbers and booleans as f64).
pub fn metric_value(columns: &[Column], name: &str) -> f64 {
    columns
        .iter()
        .find(|c| c.name == name)
        .map_or(f64::NAN, |c| match &c.value {
            CellValue::Float(x) => *x,
            CellValue::Int(x) => *x as f64,
            CellValue::UInt(x) => *x as f64,
            CellValue::Bool(b) => *b as u8 as f64,
            CellValue::Text(_) => f64::NAN,
        })
}

/// A replicate's result from its metrics.
pub fn replicate_result(
    metrics: &RunMetrics,
    n_revolute: usize,
    needed: &[String],
) -> ReplicateResult {
    let columns = metrics.columns(n_revolute);
    ReplicateResult {
        ok: !metrics.status.is_failure(),
        values: needed.iter().map(|n| metric_value(&columns, n)).collect(),
    }
}

/// Whether a status name (as stored) means the run went to its end.
pub fn status_ok(name: &str) -> bool {
    name == Status::Ok.name() || name == Status::StrokeLimit.name()
}

/// Reflect `y` into [0, 1] at the faces (a triangle wave of period 2): the map from the
/// unbounded space CMA-ES searches to the box. It is the identity inside the box and
/// continuous everywhere, so a point outside is evaluated at its mirror image inside.
pub fn reflect(y: f64) -> f64 {
    let t = y.rem_euclid(2.0);
    if t <= 1.0 {
        t
    } else {
        2.0 - t
    }
}

/// The instances of a candidate: one per replicate.
pub fn instances(config: &OptimizeConfig, candidate: &Candidate) -> Vec<Instance> {
    let study = &config.studies[candidate.study];
    let replicates = config.file.optimize.replicates;
    (0..replicates)
        .map(|r| {
            let mut scenario = config.base.clone();
            let mut parameters = Vec::new();
            for (k, &v) in study.variables.iter().enumerate() {
                let p = config.variable_params[v];
                (p.set)(&mut scenario, candidate.values[k]);
            }
            let seed = derive(config.file.optimize.seed, PURPOSE_REPLICATE, r);
            let corner = match config.file.optimize.replicate_design {
                ReplicateDesign::Random => None,
                ReplicateDesign::CornersRandom => {
                    replicate_levels(r, config.file.dispersions.len(), replicates)
                }
            };
            if let Some(levels) = corner {
                disperse_at_levels(
                    &mut scenario,
                    &config.dispersion_params,
                    &config.file.dispersions,
                    &levels,
                    config.file.optimize.corner_sigmas,
                );
            } else {
                let mut rng = Rng::new(seed);
                disperse(
                    &mut scenario,
                    &config.dispersion_params,
                    &config.file.dispersions,
                    &mut rng,
                );
            }
            // Every variable of every controller, then the dispersed parameters, each once:
            // one schema for every row of the study (a parameter another controller tunes has
            // the base scenario's value here).
            for p in &config.variable_params {
                if !parameters.iter().any(|(n, _)| n == p.path) {
                    parameters.push((p.path.to_string(), (p.get)(&scenario)));
                }
            }
            for p in &config.dispersion_params {
                if !parameters.iter().any(|(n, _)| n == p.path) {
                    parameters.push((p.path.to_string(), (p.get)(&scenario)));
                }
            }
            Instance {
                id: candidate.evaluation * replicates + r,
                seed,
                sample: candidate.evaluation,
                replicate: r,
                controller: candidate.controller,
                scenario,
                parameters,
            }
        })
        .collect()
}

/// The stored row of one replicate: ids, the candidate, its parameters, the metrics.
pub fn row(
    candidate: &Candidate,
    instance: &Instance,
    metrics: &RunMetrics,
    n_revolute: usize,
) -> Vec<Column> {
    let int = |name: &str, v: i64| Column {
        name: name.into(),
        unit: "",
        value: CellValue::Int(v),
    };
    let mut row = vec![
        int("instance_id", instance.id as i64),
        int("generation", candidate.generation as i64),
        Column {
            name: "controller".into(),
            unit: "",
            value: CellValue::Text(candidate.controller.name().into()),
        },
        int("evaluation", candidate.evaluation as i64),
        int("run", candidate.run as i64),
        int("candidate", candidate.index as i64),
        int("replicate", instance.replicate as i64),
        Column {
            name: "seed".into(),
            unit: "",
            value: CellValue::UInt(instance.seed),
        },
    ];
    for (name, v) in &instance.parameters {
        let unit = crate::sweep::params::find(name).map_or("", |p| p.unit);
        row.push(Column {
            name: name.clone(),
            unit,
            value: CellValue::Float(*v),
        });
    }
    row.extend(metrics.columns(n_revolute));
    row
}

/// The evaluation of `candidate` from its replicates (in replicate order).
pub fn evaluate(
    config: &OptimizeConfig,
    candidate: Candidate,
    replicates: &[ReplicateResult],
) -> Evaluation {
    let needed = needed_metrics(config);
    let index = |metric: &str| needed.iter().position(|n| n == metric).expect("needed");
    let ok: Vec<&ReplicateResult> = replicates.iter().filter(|r| r.ok).collect();
    let failed = (replicates.len() - ok.len()) as u64;
    let values_of = |metric: &str| -> Vec<f64> {
        let k = index(metric);
        ok.iter().map(|r| r.values[k]).collect()
    };
    let objectives: Vec<f64> = config
        .file
        .objectives
        .iter()
        .map(|o| o.aggregate.of(&values_of(&o.metric)))
        .collect();
    let mut total = if replicates.is_empty() {
        f64::INFINITY
    } else {
        failed as f64 / replicates.len() as f64
    };
    let mut constraint_values = Vec::new();
    let mut margins = Vec::new();
    for c in &config.file.constraints {
        let (value, margin, v) = constraint(c, &values_of(&c.metric));
        constraint_values.push(value);
        margins.push(margin);
        total += v;
    }
    if objectives.iter().any(|o| !o.is_finite()) {
        total += 1.0; // not a number (e.g. no contact for first_contact_time_s): infeasible
    }
    if ok.is_empty() {
        total = f64::INFINITY;
    }
    let fitness = Fitness {
        objective: objectives.first().copied().unwrap_or(f64::NAN),
        violation: if total.is_nan() { f64::INFINITY } else { total },
    };
    Evaluation {
        candidate,
        objectives,
        constraint_values,
        margins,
        violation: fitness.violation,
        failed_replicates: failed,
        fitness,
    }
}

/// (value, margin, violation) of constraint `c` over the values of the replicates that ran.
fn constraint(c: &Constraint, values: &[f64]) -> (f64, f64, f64) {
    let (relation, limit) = c.relation();
    let floor = if limit == 0.0 { 1.0 } else { 0.0 };
    let one = |x: f64| -> f64 {
        match relation {
            Relation::AtMost => violation(x, limit, true, floor),
            Relation::AtLeast => violation(x, limit, false, floor),
            Relation::Equals => {
                if x == limit {
                    0.0
                } else if x.is_nan() {
                    f64::INFINITY
                } else {
                    1.0
                }
            }
        }
    };
    match c.aggregate {
        Some(a) => {
            let agg = a.of(values);
            let margin = match relation {
                Relation::AtMost => limit - agg,
                _ => agg - limit,
            };
            (
                agg,
                margin,
                if agg.is_nan() {
                    f64::INFINITY
                } else {
                    one(agg)
                },
            )
        }
        None => {
            let required = c.fraction.unwrap_or(1.0);
            if values.is_empty() {
                return (f64::NAN, f64::NAN, f64::INFINITY);
            }
            let per: Vec<f64> = values.iter().map(|&x| one(x)).collect();
            let fraction = per.iter().filter(|&&v| v == 0.0).count() as f64 / per.len() as f64;
            // The margin of the replicate that decides: sorted best first, the
            // ceil(required R)-th; the constraint holds when it is >= 0. For `equals`, the
            // fraction above the required one.
            let margin = match relation {
                Relation::Equals => fraction - required,
                _ => {
                    let mut m: Vec<f64> = values
                        .iter()
                        .map(|&x| match relation {
                            Relation::AtMost => limit - x,
                            _ => x - limit,
                        })
                        .map(|m| if m.is_nan() { f64::NEG_INFINITY } else { m })
                        .collect();
                    m.sort_by(|a, b| b.total_cmp(a));
                    let k = ((required * m.len() as f64 - 1e-9).ceil() as usize).clamp(1, m.len());
                    m[k - 1]
                }
            };
            let shortfall = required - fraction;
            // A tiny tolerance: 9 of 10 replicates meet a required 0.9 exactly.
            let v = if shortfall <= 1e-12 {
                0.0
            } else {
                let mean: f64 = per.iter().map(|v| v.min(1e6)).sum::<f64>() / per.len() as f64;
                shortfall + mean
            };
            (fraction, margin, v)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::config::{Aggregate, Limit};

    fn c(
        aggregate: Option<Aggregate>,
        at_most: Option<f64>,
        at_least: Option<f64>,
        fraction: Option<f64>,
    ) -> Constraint {
        Constraint {
            metric: "m".into(),
            aggregate,
            at_most: at_most.map(Limit::Number),
            at_least: at_least.map(Limit::Number),
            equals: None,
            fraction,
        }
    }

    #[test]
    fn constraint_values_margins_and_violations() {
        // The max of (1, 2, 3) <= 2.5: violated by 0.5, relative 0.2.
        let (v, m, x) = constraint(
            &c(Some(Aggregate::Max), Some(2.5), None, None),
            &[1.0, 2.0, 3.0],
        );
        assert_eq!((v, m), (3.0, -0.5));
        assert!((x - 0.2).abs() < 1e-15);
        // The mean >= 1.5 holds with margin 0.5.
        assert_eq!(
            constraint(
                &c(Some(Aggregate::Mean), None, Some(1.5), None),
                &[1.0, 2.0, 3.0]
            ),
            (2.0, 0.5, 0.0)
        );
        // Per replicate <= 2 on 2 of 3: holds for fraction 0.6, not for 1.
        // (margins 1, 0, -1: the 2nd best decides 0.6 of 3, the 3rd decides all of them).
        let (f, m, x) = constraint(&c(None, Some(2.0), None, Some(0.6)), &[1.0, 2.0, 3.0]);
        assert!((f - 2.0 / 3.0).abs() < 1e-15 && m == 0.0 && x == 0.0);
        let (_, m, x) = constraint(&c(None, Some(2.0), None, None), &[1.0, 2.0, 3.0]);
        assert_eq!(m, -1.0);
        // Shortfall 1/3 plus the mean violation (0 + 0 + 0.5) / 3.
        assert!((x - (1.0 / 3.0 + 0.5 / 3.0)).abs() < 1e-15, "{x}");
        // A zero limit is absolute.
        let (_, _, x) = constraint(&c(Some(Aggregate::Max), Some(0.0), None, None), &[0.25]);
        assert_eq!(x, 0.25);
        // Equals on a boolean metric, per replicate.
        let eq = Constraint {
            equals: Some(Limit::Bool(true)),
            ..c(None, None, None, Some(0.5))
        };
        assert_eq!(constraint(&eq, &[1.0, 0.0]).2, 0.0);
        assert!(constraint(&eq, &[0.0, 0.0]).2 > 0.0);
    }

    #[test]
    fn max_and_min_constraints_on_nan_replicates_are_violated_not_passed() {
        // Every replicate NaN (nothing captured: capture_time_s is NaN): the aggregate is NaN
        // and the constraint violated, for every aggregate (max and min used to fold NaN
        // away into -inf / +inf and pass).
        for a in [
            Aggregate::Max,
            Aggregate::Min,
            Aggregate::Mean,
            Aggregate::Median,
            Aggregate::P95,
        ] {
            for (at_most, at_least) in [(Some(5.0), None), (None, Some(-5.0))] {
                let nan = [f64::NAN, f64::NAN, f64::NAN];
                let (v, _, x) = constraint(&c(Some(a), at_most, at_least, None), &nan);
                assert!(v.is_nan() && x == f64::INFINITY, "{a:?}: {v} {x}");
                // One NaN among numbers: the same.
                let (v, _, x) = constraint(&c(Some(a), at_most, at_least, None), &[1.0, f64::NAN]);
                assert!(v.is_nan() && x == f64::INFINITY, "{a:?}: {v} {x}");
            }
        }
        // Per replicate: the NaN replicate fails the constraint.
        let (f, _, x) = constraint(&c(None, Some(5.0), None, None), &[1.0, f64::NAN]);
        assert!(f == 0.5 && x > 0.0);
    }

    #[test]
    fn a_huge_step_reflected_into_a_log_box_stays_inside_it_exactly() {
        use crate::study::config::Variable;
        use crate::sweep::config::Spacing;
        let v = Variable {
            parameter: "slider.stiffness".into(),
            min: 20.0,
            max: 4000.0,
            spacing: Spacing::Log,
            controllers: None,
            start: None,
        };
        // exp(ln 20) is 19.999999999999996: the faces are the bounds themselves.
        assert_eq!(v.at_unit(0.0), 20.0);
        assert_eq!(v.at_unit(1.0), 4000.0);
        let mut y = 0.123_456_789_f64;
        for k in 0..2000 {
            // Points as a step of sigma0 = 1e300 gives, and every scale down to the box.
            y = (y * 7919.0 + 0.618_033_988_7).fract();
            let x = (y - 0.5) * 10f64.powi(k % 301);
            let value = v.at_unit(reflect(x));
            assert!((20.0..=4000.0).contains(&value), "{x}: {value}");
        }
    }

    #[test]
    fn reflection_maps_the_line_onto_the_box() {
        for (y, u) in [
            (0.3, 0.3),
            (1.2, 0.8),
            (-0.25, 0.25),
            (2.5, 0.5),
            (-1.5, 0.5),
            (1.0, 1.0),
            (0.0, 0.0),
        ] {
            assert!((reflect(y) - u).abs() < 1e-15, "{y}");
        }
    }
}
