// ffsweep GPU kernel, stage "capture": gripper closing, capture and grasp (src/sim/capture.rs).
// The contact is held as long as its normal force is positive; the first time it has been held
// without a break for the closing time, the target is captured. With the grasp option the
// closed gripper then holds the target point that coincided with the EE point at capture: a
// spring-damper between the two (explicit), equal and opposite.
// @if capture

// What the capture reads of the instance.
struct CaptureParams {
    enabled: bool,
    grasp: bool,
    // The closing time [steps].
    close_steps: u32,
    // k_g [N/m], c_g [N s/m].
    stiffness: f32,
    damping: f32,
}

fn capture_params(i: u32) -> CaptureParams {
    let ins = &instances[i];
    let flags = (*ins).capture_flags;
    return CaptureParams((flags & CAPTURE_ENABLED) != 0u, (flags & CAPTURE_GRASP) != 0u,
                         (*ins).close_steps, (*ins).grasp_stiffness, (*ins).grasp_damping);
}

// The grasp's force on the EE at its point [N], and the grasped point minus the target centre
// (the target gets the opposite force there).
struct Grasp {
    on: bool,
    force: vec3<f32>,
    lever: vec3<f32>,
}

// (R - I) v for R the target's rotation since capture.
fn quat_turn(s: ptr<function, State>, v: vec3<f32>) -> vec3<f32> {
    let q = (*s).target_turn;
    let u = vec3<f32>(q[1], q[2], q[3]);
    let t = 2.0 * cross(u, v);
    return q[0] * t + cross(u, t);
}

// Update the hold and the capture at step `step` from the contact `c` at the step's start
// (Capture::update); the separation speed of a break goes to the metrics.
fn capture_update(p: CaptureParams, s: ptr<function, State>, mt: ptr<function, Metrics>, c: Contact,
                  step: u32) {
    let held = c.in_contact && c.normal_force > 0.0;
    let was = ((*s).flags & FLAG_WAS_HELD) != 0u;
    if (held && !was) {
        (*s).held_since = step;
    }
    if (was && !held) {
        (*mt).separation_speed = max((*mt).separation_speed, dot(c.relative_velocity, c.normal));
    }
    if (held) {
        (*s).flags |= FLAG_WAS_HELD;
    } else {
        (*s).flags &= ~FLAG_WAS_HELD;
    }
    if (p.enabled && ((*s).flags & FLAG_CAPTURED) == 0u && held
        && step - (*s).held_since >= p.close_steps) {
        (*s).flags |= FLAG_CAPTURED;
        (*mt).capture_step = step;
        // The grasped point is the EE point: minus (target centre - EE point) from the centre.
        (*s).grasp_lever = array<f32, 3>(-c.d.x, -c.d.y, -c.d.z);
        (*s).grasp_delta = array<f32, 3>(c.delta.x, c.delta.y, c.delta.z);
        (*s).target_turn = array<f32, 4>(1.0, 0.0, 0.0, 0.0);
    }
}

// The grasp at the contact `c` of the step's start (capture::grasp_force).
fn grasp_force(p: CaptureParams, s: ptr<function, State>, c: Contact) -> Grasp {
    var out = Grasp(false, vec3<f32>(0.0), vec3<f32>(0.0));
    if (!p.grasp || ((*s).flags & FLAG_CAPTURED) == 0u) {
        return out;
    }
    let lever0 = vec3<f32>((*s).grasp_lever[0], (*s).grasp_lever[1], (*s).grasp_lever[2]);
    let turned = quat_turn(s, lever0);
    let lever = lever0 + turned;
    // p_P - c_e = (c_t - c_e) + lever = (Delta - Delta_cap) + (R_since - I) lever_cap: two
    // small differences (d and the lever are each about the target's radius, their sum is
    // micrometres); v_P - v_e = (v_t - v_e) + w_t x lever.
    let delta0 = vec3<f32>((*s).grasp_delta[0], (*s).grasp_delta[1], (*s).grasp_delta[2]);
    let v_rel = c.relative_velocity + cross(target_angular_velocity(s), lever);
    out.on = true;
    out.force = ((c.delta - delta0) + turned) * p.stiffness + v_rel * p.damping;
    out.lever = lever;
    return out;
}

// The grasp's pull -F on the target at its point over one step, before the step's
// integration (the target's velocity change; integrate() adds the contact's).
fn grasp_pull(s: ptr<function, State>, g: Grasp, t: TargetParams, dt: f32) {
    let pull = -g.force;
    add_cont3(s, C_TARGET_VEL, pull * (dt / t.mass));
    add_cont3(s, C_TARGET_ANG, cross(g.lever, pull) * (dt / t.inertia));
}

// The target's rotation since capture over one step, at its end-of-step angular velocity
// (the CPU's q <- exp(w dt) q, normalised).
fn turn_target(s: ptr<function, State>, dt: f32) {
    let w = target_angular_velocity(s);
    let angle = length(w) * dt;
    if (angle == 0.0) {
        return;
    }
    let axis = w / length(w);
    let h = 0.5 * angle;
    let sc = mf_sincos(h);
    let a = vec4<f32>(sc.y, axis * sc.x);
    let q = (*s).target_turn;
    let b = vec4<f32>(q[0], q[1], q[2], q[3]);
    var r = vec4<f32>(a.x * b.x - dot(a.yzw, b.yzw), a.x * b.yzw + b.x * a.yzw + cross(a.yzw, b.yzw));
    r = r / length(r);
    (*s).target_turn = array<f32, 4>(r.x, r.y, r.z, r.w);
}
// @endif
