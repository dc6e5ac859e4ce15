// ffsweep GPU kernel, stage "condition": the condition number of the GJM (the CPU: ratio of the
// extreme singular values from the eigenvalues of J J^T, src/control/mod.rs) by one-sided Jacobi
// on its six rows: the singular values are the norms of the orthogonalised rows.
// Loops: JACOBI_SWEEPS per check (counted in src/backend/gpu/budget.rs); the 15 row pairs of a
// sweep are unrolled.

const JACOBI_SWEEPS: u32 = 8u;

fn row_dot(a: Row, b: Row) -> f32 {
    var s = 0.0;
    for (var k = 0u; k < N_REVOLUTE; k++) { // @unroll
        s += a[k] * b[k];
    }
    return s;
}

fn condition_number(jd: Gjm) -> f32 {
    var rows = jd.j;
    for (var sweep = 0u; sweep < JACOBI_SWEEPS; sweep++) {
        for (var p = 0u; p < 5u; p++) { // @unroll
            for (var q = p + 1u; q < 6u; q++) { // @unroll
                // One Jacobi rotation of rows p and q.
                let a = rows[p];
                let b = rows[q];
                let alpha = row_dot(a, a);
                let beta = row_dot(b, b);
                let gamma = row_dot(a, b);
                if (abs(gamma) > 1e-9 * sqrt(alpha * beta) && gamma != 0.0) {
                    let zeta = (beta - alpha) / (2.0 * gamma);
                    let t = select(sign(zeta) / (abs(zeta) + sqrt(1.0 + zeta * zeta)), 1.0, zeta == 0.0);
                    let c = 1.0 / sqrt(1.0 + t * t);
                    let s = c * t;
                    for (var k = 0u; k < N_REVOLUTE; k++) { // @unroll
                        rows[p][k] = a[k] * c - b[k] * s;
                        rows[q][k] = a[k] * s + b[k] * c;
                    }
                }
            }
        }
    }
    var hi = 0.0;
    var lo = 3.0e38;
    var all_finite = true;
    for (var r = 0u; r < 6u; r++) { // @unroll
        let n = row_dot(rows[r], rows[r]);
        hi = max(hi, n);
        lo = min(lo, n);
        all_finite = all_finite && finite(n);
    }
    // Not finite or rank-deficient: reported as the largest f32 (the host reads infinity).
    if (!all_finite || !(lo > 0.0)) {
        return 3.0e38;
    }
    return sqrt(hi / lo);
}
