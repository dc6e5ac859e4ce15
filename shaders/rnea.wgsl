// ffsweep GPU kernel, part 6 of 10: recursive Newton-Euler bias forces and the generalized force
// of a wrench (src/dynamics/rnea.rs).

var<private> bias: array<f32, 16>;
// Generalized forces of the step (contact, end stops; the command is added in the solve).
var<private> genf: array<f32, 16>;
var<private> body_force: array<Force, 11>;
// Running sums of the recursion.
var<private> accel: Motion;
var<private> subtree: Force;

fn set_base_entries(v: ptr<private, array<f32, 16>>, b: Force) {
    (*v)[0] = b.lin.x;
    (*v)[1] = b.lin.y;
    (*v)[2] = b.lin.z;
    (*v)[3] = b.ang.x;
    (*v)[4] = b.ang.y;
    (*v)[5] = b.ang.z;
}

fn rnea_forward(i: u32) {
    if (i >= N_JOINTS) {
        return;
    }
    let vi = twist[i + 1u];
    accel = motion_add(accel, cross_motion(vi, motion_scale(sub[i], st.vel_hi[6u + i])));
    let inert = inertia[i + 1u];
    body_force[i + 1u] = force_add(inertia_mul(inert, accel), cross_force(vi, inertia_mul(inert, vi)));
}

fn rnea_backward(i: u32) {
    if (i >= N_JOINTS) {
        return;
    }
    subtree = force_add(subtree, body_force[i + 1u]);
    bias[6u + i] = power(sub[i], subtree);
}

// b(q, v): Coriolis and centrifugal bias, no gravity. No loops.
fn bias_forces() {
    accel = MOTION_ZERO;
    let v0 = twist[0];
    body_force[0] = cross_force(v0, inertia_mul(inertia[0], v0));
    rnea_forward(0u);
    rnea_forward(1u);
    rnea_forward(2u);
    rnea_forward(3u);
    rnea_forward(4u);
    rnea_forward(5u);
    rnea_forward(6u);
    rnea_forward(7u);
    rnea_forward(8u);
    rnea_forward(9u);
    subtree = FORCE_ZERO;
    rnea_backward(9u);
    rnea_backward(8u);
    rnea_backward(7u);
    rnea_backward(6u);
    rnea_backward(5u);
    rnea_backward(4u);
    rnea_backward(3u);
    rnea_backward(2u);
    rnea_backward(1u);
    rnea_backward(0u);
    subtree = force_add(subtree, body_force[0]);
    set_base_entries(&bias, base_force(subtree));
}

fn add_ee_wrench_joint(j: u32, f: Force) {
    if (j >= N_JOINTS) {
        return;
    }
    genf[6u + j] += power(sub[j], f);
}

// genf += the generalized force of wrench f acting on the EE body (it moves with every joint).
fn add_ee_wrench(f: Force) {
    let b = base_force(f);
    genf[0] += b.lin.x;
    genf[1] += b.lin.y;
    genf[2] += b.lin.z;
    genf[3] += b.ang.x;
    genf[4] += b.ang.y;
    genf[5] += b.ang.z;
    add_ee_wrench_joint(0u, f);
    add_ee_wrench_joint(1u, f);
    add_ee_wrench_joint(2u, f);
    add_ee_wrench_joint(3u, f);
    add_ee_wrench_joint(4u, f);
    add_ee_wrench_joint(5u, f);
    add_ee_wrench_joint(6u, f);
    add_ee_wrench_joint(7u, f);
    add_ee_wrench_joint(8u, f);
    add_ee_wrench_joint(9u, f);
}
