//! Variance-based (Sobol) sensitivity indices from a Saltelli design.
//!
//! Design (Saltelli 2002; Saltelli et al., Comput. Phys. Commun. 181, 2010): two independent
//! N x d sample matrices A and B in the unit cube and, for each factor j, the matrix AB_j (A
//! with its column j taken from B): N (d + 2) model runs. Rows are in SALib's order, base
//! sample by base sample: A_i, AB_1i, ..., AB_di, B_i. A and B are the two halves of one
//! 2d-dimensional Sobol sequence with a random digital shift where 2d <= 16, else uniform
//! pseudo-random; a point is computed from its index alone.
//!
//! Estimators, as SALib 1.6's `sobol.analyze` computes them (so the numbers agree on the same
//! outputs): the outputs are first standardised by the mean and standard deviation of all
//! N (d + 2) of them, then with V = var([f(A); f(B)]) (population variance of 2N values)
//!
//! - first order (Saltelli 2010): S_j = mean(f(B) (f(AB_j) - f(A))) / V
//! - total (Jansen 1999): ST_j = mean((f(A) - f(AB_j))^2) / (2 V)
//!
//! and both are 0 when the outputs are constant. Confidence intervals: the estimators are
//! recomputed on `resamples` bootstrap resamples of the N base samples (rows of A, B and every
//! AB_j drawn together, with replacement); the half-width is z * sd (sd with ddof = 1, z the
//! normal quantile of 1/2 + level/2), SALib's normal-approximation interval.

use super::stats::{mean, normal_quantile, variance};
use crate::sweep::rng::{derive, Rng};
use crate::sweep::sobol::{Sobol, MAX_DIMENSIONS};

/// The Saltelli design for `factors` factors and `base_samples` base samples.
pub struct SaltelliDesign {
    pub factors: usize,
    pub base_samples: u64,
    sobol: Option<Sobol>,
    seed: u64,
}

impl SaltelliDesign {
    pub fn new(factors: usize, base_samples: u64, seed: u64) -> Self {
        let dims = 2 * factors;
        let sobol = (dims <= MAX_DIMENSIONS).then(|| {
            let shifts = (0..dims)
                .map(|d| (derive(seed, 11, d as u64) >> 32) as u32)
                .collect();
            Sobol::new(dims, shifts)
        });
        SaltelliDesign {
            factors,
            base_samples,
            sobol,
            seed,
        }
    }

    /// Whether A and B come from a Sobol sequence (else pseudo-random).
    pub fn is_quasi_random(&self) -> bool {
        self.sobol.is_some()
    }

    /// Model runs: N (d + 2).
    pub fn rows(&self) -> u64 {
        self.base_samples * (self.factors as u64 + 2)
    }

    /// Rows A_i and B_i.
    pub fn base(&self, i: u64) -> (Vec<f64>, Vec<f64>) {
        let d = self.factors;
        let full: Vec<f64> = match &self.sobol {
            Some(s) => (0..2 * d).map(|k| s.point(i, k)).collect(),
            None => {
                let mut rng = Rng::new(derive(self.seed, 12, i));
                (0..2 * d).map(|_| rng.uniform()).collect()
            }
        };
        (full[..d].to_vec(), full[d..].to_vec())
    }

    /// Row `r` of the design, in the unit cube, and which block it belongs to.
    pub fn row(&self, r: u64) -> (Vec<f64>, Block) {
        let step = self.factors as u64 + 2;
        let (i, k) = (r / step, (r % step) as usize);
        let (a, b) = self.base(i);
        if k == 0 {
            (a, Block::A)
        } else if k == self.factors + 1 {
            (b, Block::B)
        } else {
            let mut ab = a;
            ab[k - 1] = b[k - 1];
            (ab, Block::AB(k - 1))
        }
    }
}

/// Which matrix a design row belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Block {
    A,
    AB(usize),
    B,
}

/// First-order and total indices of each factor with their confidence half-widths.
#[derive(Clone, Debug, PartialEq)]
pub struct SobolIndices {
    pub first: Vec<f64>,
    pub first_conf: Vec<f64>,
    pub total: Vec<f64>,
    pub total_conf: Vec<f64>,
    /// Base samples used.
    pub base_samples: usize,
}

/// Keep only the base samples whose d + 2 outputs are all finite: (outputs, samples dropped).
pub fn complete_samples(y: &[f64], factors: usize) -> (Vec<f64>, usize) {
    let step = factors + 2;
    let mut kept = Vec::with_capacity(y.len());
    let mut dropped = 0;
    for block in y.chunks(step) {
        if block.len() == step && block.iter().all(|v| v.is_finite()) {
            kept.extend_from_slice(block);
        } else {
            dropped += 1;
        }
    }
    (kept, dropped)
}

/// The indices from the outputs `y` of a Saltelli design of `factors` factors (N (d + 2) values
/// in the design's row order), with `resamples` bootstrap resamples at confidence `level`,
/// seeded. Errors when the length does not fit or a value is not finite.
pub fn analyze(
    y: &[f64],
    factors: usize,
    resamples: usize,
    level: f64,
    seed: u64,
) -> Result<SobolIndices, String> {
    let d = factors;
    let step = d + 2;
    if d == 0 || y.is_empty() || !y.len().is_multiple_of(step) {
        return Err(format!(
            "expected N ({d} + 2) outputs for {d} factors, got {}",
            y.len()
        ));
    }
    if let Some(v) = y.iter().find(|v| !v.is_finite()) {
        return Err(format!("every output must be finite, got {v}"));
    }
    let n = y.len() / step;
    // Standardise as SALib does.
    let m = mean(y);
    let sd = variance(y, 0).sqrt();
    let z: Vec<f64> = if sd > 0.0 {
        y.iter().map(|v| (v - m) / sd).collect()
    } else {
        y.iter().map(|v| v - m).collect()
    };
    let a: Vec<f64> = (0..n).map(|i| z[i * step]).collect();
    let b: Vec<f64> = (0..n).map(|i| z[i * step + step - 1]).collect();
    let ab: Vec<Vec<f64>> = (0..d)
        .map(|j| (0..n).map(|i| z[i * step + 1 + j]).collect())
        .collect();
    let all: Vec<usize> = (0..n).collect();
    let (first, total) = estimate(&a, &b, &ab, &all);
    let q = normal_quantile(0.5 + level / 2.0);
    let mut rng = Rng::new(seed);
    let mut first_boot = vec![Vec::with_capacity(resamples); d];
    let mut total_boot = vec![Vec::with_capacity(resamples); d];
    let mut constant = true;
    for _ in 0..resamples {
        let rows: Vec<usize> = (0..n).map(|_| rng.below(n as u64) as usize).collect();
        let (f, t) = estimate(&a, &b, &ab, &rows);
        constant &= range_is_zero(&a, &b, &rows);
        for j in 0..d {
            first_boot[j].push(f[j]);
            total_boot[j].push(t[j]);
        }
    }
    let conf = |boot: &Vec<f64>| {
        if constant || resamples < 2 {
            0.0
        } else {
            q * variance(boot, 1).sqrt()
        }
    };
    Ok(SobolIndices {
        first,
        first_conf: first_boot.iter().map(conf).collect(),
        total,
        total_conf: total_boot.iter().map(conf).collect(),
        base_samples: n,
    })
}

fn range_is_zero(a: &[f64], b: &[f64], rows: &[usize]) -> bool {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &i in rows {
        for v in [a[i], b[i]] {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    hi - lo == 0.0
}

/// S_j and ST_j on the base samples `rows` (with repeats for a bootstrap resample).
fn estimate(a: &[f64], b: &[f64], ab: &[Vec<f64>], rows: &[usize]) -> (Vec<f64>, Vec<f64>) {
    let k = rows.len() as f64;
    let both: Vec<f64> = rows
        .iter()
        .map(|&i| a[i])
        .chain(rows.iter().map(|&i| b[i]))
        .collect();
    let (lo, hi) = both
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    let v = variance(&both, 0);
    let d = ab.len();
    if hi - lo <= f64::EPSILON || v <= f64::EPSILON {
        return (vec![0.0; d], vec![0.0; d]);
    }
    let mut first = Vec::with_capacity(d);
    let mut total = Vec::with_capacity(d);
    for abj in ab {
        let s1: f64 = rows.iter().map(|&i| b[i] * (abj[i] - a[i])).sum::<f64>() / k;
        let st: f64 = rows
            .iter()
            .map(|&i| (a[i] - abj[i]) * (a[i] - abj[i]))
            .sum::<f64>()
            / k;
        first.push(s1 / v);
        total.push(0.5 * st / v);
    }
    (first, total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_follow_salib_order() {
        let d = SaltelliDesign::new(3, 8, 1);
        assert!(d.is_quasi_random());
        assert_eq!(d.rows(), 40);
        let (a, b) = d.base(2);
        let r = 2 * 5;
        assert_eq!(d.row(r), (a.clone(), Block::A));
        assert_eq!(d.row(r + 4), (b.clone(), Block::B));
        let (ab2, block) = d.row(r + 2);
        assert_eq!(block, Block::AB(1));
        assert_eq!(ab2, vec![a[0], b[1], a[2]]);
        // Beyond 8 factors the design is pseudo-random.
        assert!(!SaltelliDesign::new(9, 8, 1).is_quasi_random());
    }

    #[test]
    fn additive_model_has_equal_first_and_total_indices() {
        // y = x1 + 2 x2 on uniform inputs: variance shares 1/5 and 4/5, no interaction.
        let design = SaltelliDesign::new(2, 4096, 3);
        let y: Vec<f64> = (0..design.rows())
            .map(|r| {
                let (x, _) = design.row(r);
                x[0] + 2.0 * x[1]
            })
            .collect();
        let s = analyze(&y, 2, 200, 0.95, 1).unwrap();
        for (got, want) in [
            (s.first[0], 0.2),
            (s.first[1], 0.8),
            (s.total[0], 0.2),
            (s.total[1], 0.8),
        ] {
            assert!((got - want).abs() < 0.02, "{s:?}");
        }
    }

    #[test]
    fn constant_outputs_give_zero_indices() {
        let s = analyze(&[2.0; 40], 3, 10, 0.95, 1).unwrap();
        assert!(s
            .first
            .iter()
            .chain(&s.total)
            .chain(&s.first_conf)
            .all(|&v| v == 0.0));
        assert!(analyze(&[1.0; 7], 3, 10, 0.95, 1).is_err());
        assert!(analyze(&[f64::NAN; 5], 3, 10, 0.95, 1).is_err());
        let (kept, dropped) = complete_samples(&[1.0, 2.0, 3.0, f64::NAN, 5.0, 6.0], 1);
        assert_eq!((kept, dropped), (vec![1.0, 2.0, 3.0], 1));
    }
}
