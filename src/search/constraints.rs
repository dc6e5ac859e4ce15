//! Constraint handling: Deb's feasibility rules (Deb, "An efficient constraint handling method
//! for genetic algorithms", Comput. Methods Appl. Mech. Engrg. 186, 2000), used by both
//! optimisers through their rankings:
//!
//! 1. a feasible candidate (violation 0 and a finite objective) beats every infeasible one;
//! 2. of two feasible candidates, the lower objective wins;
//! 3. of two infeasible candidates, the smaller total violation wins.
//!
//! There is no penalty weight to choose, and an infeasible candidate can never be ranked above
//! a feasible one, so the best-so-far (see [`Best`]) is always feasible: when nothing feasible
//! was found, there is no optimum to report. The violation of one constraint is how far its
//! value lies past its limit relative to the limit's size; a candidate whose evaluation failed
//! gets an infinite violation and ranks last.

use std::cmp::Ordering;

/// What an evaluation gives the optimiser.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fitness {
    /// The objective (lower is better); NaN when it could not be evaluated.
    pub objective: f64,
    /// Total constraint violation, >= 0; 0 is feasible.
    pub violation: f64,
}

impl Fitness {
    pub fn feasible(&self) -> bool {
        self.violation == 0.0 && self.objective.is_finite()
    }

    /// The value the termination criteria read: the objective if feasible, +inf otherwise.
    pub fn criterion_value(&self) -> f64 {
        if self.feasible() {
            self.objective
        } else {
            f64::INFINITY
        }
    }
}

/// The normalised violation of `value <= limit` (`at_most`) or `value >= limit`: 0 when it
/// holds, else the excess over max(|limit|, `floor`); +inf when `value` is NaN.
pub fn violation(value: f64, limit: f64, at_most: bool, floor: f64) -> f64 {
    if value.is_nan() {
        return f64::INFINITY;
    }
    let excess = if at_most {
        value - limit
    } else {
        limit - value
    };
    if excess <= 0.0 {
        0.0
    } else {
        excess / limit.abs().max(floor)
    }
}

/// Deb's comparison: Less means `a` is better.
pub fn compare(a: &Fitness, b: &Fitness) -> Ordering {
    match (a.feasible(), b.feasible()) {
        (true, true) => a.objective.total_cmp(&b.objective),
        (true, false) => Ordering::Less,
        (false, true) => Ordering::Greater,
        (false, false) => {
            let (va, vb) = (nan_as_inf(a.violation), nan_as_inf(b.violation));
            va.total_cmp(&vb)
        }
    }
}

fn nan_as_inf(v: f64) -> f64 {
    if v.is_nan() {
        f64::INFINITY
    } else {
        v
    }
}

/// Indices of `fitness` best first by [`compare`], ties in index order.
pub fn rank(fitness: &[Fitness]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..fitness.len()).collect();
    order.sort_by(|&a, &b| compare(&fitness[a], &fitness[b]).then(a.cmp(&b)));
    order
}

/// The best feasible candidate seen so far (none while nothing feasible was seen).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Best<T> {
    pub best: Option<(Fitness, T)>,
}

impl<T: Clone> Best<T> {
    /// Offer a candidate; kept when feasible and better than the best so far (the first of
    /// equals is kept).
    pub fn offer(&mut self, fitness: Fitness, item: &T) -> bool {
        if !fitness.feasible() {
            return false;
        }
        let better = match &self.best {
            None => true,
            Some((f, _)) => fitness.objective < f.objective,
        };
        if better {
            self.best = Some((fitness, item.clone()));
        }
        better
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(objective: f64, violation: f64) -> Fitness {
        Fitness {
            objective,
            violation,
        }
    }

    #[test]
    fn feasible_beats_infeasible_whatever_the_objective() {
        let order = rank(&[
            f(-100.0, 0.1),
            f(5.0, 0.0),
            f(1.0, 0.0),
            f(f64::NAN, f64::INFINITY),
            f(-1e9, 0.01),
        ]);
        assert_eq!(order, [2, 1, 4, 0, 3]);
    }

    #[test]
    fn violations_are_relative_to_the_limit() {
        assert_eq!(violation(1.5, 1.0, true, 1e-12), 0.5);
        assert_eq!(violation(0.5, 1.0, true, 1e-12), 0.0);
        assert_eq!(violation(0.5, 2.0, false, 1e-12), 0.75);
        assert_eq!(violation(3.0, 0.0, true, 1.0), 3.0);
        assert_eq!(violation(f64::NAN, 0.0, true, 1.0), f64::INFINITY);
    }

    #[test]
    fn best_keeps_only_feasible() {
        let mut b = Best::default();
        assert!(!b.offer(f(-5.0, 0.2), &"a"));
        assert!(b.best.is_none());
        assert!(b.offer(f(3.0, 0.0), &"b"));
        assert!(!b.offer(f(3.0, 0.0), &"c"));
        assert!(!b.offer(f(-1.0, 1e-9), &"d"));
        assert!(b.offer(f(2.0, 0.0), &"e"));
        assert_eq!(b.best.unwrap().1, "e");
    }
}
