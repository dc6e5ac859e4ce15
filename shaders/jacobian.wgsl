// ffsweep GPU kernel, stage "jacobian": the base coupling Mbb^-1 Mb_q, the Generalized Jacobian
// Matrix of a point of the EE body (src/dynamics/jacobian.rs) and its rate along the motion.

alias Row = array<f32, N_REVOLUTE>;

struct Coupling {
    // Cholesky factor of the base block Mbb (packed lower triangle, 1 / L_jj on the diagonal).
    lbb: array<f32, 21>,
    // Whether Mbb is positive definite.
    ok: bool,
    // x[r][j] = (Mbb^-1 Mb_q)[r][j] for every joint; the first N_REVOLUTE columns are the CPU's
    // `coupling` (Mbb^-1 Mb_theta), the slider's column is used where the slider is free.
    x: array<array<f32, N_JOINTS>, 6>,
}

// J_D over the revolute joints: six rows (linear velocity of the point in I, angular velocity
// of the EE body); and the point's measured twist J v over the base and the revolute joints
// (the slider's column is left out: it is locked where the twist is used, under model_based).
struct Gjm {
    j: array<Row, 6>,
    xd: Motion,
}

fn base_coupling(mm: MassMatrix) -> Coupling {
    var out: Coupling;
    // (Pointer arguments must point to whole variables.)
    var lbb: array<f32, 21>;
    for (var r = 0u; r < 6u; r++) { // @unroll
        for (var c = 0u; c <= r; c++) { // @unroll
            lbb[@tri(r, c)] = mm.m[@tri(r, c)];
        }
    }
    out.ok = chol_6(&lbb);
    out.lbb = lbb;
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        var col = array<f32, 6>(mm.m[@tri(0u, 6u + j)], mm.m[@tri(1u, 6u + j)], mm.m[@tri(2u, 6u + j)],
                                mm.m[@tri(3u, 6u + j)], mm.m[@tri(4u, 6u + j)], mm.m[@tri(5u, 6u + j)]);
        chol_6_solve(&lbb, &col);
        for (var r = 0u; r < 6u; r++) { // @unroll
            out.x[r][j] = col[r];
        }
    }
    return out;
}

// J_D = J_theta - J_b Mbb^-1 Mb_theta (the paper's eq. 25 with M's blocks) of the point `dp` away from the
// reference EE point (the EE point or W), rigidly moving with the EE body, and its twist at the
// velocities of state `s`. Lever arms come from differences of displacements.
fn generalized_jacobian(k: Kinematics, r: Reference, c: Coupling, dp: vec3<f32>, s: ptr<function, State>) -> Gjm {
    var out: Gjm;
    let to_base = r.lever_base + (dp - k.dpos0);
    // The base columns of the point Jacobian: (R_c, 0) and (R_c x (p - p0), R_c).
    let base_lin = array<vec3<f32>, 6>(k.rot0[0], k.rot0[1], k.rot0[2],
                                       cross(k.rot0[0], to_base), cross(k.rot0[1], to_base), cross(k.rot0[2], to_base));
    let base_ang = array<vec3<f32>, 6>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0), k.rot0[0], k.rot0[1], k.rot0[2]);
    var xd = MOTION_ZERO;
    for (var b = 0u; b < 6u; b++) { // @unroll
        xd.lin += base_lin[b] * (*s).vel_hi[b];
        xd.ang += base_ang[b] * (*s).vel_hi[b];
    }
    for (var j = 0u; j < N_REVOLUTE; j++) { // @unroll
        let axis = k.sub[j].ang;
        let lever = r.lever[j] + (dp - k.dorigin[j]);
        let col = cross(axis, lever);
        xd.lin += col * (*s).vel_hi[6u + j];
        xd.ang += axis * (*s).vel_hi[6u + j];
        let lin = col - base_lin[0] * c.x[0][j] - base_lin[1] * c.x[1][j] - base_lin[2] * c.x[2][j]
            - base_lin[3] * c.x[3][j] - base_lin[4] * c.x[4][j] - base_lin[5] * c.x[5][j];
        let ang = axis - base_ang[3] * c.x[3][j] - base_ang[4] * c.x[4][j] - base_ang[5] * c.x[5][j];
        out.j[0][j] = lin.x;
        out.j[1][j] = lin.y;
        out.j[2][j] = lin.z;
        out.j[3][j] = ang.x;
        out.j[4][j] = ang.y;
        out.j[5][j] = ang.z;
    }
    out.xd = xd;
    return out;
}

// ---------------------------------------------------------------------------------------------
// The rate of the GJM along the current motion, for controller model_based's
// G = Jdot_D thetad. The CPU path takes the backward difference (J_D(t) - J_D(t - T)) / T over
// one control period; in f32 that difference is below the rounding of J_D itself (J_D changes by
// ~1e-8 per step), so the kernel evaluates the time derivative analytically instead (the two
// agree to first order in the period). Every quantity's rate follows from the body twists:
// a vector fixed in body b turns with omega_b, a point of it moves with the twist, a spatial
// inertia changes by (m v + omega x h, 0, 2 (h.v) I - v h^T - h v^T + [omega] I_rot - I_rot [omega]).
// With X = Mbb^-1 Mb_theta, u = X thetad and z = Mbb^-1 (Mdot_b_theta thetad - Mdot_bb u):
//   Jdot_D thetad = Jdot_theta thetad - Jdot_b u - J_b z.

fn inertia_rate(i: Inertia, t: Motion) -> Inertia {
    let v = t.lin;
    let w = t.ang;
    let dh = v * i.mass + cross(w, i.h);
    let k = skew(w);
    let rot = sym_mat(i.diag, i.off);
    let d_rot = IDENTITY3 * (2.0 * dot(i.h, v)) - outer(v, i.h) - outer(i.h, v) + k * rot - rot * k;
    return Inertia(dh, 0.0, sym_diag(d_rot), sym_off(d_rot));
}

// d/dt base_force(f) given f and its rate df (the base turns with omega0, its origin moves at
// p0_rate).
fn base_force_rate(rot0: mat3x3<f32>, pos0: vec3<f32>, f: Force, df: Force, omega0: vec3<f32>,
                   p0_rate: vec3<f32>) -> Force {
    let rt = transpose(rot0);
    let moment = f.ang - cross(pos0, f.lin);
    let d_moment = df.ang - cross(p0_rate, f.lin) - cross(pos0, df.lin);
    return Force(rt * (df.lin - cross(omega0, f.lin)), rt * (d_moment - cross(omega0, moment)));
}

// Jdot_D thetad at the point `dp` away from the reference EE point, moving with the EE body,
// along the motion of body twists `twist` (k.twist, or those of another motion of the same
// configuration: gjm_difference_times). `thetad` the revolute joint rates, `u` = X thetad.
fn gjm_rate_times(k: Kinematics, twist: array<Motion, N_BODIES>, r: Reference, c: Coupling,
                  thetad: Row, u: array<f32, 6>, dp: vec3<f32>) -> Force {
    let t0 = twist[0];
    let omega0 = t0.ang;
    let p0_rate = t0.lin + cross(t0.ang, k.pos0);
    let te = twist[N_JOINTS];
    let p = r.ee_pos + dp;
    let p_rate = te.lin + cross(te.ang, p);
    // Sums over the revolute joints of thetad_j f_j, thetad_j (d/dt f_j) with f_j = Ic_{j+1} S_j,
    // and of thetad_j d/dt J_theta[:, j] (linear, angular); composite inertias and their rates
    // summed tip to base.
    var sum_f = FORCE_ZERO;
    var sum_df = FORCE_ZERO;
    var sum_dj = FORCE_ZERO;
    var ic = k.inertia[N_JOINTS];
    var dic = inertia_rate(k.inertia[N_JOINTS], twist[N_JOINTS]);
    for (var j = N_REVOLUTE - 1u; j >= 0u; j--) { // @unroll
        ic = inertia_add(ic, k.inertia[j + 1u]);
        dic = inertia_add(dic, inertia_rate(k.inertia[j + 1u], twist[j + 1u]));
        let t = twist[j];
        let s = k.sub[j];
        let ds = cross_motion(t, s);
        let f = inertia_mul(ic, s);
        let df = force_add(inertia_mul(dic, s), inertia_mul(ic, ds));
        sum_f = force_add(sum_f, force_scale(f, thetad[j]));
        sum_df = force_add(sum_df, force_scale(df, thetad[j]));
        let axis = s.ang;
        let d_axis = cross(t.ang, axis);
        let origin = r.pos[j + 1u] + k.dorigin[j];
        let origin_rate = t.lin + cross(t.ang, origin);
        let lever = r.lever[j] + (dp - k.dorigin[j]);
        let d_lever = p_rate - origin_rate;
        sum_dj.lin += (cross(d_axis, lever) + cross(axis, d_lever)) * thetad[j];
        sum_dj.ang += d_axis * thetad[j];
    }
    ic = inertia_add(ic, k.inertia[0]);
    dic = inertia_add(dic, inertia_rate(k.inertia[0], twist[0]));
    // Mdot_b_theta thetad.
    let w1 = base_force_rate(k.rot0, k.pos0, sum_f, sum_df, omega0, p0_rate);
    // Mdot_bb u: the base motion of generalized velocity u, s_u = S_base u.
    let rb = k.rot0;
    let u_lin = rb * vec3<f32>(u[0], u[1], u[2]);
    let u_ang = rb * vec3<f32>(u[3], u[4], u[5]);
    let s_u = Motion(u_lin + cross(k.pos0, u_ang), u_ang);
    let f_u = inertia_mul(ic, s_u);
    let df_u = force_add(inertia_mul(dic, s_u), inertia_mul(ic, cross_motion(t0, s_u)));
    let w2 = base_force_rate(k.rot0, k.pos0, f_u, df_u, omega0, p0_rate);
    var z = array<f32, 6>(w1.lin.x - w2.lin.x, w1.lin.y - w2.lin.y, w1.lin.z - w2.lin.z,
                          w1.ang.x - w2.ang.x, w1.ang.y - w2.ang.y, w1.ang.z - w2.ang.z);
    var lbb = c.lbb;
    chol_6_solve(&lbb, &z);
    // Jdot_b u and J_b z at the point (base columns: (R_c, 0) and (R_c x (p - p0), R_c)).
    let to_base = r.lever_base + (dp - k.dpos0);
    let to_base_rate = p_rate - p0_rate;
    let db_lin = cross(omega0, u_lin) + cross(cross(omega0, u_ang), to_base) + cross(u_ang, to_base_rate);
    let db_ang = cross(omega0, u_ang);
    let z_lin = rb * vec3<f32>(z[0], z[1], z[2]);
    let z_ang = rb * vec3<f32>(z[3], z[4], z[5]);
    let jb_lin = z_lin + cross(z_ang, to_base);
    return Force(sum_dj.lin - db_lin - jb_lin, sum_dj.ang - db_ang - z_ang);
}
