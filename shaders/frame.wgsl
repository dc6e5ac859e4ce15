// ffsweep GPU kernel, stage "frame": the controllers' Cartesian reference held in the base
// frame from a schedule phase's trigger t_p on (src/control/mod.rs, desired;
// src/control/schedule.rs, advance): x0(t) = p_b(t) + R_b(t) r, R0(t) = R_b(t) Q with r, Q taken
// at t_p, xd0 the twist of that base-fixed frame, xdd0 = 0. Kept as changes since the trigger, so
// that f32 keeps the small tracking errors (as reference.wgsl does for the virtual trajectory):
//   x0(t) - P(t) = (x0 - P)(t_p) + Delta p_b + (R_rel - I) (x0 - p_b)(t_p) - Delta P,
//   R0 R^T - I   = (R_rel - I) (M + I) + M,   M = R0(t_p) R^T - I,
// P the EE point or W, R_rel = R_b(t) R_b(t_p)^T from the df attitudes, Delta p_b and Delta P
// from df displacements. A phase freezes the frame only if none is held (a second freeze
// would give the same r and Q), and the frame is taken when the trajectory's R0 is in force.
// @if schedule

// The reference held in the base frame as the controllers read it: x0 - x of the EE point and
// of W, R0 R^T - I of the EE body, xd0 (linear [m/s], angular [rad/s]; xdd0 = 0).
struct FrameDesired {
    error_ee: vec3<f32>,
    error_w: vec3<f32>,
    attitude: mat3x3<f32>,
    velocity: vec3<f32>,
    rate: vec3<f32>,
}

// The base's turn since the trigger, R_rel - I, at state `s`, from the quaternion product
// q conj(q_p) of the df attitudes (w - 1, x, y, z): its vector part from differences.
fn frame_turn(s: ptr<function, State>) -> mat3x3<f32> {
    let a = (*s).cont_hi[C_BASE_QUAT] - (*s).cont_lo[C_BASE_QUAT];
    let ap = (*s).frame_base_hi[C_BASE_QUAT] + (*s).frame_base_lo[C_BASE_QUAT];
    var v: vec3<f32>;
    var vp: vec3<f32>;
    var dv: vec3<f32>;
    for (var c = 0u; c < 3u; c++) { // @unroll
        let q = C_BASE_QUAT + 1u + c;
        v[c] = (*s).cont_hi[q] - (*s).cont_lo[q];
        vp[c] = (*s).frame_base_hi[q] + (*s).frame_base_lo[q];
        dv[c] = pair_delta((*s).cont_hi[q], (*s).cont_lo[q],
                           vec2<f32>((*s).frame_base_hi[q], (*s).frame_base_lo[q]));
    }
    let u = dv + ap * v - a * vp - cross(v, vp);
    let w = 1.0 + (a + ap + a * ap + dot(v, vp));
    let ku = skew(u);
    return (2.0 * w) * ku + 2.0 * (ku * ku);
}

// Hold the reference in the base frame from now on (state `s`, kinematics `k`, reference `r`,
// desired pose `pose`): the tracking errors, displacements and base pose at the trigger.
fn frame_freeze(k: Kinematics, r: Reference, s: ptr<function, State>, pose: Pose) {
    if ((*s).frame_on != 0u) {
        return;
    }
    let virt = trajectory_at(r, pose.trajectory, (*s).step);
    let d_ee = ee_change(k, pose.ee);
    let stroke = stroke_change(k);
    let e_ee = r.error_ee + virt.offset_change - d_ee;
    let e_w = r.error_w + virt.offset_change - (d_ee - stroke);
    let ee_p = df3_add(r.ee, df3(d_ee));
    let stroke_p = df3_add(r.stroke, df3(stroke));
    let lever = e_ee + r.lever_base + (d_ee - k.dpos0);
    for (var c = 0u; c < 3u; c++) { // @unroll
        (*s).frame_error_ee[c] = e_ee[c];
        (*s).frame_error_w[c] = e_w[c];
        (*s).frame_ee_hi[c] = ee_p.hi[c];
        (*s).frame_ee_lo[c] = ee_p.lo[c];
        (*s).frame_stroke_hi[c] = stroke_p.hi[c];
        (*s).frame_stroke_lo[c] = stroke_p.lo[c];
        (*s).frame_lever[c] = lever[c];
    }
    for (var q = 0u; q < 7u; q++) { // @unroll
        let d = pair_df((*s).cont_hi[q], (*s).cont_lo[q]);
        (*s).frame_base_hi[q] = d.x;
        (*s).frame_base_lo[q] = d.y;
    }
    (*s).frame_on = 1u;
}

// The reference held in the base frame at state `s` (kinematics `k` of that state, reference
// `r`, the EE point `ee` in the slider frame), with `m` = R0(t_p) R^T - I of the trajectory's R0.
fn frame_desired(k: Kinematics, r: Reference, s: ptr<function, State>, ee: vec3<f32>,
                 m: mat3x3<f32>) -> FrameDesired {
    let turn = frame_turn(s);
    let lever = vec3<f32>((*s).frame_lever[0], (*s).frame_lever[1], (*s).frame_lever[2]);
    // Delta p_b - (P(ref) - P(t_p)) in df, then the changes since the reference.
    let base_now = Df3(vec3<f32>((*s).cont_hi[C_BASE_POS], (*s).cont_hi[C_BASE_POS + 1u], (*s).cont_hi[C_BASE_POS + 2u]),
                       -vec3<f32>((*s).cont_lo[C_BASE_POS], (*s).cont_lo[C_BASE_POS + 1u], (*s).cont_lo[C_BASE_POS + 2u]));
    let base_p = Df3(vec3<f32>((*s).frame_base_hi[C_BASE_POS], (*s).frame_base_hi[C_BASE_POS + 1u], (*s).frame_base_hi[C_BASE_POS + 2u]),
                     vec3<f32>((*s).frame_base_lo[C_BASE_POS], (*s).frame_base_lo[C_BASE_POS + 1u], (*s).frame_base_lo[C_BASE_POS + 2u]));
    let ee_p = Df3(vec3<f32>((*s).frame_ee_hi[0], (*s).frame_ee_hi[1], (*s).frame_ee_hi[2]),
                   vec3<f32>((*s).frame_ee_lo[0], (*s).frame_ee_lo[1], (*s).frame_ee_lo[2]));
    let stroke_p = Df3(vec3<f32>((*s).frame_stroke_hi[0], (*s).frame_stroke_hi[1], (*s).frame_stroke_hi[2]),
                       vec3<f32>((*s).frame_stroke_lo[0], (*s).frame_stroke_lo[1], (*s).frame_stroke_lo[2]));
    let shift = df3_sub(df3_sub(base_now, base_p), df3_sub(r.ee, ee_p));
    let stroke_shift = df3_sub(r.stroke, stroke_p);
    let moved = (shift.hi + shift.lo) + turn * lever - ee_change(k, ee);
    let e_ee = vec3<f32>((*s).frame_error_ee[0], (*s).frame_error_ee[1], (*s).frame_error_ee[2]) + moved;
    let e_w = vec3<f32>((*s).frame_error_w[0], (*s).frame_error_w[1], (*s).frame_error_w[2]) + moved
        + ((stroke_shift.hi + stroke_shift.lo) + stroke_change(k));
    let omega = k.twist[0].ang;
    let x0 = k.pos0 + lever + turn * lever;
    return FrameDesired(e_ee, e_w, turn * (m + IDENTITY3) + m, k.twist[0].lin + cross(omega, x0), omega);
}
// @endif
