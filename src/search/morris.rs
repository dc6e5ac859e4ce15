//! Morris screening (Morris, Technometrics 33(2), 1991; mu* from Campolongo, Cariboni and
//! Saltelli, Environ. Model. Softw. 22, 2007): the cheap option, d + 1 model runs per
//! trajectory instead of the d + 2 per base sample of the Sobol indices, for ranking factors.
//!
//! A trajectory on the p-level grid {0, 1/(p-1), ..., 1} of the unit cube (p even) starts at a
//! random base point whose coordinates are levels l/(p-1) with l < p/2, and moves one factor
//! at a time, in a random order, by Delta = p / (2 (p - 1)) up or down (a random direction per
//! factor; a factor going down starts at base + Delta). Trajectory t comes from its own random
//! stream, so a row is computed from its index alone.
//!
//! Elementary effect of factor i on one trajectory: (f(x with x_i high) - f(x with x_i low)) /
//! Delta, Delta in unit-cube units (as SALib 1.6's `morris.analyze`, so the numbers agree on
//! the same inputs and outputs). Statistics per factor: mu (mean effect), mu* (mean absolute
//! effect), sigma (standard deviation, ddof = 1) and a bootstrap confidence half-width of mu*
//! (z * sd of mu* over resamples of the effects). Effects with a non-finite output are dropped.

use super::stats::{mean, normal_quantile, variance};
use crate::sweep::rng::{derive, Rng};

/// The trajectory design.
pub struct MorrisDesign {
    pub factors: usize,
    pub trajectories: u64,
    pub levels: u32,
    seed: u64,
}

impl MorrisDesign {
    /// `levels` must be even and at least 2.
    pub fn new(factors: usize, trajectories: u64, levels: u32, seed: u64) -> Self {
        MorrisDesign {
            factors,
            trajectories,
            levels,
            seed,
        }
    }

    /// The grid step Delta = p / (2 (p - 1)).
    pub fn delta(&self) -> f64 {
        delta(self.levels)
    }

    pub fn rows(&self) -> u64 {
        self.trajectories * (self.factors as u64 + 1)
    }

    /// The d + 1 points of trajectory `t`.
    pub fn trajectory(&self, t: u64) -> Vec<Vec<f64>> {
        let d = self.factors;
        let p = self.levels.max(2) as u64;
        let step = self.delta();
        let mut rng = Rng::new(derive(self.seed, 21, t));
        let base: Vec<f64> = (0..d)
            .map(|_| rng.below(p / 2) as f64 / (p - 1) as f64)
            .collect();
        let up: Vec<bool> = (0..d).map(|_| rng.uniform() < 0.5).collect();
        let mut order: Vec<usize> = (0..d).collect();
        for i in (1..d).rev() {
            let j = rng.below(i as u64 + 1) as usize;
            order.swap(i, j);
        }
        let mut x: Vec<f64> = (0..d)
            .map(|i| if up[i] { base[i] } else { base[i] + step })
            .collect();
        let mut points = vec![x.clone()];
        for &i in &order {
            x[i] = if up[i] { base[i] + step } else { base[i] };
            points.push(x.clone());
        }
        points
    }

    /// Row `r` of the design (trajectory r / (d + 1), point r % (d + 1)).
    pub fn row(&self, r: u64) -> Vec<f64> {
        let k = self.factors as u64 + 1;
        self.trajectory(r / k).swap_remove((r % k) as usize)
    }
}

/// Delta = p / (2 (p - 1)) for p levels.
pub fn delta(levels: u32) -> f64 {
    let p = levels as f64;
    p / (2.0 * (p - 1.0))
}

/// Morris statistics per factor.
#[derive(Clone, Debug, PartialEq)]
pub struct MorrisIndices {
    pub mu: Vec<f64>,
    pub mu_star: Vec<f64>,
    pub sigma: Vec<f64>,
    pub mu_star_conf: Vec<f64>,
    /// Elementary effects used per factor.
    pub effects: Vec<usize>,
}

/// The Morris statistics of inputs `x` (rows of d values, trajectories of d + 1 rows one after
/// the other, any scaling) and outputs `y`, for `levels` grid levels, with `resamples`
/// bootstrap resamples at confidence `level`, seeded.
pub fn analyze(
    x: &[Vec<f64>],
    y: &[f64],
    levels: u32,
    resamples: usize,
    level: f64,
    seed: u64,
) -> Result<MorrisIndices, String> {
    let d = x.first().map_or(0, Vec::len);
    let k = d + 1;
    if d == 0 || x.len() != y.len() || !x.len().is_multiple_of(k) {
        return Err(format!(
            "expected trajectories of {k} rows with one output each, got {} rows and {} outputs",
            x.len(),
            y.len()
        ));
    }
    let step = delta(levels);
    let mut effects: Vec<Vec<f64>> = vec![Vec::new(); d];
    for (t, rows) in x.chunks(k).enumerate() {
        for s in 0..d {
            let (r0, r1) = (t * k + s, t * k + s + 1);
            let changed: Vec<usize> = (0..d).filter(|&i| rows[s + 1][i] != rows[s][i]).collect();
            let [i] = changed[..] else {
                return Err(format!(
                    "trajectory {t}, step {s}: expected one factor to change, {} did",
                    changed.len()
                ));
            };
            let ee = if rows[s + 1][i] > rows[s][i] {
                (y[r1] - y[r0]) / step
            } else {
                (y[r0] - y[r1]) / step
            };
            if ee.is_finite() {
                effects[i].push(ee);
            }
        }
    }
    let q = normal_quantile(0.5 + level / 2.0);
    let mut rng = Rng::new(seed);
    let mut out = MorrisIndices {
        mu: Vec::new(),
        mu_star: Vec::new(),
        sigma: Vec::new(),
        mu_star_conf: Vec::new(),
        effects: Vec::new(),
    };
    for e in &effects {
        let abs: Vec<f64> = e.iter().map(|v| v.abs()).collect();
        out.mu.push(mean(e));
        out.mu_star.push(mean(&abs));
        out.sigma.push(variance(e, 1).sqrt());
        out.effects.push(e.len());
        let boot: Vec<f64> = (0..resamples)
            .map(|_| {
                let s: f64 = (0..e.len())
                    .map(|_| abs[rng.below(e.len() as u64) as usize])
                    .sum();
                s / e.len() as f64
            })
            .collect();
        out.mu_star_conf.push(if e.is_empty() || resamples < 2 {
            f64::NAN
        } else {
            q * variance(&boot, 1).sqrt()
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trajectories_step_one_factor_by_delta_on_the_grid() {
        let design = MorrisDesign::new(5, 20, 4, 9);
        assert!((design.delta() - 2.0 / 3.0).abs() < 1e-15);
        for t in 0..20 {
            let pts = design.trajectory(t);
            assert_eq!(pts.len(), 6);
            let mut moved = [false; 5];
            for w in pts.windows(2) {
                let diff: Vec<usize> = (0..5).filter(|&i| w[0][i] != w[1][i]).collect();
                assert_eq!(diff.len(), 1);
                let i = diff[0];
                assert!(((w[1][i] - w[0][i]).abs() - 2.0 / 3.0).abs() < 1e-12);
                assert!(!moved[i]);
                moved[i] = true;
            }
            for p in &pts {
                for &v in p {
                    let level = v * 3.0;
                    assert!((level - level.round()).abs() < 1e-12 && (0.0..=1.0).contains(&v));
                }
            }
        }
        assert_eq!(design.row(7), design.trajectory(1)[1]);
    }

    #[test]
    fn linear_model_effects_are_its_slopes_in_unit_cube_units() {
        // y = 3 x1 - 2 x2 + 0 x3: every elementary effect of factor i is its slope.
        let design = MorrisDesign::new(3, 30, 4, 2);
        let x: Vec<Vec<f64>> = (0..design.rows()).map(|r| design.row(r)).collect();
        let y: Vec<f64> = x.iter().map(|p| 3.0 * p[0] - 2.0 * p[1]).collect();
        let m = analyze(&x, &y, 4, 100, 0.95, 1).unwrap();
        for (got, want) in m.mu.iter().zip([3.0, -2.0, 0.0]) {
            assert!((got - want).abs() < 1e-12, "{m:?}");
        }
        assert!((m.mu_star[1] - 2.0).abs() < 1e-12);
        assert!(m.sigma.iter().all(|s| s.abs() < 1e-12));
        assert!(m.mu_star_conf.iter().all(|c| c.abs() < 1e-12));
    }
}
