// ffsweep GPU kernel, stage "sensors": what the controllers see of the true state at a control
// update (src/sim/sensors.rs, measure). Only in the kernels of a batch with sensor models.
//
// - Encoders and the slider's position sensor: theta_m = Q(theta + n), n ~ N(0, sigma^2), Q the
//   rounding to a resolution (0: none). The state holds joint changes from the initial angles;
//   the rounding applies to the angle itself, so it is done in double-f32 (initial angle,
//   change, resolution), which puts the rounding threshold where the f64 path puts it to about
//   1e-14 rad.
// - Rates: `ideal` (true), `noisy` (true plus white noise), `difference` (the backward
//   difference of the measured positions over one control period, low-passed:
//   y_k = y_(k-1) + a (x_k - y_(k-1))).
// - The F/T sensor at the EE: F_m = LP(F + b + n), per component.
// - Navigation: the base attitude turned by a noise rotation vector, the base rate plus noise.
//
// Noise: channel c is normal c % 4 of noise group c / 4 (noise_group_normals: one Philox block
// gives four), as src/sim/noise.rs draws them; the channels are those of
// crate::sim::sensors::channel. A group is drawn only where one of its channels' sigma is
// positive, and a channel whose sigma is not positive reads 0.

// @if sensors
const CHANNEL_POSITION: u32 = 0u;
const CHANNEL_RATE: u32 = 16u;
const CHANNEL_WRENCH: u32 = 32u;
const CHANNEL_ATTITUDE: u32 = 40u;
const CHANNEL_BASE_RATE: u32 = 44u;

// The four standard normals of noise group `group` at control update `update` of instance `i`
// (zeros without drawing unless `on`).
fn sensor_group(i: u32, group: u32, update: u32, on: bool) -> vec4<f32> {
    if (!on) {
        return vec4<f32>(0.0);
    }
    let ins = &instances[i];
    return noise_group_normals(vec2<u32>((*ins).noise_seed_lo, (*ins).noise_seed_hi), group,
                               vec2<u32>(update, 0u));
}

// Normal `z` of a channel times its `sigma` (0 where sigma is not positive).
fn scaled_noise(z: f32, sigma: f32) -> f32 {
    return select(0.0, z * sigma, sigma > 0.0);
}


// The joint change (hi, lo pair of the state: value hi - lo) whose angle q0 + change is rounded
// to a multiple of `res` (res_hi + res_lo), all in double-f32; q0 = q0_hi + q0_lo.
fn quantised_change(hi: f32, lo: f32, q0_hi: f32, q0_lo: f32, res_hi: f32, res_lo: f32) -> vec2<f32> {
    let q0 = vec2<f32>(q0_hi, q0_lo);
    let angle = df_add(q0, df_add(df(hi), df(-lo)));
    let res = vec2<f32>(res_hi, res_lo);
    // The nearest multiple: a first guess in f32, corrected by the double-f32 remainder. The
    // remainder is compared with half a step in double-f32 too: rounded to f32 first, a
    // remainder within 2^-25 of a step of the threshold would read as the threshold itself.
    var k = round(angle.x / res_hi);
    let rest = df_add(angle, df_neg(df_add(two_prod(k, res_hi), df(k * res_lo))));
    let half = vec2<f32>(0.5 * res_hi, 0.5 * res_lo);
    let above = df_add(rest, df_neg(half));
    let below = df_add(rest, half);
    if (above.x + above.y > 0.0) {
        k += 1.0;
    } else if (below.x + below.y < 0.0) {
        k -= 1.0;
    }
    let value = df_add(df_add(two_prod(k, res_hi), df(k * res_lo)), df_neg(q0));
    // As a state pair: value = hi - lo.
    return vec2<f32>(value.x, -value.y);
}

// The measurement at control update `update` of instance `i`: `m` (a copy of the true state
// `s` on entry) gets the measured joint positions, rates and base attitude and rate; the
// sensors' memory in `s` is updated; returns the F/T sensor's wrench (from the true EE wrench
// `wrench`: force, moment about the EE point).
fn sense(i: u32, s: ptr<function, State>, m: ptr<function, State>, wrench: Force, update: u32) -> Force {
    let ins = &instances[i];
    let flags = (*ins).sensor_flags;
    let started = (*s).sensed_started != 0u;
    let noisy_rates = (flags & SENSOR_NOISY_RATES) != 0u;
    let difference = (flags & SENSOR_DIFFERENCE_RATES) != 0u;
    let rate_filtered = (flags & SENSOR_RATE_FILTER) != 0u;
    let a = (*ins).rate_filter;
    let positions_on = (*ins).joint_noise > 0.0 || (*ins).slider_noise > 0.0;
    let rates_on = (*ins).joint_rate_noise > 0.0 || (*ins).slider_rate_noise > 0.0;
    var z_position = vec4<f32>(0.0);
    var z_rate = vec4<f32>(0.0);
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        if (j % 4u == 0u) {
            z_position = sensor_group(i, (CHANNEL_POSITION + j) / 4u, update, positions_on);
            z_rate = sensor_group(i, (CHANNEL_RATE + j) / 4u, update, rates_on);
        }
        // Positions.
        var sigma = (*ins).joint_noise;
        var res_hi = (*ins).joint_resolution;
        var res_lo = (*ins).joint_resolution_lo;
        var rate_sigma = (*ins).joint_rate_noise;
        if (j == SLIDER) {
            sigma = (*ins).slider_noise;
            res_hi = (*ins).slider_resolution;
            res_lo = (*ins).slider_resolution_lo;
            rate_sigma = (*ins).slider_rate_noise;
        }
        var hi = (*s).q_hi[j];
        var lo = (*s).q_lo[j];
        let n = scaled_noise(z_position[j % 4u], sigma);
        if (n != 0.0) {
            let sum = kahan(hi, lo, n);
            hi = sum.x;
            lo = sum.y;
        }
        if (res_hi > 0.0) {
            let qz = quantised_change(hi, lo, (*ins).q0_hi[j], (*ins).q0_lo[j], res_hi, res_lo);
            hi = qz.x;
            lo = qz.y;
        }
        (*m).q_hi[j] = hi;
        (*m).q_lo[j] = lo;
        // Rates.
        let true_rate = (*s).vel_hi[6u + j];
        let with_noise = true_rate + scaled_noise(z_rate[j % 4u], rate_sigma);
        var raw = 0.0;
        if (started) {
            raw = ((hi - (*s).sensed_previous_hi[j]) - (lo - (*s).sensed_previous_lo[j]))
                / (*ins).control_period;
        }
        var filtered = raw;
        if (rate_filtered) {
            filtered = (*s).sensed_rates[j] + a * (raw - (*s).sensed_rates[j]);
        }
        var rate = true_rate;
        if (difference) {
            rate = filtered;
        } else if (noisy_rates) {
            rate = with_noise;
        }
        (*m).vel_hi[6u + j] = rate;
        (*m).vel_lo[6u + j] = 0.0;
        (*s).sensed_rates[j] = filtered;
        (*s).sensed_previous_hi[j] = hi;
        (*s).sensed_previous_lo[j] = lo;
    }
    // Navigation: the base attitude q (x) exp(tilt), renormalised (as integrate_attitude, in the
    // small form of (w - 1, x, y, z)), and the base rate (base frame).
    let att_sigma = (*ins).attitude_noise;
    if (att_sigma > 0.0) {
        let tilt = sensor_group(i, CHANNEL_ATTITUDE / 4u, update, true).xyz * att_sigma;
        let b = C_BASE_QUAT;
        let wp = (*s).cont_hi[b] - (*s).cont_lo[b];
        let v = vec3<f32>((*s).cont_hi[b + 1u] - (*s).cont_lo[b + 1u],
                          (*s).cont_hi[b + 2u] - (*s).cont_lo[b + 2u],
                          (*s).cont_hi[b + 3u] - (*s).cont_lo[b + 3u]);
        let w = 1.0 + wp;
        let angle = length(tilt);
        var half_sinc = 0.5;
        if (angle > 1e-4) {
            half_sinc = mf_sin(0.5 * angle) / angle;
        } else {
            half_sinc = 0.5 * (1.0 - angle * angle / 24.0);
        }
        let u = tilt * half_sinc;
        let sq = mf_sin(0.25 * angle);
        let eps = 2.0 * sq * sq;
        let wp2 = wp + (-eps * w - dot(v, u));
        let v2 = v + (w * u - eps * v + cross(v, u));
        let eta = 2.0 * wp2 + wp2 * wp2 + dot(v2, v2);
        let root = sqrt(1.0 + eta);
        let kn = -eta / (root * (1.0 + root));
        (*m).cont_hi[b] = wp2 + (1.0 + wp2) * kn;
        (*m).cont_lo[b] = 0.0;
        for (var q = 0u; q < 3u; q++) { // @unroll
            (*m).cont_hi[b + 1u + q] = v2[q] + v2[q] * kn;
            (*m).cont_lo[b + 1u + q] = 0.0;
        }
    }
    let base_rate_sigma = (*ins).base_rate_noise;
    let z_base_rate = sensor_group(i, CHANNEL_BASE_RATE / 4u, update, base_rate_sigma > 0.0);
    for (var k = 0u; k < 3u; k++) { // @unroll
        (*m).vel_hi[3u + k] = (*s).vel_hi[3u + k] + scaled_noise(z_base_rate[k], base_rate_sigma);
    }
    // The F/T sensor.
    let true_wrench = array<f32, 6>(wrench.lin.x, wrench.lin.y, wrench.lin.z,
                                    wrench.ang.x, wrench.ang.y, wrench.ang.z);
    let force_filtered = started && (flags & SENSOR_FORCE_FILTER) != 0u;
    var out: array<f32, 6>;
    // Channels 32..35 (force, first torque component) and 36, 37.
    let z_wrench = array<vec4<f32>, 2>(
        sensor_group(i, CHANNEL_WRENCH / 4u, update,
                     (*ins).force_noise > 0.0 || (*ins).torque_noise > 0.0),
        sensor_group(i, CHANNEL_WRENCH / 4u + 1u, update, (*ins).torque_noise > 0.0));
    for (var c = 0u; c < 6u; c++) { // @unroll
        var sigma = (*ins).force_noise;
        if (c >= 3u) {
            sigma = (*ins).torque_noise;
        }
        let raw = true_wrench[c] + (*ins).force_bias[c] + scaled_noise(z_wrench[c / 4u][c % 4u], sigma);
        var filtered = raw;
        if (force_filtered) {
            filtered = (*s).sensed_wrench[c] + (*ins).force_filter * (raw - (*s).sensed_wrench[c]);
        }
        out[c] = filtered;
        (*s).sensed_wrench[c] = filtered;
    }
    (*s).sensed_started = 1u;
    return Force(vec3<f32>(out[0], out[1], out[2]), vec3<f32>(out[3], out[4], out[5]));
}

// The measured rates in the command `cmd` computed on the measurement `m` (true state `s`):
// the noise of `noisy` rates enters explicitly (the true part stays implicit); `difference`
// rates are explicit altogether (src/sim/integrator.rs).
fn measured_rates(i: u32, cmd: Command, s: ptr<function, State>, m: ptr<function, State>) -> Command {
    let flags = instances[i].sensor_flags;
    var out = cmd;
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        let c = cmd.damping[j];
        let measured = (*m).vel_hi[6u + j];
        if ((flags & SENSOR_DIFFERENCE_RATES) != 0u) {
            out.force[j] = cmd.force[j] - c * measured;
            out.damping[j] = 0.0;
        } else if ((flags & SENSOR_NOISY_RATES) != 0u) {
            out.force[j] = cmd.force[j] - c * (measured - (*s).vel_hi[6u + j]);
        }
    }
    return out;
}
// @endif
