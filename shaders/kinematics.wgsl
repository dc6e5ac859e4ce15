// ffsweep GPU kernel, stage "kinematics": forward kinematics and body twists
// (src/dynamics/kinematics.rs: forward_kinematics and velocities), as the reference pose of the
// dispatch (reference.wgsl) plus small displacements.
//
// Every rotation is R = R_ref + dR and every origin p = p_ref + dp, with dR and dp the change
// since the reference, computed from the joint changes dq = q - q_ref in f32 (full relative
// precision on quantities that stay far below one ulp of R or p). With turn[j] = P_j
// Rot(a_j, q_ref_j) = R_ref[j]^T R_ref[j+1] and E_j = Rot(a_j, dq_j) = I + dE_j:
//   R[j+1] = R[j] turn[j] E_j,   dR[j+1] = dR[j] turn[j] E_j + R_ref[j+1] dE_j,
//   dp(joint origin) = dp[j] + dR[j] t_j (plus the slider's stroke for the prismatic stage).

struct Kinematics {
    // Base rotation and origin, and the origin's change since the reference.
    rot0: mat3x3<f32>,
    pos0: vec3<f32>,
    dpos0: vec3<f32>,
    // Joint motion subspaces in I about the origin (a revolute joint's axis is its angular part,
    // the slider's its linear part), and joint-origin changes since the reference.
    sub: array<Motion, N_JOINTS>,
    dorigin: array<vec3<f32>, N_JOINTS>,
    // Spatial inertias and twists of the bodies (0: base; j + 1: moved by joint j).
    inertia: array<Inertia, N_BODIES>,
    twist: array<Motion, N_BODIES>,
    // Change of the EE body's rotation and origin since the reference.
    ee_drot: mat3x3<f32>,
    ee_dpos: vec3<f32>,
}

// The robot model as the kinematics reads it every step (ModelReads in
// src/backend/gpu/shader.rs): on a GPU where it lies, in `models` (the instances of a batch
// share few models, so the reads hit the caches; a copy would live in each thread's local
// memory); on a CPU driver (lavapipe, which makes every load from a storage buffer indexed per
// instance a gather) loaded once per dispatch.
// @if copied_model
struct Chain {
    base: BodyInertia,
    // Per joint: the axis in the joint frame, in the parent body frame, and the joint origin in
    // the parent body frame.
    axis: array<vec3<f32>, N_JOINTS>,
    parent_axis: array<vec3<f32>, N_JOINTS>,
    translation: array<vec3<f32>, N_JOINTS>,
    // bodies[j] is moved by joint j.
    bodies: array<BodyInertia, N_JOINTS>,
}

fn chain(m: u32) -> Chain {
    var out: Chain;
    out.base = body_of(models[m].base);
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        let joint = models[m].joints[j];
        out.axis[j] = joint.axis;
        out.parent_axis[j] = joint.rotation * joint.axis;
        out.translation[j] = joint.translation;
        out.bodies[j] = body_of(models[m].bodies[j]);
    }
    return out;
}
// @else
struct Chain {
    m: u32,
}

fn chain(m: u32) -> Chain {
    return Chain(m);
}
// @endif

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

// Poses, motion subspaces, spatial inertias and twists of every body of robot `c` at state `s`,
// against reference `r`.
fn kinematics(c: Chain, r: Reference, s: ptr<function, State>) -> Kinematics {
    var k: Kinematics;
    let rq = vec4<f32>(1.0 + r.base[C_BASE_QUAT].x, r.base[C_BASE_QUAT + 1u].x,
                       r.base[C_BASE_QUAT + 2u].x, r.base[C_BASE_QUAT + 3u].x);
    var dq4: vec4<f32>;
    for (var q = 0u; q < 4u; q++) { // @unroll
        dq4[q] = pair_delta((*s).cont_hi[C_BASE_QUAT + q], (*s).cont_lo[C_BASE_QUAT + q], r.base[C_BASE_QUAT + q]);
    }
    let dp0 = vec3<f32>(pair_delta((*s).cont_hi[C_BASE_POS], (*s).cont_lo[C_BASE_POS], r.base[C_BASE_POS]),
                        pair_delta((*s).cont_hi[C_BASE_POS + 1u], (*s).cont_lo[C_BASE_POS + 1u], r.base[C_BASE_POS + 1u]),
                        pair_delta((*s).cont_hi[C_BASE_POS + 2u], (*s).cont_lo[C_BASE_POS + 2u], r.base[C_BASE_POS + 2u]));
    var drot = quat_rotation_change(rq, dq4);
    var dpos = dp0;
    var rot = r.rot[0] + drot;
    k.rot0 = rot;
    k.pos0 = r.pos[0] + dp0;
    k.dpos0 = dp0;
    // @if copied_model
    let base = c.base;
    // @else
    let base = body_of(models[c.m].base);
    // @endif
    k.inertia[0] = body_inertia(base, rot, k.pos0);
    let v_lin = rot * vec3<f32>((*s).vel_hi[0], (*s).vel_hi[1], (*s).vel_hi[2]);
    let v_ang = rot * vec3<f32>((*s).vel_hi[3], (*s).vel_hi[4], (*s).vel_hi[5]);
    k.twist[0] = Motion(v_lin + cross(k.pos0, v_ang), v_ang);
    for (var j = 0u; j < N_REVOLUTE; j++) { // @unroll
        // @if copied_model
        let joint_axis = c.axis[j];
        let parent_axis = c.parent_axis[j];
        let translation = c.translation[j];
        let body = c.bodies[j];
        // @else
        let joint = &models[c.m].joints[j];
        let joint_axis = (*joint).axis;
        let parent_axis = (*joint).rotation * joint_axis;
        let translation = (*joint).translation;
        let body = body_of(models[c.m].bodies[j]);
        // @endif
        let axis = rot * parent_axis;
        let d_origin = dpos + drot * translation;
        let p0 = r.pos[j + 1u];
        let dq = pair_delta((*s).q_hi[j], (*s).q_lo[j], r.q[j]);
        let kk = skew(joint_axis);
        let h = mf_sin(0.5 * dq);
        let de = kk * mf_sin(dq) + (kk * kk) * (2.0 * h * h);
        // The turn from the reference rotations (its f32 error, a few u, multiplies the small
        // dR only).
        let turn = transpose(r.rot[j]) * r.rot[j + 1u];
        drot = drot * turn * (IDENTITY3 + de) + r.rot[j + 1u] * de;
        dpos = d_origin;
        rot = r.rot[j + 1u] + drot;
        let sub = Motion(cross(p0 + d_origin, axis), axis);
        k.sub[j] = sub;
        k.dorigin[j] = d_origin;
        k.inertia[j + 1u] = body_inertia(body, rot, p0 + dpos);
        k.twist[j + 1u] = motion_add(k.twist[j], motion_scale(sub, (*s).vel_hi[6u + j]));
    }
    // The slider: p = origin + axis lambda; its change is d_origin + axis d_lambda + (axis
    // change) lambda_ref.
    // @if copied_model
    let local_axis = c.parent_axis[SLIDER];
    let slider_translation = c.translation[SLIDER];
    let slider_body = c.bodies[SLIDER];
    // @else
    let slider = &models[c.m].joints[SLIDER];
    let local_axis = (*slider).rotation * (*slider).axis;
    let slider_translation = (*slider).translation;
    let slider_body = body_of(models[c.m].bodies[SLIDER]);
    // @endif
    let axis = rot * local_axis;
    let d_origin = dpos + drot * slider_translation;
    let dq = pair_delta((*s).q_hi[SLIDER], (*s).q_lo[SLIDER], r.q[SLIDER]);
    let d_axis = drot * local_axis;
    drot = drot * (transpose(r.rot[SLIDER]) * r.rot[N_JOINTS]);
    dpos = d_origin + axis * dq + d_axis * r.q[SLIDER].x;
    rot = r.rot[N_JOINTS] + drot;
    let sub = Motion(axis, vec3<f32>(0.0));
    k.sub[SLIDER] = sub;
    k.dorigin[SLIDER] = d_origin;
    k.inertia[N_JOINTS] = body_inertia(slider_body, rot, r.pos[N_JOINTS] + dpos);
    k.twist[N_JOINTS] = motion_add(k.twist[SLIDER], motion_scale(sub, (*s).vel_hi[6u + SLIDER]));
    k.ee_drot = drot;
    k.ee_dpos = dpos;
    return k;
}

// Change of the EE point (`ee`: its offset in the slider frame) since the reference.
fn ee_change(k: Kinematics, ee: vec3<f32>) -> vec3<f32> {
    return k.ee_dpos + k.ee_drot * ee;
}

// Change of the slider's stroke vector axis * lambda since the reference.
fn stroke_change(k: Kinematics) -> vec3<f32> {
    return k.ee_dpos - k.dorigin[SLIDER];
}
