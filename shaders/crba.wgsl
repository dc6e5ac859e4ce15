// ffsweep GPU kernel, part 5 of 10: the composite rigid body algorithm (src/dynamics/crba.rs):
// the floating-base mass matrix, row-major MAX_DOF x MAX_DOF in `mass`, both triangles.

var<private> mass: array<f32, 256>;
var<private> composite: array<Inertia, 11>;
// f_j = Ic_{j+1} S_j of each joint column (kept for the GJM's rate, jacobian.wgsl).
var<private> column_force: array<Force, 10>;

fn mi(r: u32, c: u32) -> u32 {
    return r * MAX_DOF + c;
}

// S_base^T f: the generalized base force of wrench f, (linear, angular) in base axes.
fn base_force(f: Force) -> Force {
    let rt = transpose(rot[0]);
    return Force(rt * f.lin, rt * (f.ang - cross(pos[0], f.lin)));
}

// Base motion-subspace column c (0..6): base linear velocity in B (0..3), angular (3..6).
fn base_subspace(c: u32) -> Motion {
    let axis = rot[0][c % 3u];
    if (c < 3u) {
        return Motion(axis, vec3<f32>(0.0));
    }
    return Motion(cross(pos[0], axis), axis);
}

fn set_base_column(c: u32, b: Force) {
    mass[mi(0u, c)] = b.lin.x;
    mass[mi(1u, c)] = b.lin.y;
    mass[mi(2u, c)] = b.lin.z;
    mass[mi(3u, c)] = b.ang.x;
    mass[mi(4u, c)] = b.ang.y;
    mass[mi(5u, c)] = b.ang.z;
}

fn set_base_row(r: u32, b: Force) {
    mass[mi(r, 0u)] = b.lin.x;
    mass[mi(r, 1u)] = b.lin.y;
    mass[mi(r, 2u)] = b.lin.z;
    mass[mi(r, 3u)] = b.ang.x;
    mass[mi(r, 4u)] = b.ang.y;
    mass[mi(r, 5u)] = b.ang.z;
}

fn base_block_column(c: u32) {
    set_base_column(c, base_force(inertia_mul(composite[0], base_subspace(c))));
}

// Composite inertia of the subtree at body b (called tip to base).
fn crba_composite(b: u32) {
    if (b >= N_JOINTS) {
        return;
    }
    composite[b] = inertia_add(composite[b + 1u], inertia[b]);
}

// M[6 + k][6 + j] for k <= j, with f = Ic_{j+1} S_j.
fn crba_entry(j: u32, k: u32, f: Force) {
    if (k > j) {
        return;
    }
    let value = power(sub[k], f);
    mass[mi(6u + k, 6u + j)] = value;
    mass[mi(6u + j, 6u + k)] = value;
}

// Column 6 + j of the mass matrix: joint j moves body j+1 and everything beyond it.
fn crba_column(j: u32) {
    if (j >= N_JOINTS) {
        return;
    }
    let f = inertia_mul(composite[j + 1u], sub[j]);
    column_force[j] = f;
    crba_entry(j, 0u, f);
    crba_entry(j, 1u, f);
    crba_entry(j, 2u, f);
    crba_entry(j, 3u, f);
    crba_entry(j, 4u, f);
    crba_entry(j, 5u, f);
    crba_entry(j, 6u, f);
    crba_entry(j, 7u, f);
    crba_entry(j, 8u, f);
    crba_entry(j, 9u, f);
    let b = base_force(f);
    set_base_column(6u + j, b);
    set_base_row(6u + j, b);
}

// The floating-base mass matrix, both triangles. No loops.
fn crba() {
    composite[N_JOINTS] = inertia[N_JOINTS];
    crba_composite(9u);
    crba_composite(8u);
    crba_composite(7u);
    crba_composite(6u);
    crba_composite(5u);
    crba_composite(4u);
    crba_composite(3u);
    crba_composite(2u);
    crba_composite(1u);
    crba_composite(0u);
    crba_column(0u);
    crba_column(1u);
    crba_column(2u);
    crba_column(3u);
    crba_column(4u);
    crba_column(5u);
    crba_column(6u);
    crba_column(7u);
    crba_column(8u);
    crba_column(9u);
    // The base block.
    base_block_column(0u);
    base_block_column(1u);
    base_block_column(2u);
    base_block_column(3u);
    base_block_column(4u);
    base_block_column(5u);
}
