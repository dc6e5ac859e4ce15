// ffsweep GPU kernel, stage "rnea": recursive Newton-Euler bias forces and the generalized force
// of a wrench (src/dynamics/rnea.rs).

// b(q, v): Coriolis and centrifugal bias at kinematics `k` and joint rates of state `s`, no
// gravity.
fn bias_forces(k: Kinematics, s: ptr<function, State>) -> array<f32, NV> {
    var bias: array<f32, NV>;
    var body_force: array<Force, N_BODIES>;
    var accel = MOTION_ZERO;
    body_force[0] = cross_force(k.twist[0], inertia_mul(k.inertia[0], k.twist[0]));
    for (var i = 0u; i < N_JOINTS; i++) { // @unroll
        let vi = k.twist[i + 1u];
        accel = motion_add(accel, cross_motion(vi, motion_scale(k.sub[i], (*s).vel_hi[6u + i])));
        let inert = k.inertia[i + 1u];
        body_force[i + 1u] = force_add(inertia_mul(inert, accel), cross_force(vi, inertia_mul(inert, vi)));
    }
    var subtree = FORCE_ZERO;
    for (var i = N_JOINTS - 1u; i >= 0u; i--) { // @unroll
        subtree = force_add(subtree, body_force[i + 1u]);
        bias[6u + i] = power(k.sub[i], subtree);
    }
    subtree = force_add(subtree, body_force[0]);
    let b = base_force(k.rot0, k.pos0, subtree);
    bias[0] = b.lin.x;
    bias[1] = b.lin.y;
    bias[2] = b.lin.z;
    bias[3] = b.ang.x;
    bias[4] = b.ang.y;
    bias[5] = b.ang.z;
    return bias;
}

// The generalized force of wrench `f` acting on the EE body (it moves with every joint).
fn ee_wrench_forces(k: Kinematics, f: Force) -> array<f32, NV> {
    var out: array<f32, NV>;
    let b = base_force(k.rot0, k.pos0, f);
    out[0] = b.lin.x;
    out[1] = b.lin.y;
    out[2] = b.lin.z;
    out[3] = b.ang.x;
    out[4] = b.ang.y;
    out[5] = b.ang.z;
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        out[6u + j] = power(k.sub[j], f);
    }
    return out;
}
