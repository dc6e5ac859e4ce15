//! One run of CMA-ES (the covariance matrix adaptation evolution strategy), written from
//! Hansen's tutorial, "The CMA Evolution Strategy: A Tutorial" (arXiv:1604.00772, 2016):
//! Table 1 for the default parameters (with the negative recombination weights of the
//! "active" update), Figure 6 for one generation, Appendix B.3 for the termination criteria.
//!
//! Ask/tell: [`CmaEs::ask`] returns the whole population (lambda points), the caller evaluates
//! them together, and [`CmaEs::tell`] takes their ranking. The run is deterministic in its
//! seed: the same seed and the same rankings give bit-identical populations, so a run can be
//! resumed by replaying the rankings of a stored history.
//!
//! The search space is R^n; bounds are the caller's business (the optimisation command maps
//! a normalised box onto R^n by reflection at its faces, see `study::optimize`).

use crate::sweep::rng::Rng;
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use std::collections::VecDeque;

/// The strategy parameters of the tutorial's Table 1 for dimension `n` and population `lambda`.
#[derive(Clone, Debug, PartialEq)]
pub struct Parameters {
    pub n: usize,
    pub lambda: usize,
    /// Parents: floor(lambda / 2).
    pub mu: usize,
    /// lambda recombination weights, best first; the first mu are positive and sum to 1, the
    /// others are negative (the active covariance update).
    pub weights: Vec<f64>,
    /// Variance-effective selection mass of the positive weights.
    pub mu_eff: f64,
    pub c_sigma: f64,
    pub d_sigma: f64,
    pub c_c: f64,
    pub c_1: f64,
    pub c_mu: f64,
    /// E||N(0, I)|| ~ sqrt(n) (1 - 1/(4n) + 1/(21 n^2)).
    pub chi_n: f64,
}

/// The default population size 4 + floor(3 ln n).
pub fn default_population(n: usize) -> usize {
    4 + (3.0 * (n.max(1) as f64).ln()).floor() as usize
}

impl Parameters {
    /// Table 1 of the tutorial. `lambda` at least 2.
    pub fn new(n: usize, lambda: usize) -> Self {
        let n = n.max(1);
        let lambda = lambda.max(2);
        let nf = n as f64;
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=lambda)
            .map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - (i as f64).ln())
            .collect();
        let pos_sum: f64 = raw[..mu].iter().sum();
        let pos_sq: f64 = raw[..mu].iter().map(|w| w * w).sum();
        let mu_eff = pos_sum * pos_sum / pos_sq;
        let neg: Vec<f64> = raw[mu..].iter().copied().filter(|w| *w < 0.0).collect();
        let neg_sum: f64 = neg.iter().map(|w| w.abs()).sum();
        let neg_sq: f64 = neg.iter().map(|w| w * w).sum();
        let mu_eff_neg = if neg_sq > 0.0 {
            neg_sum * neg_sum / neg_sq
        } else {
            0.0
        };
        let alpha_cov = 2.0;
        let c_1 = alpha_cov / ((nf + 1.3).powi(2) + mu_eff);
        let c_mu = (1.0 - c_1).min(
            alpha_cov * (mu_eff - 2.0 + 1.0 / mu_eff)
                / ((nf + 2.0).powi(2) + alpha_cov * mu_eff / 2.0),
        );
        let alpha_mu_neg = 1.0 + c_1 / c_mu;
        let alpha_mu_eff_neg = 1.0 + 2.0 * mu_eff_neg / (mu_eff + 2.0);
        let alpha_posdef_neg = (1.0 - c_1 - c_mu) / (nf * c_mu);
        let neg_scale = alpha_mu_neg.min(alpha_mu_eff_neg).min(alpha_posdef_neg);
        let weights = raw
            .iter()
            .map(|&w| {
                if w >= 0.0 {
                    w / pos_sum
                } else if neg_sum > 0.0 {
                    neg_scale * w / neg_sum
                } else {
                    0.0
                }
            })
            .collect();
        let c_sigma = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
        let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
        let c_c = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        Parameters {
            n,
            lambda,
            mu,
            weights,
            mu_eff,
            c_sigma,
            d_sigma,
            c_c,
            c_1,
            c_mu,
            chi_n,
        }
    }
}

/// Thresholds of the termination criteria (Appendix B.3 of the tutorial; the defaults are
/// pycma's).
#[derive(Clone, Debug, PartialEq)]
pub struct Tolerances {
    /// TolFun: stop when the best values of the last 10 + ceil(30 n / lambda) generations and
    /// all values of the current one span less than this.
    pub fun: f64,
    /// TolX: stop when sigma times every standard deviation (and every component of sigma
    /// p_c) is below this.
    pub x: f64,
    /// ConditionCov: stop when the condition number of C passes this.
    pub condition: f64,
    /// TolUpSigma: stop when sigma / sigma0 passes this times the largest standard deviation
    /// (a diverging run).
    pub up_sigma: f64,
    /// Stop after this many generations (0: no limit).
    pub max_generations: u64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            fun: 1e-11,
            x: 1e-11,
            condition: 1e14,
            up_sigma: 1e20,
            max_generations: 0,
        }
    }
}

/// Why a run stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Termination {
    TolFun,
    TolX,
    /// The best values of 10 + ceil(30 n / lambda) generations are all equal.
    EqualFunValues,
    /// The recent best and median values are no better than those 20 % of the run ago.
    Stagnation,
    ConditionCov,
    /// Adding 0.1 sigma along a principal axis does not change the mean.
    NoEffectAxis,
    /// Adding 0.2 sigma in a coordinate does not change the mean.
    NoEffectCoord,
    TolUpSigma,
    MaxGenerations,
    /// The covariance matrix lost positive definiteness or a value was not finite.
    Numerical,
}

impl Termination {
    pub fn name(self) -> &'static str {
        match self {
            Termination::TolFun => "tolfun",
            Termination::TolX => "tolx",
            Termination::EqualFunValues => "equalfunvalues",
            Termination::Stagnation => "stagnation",
            Termination::ConditionCov => "conditioncov",
            Termination::NoEffectAxis => "noeffectaxis",
            Termination::NoEffectCoord => "noeffectcoord",
            Termination::TolUpSigma => "tolupsigma",
            Termination::MaxGenerations => "maxgenerations",
            Termination::Numerical => "numerical",
        }
    }
}

/// The state of one CMA-ES run.
#[derive(Clone, Debug)]
pub struct CmaEs {
    pub parameters: Parameters,
    pub tolerances: Tolerances,
    mean: DVector<f64>,
    sigma: f64,
    sigma0: f64,
    c: DMatrix<f64>,
    /// Eigenvectors of C (columns) and the square roots of its eigenvalues.
    b: DMatrix<f64>,
    d: DVector<f64>,
    p_sigma: DVector<f64>,
    p_c: DVector<f64>,
    generation: u64,
    evaluations: u64,
    rng: Rng,
    /// The y = B D z of the population asked and not yet told.
    pending: Option<Vec<DVector<f64>>>,
    best_history: VecDeque<f64>,
    /// Best and median value of every generation (for the stagnation test).
    best_values: Vec<f64>,
    median_values: Vec<f64>,
    stopped: Option<Termination>,
}

impl CmaEs {
    /// A run from `mean` with step size `sigma0`, population `lambda` (0: the default), seeded.
    pub fn new(mean: &[f64], sigma0: f64, lambda: usize, seed: u64) -> Self {
        let n = mean.len().max(1);
        let lambda = if lambda == 0 {
            default_population(n)
        } else {
            lambda
        };
        let parameters = Parameters::new(n, lambda);
        let mut m = DVector::zeros(n);
        for (i, v) in mean.iter().enumerate() {
            m[i] = *v;
        }
        CmaEs {
            parameters,
            tolerances: Tolerances::default(),
            mean: m,
            sigma: sigma0,
            sigma0,
            c: DMatrix::identity(n, n),
            b: DMatrix::identity(n, n),
            d: DVector::from_element(n, 1.0),
            p_sigma: DVector::zeros(n),
            p_c: DVector::zeros(n),
            generation: 0,
            evaluations: 0,
            rng: Rng::new(seed),
            pending: None,
            best_history: VecDeque::new(),
            best_values: Vec::new(),
            median_values: Vec::new(),
            stopped: None,
        }
    }

    pub fn with_tolerances(mut self, tolerances: Tolerances) -> Self {
        self.tolerances = tolerances;
        self
    }

    pub fn dimension(&self) -> usize {
        self.parameters.n
    }

    pub fn population(&self) -> usize {
        self.parameters.lambda
    }

    pub fn mean(&self) -> Vec<f64> {
        self.mean.iter().copied().collect()
    }

    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    pub fn generation(&self) -> u64 {
        self.generation
    }

    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    /// Why the run stopped, once it has.
    pub fn stopped(&self) -> Option<Termination> {
        self.stopped
    }

    /// The condition number of C.
    pub fn condition(&self) -> f64 {
        let max = self.d.max();
        let min = self.d.min();
        (max / min).powi(2)
    }

    /// The population of this generation: lambda points x = m + sigma B D z, z ~ N(0, I). Asking
    /// twice without telling returns the same points.
    pub fn ask(&mut self) -> Vec<Vec<f64>> {
        if self.pending.is_none() {
            let n = self.parameters.n;
            let bd = &self.b * DMatrix::from_diagonal(&self.d);
            let ys: Vec<DVector<f64>> = (0..self.parameters.lambda)
                .map(|_| {
                    let z = DVector::from_fn(n, |_, _| self.rng.normal());
                    &bd * z
                })
                .collect();
            self.pending = Some(ys);
        }
        let ys = self.pending.as_ref().expect("pending population");
        ys.iter()
            .map(|y| (&self.mean + self.sigma * y).iter().copied().collect())
            .collect()
    }

    /// Tell the values of the population asked (lower is better; NaN ranks last). Ties keep
    /// the order of the population.
    pub fn tell_values(&mut self, values: &[f64]) {
        let order = order_by_value(values);
        self.tell(&order, values);
    }

    /// Tell the ranking of the population asked: `order` lists its indices best first;
    /// `values` (one per candidate, in population order) are only read by the termination
    /// criteria (give +inf for candidates that have no comparable value, e.g. infeasible ones).
    pub fn tell(&mut self, order: &[usize], values: &[f64]) {
        let Some(ys) = self.pending.take() else {
            return;
        };
        let p = &self.parameters;
        let (n, lambda, mu) = (p.n, p.lambda, p.mu);
        assert_eq!(order.len(), lambda, "one rank per candidate");
        self.evaluations += lambda as u64;
        self.generation += 1;
        let sorted: Vec<&DVector<f64>> = order.iter().map(|&k| &ys[k]).collect();

        // C^-1/2 = B D^-1 B^T.
        let inv_d = self.d.map(|x| 1.0 / x);
        let inv_sqrt_c = &self.b * DMatrix::from_diagonal(&inv_d) * self.b.transpose();

        // Selection and recombination.
        let mut y_w = DVector::zeros(n);
        for i in 0..mu {
            y_w += p.weights[i] * sorted[i];
        }
        self.mean += self.sigma * &y_w; // c_m = 1

        // Step-size control.
        let cs = p.c_sigma;
        self.p_sigma =
            (1.0 - cs) * &self.p_sigma + (cs * (2.0 - cs) * p.mu_eff).sqrt() * (&inv_sqrt_c * &y_w);
        let ps_norm = self.p_sigma.norm();
        let h_sigma = ps_norm / (1.0 - (1.0 - cs).powi(2 * self.generation as i32)).sqrt()
            < (1.4 + 2.0 / (n as f64 + 1.0)) * p.chi_n;

        // Covariance matrix adaptation.
        let cc = p.c_c;
        self.p_c = (1.0 - cc) * &self.p_c
            + if h_sigma {
                (cc * (2.0 - cc) * p.mu_eff).sqrt()
            } else {
                0.0
            } * &y_w;
        let delta_h = if h_sigma { 0.0 } else { cc * (2.0 - cc) };
        let weight_sum: f64 = p.weights.iter().sum();
        let mut rank_mu = DMatrix::zeros(n, n);
        for (i, y) in sorted.iter().enumerate() {
            let w = p.weights[i];
            let w_circ = if w >= 0.0 {
                w
            } else {
                let s = (&inv_sqrt_c * *y).norm_squared();
                if s > 0.0 {
                    w * n as f64 / s
                } else {
                    0.0
                }
            };
            if w_circ != 0.0 {
                rank_mu += w_circ * (*y * y.transpose());
            }
        }
        self.c = (1.0 + p.c_1 * delta_h - p.c_1 - p.c_mu * weight_sum) * &self.c
            + p.c_1 * (&self.p_c * self.p_c.transpose())
            + p.c_mu * rank_mu;
        self.sigma *= ((cs / p.d_sigma) * (ps_norm / p.chi_n - 1.0)).exp();

        // Decomposition C = B D^2 B^T (every generation: n is small here).
        self.c = (&self.c + self.c.transpose()) * 0.5;
        let finite = self.c.iter().all(|x| x.is_finite()) && self.sigma.is_finite();
        if finite {
            let eigen = SymmetricEigen::new(self.c.clone());
            if eigen.eigenvalues.iter().all(|&e| e > 0.0) {
                self.d = eigen.eigenvalues.map(f64::sqrt);
                self.b = eigen.eigenvectors;
            } else {
                self.stopped = Some(Termination::Numerical);
            }
        } else {
            self.stopped = Some(Termination::Numerical);
        }

        // Values for the termination criteria.
        let mut ranked: Vec<f64> = order.iter().map(|&k| values[k]).collect();
        let best = ranked[0];
        ranked.sort_by(f64::total_cmp);
        let median = ranked[ranked.len() / 2];
        let history_len = 10 + (30.0 * n as f64 / lambda as f64).ceil() as usize;
        self.best_history.push_back(best);
        while self.best_history.len() > history_len {
            self.best_history.pop_front();
        }
        self.best_values.push(best);
        self.median_values.push(median);
        if self.stopped.is_none() {
            self.stopped = self.check(values, history_len);
        }
    }

    fn check(&self, values: &[f64], history_len: usize) -> Option<Termination> {
        let t = &self.tolerances;
        let n = self.parameters.n;
        let lambda = self.parameters.lambda;
        let g = self.generation;
        if t.max_generations > 0 && g >= t.max_generations {
            return Some(Termination::MaxGenerations);
        }
        let range = |v: &mut dyn Iterator<Item = f64>| {
            let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            });
            if lo.is_finite() && hi.is_finite() {
                hi - lo
            } else {
                f64::INFINITY
            }
        };
        let full = self.best_history.len() >= history_len;
        if full {
            let hist = range(&mut self.best_history.iter().copied());
            if hist == 0.0 {
                return Some(Termination::EqualFunValues);
            }
            let now = range(&mut values.iter().copied());
            if hist.max(now) < t.fun {
                return Some(Termination::TolFun);
            }
        }
        let diag: Vec<f64> = (0..n).map(|i| self.c[(i, i)].sqrt()).collect();
        if diag
            .iter()
            .zip(self.p_c.iter())
            .all(|(s, pc)| self.sigma * s < t.x && (self.sigma * pc).abs() < t.x)
        {
            return Some(Termination::TolX);
        }
        if self.condition() > t.condition {
            return Some(Termination::ConditionCov);
        }
        let axis = (g % n as u64) as usize;
        let shift = 0.1 * self.sigma * self.d[axis] * self.b.column(axis);
        if (0..n).all(|i| self.mean[i] + shift[i] == self.mean[i]) {
            return Some(Termination::NoEffectAxis);
        }
        if (0..n).any(|i| self.mean[i] + 0.2 * self.sigma * diag[i] == self.mean[i]) {
            return Some(Termination::NoEffectCoord);
        }
        if self.sigma / self.sigma0 > t.up_sigma * self.d.max() {
            return Some(Termination::TolUpSigma);
        }
        // Stagnation: over the last 20 % of the run (at least 120 + 30 n / lambda generations,
        // at most 20000), the median of the 20 newest best and median values is not better
        // than that of the 20 oldest.
        let min_len = 120 + (30.0 * n as f64 / lambda as f64).ceil() as usize;
        let len = ((0.2 * g as f64) as usize).max(min_len).min(20_000);
        if self.best_values.len() >= len && len >= 40 {
            let stagnant = |v: &[f64]| {
                let w = &v[v.len() - len..];
                median(&w[len - 20..]) >= median(&w[..20])
            };
            if stagnant(&self.best_values) && stagnant(&self.median_values) {
                return Some(Termination::Stagnation);
            }
        }
        None
    }
}

/// Indices of `values` sorted ascending, NaN last, ties in index order.
pub fn order_by_value(values: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| {
        let (x, y) = (values[a], values[b]);
        match (x.is_nan(), y.is_nan()) {
            (true, true) => std::cmp::Ordering::Equal,
            (true, false) => std::cmp::Ordering::Greater,
            (false, true) => std::cmp::Ordering::Less,
            _ => x.total_cmp(&y),
        }
        .then(a.cmp(&b))
    });
    order
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let k = s.len() / 2;
    if s.len() % 2 == 1 {
        s[k]
    } else {
        0.5 * (s[k - 1] + s[k])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_1_parameters_for_n_10() {
        // The tutorial's defaults at n = 10: lambda = 10, mu = 5; the positive weights sum to
        // one and the negative ones to at most alpha_mu^- and alpha_posdef^-.
        let p = Parameters::new(10, default_population(10));
        assert_eq!((p.lambda, p.mu), (10, 5));
        let pos: f64 = p.weights[..p.mu].iter().sum();
        assert!((pos - 1.0).abs() < 1e-15);
        let neg: f64 = p.weights[p.mu..].iter().map(|w| -w).sum();
        let alpha_posdef = (1.0 - p.c_1 - p.c_mu) / (10.0 * p.c_mu);
        assert!(neg > 0.0 && neg <= alpha_posdef + 1e-15 && neg <= 1.0 + p.c_1 / p.c_mu);
        assert!(p.weights.windows(2).all(|w| w[0] >= w[1]));
        // mu_eff of the log weights for lambda = 10 (computed by hand: 3.1672).
        assert!((p.mu_eff - 3.1672).abs() < 1e-4, "{}", p.mu_eff);
        assert!((p.chi_n - 10f64.sqrt() * (1.0 - 0.025 + 1.0 / 2100.0)).abs() < 1e-15);
        assert_eq!(default_population(2), 6);
        assert_eq!(default_population(5), 8);
    }

    #[test]
    fn ask_is_idempotent_until_tell() {
        let mut es = CmaEs::new(&[1.0, 2.0, 3.0], 0.5, 0, 7);
        let a = es.ask();
        let b = es.ask();
        assert_eq!(a, b);
        es.tell_values(&a.iter().map(|x| x.iter().sum::<f64>()).collect::<Vec<_>>());
        assert_ne!(es.ask(), a);
        assert_eq!(es.generation(), 1);
    }

    #[test]
    fn ranking_puts_nan_last_and_keeps_ties_in_order() {
        assert_eq!(
            order_by_value(&[3.0, f64::NAN, 1.0, 3.0, f64::NEG_INFINITY]),
            [4, 2, 0, 3, 1]
        );
    }
}
