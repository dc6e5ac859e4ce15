// ffsweep GPU kernel, part 9 of 10: the virtual trajectory, the pose error, the damped
// pseudo-inverse, the controllers model_based, prismatic and passive, and the GJM condition
// number (src/control/*.rs). Matrices over the revolute joints are 6 rows of MAX_REVOLUTE = 9
// entries (three vec3 each, zero past n_revolute), so that their algebra needs no loops.

struct Row9 {
    a: vec3<f32>,
    b: vec3<f32>,
    c: vec3<f32>,
}

const ROW9_ZERO: Row9 = Row9(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));

fn r9_dot(x: Row9, y: Row9) -> f32 {
    return dot(x.a, y.a) + dot(x.b, y.b) + dot(x.c, y.c);
}

// x * s + y
fn r9_axpy(x: Row9, s: f32, y: Row9) -> Row9 {
    return Row9(x.a * s + y.a, x.b * s + y.b, x.c * s + y.c);
}

fn r9_scale(x: Row9, s: f32) -> Row9 {
    return Row9(x.a * s, x.b * s, x.c * s);
}

fn r9_sub(x: Row9, y: Row9) -> Row9 {
    return Row9(x.a - y.a, x.b - y.b, x.c - y.c);
}

fn r9_get(x: Row9, k: u32) -> f32 {
    if (k < 3u) {
        return x.a[k];
    } else if (k < 6u) {
        return x.b[k - 3u];
    }
    return x.c[k - 6u];
}

fn gjm_row(r: u32) -> Row9 {
    return Row9(vec3<f32>(gjm[r][0], gjm[r][1], gjm[r][2]),
                vec3<f32>(gjm[r][3], gjm[r][4], gjm[r][5]),
                vec3<f32>(gjm[r][6], gjm[r][7], gjm[r][8]));
}

// The GJM as six rows.
struct Arm {
    r0: Row9,
    r1: Row9,
    r2: Row9,
    r3: Row9,
    r4: Row9,
    r5: Row9,
}

fn arm_from_gjm() -> Arm {
    return Arm(gjm_row(0u), gjm_row(1u), gjm_row(2u), gjm_row(3u), gjm_row(4u), gjm_row(5u));
}

// J x (6 entries: (linear, angular)).
fn arm_times(j: Arm, x: Row9) -> Force {
    return Force(vec3<f32>(r9_dot(j.r0, x), r9_dot(j.r1, x), r9_dot(j.r2, x)),
                 vec3<f32>(r9_dot(j.r3, x), r9_dot(j.r4, x), r9_dot(j.r5, x)));
}

// J^T y.
fn arm_transpose_times(j: Arm, y: Force) -> Row9 {
    var out = r9_scale(j.r0, y.lin.x);
    out = r9_axpy(j.r1, y.lin.y, out);
    out = r9_axpy(j.r2, y.lin.z, out);
    out = r9_axpy(j.r3, y.ang.x, out);
    out = r9_axpy(j.r4, y.ang.y, out);
    out = r9_axpy(j.r5, y.ang.z, out);
    return out;
}

fn arm_row(j: Arm, r: u32) -> Row9 {
    switch r {
        case 0u: { return j.r0; }
        case 1u: { return j.r1; }
        case 2u: { return j.r2; }
        case 3u: { return j.r3; }
        case 4u: { return j.r4; }
        default: { return j.r5; }
    }
}

// ---------------------------------------------------------------------------------------------
// Damped least-squares pseudo-inverse (DampedPseudoInverse): the Cholesky factor of
// J J^T + lambda^2 I, straight-line.

fn dls_entry(f: ptr<function, array<f32, 36>>, j: Arm, r: u32, c: u32, lambda2: f32) {
    var s = r9_dot(arm_row(j, r), arm_row(j, c));
    if (r == c) {
        s += lambda2;
    }
    (*f)[r * 6u + c] = s;
    (*f)[c * 6u + r] = s;
}

fn dls_factor(f: ptr<function, array<f32, 36>>, j: Arm, lambda: f32) -> bool {
    let l2 = lambda * lambda;
    dls_entry(f, j, 0u, 0u, l2);
    dls_entry(f, j, 1u, 0u, l2);
    dls_entry(f, j, 1u, 1u, l2);
    dls_entry(f, j, 2u, 0u, l2);
    dls_entry(f, j, 2u, 1u, l2);
    dls_entry(f, j, 2u, 2u, l2);
    dls_entry(f, j, 3u, 0u, l2);
    dls_entry(f, j, 3u, 1u, l2);
    dls_entry(f, j, 3u, 2u, l2);
    dls_entry(f, j, 3u, 3u, l2);
    dls_entry(f, j, 4u, 0u, l2);
    dls_entry(f, j, 4u, 1u, l2);
    dls_entry(f, j, 4u, 2u, l2);
    dls_entry(f, j, 4u, 3u, l2);
    dls_entry(f, j, 4u, 4u, l2);
    dls_entry(f, j, 5u, 0u, l2);
    dls_entry(f, j, 5u, 1u, l2);
    dls_entry(f, j, 5u, 2u, l2);
    dls_entry(f, j, 5u, 3u, l2);
    dls_entry(f, j, 5u, 4u, l2);
    dls_entry(f, j, 5u, 5u, l2);
    return chol6(f);
}

// (J J^T + lambda^2 I)^-1 y.
fn dls_solve(f: ptr<function, array<f32, 36>>, y: Force) -> Force {
    var b: array<f32, 6>;
    b[0] = y.lin.x;
    b[1] = y.lin.y;
    b[2] = y.lin.z;
    b[3] = y.ang.x;
    b[4] = y.ang.y;
    b[5] = y.ang.z;
    chol6_solve(f, &b);
    return Force(vec3<f32>(b[0], b[1], b[2]), vec3<f32>(b[3], b[4], b[5]));
}

// J+ y.
fn dls_apply(f: ptr<function, array<f32, 36>>, j: Arm, y: Force) -> Row9 {
    return arm_transpose_times(j, dls_solve(f, y));
}

// ---------------------------------------------------------------------------------------------
// Virtual trajectory (src/control/trajectory.rs): the quintic s(u) times the travel, along k_a.

struct TrajectoryPoint {
    // Change of the virtual EE point since the reference (rebase).
    offset_change: vec3<f32>,
    velocity: vec3<f32>,
    acceleration: vec3<f32>,
}

// The virtual trajectory at `step`. Its position is taken as the change since the reference,
// s(u) - s(u_ref) = du (10 (b^2 + ab + a^2) - 15 (b^3 + ...) + 6 (b^4 + ...)) with a = u_ref,
// b = u, in f32 (full relative precision on the small change).
fn trajectory_at(step: u32) -> TrajectoryPoint {
    let duration = ins.timing.z;
    let du_raw = f32(step - step_ref) * ins.dt_over_t.x;
    let u = u_ref.x + du_raw;
    var ds = 0.0;
    var dds = 0.0;
    if (u < 1.0) {
        let u2 = u * u;
        ds = 30.0 * u2 * (1.0 - 2.0 * u + u2) / duration;
        dds = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2) / (duration * duration);
    }
    var change = 0.0;
    if (u_ref.x < 1.0) {
        let du = min(du_raw, one_minus_u_ref);
        let a = u_ref.x;
        let b = a + du;
        let a2 = a * a;
        let b2 = b * b;
        let p3 = b2 + a * b + a2;
        let p4 = b2 * b + b2 * a + b * a2 + a2 * a;
        let p5 = b2 * b2 + b2 * b * a + b2 * a2 + b * a2 * a + a2 * a2;
        change = du * (10.0 * p3 - 15.0 * p4 + 6.0 * p5);
    }
    let dk = ins.traj_dk.xyz;
    return TrajectoryPoint(dk * change, dk * ds, dk * dds);
}

// log(R0 R^T) of the EE body against its initial rotation R0, from R = R_ref + dR:
// R0 R^T - I = (R0 R_ref^T - I) + R0 dR^T, both small (the first from the df reference).
fn orientation_error() -> vec3<f32> {
    let r0 = m3(ins.ee_rot0[0]);
    let m = attitude_ref + r0 * transpose(drot[N_JOINTS]);
    // m[c][r] is row r, column c; m = R0 R^T - I.
    let axial = 0.5 * vec3<f32>(m[1][2] - m[2][1], m[2][0] - m[0][2], m[0][1] - m[1][0]);
    let sin_angle = length(axial);
    let cos_angle = 1.0 + 0.5 * (m[0][0] + m[1][1] + m[2][2]);
    if (sin_angle < 1e-12) {
        return axial;
    }
    return axial * (atan2(sin_angle, cos_angle) / sin_angle);
}

// ---------------------------------------------------------------------------------------------
// The command of one control update: explicit forces and implicit gains per joint.

// The command is written into st.cmd_explicit / st.cmd_damping and held there between updates.
fn clear_command() {
    st.cmd_explicit[0] = 0.0;
    st.cmd_damping[0] = 0.0;
    st.cmd_explicit[1] = 0.0;
    st.cmd_damping[1] = 0.0;
    st.cmd_explicit[2] = 0.0;
    st.cmd_damping[2] = 0.0;
    st.cmd_explicit[3] = 0.0;
    st.cmd_damping[3] = 0.0;
    st.cmd_explicit[4] = 0.0;
    st.cmd_damping[4] = 0.0;
    st.cmd_explicit[5] = 0.0;
    st.cmd_damping[5] = 0.0;
    st.cmd_explicit[6] = 0.0;
    st.cmd_damping[6] = 0.0;
    st.cmd_explicit[7] = 0.0;
    st.cmd_damping[7] = 0.0;
    st.cmd_explicit[8] = 0.0;
    st.cmd_damping[8] = 0.0;
    st.cmd_explicit[9] = 0.0;
    st.cmd_damping[9] = 0.0;
}

fn revolute_rate(k: u32) -> f32 {
    if (k >= N_REVOLUTE) {
        return 0.0;
    }
    return st.vel_hi[6u + k];
}

// The revolute joint rates (zero past N_REVOLUTE).
fn revolute_rates() -> Row9 {
    return Row9(vec3<f32>(revolute_rate(0u), revolute_rate(1u), revolute_rate(2u)),
                vec3<f32>(revolute_rate(3u), revolute_rate(4u), revolute_rate(5u)),
                vec3<f32>(revolute_rate(6u), revolute_rate(7u), revolute_rate(8u)));
}

// Column c of the point Jacobian times v_c, added to (lin, ang); columns past the revolute
// joints are left out (the slider is locked under model_based).
fn add_jac_column(xd: ptr<function, Force>, c: u32) {
    if (c >= 6u + N_REVOLUTE) {
        return;
    }
    let vc = st.vel_hi[c];
    (*xd).lin += vec3<f32>(jac[0][c], jac[1][c], jac[2][c]) * vc;
    (*xd).ang += vec3<f32>(jac[3][c], jac[4][c], jac[5][c]) * vc;
}

fn add_coupling_times(u: ptr<function, array<f32, 6>>, j: u32, t: f32) {
    if (j >= N_REVOLUTE) {
        return;
    }
    (*u)[0] += coupling[0][j] * t;
    (*u)[1] += coupling[1][j] * t;
    (*u)[2] += coupling[2][j] * t;
    (*u)[3] += coupling[3][j] * t;
    (*u)[4] += coupling[4][j] * t;
    (*u)[5] += coupling[5][j] * t;
}

// tau_i of model_based for revolute joint i.
fn model_based_joint(i: u32, thetadd: Row9, u: ptr<function, array<f32, 6>>, jt_f: Row9, w: Row9,
                     null_proj: Row9) {
    if (i >= N_REVOLUTE) {
        return;
    }
    let row = 6u + i;
    let m_row = Row9(vec3<f32>(mass[mi(row, 6u)], mass[mi(row, 7u)], mass[mi(row, 8u)]),
                     vec3<f32>(mass[mi(row, 9u)], mass[mi(row, 10u)], mass[mi(row, 11u)]),
                     vec3<f32>(mass[mi(row, 12u)], mass[mi(row, 13u)], mass[mi(row, 14u)]));
    var tau = r9_dot(m_row, thetadd);
    tau -= mass[mi(row, 0u)] * (*u)[0] + mass[mi(row, 1u)] * (*u)[1] + mass[mi(row, 2u)] * (*u)[2]
         + mass[mi(row, 3u)] * (*u)[3] + mass[mi(row, 4u)] * (*u)[4] + mass[mi(row, 5u)] * (*u)[5];
    var c_m = bias[row];
    c_m -= coupling[0][i] * bias[0] + coupling[1][i] * bias[1] + coupling[2][i] * bias[2]
         + coupling[3][i] * bias[3] + coupling[4][i] * bias[4] + coupling[5][i] * bias[5];
    st.cmd_explicit[i] = tau + c_m - r9_get(jt_f, i) - (r9_get(w, i) - r9_get(null_proj, i));
}

fn prismatic_joint(k: u32, thetad_cmd: Row9, gain: f32) {
    if (k >= N_REVOLUTE) {
        return;
    }
    st.cmd_explicit[k] = gain * r9_get(thetad_cmd, k);
    st.cmd_damping[k] = gain;
}

// Controller model_based (the paper's eq. 40, src/control/model_based.rs). `jd` is J_D at the EE
// point; `wrench` the contact wrench on the EE about the EE point.
fn model_based(jd: Arm, wrench: Force, l: ptr<function, array<f32, 36>>) {
    let inst = &ins;
    let thetad = revolute_rates();

    // Measured EE twist xd = J v over the base and the revolute joints.
    var xd = FORCE_ZERO;
    add_jac_column(&xd, 0u);
    add_jac_column(&xd, 1u);
    add_jac_column(&xd, 2u);
    add_jac_column(&xd, 3u);
    add_jac_column(&xd, 4u);
    add_jac_column(&xd, 5u);
    add_jac_column(&xd, 6u);
    add_jac_column(&xd, 7u);
    add_jac_column(&xd, 8u);
    add_jac_column(&xd, 9u);
    add_jac_column(&xd, 10u);
    add_jac_column(&xd, 11u);
    add_jac_column(&xd, 12u);
    add_jac_column(&xd, 13u);
    add_jac_column(&xd, 14u);
    let xd_lin = xd.lin;
    let xd_ang = xd.ang;
    let virt = trajectory_at(st.step);
    let e_lin = error_ref_ee + virt.offset_change - ee_change();
    let e_ang = orientation_error();
    let a_lin = virt.acceleration + m3((*inst).mb_inv_mass[0]) * (m3((*inst).mb_stiffness[0]) * e_lin
        + m3((*inst).mb_damping[0]) * (virt.velocity - xd_lin) + wrench.lin);
    let a_ang = m3((*inst).mb_inv_mass[1]) * (m3((*inst).mb_stiffness[1]) * e_ang
        + m3((*inst).mb_damping[1]) * (-xd_ang) + wrench.ang);

    // G = Jdot_D thetad (the CPU: a backward difference over one control period, zero at the
    // first update), analytically (jacobian.wgsl, gjm_rate_times).
    var u = array<f32, 6>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    add_coupling_times(&u, 0u, r9_get(thetad, 0u));
    add_coupling_times(&u, 1u, r9_get(thetad, 1u));
    add_coupling_times(&u, 2u, r9_get(thetad, 2u));
    add_coupling_times(&u, 3u, r9_get(thetad, 3u));
    add_coupling_times(&u, 4u, r9_get(thetad, 4u));
    add_coupling_times(&u, 5u, r9_get(thetad, 5u));
    add_coupling_times(&u, 6u, r9_get(thetad, 6u));
    add_coupling_times(&u, 7u, r9_get(thetad, 7u));
    add_coupling_times(&u, 8u, r9_get(thetad, 8u));
    var g = FORCE_ZERO;
    if ((st.flags & FLAG_HAS_PREVIOUS_GJM) != 0u) {
        g = gjm_rate_times(l, thetad, &u, ee_change());
    }
    st.flags |= FLAG_HAS_PREVIOUS_GJM;

    var factor: array<f32, 36>;
    _ = dls_factor(&factor, jd, (*inst).control.y);
    let thetadd = dls_apply(&factor, jd, Force(a_lin - g.lin, a_ang - g.ang));
    let jt_f = arm_transpose_times(jd, wrench);
    let w = r9_scale(thetad, (*inst).control.x);
    let null_proj = dls_apply(&factor, jd, arm_times(jd, w));

    // Reduced mass matrix Mm = M_tt - M_tb Mbb^-1 M_bt applied to thetadd, and
    // c_m = b_t - M_tb Mbb^-1 b_b: tau_i = (M_tt thetadd)_i - M_tb[i] (X thetadd) + c_m_i - ...
    var ut = array<f32, 6>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    add_coupling_times(&ut, 0u, r9_get(thetadd, 0u));
    add_coupling_times(&ut, 1u, r9_get(thetadd, 1u));
    add_coupling_times(&ut, 2u, r9_get(thetadd, 2u));
    add_coupling_times(&ut, 3u, r9_get(thetadd, 3u));
    add_coupling_times(&ut, 4u, r9_get(thetadd, 4u));
    add_coupling_times(&ut, 5u, r9_get(thetadd, 5u));
    add_coupling_times(&ut, 6u, r9_get(thetadd, 6u));
    add_coupling_times(&ut, 7u, r9_get(thetadd, 7u));
    add_coupling_times(&ut, 8u, r9_get(thetadd, 8u));
    model_based_joint(0u, thetadd, &ut, jt_f, w, null_proj);
    model_based_joint(1u, thetadd, &ut, jt_f, w, null_proj);
    model_based_joint(2u, thetadd, &ut, jt_f, w, null_proj);
    model_based_joint(3u, thetadd, &ut, jt_f, w, null_proj);
    model_based_joint(4u, thetadd, &ut, jt_f, w, null_proj);
    model_based_joint(5u, thetadd, &ut, jt_f, w, null_proj);
    model_based_joint(6u, thetadd, &ut, jt_f, w, null_proj);
    model_based_joint(7u, thetadd, &ut, jt_f, w, null_proj);
    model_based_joint(8u, thetadd, &ut, jt_f, w, null_proj);
}

// Controller prismatic (the paper's eqs. 41 and 43, src/control/prismatic.rs). `jw` is J_W at W;
// `axial` the contact force on the EE along the slider axis.
fn prismatic(jw: Arm, axial: f32) {
    let slider = N_REVOLUTE;
    let inst = &ins;
    let gains = (*inst).prismatic;
    let virt = trajectory_at(st.step);
    let lambda = st.q_hi[slider];
    let e_w = error_ref_w + virt.offset_change - (ee_change() - stroke_change());
    var desired = Force(e_w * gains.y, orientation_error() * gains.y);
    if ((*inst).feedforward != 0u) {
        desired.lin += virt.velocity;
    }
    var factor: array<f32, 36>;
    _ = dls_factor(&factor, jw, (*inst).control.y);
    let thetad_cmd = dls_apply(&factor, jw, desired);
    prismatic_joint(0u, thetad_cmd, gains.x);
    prismatic_joint(1u, thetad_cmd, gains.x);
    prismatic_joint(2u, thetad_cmd, gains.x);
    prismatic_joint(3u, thetad_cmd, gains.x);
    prismatic_joint(4u, thetad_cmd, gains.x);
    prismatic_joint(5u, thetad_cmd, gains.x);
    prismatic_joint(6u, thetad_cmd, gains.x);
    prismatic_joint(7u, thetad_cmd, gains.x);
    prismatic_joint(8u, thetad_cmd, gains.x);
    if ((*inst).has_sensor == 0u) {
        st.cmd_explicit[slider] = -gains.z * lambda;
        st.cmd_damping[slider] = gains.w;
    } else {
        let ratio = (*inst).sensor.x;
        st.cmd_explicit[slider] = ratio * (-gains.z * lambda + axial) - axial;
        st.cmd_damping[slider] = ratio * gains.w;
    }
}

// ---------------------------------------------------------------------------------------------
// Condition number of the GJM: one-sided Jacobi on its six rows (the singular values are the
// norms of the orthogonalised rows). Loops: JACOBI_SWEEPS (the 15 pairs written out).

const JACOBI_SWEEPS: u32 = 8u;

// One Jacobi rotation of rows p and q (constants after inlining).
fn jacobi_pair(rows: ptr<function, array<Row9, 6>>, p: u32, q: u32) {
    let a = (*rows)[p];
    let b = (*rows)[q];
    let alpha = r9_dot(a, a);
    let beta = r9_dot(b, b);
    let gamma = r9_dot(a, b);
    if (abs(gamma) > 1e-9 * sqrt(alpha * beta) && gamma != 0.0) {
        let zeta = (beta - alpha) / (2.0 * gamma);
        let t = select(sign(zeta) / (abs(zeta) + sqrt(1.0 + zeta * zeta)), 1.0, zeta == 0.0);
        let c = 1.0 / sqrt(1.0 + t * t);
        let s = c * t;
        (*rows)[p] = r9_axpy(a, c, r9_scale(b, -s));
        (*rows)[q] = r9_axpy(a, s, r9_scale(b, c));
    }
}

fn condition_number(j: Arm) -> f32 {
    var rows = array<Row9, 6>(j.r0, j.r1, j.r2, j.r3, j.r4, j.r5);
    for (var sweep = 0u; sweep < JACOBI_SWEEPS; sweep++) {
        jacobi_pair(&rows, 0u, 1u);
        jacobi_pair(&rows, 0u, 2u);
        jacobi_pair(&rows, 0u, 3u);
        jacobi_pair(&rows, 0u, 4u);
        jacobi_pair(&rows, 0u, 5u);
        jacobi_pair(&rows, 1u, 2u);
        jacobi_pair(&rows, 1u, 3u);
        jacobi_pair(&rows, 1u, 4u);
        jacobi_pair(&rows, 1u, 5u);
        jacobi_pair(&rows, 2u, 3u);
        jacobi_pair(&rows, 2u, 4u);
        jacobi_pair(&rows, 2u, 5u);
        jacobi_pair(&rows, 3u, 4u);
        jacobi_pair(&rows, 3u, 5u);
        jacobi_pair(&rows, 4u, 5u);
    }
    let n0 = r9_dot(rows[0], rows[0]);
    let n1 = r9_dot(rows[1], rows[1]);
    let n2 = r9_dot(rows[2], rows[2]);
    let n3 = r9_dot(rows[3], rows[3]);
    let n4 = r9_dot(rows[4], rows[4]);
    let n5 = r9_dot(rows[5], rows[5]);
    let hi = max(max(max(n0, n1), max(n2, n3)), max(n4, n5));
    let lo = min(min(min(n0, n1), min(n2, n3)), min(n4, n5));
    if (!(lo > 0.0)) {
        return 3.0e38;
    }
    return sqrt(hi / lo);
}
