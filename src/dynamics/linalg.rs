//! Small dense linear algebra on fixed-size arrays, operating on a leading n x n block: the
//! step's matrices have a size fixed by the model, so nothing is allocated. Written as plain
//! loops so that the WGSL kernels can mirror them line for line.

use crate::real::{Mask, Real};

/// In-place Cholesky factorisation A = L L^T of the leading `n x n` block: on return the
/// strict lower triangle holds L and the diagonal holds 1 / L_jj (so that the solve multiplies
/// instead of dividing; the GPU kernel stores it the same way). Reads and writes the lower
/// triangle only. The mask is clear in the lanes where A is not positive definite; there the
/// factor is garbage (a unit pivot replaces the bad one so that the other lanes go on).
#[inline(always)]
pub fn cholesky<S: Real, const N: usize>(a: &mut [[S; N]; N], n: usize) -> S::Mask {
    let mut ok = S::Mask::splat(true);
    for j in 0..n {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k];
        }
        let bad = d.le(S::zero()).or(d.is_finite().not());
        ok = ok.and(bad.not());
        let inv = S::one() / S::select(bad, S::one(), d).sqrt();
        a[j][j] = inv;
        for i in j + 1..n {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s * inv;
        }
    }
    ok
}

/// Solve L L^T x = b in place, L from [`cholesky`] (reciprocal diagonal).
#[inline(always)]
pub fn cholesky_solve<S: Real, const N: usize>(l: &[[S; N]; N], n: usize, b: &mut [S; N]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * b[k];
        }
        b[i] = s * l[i][i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k][i] * b[k];
        }
        b[i] = s * l[i][i];
    }
}

/// Eigenvalues of the leading `n x n` block of the symmetric `a` by cyclic Jacobi rotations
/// (a fixed number of sweeps, so that every lane does the same work; the off-diagonal part
/// shrinks quadratically, and 10 sweeps reach rounding level for the 6 x 6 matrices here).
/// `a` is overwritten; the eigenvalues are its diagonal on return.
#[inline(always)]
pub fn symmetric_eigenvalues<S: Real, const N: usize>(a: &mut [[S; N]; N], n: usize) {
    const SWEEPS: usize = 10;
    let zero = S::zero();
    let one = S::one();
    for _ in 0..SWEEPS {
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p][q];
                let skip = apq.eq_mask(zero);
                // The rotation that zeroes a[p][q] (Golub and Van Loan, algorithm 8.4.1).
                let theta = (a[q][q] - a[p][p]) / (S::splat(2.0) * S::select(skip, one, apq));
                let t = S::select(theta.lt(zero), -one, one)
                    / (theta.abs() + (theta * theta + one).sqrt());
                let t = S::select(skip.or(theta.is_finite().not()), zero, t);
                let c = one / (t * t + one).sqrt();
                let s = t * c;
                for k in 0..n {
                    let akp = a[k][p];
                    let akq = a[k][q];
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let apk = a[p][k];
                    let aqk = a[q][k];
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_spd_system() {
        let mut a = [[0.0; 4]; 4];
        let m = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        for i in 0..3 {
            a[i][..3].copy_from_slice(&m[i]);
        }
        let x = [1.0, -2.0, 0.5];
        let mut b = [0.0; 4];
        for i in 0..3 {
            b[i] = (0..3).map(|k| m[i][k] * x[k]).sum();
        }
        assert!(cholesky(&mut a, 3));
        cholesky_solve(&a, 3, &mut b);
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-14);
        }
    }

    #[test]
    fn cholesky_refuses_an_indefinite_matrix() {
        let mut a = [[1.0, 2.0], [2.0, 1.0]];
        assert!(!cholesky(&mut a, 2));
    }

    #[test]
    fn jacobi_eigenvalues_match_nalgebra() {
        let mut s = 12345u64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for _ in 0..50 {
            // J J^T of a random 6 x 7 matrix with a spread of scales, as the GJM gives.
            let j = nalgebra::SMatrix::<f64, 6, 7>::from_fn(|r, _| {
                next() * 10f64.powf(r as f64 * 0.4 - 1.0)
            });
            let m = j * j.transpose();
            let mut a = [[0.0; 6]; 6];
            for r in 0..6 {
                for c in 0..6 {
                    a[r][c] = m[(r, c)];
                }
            }
            symmetric_eigenvalues(&mut a, 6);
            let mut ours: Vec<f64> = (0..6).map(|k| a[k][k]).collect();
            ours.sort_by(f64::total_cmp);
            let mut theirs: Vec<f64> = m.symmetric_eigenvalues().iter().copied().collect();
            theirs.sort_by(f64::total_cmp);
            let scale = theirs[5];
            for k in 0..6 {
                assert!(
                    (ours[k] - theirs[k]).abs() < 1e-13 * scale,
                    "{ours:?} {theirs:?}"
                );
            }
            // The condition number, the quantity the simulator uses, to 1e-9 relative.
            let cond = |e: &[f64]| (e[5] / e[0]).sqrt();
            assert!((cond(&ours) / cond(&theirs) - 1.0).abs() < 1e-9);
        }
    }
}
