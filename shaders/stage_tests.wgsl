// ffsweep GPU stage tests (not part of the simulation kernel): one entry point per stage,
// appended to the kernel for the tests only (src/backend/gpu/shader.rs, test_source). Case c
// (one invocation) runs the stages of instance c at state c up to the stage under test, from
// the same packed buffers as the kernel, and writes the stage's outputs as f32 from
// test_out[c * TEST_STRIDE] (as bit patterns) in the order the host reads them
// (tests/suite/gpu_stages.rs).

const TEST_STRIDE: u32 = 512u;

@group(0) @binding(6) var<storage, read> test_in: array<u32>;
@group(0) @binding(7) var<storage, read_write> test_out: array<u32>;

fn put(o: ptr<function, u32>, x: f32) {
    test_out[*o] = bitcast<u32>(x);
    *o += 1u;
}

fn put_u32(o: ptr<function, u32>, x: u32) {
    test_out[*o] = x;
    *o += 1u;
}

fn put3(o: ptr<function, u32>, v: vec3<f32>) {
    put(o, v.x);
    put(o, v.y);
    put(o, v.z);
}

fn put_mat(o: ptr<function, u32>, m: mat3x3<f32>) {
    // Row-major, as nalgebra's (r, c) indexing reads it.
    put3(o, vec3<f32>(m[0][0], m[1][0], m[2][0]));
    put3(o, vec3<f32>(m[0][1], m[1][1], m[2][1]));
    put3(o, vec3<f32>(m[0][2], m[1][2], m[2][2]));
}

fn put_motion(o: ptr<function, u32>, m: Motion) {
    put3(o, m.lin);
    put3(o, m.ang);
}

fn put_gjm(o: ptr<function, u32>, j: Gjm) {
    for (var r = 0u; r < 6u; r++) { // @unroll
        for (var c = 0u; c < N_REVOLUTE; c++) { // @unroll
            put(o, j.j[r][c]);
        }
    }
}

fn put_command(o: ptr<function, u32>, cmd: Command) {
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        put(o, cmd.force[j]);
    }
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        put(o, cmd.damping[j]);
    }
}

// The stages every test needs: the reference and the kinematics of case c. The reference is
// taken at another state, as at the start of a dispatch: the joints and the base halfway from
// their initial values, 500 steps earlier, so that the kinematics works with real changes
// since the reference.
struct Case {
    m: u32,
    p: StepParams,
    s: State,
    r: Reference,
    k: Kinematics,
}

fn load_case(c: u32) -> Case {
    let m = instances[c].model;
    var s = states[c];
    var earlier = s;
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        earlier.q_hi[j] = 0.5 * s.q_hi[j];
        earlier.q_lo[j] = 0.5 * s.q_lo[j];
    }
    for (var k = 0u; k < 3u; k++) { // @unroll
        earlier.cont_hi[C_BASE_POS + k] = 0.5 * s.cont_hi[C_BASE_POS + k];
        earlier.cont_hi[C_BASE_QUAT + 1u + k] = 0.5 * s.cont_hi[C_BASE_QUAT + 1u + k];
    }
    // Half the rotation angle: w - 1 a quarter (to second order, the unit norm kept to 1e-9).
    earlier.cont_hi[C_BASE_QUAT] = 0.25 * s.cont_hi[C_BASE_QUAT];
    earlier.step = s.step - min(s.step, 500u);
    let r = reference(m, c, &earlier);
    return Case(m, step_params(c, m), s, r, kinematics(chain(m), r, &s));
}

// Bodies: inertia (h, mass, rot), twist; joints: subspace; EE: point, displacement since t = 0,
// rotation; base: rotation, origin.
@compute @workgroup_size(1)
fn test_kinematics(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let t = load_case(c);
    var s = t.s;
    var o = c * TEST_STRIDE;
    for (var b = 0u; b < N_BODIES; b++) { // @unroll
        put3(&o, t.k.inertia[b].h);
        put(&o, t.k.inertia[b].mass);
        put_mat(&o, sym_mat(t.k.inertia[b].diag, t.k.inertia[b].off));
        put_motion(&o, t.k.twist[b]);
    }
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        put_motion(&o, t.k.sub[j]);
    }
    let d_ee = ee_change(t.k, models[t.m].ee.xyz);
    put3(&o, t.r.ee_pos + d_ee);
    put3(&o, (t.r.ee.hi + t.r.ee.lo) + d_ee);
    put_mat(&o, t.r.rot[N_JOINTS] + t.k.ee_drot);
    put_mat(&o, t.k.rot0);
    put3(&o, t.k.pos0);
}

// M, row by row, every entry.
@compute @workgroup_size(1)
fn test_crba(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let t = load_case(c);
    var s = t.s;
    let mm = crba(t.k);
    var o = c * TEST_STRIDE;
    for (var r = 0u; r < NV; r++) { // @unroll
        for (var q = 0u; q < NV; q++) { // @unroll
            put(&o, mm.m[@tri(r, q)]);
        }
    }
}

// b(q, v); the generalized force of a unit-free test wrench (test_in: 6 f32 bit patterns per
// case) on the EE body.
@compute @workgroup_size(1)
fn test_rnea(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let t = load_case(c);
    var s = t.s;
    let b = bias_forces(t.k, &s);
    let w = Force(vec3<f32>(bitcast<f32>(test_in[c * 8u]), bitcast<f32>(test_in[c * 8u + 1u]), bitcast<f32>(test_in[c * 8u + 2u])),
                  vec3<f32>(bitcast<f32>(test_in[c * 8u + 3u]), bitcast<f32>(test_in[c * 8u + 4u]), bitcast<f32>(test_in[c * 8u + 5u])));
    let f = ee_wrench_forces(t.k, w);
    var o = c * TEST_STRIDE;
    for (var k = 0u; k < NV; k++) { // @unroll
        put(&o, b[k]);
    }
    for (var k = 0u; k < NV; k++) { // @unroll
        put(&o, f[k]);
    }
}

// Total momentum (linear, angular), largest body momenta.
@compute @workgroup_size(1)
fn test_momentum(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let t = load_case(c);
    var s = t.s;
    let mo = momentum(t.k, target_body(t.p.target_body, &s));
    var o = c * TEST_STRIDE;
    put3(&o, mo.total.lin);
    put3(&o, mo.total.ang);
    put(&o, mo.largest_linear);
    put(&o, mo.largest_angular);
}

// In contact (1/0), penetration, force on the target, contact point minus the EE point.
@compute @workgroup_size(1)
fn test_contact(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let t = load_case(c);
    var s = t.s;
    let ct = contact(t.k, t.r, &s, t.p.contact);
    var o = c * TEST_STRIDE;
    put(&o, select(0.0, 1.0, ct.in_contact));
    put(&o, ct.penetration);
    put3(&o, ct.force_on_target);
    put3(&o, ct.point_from_ee);
}

// X (6 x N_JOINTS), J_D at the EE point, its twist J v, J_W at W, Jdot_D thetad at the EE point.
@compute @workgroup_size(1)
fn test_jacobian(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let t = load_case(c);
    var s = t.s;
    let cpl = base_coupling(crba(t.k));
    let d_ee = ee_change(t.k, models[t.m].ee.xyz);
    let jd = generalized_jacobian(t.k, t.r, cpl, d_ee, &s);
    let jw = generalized_jacobian(t.k, t.r, cpl, d_ee - (t.r.stroke.hi + stroke_change(t.k)), &s);
    let thetad = revolute_rates(&s);
    let g = gjm_rate_times(t.k, t.k.twist, t.r, cpl, thetad, coupling_times(cpl, thetad), d_ee);
    var o = c * TEST_STRIDE;
    put(&o, select(0.0, 1.0, cpl.ok));
    for (var r = 0u; r < 6u; r++) { // @unroll
        for (var j = 0u; j < N_JOINTS; j++) { // @unroll
            put(&o, cpl.x[r][j]);
        }
    }
    put_gjm(&o, jd);
    put_motion(&o, jd.xd);
    put_gjm(&o, jw);
    put3(&o, g.lin);
    put3(&o, g.ang);
}

// The command of the instance's controller at its first control update (explicit, then the
// implicit gains), the GJM condition number of its control point, and admittance's reference
// twist after the update.
@compute @workgroup_size(1)
fn test_controller(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let t = load_case(c);
    var s = t.s;
    let mm = crba(t.k);
    let bias = bias_forces(t.k, &s);
    let cpl = base_coupling(mm);
    let cp = t.p.contact;
    let ct = contact(t.k, t.r, &s, cp);
    let d_ee = ee_change(t.k, cp.ee.xyz);
    let on_ee = -ct.force_on_target;
    let controller = t.p.controller;
    var point = d_ee;
    if (jacobian_at_w(controller)) {
        point = d_ee - (t.r.stroke.hi + stroke_change(t.k));
    }
    let jd = generalized_jacobian(t.k, t.r, cpl, point, &s);
    // The kernel's dispatch (generated from the registry), as at a first control update.
    s.flags &= ~FLAG_HAS_PREVIOUS_GJM;
    var p = t.p;
    let cmd = controller_command(controller, t.k, t.r, mm, bias, cpl, jd,
                                 Force(on_ee, cross(ct.point_from_ee, on_ee)), &s, &p);
    var o = c * TEST_STRIDE;
    put_command(&o, cmd);
    put(&o, condition_number(jd));
    // @if admittance
    // The reference's twist after the update (admittance; zero for the others).
    for (var q = 0u; q < 6u; q++) { // @unroll
        put(&o, s.admittance.velocity[q]);
    }
    // @endif
}

// The implicit solve with the command held in the state (ok, accelerations).
@compute @workgroup_size(1)
fn test_solve(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let t = load_case(c);
    var s = t.s;
    let mm = crba(t.k);
    let cpl = base_coupling(mm);
    let cp = t.p.contact;
    let ct = contact(t.k, t.r, &s, cp);
    var genf: array<f32, NV>;
    if (ct.in_contact) {
        let on_ee = -ct.force_on_target;
        genf = ee_wrench_forces(t.k, force_at_point(on_ee, t.r.ee_pos + ee_change(t.k, cp.ee.xyz) + ct.point_from_ee));
    }
    let locked = locks_slider(t.p.controller);
    let sol = implicit_solve(mm, bias_forces(t.k, &s), genf, &s, cpl, t.p.dt, locked);
    var o = c * TEST_STRIDE;
    put(&o, select(0.0, 1.0, sol.ok));
    for (var k = 0u; k < NV; k++) { // @unroll
        put(&o, sol.accel[k]);
    }
}

// One whole step (step_once, the held command of the state replaced where control is due):
// the new velocities, joint displacements (hi - lo), continuous state (hi - lo), what the step
// applied, and the flags.
@compute @workgroup_size(1)
fn test_step(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let t = load_case(c);
    var s = t.s;
    var mt = metrics[c];
    var p = t.p;
    let rec = step_once(&p, t.r, t.k,
                        // @if sensors
                        chain(t.m),
                        // @endif
                        &s, &mt);
    var o = c * TEST_STRIDE;
    for (var k = 0u; k < NV; k++) { // @unroll
        put(&o, s.vel_hi[k] - s.vel_lo[k]);
    }
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        put(&o, s.q_hi[j] - s.q_lo[j]);
    }
    for (var k = 0u; k < 16u; k++) { // @unroll
        put(&o, s.cont_hi[k] - s.cont_lo[k]);
    }
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        put(&o, rec.applied[j]);
    }
    put(&o, rec.contact_force);
    put(&o, f32(s.flags & FLAG_STOPPED));
}

// Philox4x32-10 streams: test_in holds (seed lo, seed hi, stream, index lo, index hi) per case;
// test_out the first 8 u32 words of the stream (as bits), its first normal pair (f32) and the
// four normals of the noise group of that number (noise_group_normals).
@compute @workgroup_size(1)
fn test_noise(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let b = c * 8u;
    var n = noise_stream(vec2<u32>(test_in[b], test_in[b + 1u]), test_in[b + 2u],
                         vec2<u32>(test_in[b + 3u], test_in[b + 4u]));
    var o = c * TEST_STRIDE;
    for (var k = 0u; k < 8u; k++) { // @unroll
        put_u32(&o, noise_next_u32(&n));
    }
    var m = noise_stream(vec2<u32>(test_in[b], test_in[b + 1u]), test_in[b + 2u],
                         vec2<u32>(test_in[b + 3u], test_in[b + 4u]));
    let z = noise_normal_pair(&m);
    put(&o, z.x);
    put(&o, z.y);
    let g = noise_group_normals(vec2<u32>(test_in[b], test_in[b + 1u]), test_in[b + 2u],
                                vec2<u32>(test_in[b + 3u], test_in[b + 4u]));
    for (var k = 0u; k < 4u; k++) { // @unroll
        put(&o, g[k]);
    }
}

// The capture stage at the case's contact (capture.wgsl): the hold and capture update, then the
// grasp, the grasp's pull on the target over one step and the target's turn over one step.
// Out: held (1/0), flags, held_since, capture_step, grasp_lever, grasp_delta, separation speed;
// grasp on (1/0), force, lever; target velocity and angular velocity after the pull (hi, lo
// each); target_turn after the turn.
@compute @workgroup_size(1)
fn test_capture(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let t = load_case(c);
    var s = t.s;
    var mt = metrics[c];
    let ct = contact(t.k, t.r, &s, t.p.contact);
    capture_update(t.p.capture, &s, &mt, ct, s.step);
    let g = grasp_force(t.p.capture, &s, ct);
    var o = c * TEST_STRIDE;
    put(&o, select(0.0, 1.0, ct.in_contact && ct.normal_force > 0.0));
    put_u32(&o, s.flags);
    put_u32(&o, s.held_since);
    put_u32(&o, mt.capture_step);
    for (var k = 0u; k < 3u; k++) { // @unroll
        put(&o, s.grasp_lever[k]);
    }
    for (var k = 0u; k < 3u; k++) { // @unroll
        put(&o, s.grasp_delta[k]);
    }
    put(&o, mt.separation_speed);
    put(&o, select(0.0, 1.0, g.on));
    put3(&o, g.force);
    put3(&o, g.lever);
    grasp_pull(&s, g, t.p.target_body, t.p.dt);
    for (var k = 0u; k < 6u; k++) { // @unroll
        put(&o, s.cont_hi[C_TARGET_VEL + k]);
        put(&o, s.cont_lo[C_TARGET_VEL + k]);
    }
    turn_target(&s, t.p.dt);
    for (var k = 0u; k < 4u; k++) { // @unroll
        put(&o, s.target_turn[k]);
    }
}

// The schedule stage (schedule.wgsl) at the gap of test_in (f32 bits, 8 words per case): the
// phases due at the case's step, the gains then in force and the controllers' parameters they
// set (schedule_params). Out: phase_next, the step each phase fired, each gain's ramp (from,
// to, start, duration), each gain's value, the setpoint rate; the prismatic setpoint and its
// rate, E, D, the sensor ratio; the model-based factors on Md^-1, D, E.
@compute @workgroup_size(1)
fn test_schedule(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let t = load_case(c);
    var s = t.s;
    var mt = metrics[c];
    let gap = bitcast<f32>(test_in[c * 8u]);
    var p = t.p;
    schedule_params(&p, &s, &mt, s.step, gap, t.k, t.r);
    let gains = gains_at(&s, s.step, t.p.dt);
    var o = c * TEST_STRIDE;
    put_u32(&o, s.phase_next);
    for (var k = 0u; k < MAX_PHASES; k++) { // @unroll
        put_u32(&o, mt.phase_step[k]);
    }
    for (var g = 0u; g < N_GAINS; g++) { // @unroll
        put(&o, s.ramp_from[g]);
        put(&o, s.ramp_to[g]);
        put_u32(&o, s.ramp_start[g]);
        put(&o, s.ramp_duration[g]);
    }
    for (var g = 0u; g < N_GAINS; g++) { // @unroll
        put(&o, gains.value[g]);
    }
    put(&o, gains.setpoint_rate);
    put(&o, p.prismatic.setpoint);
    put(&o, p.prismatic.setpoint_rate);
    put(&o, p.prismatic.gains.z);
    put(&o, p.prismatic.gains.w);
    put(&o, p.prismatic.sensor_ratio);
    put3(&o, p.model_based.factors);
}

// The double-f32 quantiser of the encoders (sensors.wgsl, quantised_change): test_in holds
// (hi, lo, q0 hi, q0 lo, resolution hi, resolution lo) as f32 bits, 8 words per case; out: the
// quantised change's (hi, lo) pair (value hi - lo).
@compute @workgroup_size(1)
fn test_quantise(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let b = c * 8u;
    let x = array<f32, 6>(bitcast<f32>(test_in[b]), bitcast<f32>(test_in[b + 1u]),
                          bitcast<f32>(test_in[b + 2u]), bitcast<f32>(test_in[b + 3u]),
                          bitcast<f32>(test_in[b + 4u]), bitcast<f32>(test_in[b + 5u]));
    let q = quantised_change(x[0], x[1], x[2], x[3], x[4], x[5]);
    var o = c * TEST_STRIDE;
    put(&o, q.x);
    put(&o, q.y);
}

// The sensors (sensors.wgsl, sense) of instance c at state c: test_in holds the true EE wrench
// (6 f32 bits) and the control update's index, 8 words per case. Out: per joint the measured
// change (hi, lo), the measured rate, and the sensors' memory after (previous hi, lo, low-passed
// rate); the measured base attitude (w - 1, x, y, z) and base rate; the F/T wrench and its
// memory after; the started flag after; the standard normal of channels 0..48 at the update.
@compute @workgroup_size(1)
fn test_sense(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let b = c * 8u;
    var s = states[c];
    var m = s;
    let w = Force(vec3<f32>(bitcast<f32>(test_in[b]), bitcast<f32>(test_in[b + 1u]), bitcast<f32>(test_in[b + 2u])),
                  vec3<f32>(bitcast<f32>(test_in[b + 3u]), bitcast<f32>(test_in[b + 4u]), bitcast<f32>(test_in[b + 5u])));
    let f = sense(c, &s, &m, w, test_in[b + 6u]);
    var o = c * TEST_STRIDE;
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        put(&o, m.q_hi[j]);
        put(&o, m.q_lo[j]);
        put(&o, m.vel_hi[6u + j]);
        put(&o, s.sensed_previous_hi[j]);
        put(&o, s.sensed_previous_lo[j]);
        put(&o, s.sensed_rates[j]);
    }
    for (var k = 0u; k < 4u; k++) { // @unroll
        put(&o, m.cont_hi[C_BASE_QUAT + k] - m.cont_lo[C_BASE_QUAT + k]);
    }
    for (var k = 0u; k < 3u; k++) { // @unroll
        put(&o, m.vel_hi[3u + k]);
    }
    put3(&o, f.lin);
    put3(&o, f.ang);
    for (var k = 0u; k < 6u; k++) { // @unroll
        put(&o, s.sensed_wrench[k]);
    }
    put_u32(&o, s.sensed_started);
    // The standard normal of every channel at this update (the draws of sense times 1 / sigma).
    for (var g = 0u; g < 12u; g++) {
        let z = sensor_group(c, g, test_in[b + 6u], true);
        put(&o, z.x);
        put(&o, z.y);
        put(&o, z.z);
        put(&o, z.w);
    }
}

// The delay line (actuators.wgsl, delay_push) of case c (delays[c], zero at the start): test_in holds the delay [control
// periods] and then DELAY_TEST_PUSHES fresh commands (N_JOINTS explicit, N_JOINTS gains, f32
// bits), DELAY_TEST_STRIDE words per case; out: the command due after each push.
const DELAY_TEST_PUSHES: u32 = 12u;
const DELAY_TEST_STRIDE: u32 = 1u + DELAY_TEST_PUSHES * 2u * MAX_JOINTS;

@compute @workgroup_size(1)
fn test_delay(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let b = c * DELAY_TEST_STRIDE;
    let delay = test_in[b];
    var o = c * TEST_STRIDE;
    for (var k = 0u; k < DELAY_TEST_PUSHES; k++) {
        var fresh = passive();
        let at = b + 1u + k * 2u * MAX_JOINTS;
        for (var j = 0u; j < N_JOINTS; j++) { // @unroll
            fresh.force[j] = bitcast<f32>(test_in[at + j]);
            fresh.damping[j] = bitcast<f32>(test_in[at + MAX_JOINTS + j]);
        }
        put_command(&o, delay_push(c, fresh, delay));
    }
}

// The implicit solve under the instance's actuator limits (actuators.wgsl, limited_solve) with
// the command held in the state: ok, saturated (1/0), the accelerations, and the command after
// (explicit, gains: a held joint's gain is 0 and its force at the limit).
@compute @workgroup_size(1)
fn test_limited_solve(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    let t = load_case(c);
    var s = t.s;
    let mm = crba(t.k);
    let cpl = base_coupling(mm);
    let cp = t.p.contact;
    let ct = contact(t.k, t.r, &s, cp);
    var genf: array<f32, NV>;
    if (ct.in_contact) {
        let on_ee = -ct.force_on_target;
        genf = ee_wrench_forces(t.k, force_at_point(on_ee, t.r.ee_pos + ee_change(t.k, cp.ee.xyz) + ct.point_from_ee));
    }
    let locked = locks_slider(t.p.controller);
    let ls = limited_solve(c, mm, bias_forces(t.k, &s), genf, &s, cpl, t.p.dt, locked);
    var o = c * TEST_STRIDE;
    put(&o, select(0.0, 1.0, ls.sol.ok));
    put(&o, select(0.0, 1.0, ls.saturated));
    for (var k = 0u; k < NV; k++) { // @unroll
        put(&o, ls.sol.accel[k]);
    }
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        put(&o, s.cmd_explicit[j]);
    }
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        put(&o, s.cmd_damping[j]);
    }
}

// The kernel's own sin, cos and atan2 (mathf.wgsl): test_in holds MATHF_POINTS pairs (x, y) of
// f32 bits per case; test_out, per pair, mf_sincos(x) (2 words), mf_sin(x), mf_cos(x) and
// mf_atan2(x, y).
const MATHF_POINTS: u32 = 96u;

@compute @workgroup_size(1)
fn test_mathf(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    var o = c * TEST_STRIDE;
    for (var k = 0u; k < MATHF_POINTS; k++) {
        let x = bitcast<f32>(test_in[(c * MATHF_POINTS + k) * 2u]);
        let y = bitcast<f32>(test_in[(c * MATHF_POINTS + k) * 2u + 1u]);
        let sc = mf_sincos(x);
        put(&o, sc.x);
        put(&o, sc.y);
        put(&o, mf_sin(x));
        put(&o, mf_cos(x));
        put(&o, mf_atan2(x, y));
    }
}
