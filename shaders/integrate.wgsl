// ffsweep GPU kernel, stage "integrate": semi-implicit Euler (src/sim/integrator.rs, as the
// CPU step): v+ = v + dt a, q+ = q (+) dt v+, the target a free sphere. Integrated coordinates
// and velocities are Kahan pairs (value = hi - lo) summed with the opaque-zero trick of
// common.wgsl; the base attitude is the quaternion (w - 1, x, y, z), renormalised every step by
// a small correction.

fn add_velocity(s: ptr<function, State>, i: u32, x: f32) {
    let r = kahan((*s).vel_hi[i], (*s).vel_lo[i], x);
    (*s).vel_hi[i] = r.x;
    (*s).vel_lo[i] = r.y;
}

fn add_joint(s: ptr<function, State>, i: u32, x: f32) {
    let r = kahan((*s).q_hi[i], (*s).q_lo[i], x);
    (*s).q_hi[i] = r.x;
    (*s).q_lo[i] = r.y;
}

fn add_cont(s: ptr<function, State>, i: u32, x: f32) {
    let r = kahan((*s).cont_hi[i], (*s).cont_lo[i], x);
    (*s).cont_hi[i] = r.x;
    (*s).cont_lo[i] = r.y;
}

fn add_cont3(s: ptr<function, State>, i: u32, x: vec3<f32>) {
    add_cont(s, i, x.x);
    add_cont(s, i + 1u, x.y);
    add_cont(s, i + 2u, x.z);
}

// Base attitude q <- q (x) exp(omega dt), in the small form q (x) (1 - eps, u) = q + dq with
// dq = (-eps w - v.u, w u - eps v + v x u), then renormalised by a small correction, so that all
// of it goes through the compensated sums of (w - 1, x, y, z).
fn integrate_attitude(s: ptr<function, State>, omega: vec3<f32>, dt: f32) {
    let b = C_BASE_QUAT;
    let wp = (*s).cont_hi[b];
    let w = 1.0 + wp;
    let v = vec3<f32>((*s).cont_hi[b + 1u], (*s).cont_hi[b + 2u], (*s).cont_hi[b + 3u]);
    let phi = omega * dt;
    let angle = length(phi);
    var half_sinc = 0.5;
    if (angle > 1e-4) {
        half_sinc = mf_sin(0.5 * angle) / angle;
    } else {
        half_sinc = 0.5 * (1.0 - angle * angle / 24.0);
    }
    let u = phi * half_sinc;
    let sq = mf_sin(0.25 * angle);
    let eps = 2.0 * sq * sq;
    let dw = -eps * w - dot(v, u);
    let dv = w * u - eps * v + cross(v, u);
    add_cont(s, b, dw);
    add_cont3(s, b + 1u, dv);
    // Renormalise: eta = |q|^2 - 1 from small quantities; k = 1/sqrt(1 + eta) - 1.
    let wp2 = (*s).cont_hi[b];
    let v2 = vec3<f32>((*s).cont_hi[b + 1u], (*s).cont_hi[b + 2u], (*s).cont_hi[b + 3u]);
    let eta = 2.0 * wp2 + wp2 * wp2 + dot(v2, v2);
    let root = sqrt(1.0 + eta);
    let k = -eta / (root * (1.0 + root));
    add_cont(s, b, (1.0 + wp2) * k);
    add_cont3(s, b + 1u, v2 * k);
}

// The target's constants: its centre at t = 0 [m], mass [kg], inertia [kg m^2].
struct TargetParams {
    centre0: vec3<f32>,
    mass: f32,
    inertia: f32,
    enabled: bool,
}

// One step of state `s` with accelerations `accel` (base rotation `rot0` at the step's start,
// contact `c` of the step); the slider's rate stays zero where it is locked.
fn integrate(s: ptr<function, State>, accel: array<f32, NV>, rot0: mat3x3<f32>, c: Contact,
             t: TargetParams, dt: f32, locked: bool) {
    for (var k = 0u; k < NV; k++) { // @unroll
        add_velocity(s, k, dt * accel[k]);
    }
    if (locked) {
        (*s).vel_hi[6u + SLIDER] = 0.0;
        (*s).vel_lo[6u + SLIDER] = 0.0;
    }
    // Target: a free rigid sphere (isotropic inertia: no gyroscopic term). Its attitude is not
    // integrated here: only a grasp depends on it (capture.wgsl, turn_target).
    if (t.enabled) {
        if (c.in_contact) {
            add_cont3(s, C_TARGET_VEL, c.force_on_target * (dt / t.mass));
            add_cont3(s, C_TARGET_ANG, cross(c.point_from_target, c.force_on_target) * (dt / t.inertia));
        }
        add_cont3(s, C_TARGET_POS, target_velocity(s) * dt);
    }
    // Positions from the end-of-step velocity.
    let v_lin = vec3<f32>((*s).vel_hi[0], (*s).vel_hi[1], (*s).vel_hi[2]);
    let omega = vec3<f32>((*s).vel_hi[3], (*s).vel_hi[4], (*s).vel_hi[5]);
    add_cont3(s, C_BASE_POS, rot0 * v_lin * dt);
    integrate_attitude(s, omega, dt);
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        add_joint(s, j, dt * (*s).vel_hi[6u + j]);
    }
    (*s).step += 1u;
}

// The joint forces applied over the step: the explicit command and the implicit gains at the
// end-of-step velocity.
fn applied_forces(s: ptr<function, State>) -> array<f32, N_JOINTS> {
    var out: array<f32, N_JOINTS>;
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        out[j] = (*s).cmd_explicit[j] - (*s).cmd_damping[j] * (*s).vel_hi[6u + j];
    }
    return out;
}
