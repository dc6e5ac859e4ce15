// ffsweep GPU kernel, stage "solve": the implicit solve of the step (src/sim/integrator.rs,
// as the CPU step): (M + dt C) a = f - b + u_explicit - C v, with C the diagonal of the held
// command's velocity gains. By blocks: the base block Mbb (its Cholesky factor from the coupling
// stage), X = Mbb^-1 Mb_q, then the Schur complement S = M_qq + dt C - M_qb X of the joints.
// Where the slider is locked its row of S is the identity and its acceleration zero.

struct Solve {
    // Whether M (the base block and the Schur complement) was positive definite.
    ok: bool,
    accel: array<f32, NV>,
}

fn implicit_solve(mm: MassMatrix, bias: array<f32, NV>, genf: array<f32, NV>, s: ptr<function, State>, c: Coupling,
                  dt: f32, locked: bool) -> Solve {
    var y_b = array<f32, 6>(genf[0] - bias[0], genf[1] - bias[1], genf[2] - bias[2],
                            genf[3] - bias[3], genf[4] - bias[4], genf[5] - bias[5]);
    var lbb = c.lbb;
    chol_6_solve(&lbb, &y_b);
    var schur: array<f32, N_TRI_J>;
    var rhs: array<f32, N_JOINTS>;
    for (var i = 0u; i < N_JOINTS; i++) { // @unroll
        if (i < N_REVOLUTE || !locked) {
            for (var j = 0u; j <= i; j++) { // @unroll
                schur[@tri(i, j)] = mm.m[@tri(6u + i, 6u + j)]
                    - (mm.m[@tri(6u + i, 0u)] * c.x[0][j] + mm.m[@tri(6u + i, 1u)] * c.x[1][j]
                       + mm.m[@tri(6u + i, 2u)] * c.x[2][j] + mm.m[@tri(6u + i, 3u)] * c.x[3][j]
                       + mm.m[@tri(6u + i, 4u)] * c.x[4][j] + mm.m[@tri(6u + i, 5u)] * c.x[5][j]);
            }
            schur[@tri(i, i)] += dt * (*s).cmd_damping[i];
            rhs[i] = genf[6u + i] - bias[6u + i] + (*s).cmd_explicit[i] - (*s).cmd_damping[i] * (*s).vel_hi[6u + i]
                - (mm.m[@tri(6u + i, 0u)] * y_b[0] + mm.m[@tri(6u + i, 1u)] * y_b[1] + mm.m[@tri(6u + i, 2u)] * y_b[2]
                   + mm.m[@tri(6u + i, 3u)] * y_b[3] + mm.m[@tri(6u + i, 4u)] * y_b[4] + mm.m[@tri(6u + i, 5u)] * y_b[5]);
        } else {
            schur[@tri(i, i)] = 1.0;
        }
    }
    var out: Solve;
    out.ok = c.ok && chol_j(&schur);
    if (!out.ok) {
        return out;
    }
    chol_j_solve(&schur, &rhs);
    for (var k = 0u; k < 6u; k++) { // @unroll
        out.accel[k] = y_b[k];
    }
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        out.accel[6u + j] = rhs[j];
        for (var k = 0u; k < 6u; k++) { // @unroll
            out.accel[k] -= c.x[k][j] * rhs[j];
        }
    }
    return out;
}
