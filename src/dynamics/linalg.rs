//! Small dense linear algebra on fixed-size arrays, operating on a leading n x n block: the
//! step's matrices have a size fixed by the model, so nothing is allocated. Written as plain
//! loops so that the WGSL kernels can mirror them line for line.

/// In-place Cholesky factorisation A = L L^T of the leading `n x n` block (lower triangle holds
/// L on return). Returns false where A is not positive definite.
pub fn cholesky<const N: usize>(a: &mut [[f64; N]; N], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j][j] = d;
        let inv = 1.0 / d;
        for i in j + 1..n {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s * inv;
        }
    }
    true
}

/// Solve L L^T x = b in place, L from [`cholesky`].
pub fn cholesky_solve<const N: usize>(l: &[[f64; N]; N], n: usize, b: &mut [f64; N]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * b[k];
        }
        b[i] = s / l[i][i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k][i] * b[k];
        }
        b[i] = s / l[i][i];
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
}
