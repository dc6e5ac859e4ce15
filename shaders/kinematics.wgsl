// ffsweep GPU kernel, part 4 of 10: forward kinematics and body twists
// (src/dynamics/kinematics.rs), on a reference pose plus small displacements.
//
// At the start of each dispatch, `rebase` computes the pose of every body at the current state in
// df arithmetic (df.wgsl) from the f64 initial data of the host: the reference pose, about 1e-14
// accurate. Each step then computes every rotation as R = R_ref + dR and every origin as
// p = p_ref + dp, with dR and dp the change since the reference, computed directly from the joint
// changes dq = q - q_ref in f32 (full relative precision on quantities that stay far below one
// ulp of R or p). With turn[j] = P_j Rot(a_j, q_ref_j) and E_j = Rot(a_j, dq_j) = I + dE_j:
//   R[j+1] = R[j] turn[j] E_j,   dR[j+1] = dR[j] turn[j] E_j + R_ref[j+1] dE_j,
//   dp(joint origin) = dp[j] + dR[j] t_j (plus the slider's stroke for the prismatic stage).
// The quantities that are differences of millimetre displacements (tracking errors, contact
// gap) combine the df reference, taken against the initial pose, with these small changes.

// Per-invocation scratch of the step (the CPU's `Data`). Body 0 is the base; body j+1 is moved
// by joint j. drot / dpos: change since the reference pose.
var<private> rot: array<mat3x3<f32>, 11>;
var<private> drot: array<mat3x3<f32>, 11>;
var<private> pos: array<vec3<f32>, 11>;
var<private> dpos: array<vec3<f32>, 11>;
// Joint axes in I, joint-origin changes since the reference, motion subspaces.
var<private> jaxis: array<vec3<f32>, 10>;
var<private> jdorigin: array<vec3<f32>, 10>;
var<private> sub: array<Motion, 10>;
var<private> inertia: array<Inertia, 11>;
var<private> twist: array<Motion, 11>;

// The instance's state and metrics, copied in at the start of a dispatch and out at the end.
var<private> st: State;
var<private> mt: Metrics;
// This invocation's instance, and a copy of its constants (read once per dispatch: per-lane
// loads from a storage buffer are gathers on a SIMD driver such as lavapipe).
var<private> gid: u32;
var<private> ins: Instance;

// The reference pose of this dispatch (rebase).
var<private> rref: array<mat3x3<f32>, 11>;
var<private> pref: array<vec3<f32>, 11>;
var<private> turn: array<mat3x3<f32>, 10>;
// The state at the reference: joint displacements (df, value hi + lo), base position and
// attitude (w - 1, x, y, z).
var<private> q_ref: array<vec2<f32>, 10>;
var<private> base_ref: array<vec2<f32>, 7>;
// EE point minus joint origin j, and minus the base origin, at the reference.
var<private> lever_ref: array<vec3<f32>, 10>;
var<private> lever_base_ref: vec3<f32>;
// EE point at the reference: absolute, and its displacement from the initial EE point (df).
var<private> ee_pos_ref: vec3<f32>;
var<private> ee_ref: Df3;
// The slider's stroke vector axis * lambda at the reference (df).
var<private> stroke_ref: Df3;
// R0_ee R_ref,ee^T - I (the EE's attitude error at the reference, small).
var<private> attitude_ref: mat3x3<f32>;
// Virtual trajectory at the reference: step, u = t / T (df), 1 - u, and the tracking errors
// x0 - x of the EE point and of W.
var<private> step_ref: u32;
var<private> u_ref: vec2<f32>;
var<private> one_minus_u_ref: f32;
var<private> error_ref_ee: vec3<f32>;
var<private> error_ref_w: vec3<f32>;

// Running pose of the rebase chain, and the joint origins at the reference.
var<private> chain_rot: DfM3;
var<private> chain_pos: Df3;
var<private> origin_ref: array<Df3, 10>;

fn body_inertia(b: Body, r: mat3x3<f32>, p: vec3<f32>) -> Inertia {
    let com = p + r * b.com_mass.xyz;
    let icom = r * m3(b.inertia) * transpose(r);
    return inertia_from_body(b.com_mass.w, com, icom);
}

// Value (hi + lo) of the Kahan pair (s, c) of the state (value s - c).
fn pair_df(s: f32, c: f32) -> vec2<f32> {
    return vec2<f32>(s, -c);
}

// Change of a Kahan pair since its df reference, in f32 (precise: both are close).
fn pair_delta(s: f32, c: f32, reference: vec2<f32>) -> f32 {
    return (s - reference.x) - (c + reference.y);
}

fn joint_delta(j: u32) -> f32 {
    return pair_delta(st.q_hi[j], st.q_lo[j], q_ref[j]);
}

fn base_delta(k: u32) -> f32 {
    return pair_delta(st.cont_hi[k], st.cont_lo[k], base_ref[k]);
}

// Rotation of the unit quaternion (w, x, y, z) in df, w = 1 + wp.
fn quat_rotation_df(wp: vec2<f32>, x: vec2<f32>, y: vec2<f32>, z: vec2<f32>) -> DfM3 {
    let w = df_add(df(1.0), wp);
    let xx = df_mul(x, x);
    let yy = df_mul(y, y);
    let zz = df_mul(z, z);
    let xy = df_mul(x, y);
    let xz = df_mul(x, z);
    let yz = df_mul(y, z);
    let wx = df_mul(w, x);
    let wy = df_mul(w, y);
    let wz = df_mul(w, z);
    let two = df(2.0);
    let one = df(1.0);
    let r00 = df_add(one, df_mul(df(-2.0), df_add(yy, zz)));
    let r11 = df_add(one, df_mul(df(-2.0), df_add(xx, zz)));
    let r22 = df_add(one, df_mul(df(-2.0), df_add(xx, yy)));
    let r01 = df_mul(two, df_add(xy, df_neg(wz)));
    let r10 = df_mul(two, df_add(xy, wz));
    let r02 = df_mul(two, df_add(xz, wy));
    let r20 = df_mul(two, df_add(xz, df_neg(wy)));
    let r12 = df_mul(two, df_add(yz, df_neg(wx)));
    let r21 = df_mul(two, df_add(yz, wx));
    return DfM3(mat3x3<f32>(vec3<f32>(r00.x, r10.x, r20.x), vec3<f32>(r01.x, r11.x, r21.x),
                            vec3<f32>(r02.x, r12.x, r22.x)),
                mat3x3<f32>(vec3<f32>(r00.y, r10.y, r20.y), vec3<f32>(r01.y, r11.y, r21.y),
                            vec3<f32>(r02.y, r12.y, r22.y)));
}

// d(u v) for u = ur + du, v = vr + dv.
fn dprod(ur: f32, du: f32, vr: f32, dv: f32) -> f32 {
    return ur * dv + du * vr + du * dv;
}

// R(q) - R(q_ref) of the base attitude, from the reference and the small change d = q - q_ref
// (w, x, y, z) only.
fn quat_rotation_change(r: vec4<f32>, d: vec4<f32>) -> mat3x3<f32> {
    let xx = dprod(r.y, d.y, r.y, d.y);
    let yy = dprod(r.z, d.z, r.z, d.z);
    let zz = dprod(r.w, d.w, r.w, d.w);
    let xy = dprod(r.y, d.y, r.z, d.z);
    let xz = dprod(r.y, d.y, r.w, d.w);
    let yz = dprod(r.z, d.z, r.w, d.w);
    let wx = dprod(r.x, d.x, r.y, d.y);
    let wy = dprod(r.x, d.x, r.z, d.z);
    let wz = dprod(r.x, d.x, r.w, d.w);
    return mat3x3<f32>(
        vec3<f32>(-2.0 * (yy + zz), 2.0 * (xy + wz), 2.0 * (xz - wy)),
        vec3<f32>(2.0 * (xy - wz), -2.0 * (xx + zz), 2.0 * (yz + wx)),
        vec3<f32>(2.0 * (xz + wy), 2.0 * (yz - wx), -2.0 * (xx + yy)));
}

fn skew_df_col(a: Df3, c: u32) -> Df3 {
    // Column c of skew(a): a x e_c.
    switch c {
        case 0u: { return Df3(vec3<f32>(0.0, a.hi.z, -a.hi.y), vec3<f32>(0.0, a.lo.z, -a.lo.y)); }
        case 1u: { return Df3(vec3<f32>(-a.hi.z, 0.0, a.hi.x), vec3<f32>(-a.lo.z, 0.0, a.lo.x)); }
        default: { return Df3(vec3<f32>(a.hi.y, -a.hi.x, 0.0), vec3<f32>(a.lo.y, -a.lo.x, 0.0)); }
    }
}

// Joint j of the df chain (rebase).
fn rebase_joint(j: u32) {
    if (j >= N_JOINTS) {
        return;
    }
    let joint = model.joints[j];
    let origin = df3_add(chain_pos, dfm3_mul_vec(chain_rot, Df3(joint.translation.xyz, joint.translation_lo.xyz)));
    origin_ref[j] = origin;
    let a = DfM3(m3(ins.turn0[j]), m3(ins.turn0_lo[j]));
    let axis = Df3(joint.axis.xyz, joint.axis_lo.xyz);
    var b = a;
    if (j < N_REVOLUTE) {
        let sn = df_sin(q_ref[j]);
        let omc = df_one_minus_cos(q_ref[j]);
        let k2 = outer(axis.hi, axis.hi) - IDENTITY3 * dot(axis.hi, axis.hi);
        let de = dfm3_from_cols(df3_add(df3_scale(skew_df_col(axis, 0u), sn), df3_scale(df3(k2[0]), omc)),
                                df3_add(df3_scale(skew_df_col(axis, 1u), sn), df3_scale(df3(k2[1]), omc)),
                                df3_add(df3_scale(skew_df_col(axis, 2u), sn), df3_scale(df3(k2[2]), omc)));
        b = dfm3_add(a, dfm3_mul(a, de));
    }
    let r = dfm3_mul(chain_rot, b);
    var p = origin;
    if (j == N_REVOLUTE) {
        let stroke = df3_scale(dfm3_mul_vec(r, axis), q_ref[j]);
        stroke_ref = stroke;
        p = df3_add(origin, stroke);
    }
    turn[j] = b.hi;
    rref[j + 1u] = r.hi;
    pref[j + 1u] = p.hi;
    chain_rot = r;
    chain_pos = p;
}

fn rebase_lever(j: u32, ee: Df3) {
    if (j >= N_JOINTS) {
        return;
    }
    lever_ref[j] = df3_sub(ee, origin_ref[j]).hi;
}

// s(u) = 10u^3 - 15u^4 + 6u^5 in df.
fn quintic_df(u: vec2<f32>) -> vec2<f32> {
    let u2 = df_mul(u, u);
    let u3 = df_mul(u2, u);
    let inner = df_add(df_add(df(10.0), df_mul(df(-15.0), u)), df_mul(df(6.0), u2));
    return df_mul(u3, inner);
}

// The reference pose and trajectory of this dispatch at the current state. No loops.
fn rebase() {
    base_ref[0] = pair_df(st.cont_hi[0], st.cont_lo[0]);
    base_ref[1] = pair_df(st.cont_hi[1], st.cont_lo[1]);
    base_ref[2] = pair_df(st.cont_hi[2], st.cont_lo[2]);
    base_ref[3] = pair_df(st.cont_hi[3], st.cont_lo[3]);
    base_ref[4] = pair_df(st.cont_hi[4], st.cont_lo[4]);
    base_ref[5] = pair_df(st.cont_hi[5], st.cont_lo[5]);
    base_ref[6] = pair_df(st.cont_hi[6], st.cont_lo[6]);
    q_ref[0] = pair_df(st.q_hi[0], st.q_lo[0]);
    q_ref[1] = pair_df(st.q_hi[1], st.q_lo[1]);
    q_ref[2] = pair_df(st.q_hi[2], st.q_lo[2]);
    q_ref[3] = pair_df(st.q_hi[3], st.q_lo[3]);
    q_ref[4] = pair_df(st.q_hi[4], st.q_lo[4]);
    q_ref[5] = pair_df(st.q_hi[5], st.q_lo[5]);
    q_ref[6] = pair_df(st.q_hi[6], st.q_lo[6]);
    q_ref[7] = pair_df(st.q_hi[7], st.q_lo[7]);
    q_ref[8] = pair_df(st.q_hi[8], st.q_lo[8]);
    q_ref[9] = pair_df(st.q_hi[9], st.q_lo[9]);
    chain_rot = quat_rotation_df(base_ref[C_BASE_QUAT], base_ref[C_BASE_QUAT + 1u],
                                 base_ref[C_BASE_QUAT + 2u], base_ref[C_BASE_QUAT + 3u]);
    chain_pos = Df3(vec3<f32>(base_ref[0].x, base_ref[1].x, base_ref[2].x),
                    vec3<f32>(base_ref[0].y, base_ref[1].y, base_ref[2].y));
    let base_pos = chain_pos;
    rref[0] = chain_rot.hi;
    pref[0] = chain_pos.hi;
    rebase_joint(0u);
    rebase_joint(1u);
    rebase_joint(2u);
    rebase_joint(3u);
    rebase_joint(4u);
    rebase_joint(5u);
    rebase_joint(6u);
    rebase_joint(7u);
    rebase_joint(8u);
    rebase_joint(9u);
    let ee = df3_add(chain_pos, dfm3_mul_vec(chain_rot, Df3(model.ee.xyz, model.ee_lo.xyz)));
    ee_pos_ref = ee.hi;
    ee_ref = df3_sub(ee, Df3(ins.ee0.xyz, ins.ee0_lo.xyz));
    rebase_lever(0u, ee);
    rebase_lever(1u, ee);
    rebase_lever(2u, ee);
    rebase_lever(3u, ee);
    rebase_lever(4u, ee);
    rebase_lever(5u, ee);
    rebase_lever(6u, ee);
    rebase_lever(7u, ee);
    rebase_lever(8u, ee);
    rebase_lever(9u, ee);
    lever_base_ref = df3_sub(ee, base_pos).hi;
    // R0_ee R_ref^T - I: the diagonal's 1 cancels exactly in df.
    let m = dfm3_mul(DfM3(m3(ins.ee_rot0[0]), m3(ins.ee_rot0[1])), dfm3_transpose(chain_rot));
    let d0 = df_add(vec2<f32>(m.hi[0][0], m.lo[0][0]), df(-1.0));
    let d1 = df_add(vec2<f32>(m.hi[1][1], m.lo[1][1]), df(-1.0));
    let d2 = df_add(vec2<f32>(m.hi[2][2], m.lo[2][2]), df(-1.0));
    var att = m.hi + m.lo;
    att[0][0] = d0.x + d0.y;
    att[1][1] = d1.x + d1.y;
    att[2][2] = d2.x + d2.y;
    attitude_ref = att;
    // The virtual trajectory at the reference: x0 - x0(0) = s(u) (g + p) k_a.
    step_ref = st.step;
    let dt_over_t = ins.dt_over_t.xy;
    let step_f = f32(st.step);
    let p = two_prod(step_f, dt_over_t.x);
    u_ref = df_norm(p.x, p.y + step_f * dt_over_t.y);
    var s = df(1.0);
    if (u_ref.x < 1.0) {
        s = quintic_df(u_ref);
    }
    let one_minus = df_add(df(1.0), df_neg(u_ref));
    one_minus_u_ref = one_minus.x + one_minus.y;
    let offset = df3_scale(Df3(ins.traj_dk.xyz, ins.traj_dk_lo.xyz), s);
    let e_ee = df3_sub(offset, ee_ref);
    error_ref_ee = e_ee.hi + e_ee.lo;
    let e_w = df3_add(e_ee, stroke_ref);
    error_ref_w = e_w.hi + e_w.lo;
}

// One joint of forward_kinematics: body j+1 from body j (a constant j after inlining).
fn fk_joint(j: u32) {
    if (j >= N_JOINTS) {
        return;
    }
    let joint = model.joints[j];
    let parent_rot = rot[j];
    let parent_drot = drot[j];
    let local_axis = m3(joint.rotation) * joint.axis.xyz;
    let axis = parent_rot * local_axis;
    let d_origin = dpos[j] + parent_drot * joint.translation.xyz;
    let r0 = rref[j + 1u];
    let p0 = pref[j + 1u];
    let dq = joint_delta(j);
    var dr: mat3x3<f32>;
    var dp: vec3<f32>;
    var s: Motion;
    if (j < N_REVOLUTE) {
        let k = skew(joint.axis.xyz);
        let h = sin(0.5 * dq);
        let de = k * sin(dq) + (k * k) * (2.0 * h * h);
        dr = parent_drot * turn[j] * (IDENTITY3 + de) + r0 * de;
        dp = d_origin;
        s = Motion(cross(p0 + d_origin, axis), axis);
    } else {
        // p = origin + axis lambda: its change is d_origin + axis d_lambda + (axis change) lambda_ref.
        dr = parent_drot * turn[j];
        dp = d_origin + axis * dq + (parent_drot * local_axis) * q_ref[j].x;
        s = Motion(axis, vec3<f32>(0.0));
    }
    let r = r0 + dr;
    let p = p0 + dp;
    drot[j + 1u] = dr;
    rot[j + 1u] = r;
    dpos[j + 1u] = dp;
    pos[j + 1u] = p;
    jaxis[j] = axis;
    jdorigin[j] = d_origin;
    sub[j] = s;
    if (j == N_REVOLUTE) {
        inertia[j + 1u] = body_inertia(ins.ee_body, r, p);
    } else {
        inertia[j + 1u] = body_inertia(model.bodies[j], r, p);
    }
    twist[j + 1u] = motion_add(twist[j], motion_scale(s, st.vel_hi[6u + j]));
}

// Poses, joint axes, motion subspaces, spatial inertias and twists of every body at the current
// state (forward_kinematics and velocities of the CPU path in one pass). No loops.
fn forward_kinematics() {
    let q = C_BASE_QUAT;
    let r = vec4<f32>(1.0 + base_ref[q].x, base_ref[q + 1u].x, base_ref[q + 2u].x, base_ref[q + 3u].x);
    let d = vec4<f32>(base_delta(q), base_delta(q + 1u), base_delta(q + 2u), base_delta(q + 3u));
    let dr0 = quat_rotation_change(r, d);
    let dp0 = vec3<f32>(base_delta(C_BASE_POS), base_delta(C_BASE_POS + 1u), base_delta(C_BASE_POS + 2u));
    drot[0] = dr0;
    rot[0] = rref[0] + dr0;
    dpos[0] = dp0;
    pos[0] = pref[0] + dp0;
    inertia[0] = body_inertia(model.base, rot[0], pos[0]);
    let r_base = rot[0];
    let v_lin = r_base * vec3<f32>(st.vel_hi[0], st.vel_hi[1], st.vel_hi[2]);
    let v_ang = r_base * vec3<f32>(st.vel_hi[3], st.vel_hi[4], st.vel_hi[5]);
    twist[0] = Motion(v_lin + cross(pos[0], v_ang), v_ang);
    fk_joint(0u);
    fk_joint(1u);
    fk_joint(2u);
    fk_joint(3u);
    fk_joint(4u);
    fk_joint(5u);
    fk_joint(6u);
    fk_joint(7u);
    fk_joint(8u);
    fk_joint(9u);
}

// Change of the EE point since the reference.
fn ee_change() -> vec3<f32> {
    return dpos[N_JOINTS] + drot[N_JOINTS] * model.ee.xyz;
}

// Change of the slider's stroke vector axis * lambda since the reference.
fn stroke_change() -> vec3<f32> {
    return dpos[N_JOINTS] - jdorigin[N_REVOLUTE];
}

// The EE point in I.
fn ee_position() -> vec3<f32> {
    return ee_pos_ref + ee_change();
}
