// ffsweep GPU kernel, part 7 of 10: point Jacobian, base coupling and the Generalized Jacobian
// Matrix (src/dynamics/jacobian.rs).

// Point Jacobian, 6 x MAX_DOF: rows 0..3 the point's linear velocity in I, 3..6 the body's
// angular velocity.
var<private> jac: array<array<f32, 16>, 6>;
// Mbb^-1 Mb_q, 6 x (joints of the solve); its first n_revolute columns are the CPU's
// `coupling` (Mbb^-1 Mb_theta).
var<private> coupling: array<array<f32, 10>, 6>;
// J_D over the revolute joints, 6 x MAX_REVOLUTE (columns past n_revolute stay zero).
var<private> gjm: array<array<f32, 9>, 6>;

fn put_jac_column(c: u32, lin: vec3<f32>, ang: vec3<f32>) {
    jac[0][c] = lin.x;
    jac[1][c] = lin.y;
    jac[2][c] = lin.z;
    jac[3][c] = ang.x;
    jac[4][c] = ang.y;
    jac[5][c] = ang.z;
}

fn point_jacobian_joint(j: u32, dp: vec3<f32>) {
    if (j >= N_JOINTS) {
        return;
    }
    let axis = jaxis[j];
    if (j < N_REVOLUTE) {
        let lever = lever_ref[j] + (dp - jdorigin[j]);
        put_jac_column(6u + j, cross(axis, lever), axis);
    } else {
        put_jac_column(6u + j, axis, vec3<f32>(0.0));
    }
}

// Jacobian of the point that is `dp` away from the reference EE point (the EE point or
// W), rigidly moving with the EE body. Lever arms come from differences of displacements.
fn point_jacobian(dp: vec3<f32>) {
    let to_base = lever_base_ref + (dp - dpos[0]);
    let r0 = rot[0];
    put_jac_column(0u, r0[0], vec3<f32>(0.0));
    put_jac_column(1u, r0[1], vec3<f32>(0.0));
    put_jac_column(2u, r0[2], vec3<f32>(0.0));
    put_jac_column(3u, cross(r0[0], to_base), r0[0]);
    put_jac_column(4u, cross(r0[1], to_base), r0[1]);
    put_jac_column(5u, cross(r0[2], to_base), r0[2]);
    point_jacobian_joint(0u, dp);
    point_jacobian_joint(1u, dp);
    point_jacobian_joint(2u, dp);
    point_jacobian_joint(3u, dp);
    point_jacobian_joint(4u, dp);
    point_jacobian_joint(5u, dp);
    point_jacobian_joint(6u, dp);
    point_jacobian_joint(7u, dp);
    point_jacobian_joint(8u, dp);
    point_jacobian_joint(9u, dp);
}

fn copy_base_row(l: ptr<function, array<f32, 36>>, r: u32) {
    (*l)[r * 6u] = mass[mi(r, 0u)];
    (*l)[r * 6u + 1u] = mass[mi(r, 1u)];
    (*l)[r * 6u + 2u] = mass[mi(r, 2u)];
    (*l)[r * 6u + 3u] = mass[mi(r, 3u)];
    (*l)[r * 6u + 4u] = mass[mi(r, 4u)];
    (*l)[r * 6u + 5u] = mass[mi(r, 5u)];
}

// Cholesky factor of the base block Mbb into `l` (straight-line).
fn base_block_factor(l: ptr<function, array<f32, 36>>) -> bool {
    copy_base_row(l, 0u);
    copy_base_row(l, 1u);
    copy_base_row(l, 2u);
    copy_base_row(l, 3u);
    copy_base_row(l, 4u);
    copy_base_row(l, 5u);
    return chol6(l);
}

fn base_coupling_column(l: ptr<function, array<f32, 36>>, j: u32) {
    if (j >= N_JOINTS) {
        return;
    }
    var col: array<f32, 6>;
    col[0] = mass[mi(0u, 6u + j)];
    col[1] = mass[mi(1u, 6u + j)];
    col[2] = mass[mi(2u, 6u + j)];
    col[3] = mass[mi(3u, 6u + j)];
    col[4] = mass[mi(4u, 6u + j)];
    col[5] = mass[mi(5u, 6u + j)];
    chol6_solve(l, &col);
    coupling[0][j] = col[0];
    coupling[1][j] = col[1];
    coupling[2][j] = col[2];
    coupling[3][j] = col[3];
    coupling[4][j] = col[4];
    coupling[5][j] = col[5];
}

// coupling[:, j] = Mbb^-1 M[0..6, 6 + j] for every joint (the slider's column is used only when
// the slider is free).
fn base_coupling(l: ptr<function, array<f32, 36>>) {
    base_coupling_column(l, 0u);
    base_coupling_column(l, 1u);
    base_coupling_column(l, 2u);
    base_coupling_column(l, 3u);
    base_coupling_column(l, 4u);
    base_coupling_column(l, 5u);
    base_coupling_column(l, 6u);
    base_coupling_column(l, 7u);
    base_coupling_column(l, 8u);
    base_coupling_column(l, 9u);
}

fn gjm_entry(r: u32, j: u32) -> f32 {
    var s = jac[r][6u + j];
    s -= jac[r][0] * coupling[0][j];
    s -= jac[r][1] * coupling[1][j];
    s -= jac[r][2] * coupling[2][j];
    s -= jac[r][3] * coupling[3][j];
    s -= jac[r][4] * coupling[4][j];
    s -= jac[r][5] * coupling[5][j];
    return s;
}

fn gjm_column(j: u32) {
    if (j >= N_REVOLUTE) {
        return;
    }
    gjm[0][j] = gjm_entry(0u, j);
    gjm[1][j] = gjm_entry(1u, j);
    gjm[2][j] = gjm_entry(2u, j);
    gjm[3][j] = gjm_entry(3u, j);
    gjm[4][j] = gjm_entry(4u, j);
    gjm[5][j] = gjm_entry(5u, j);
}

// J_D = J_theta - J_b Mbb^-1 Mb_theta (SPEC section 5).
fn generalized_jacobian() {
    gjm_column(0u);
    gjm_column(1u);
    gjm_column(2u);
    gjm_column(3u);
    gjm_column(4u);
    gjm_column(5u);
    gjm_column(6u);
    gjm_column(7u);
    gjm_column(8u);
}

// ---------------------------------------------------------------------------------------------
// The rate of the GJM along the current motion, for controller model_based's
// G = Jdot_D thetad. The CPU path takes the backward difference (J_D(t) - J_D(t - T)) / T over
// one control period; in f32 that difference is below the rounding of J_D itself (J_D changes by
// ~1e-8 per step), so the kernel evaluates the time derivative analytically instead (the two
// agree to first order in the period). Every quantity's rate follows from the body twists:
// a vector fixed in body b turns with omega_b, a point of it moves with the twist, a spatial
// inertia changes by (0, m v + omega x h, 2 (h.v) I - v h^T - h v^T + [omega] I_rot - I_rot [omega]).
// With X = Mbb^-1 Mb_theta, u = X thetad and z = Mbb^-1 (Mdot_b_theta thetad - Mdot_bb u):
//   Jdot_D thetad = Jdot_theta thetad - Jdot_b u - J_b z.

var<private> dcomposite: array<Inertia, 11>;

fn inertia_rate(i: Inertia, t: Motion) -> Inertia {
    let v = t.lin;
    let w = t.ang;
    let dh = v * i.mass + cross(w, i.h);
    let k = skew(w);
    let d_rot = IDENTITY3 * (2.0 * dot(i.h, v)) - outer(v, i.h) - outer(i.h, v) + k * i.rot - i.rot * k;
    return Inertia(0.0, dh, d_rot);
}

fn composite_rate(b: u32) {
    if (b >= N_JOINTS) {
        return;
    }
    dcomposite[b] = inertia_add(dcomposite[b + 1u], inertia_rate(inertia[b], twist[b]));
}

// d/dt base_force(f) given f and its rate df (the base turns with omega0, its origin moves at
// p0_rate).
fn base_force_rate(f: Force, df: Force, omega0: vec3<f32>, p0_rate: vec3<f32>) -> Force {
    let rt = transpose(rot[0]);
    let moment = f.ang - cross(pos[0], f.lin);
    let d_moment = df.ang - cross(p0_rate, f.lin) - cross(pos[0], df.lin);
    return Force(rt * (df.lin - cross(omega0, f.lin)), rt * (d_moment - cross(omega0, moment)));
}

struct RateSums {
    // Sum over joints of thetad_j f_j and thetad_j (d/dt f_j).
    f: Force,
    df: Force,
    // Sum over joints of thetad_j d/dt J_theta[:, j] (linear, angular).
    dj: Force,
}

fn rate_joint(sums: ptr<function, RateSums>, j: u32, thetad: f32, p: vec3<f32>, p_rate: vec3<f32>,
              dp: vec3<f32>) {
    if (j >= N_REVOLUTE) {
        return;
    }
    let t = twist[j];
    let s = sub[j];
    let ds = cross_motion(t, s);
    let f = column_force[j];
    let df = force_add(inertia_mul(dcomposite[j + 1u], s), inertia_mul(composite[j + 1u], ds));
    (*sums).f = force_add((*sums).f, Force(f.lin * thetad, f.ang * thetad));
    (*sums).df = force_add((*sums).df, Force(df.lin * thetad, df.ang * thetad));
    let axis = jaxis[j];
    let d_axis = cross(t.ang, axis);
    let origin = pref[j + 1u] + jdorigin[j];
    let origin_rate = t.lin + cross(t.ang, origin);
    let lever = lever_ref[j] + (dp - jdorigin[j]);
    let d_lever = p_rate - origin_rate;
    (*sums).dj.lin += (cross(d_axis, lever) + cross(axis, d_lever)) * thetad;
    (*sums).dj.ang += d_axis * thetad;
}

// Jdot_D thetad at the point with displacement dp (the EE point), moving with the EE body.
// `l` is the Cholesky factor of Mbb, `u` = X thetad.
fn gjm_rate_times(l: ptr<function, array<f32, 36>>, thetad: Row9, u: ptr<function, array<f32, 6>>,
                  dp: vec3<f32>) -> Force {
    dcomposite[N_JOINTS] = inertia_rate(inertia[N_JOINTS], twist[N_JOINTS]);
    composite_rate(9u);
    composite_rate(8u);
    composite_rate(7u);
    composite_rate(6u);
    composite_rate(5u);
    composite_rate(4u);
    composite_rate(3u);
    composite_rate(2u);
    composite_rate(1u);
    composite_rate(0u);
    let t0 = twist[0];
    let omega0 = t0.ang;
    let p0_rate = t0.lin + cross(t0.ang, pos[0]);
    let te = twist[N_JOINTS];
    let p = ee_pos_ref + dp;
    let p_rate = te.lin + cross(te.ang, p);
    var sums = RateSums(FORCE_ZERO, FORCE_ZERO, FORCE_ZERO);
    rate_joint(&sums, 0u, r9_get(thetad, 0u), p, p_rate, dp);
    rate_joint(&sums, 1u, r9_get(thetad, 1u), p, p_rate, dp);
    rate_joint(&sums, 2u, r9_get(thetad, 2u), p, p_rate, dp);
    rate_joint(&sums, 3u, r9_get(thetad, 3u), p, p_rate, dp);
    rate_joint(&sums, 4u, r9_get(thetad, 4u), p, p_rate, dp);
    rate_joint(&sums, 5u, r9_get(thetad, 5u), p, p_rate, dp);
    rate_joint(&sums, 6u, r9_get(thetad, 6u), p, p_rate, dp);
    rate_joint(&sums, 7u, r9_get(thetad, 7u), p, p_rate, dp);
    rate_joint(&sums, 8u, r9_get(thetad, 8u), p, p_rate, dp);
    // Mdot_b_theta thetad.
    let w1 = base_force_rate(sums.f, sums.df, omega0, p0_rate);
    // Mdot_bb u: the base motion of generalized velocity u, s_u = S_base u.
    let r = rot[0];
    let u_lin = r * vec3<f32>((*u)[0], (*u)[1], (*u)[2]);
    let u_ang = r * vec3<f32>((*u)[3], (*u)[4], (*u)[5]);
    let s_u = Motion(u_lin + cross(pos[0], u_ang), u_ang);
    let f_u = inertia_mul(composite[0], s_u);
    let df_u = force_add(inertia_mul(dcomposite[0], s_u), inertia_mul(composite[0], cross_motion(t0, s_u)));
    let w2 = base_force_rate(f_u, df_u, omega0, p0_rate);
    var z = array<f32, 6>(w1.lin.x - w2.lin.x, w1.lin.y - w2.lin.y, w1.lin.z - w2.lin.z,
                          w1.ang.x - w2.ang.x, w1.ang.y - w2.ang.y, w1.ang.z - w2.ang.z);
    chol6_solve(l, &z);
    // Jdot_b u and J_b z at the point (base columns: (R_c, 0) and (R_c x (p - p0), R_c)).
    let to_base = lever_base_ref + (dp - dpos[0]);
    let to_base_rate = p_rate - p0_rate;
    let db_lin = cross(omega0, u_lin) + cross(cross(omega0, u_ang), to_base) + cross(u_ang, to_base_rate);
    let db_ang = cross(omega0, u_ang);
    let z_lin = r * vec3<f32>(z[0], z[1], z[2]);
    let z_ang = r * vec3<f32>(z[3], z[4], z[5]);
    let jb_lin = z_lin + cross(z_ang, to_base);
    return Force(sums.dj.lin - db_lin - jb_lin, sums.dj.ang - db_ang - z_ang);
}
