// ffsweep GPU kernel, stage "crba": the composite rigid body algorithm (src/dynamics/crba.rs),
// the floating-base mass matrix M, stored as its packed lower triangle.

struct MassMatrix {
    // The entries on and below the diagonal, row by row (M is symmetric; rows and columns: 6
    // base, then one per joint).
    m: array<f32, N_TRI_V>,
}

// M at kinematics `k`. Composite inertias are summed tip to base, and each joint's column is
// written as soon as its subtree is complete.
fn crba(k: Kinematics) -> MassMatrix {
    var out: MassMatrix;
    var composite = INERTIA_ZERO;
    for (var j = N_JOINTS - 1u; j >= 0u; j--) { // @unroll
        // Joint j moves body j + 1 and everything beyond it: composite = Ic_{j+1}.
        composite = inertia_add(composite, k.inertia[j + 1u]);
        let f = inertia_mul(composite, k.sub[j]);
        for (var c = 0u; c <= j; c++) { // @unroll
            out.m[@tri(6u + j, 6u + c)] = power(k.sub[c], f);
        }
        let b = base_force(k.rot0, k.pos0, f);
        out.m[@tri(6u + j, 0u)] = b.lin.x;
        out.m[@tri(6u + j, 1u)] = b.lin.y;
        out.m[@tri(6u + j, 2u)] = b.lin.z;
        out.m[@tri(6u + j, 3u)] = b.ang.x;
        out.m[@tri(6u + j, 4u)] = b.ang.y;
        out.m[@tri(6u + j, 5u)] = b.ang.z;
    }
    // The base block: Ic_0 = the whole robot.
    composite = inertia_add(composite, k.inertia[0]);
    for (var c = 0u; c < 6u; c++) { // @unroll
        let b = base_force(k.rot0, k.pos0, inertia_mul(composite, base_subspace(k.rot0[c % 3u], k.pos0, c >= 3u)));
        let col = array<f32, 6>(b.lin.x, b.lin.y, b.lin.z, b.ang.x, b.ang.y, b.ang.z);
        for (var r = c; r < 6u; r++) { // @unroll
            out.m[@tri(r, c)] = col[r];
        }
    }
    return out;
}
