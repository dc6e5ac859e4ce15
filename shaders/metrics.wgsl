// ffsweep GPU kernel, stage "metrics": what each run reports (src/sim/metrics.rs), accumulated
// step by step, and the final values (Simulation::finish).

const RAD_TO_DEG: f32 = 57.29577951308232;

// Stop the run with `status` (the host writes the message from code, step, value and joint).
fn stop(s: ptr<function, State>, mt: ptr<function, Metrics>, status: u32, code: u32, value: f32,
        joint: u32) {
    (*s).flags |= FLAG_STOPPED;
    (*mt).status = status;
    (*mt).failure_code = code;
    (*mt).failure_step = (*s).step;
    (*mt).failure_value = value;
    (*mt).failure_joint = joint;
}

// Record one step that started at step index `step` (MetricsAccumulator::observe_step):
// `applied` the joint forces over the step, `c` the contact at its start, `lambda` the slider
// after it, `base_rate_deg` the norm of the base's angular rate after it.
fn observe_step(mt: ptr<function, Metrics>, step: u32, applied: array<f32, N_JOINTS>, c: Contact,
                lambda: f32, base_rate_deg: f32, was_in_contact: bool) {
    for (var j = 0u; j < N_REVOLUTE; j++) { // @unroll
        (*mt).peak_joint_torque[j] = max((*mt).peak_joint_torque[j], abs(applied[j]));
    }
    (*mt).peak_slider_force = max((*mt).peak_slider_force, abs(applied[SLIDER]));
    (*mt).peak_contact_force = max((*mt).peak_contact_force, length(c.force_on_target));
    if (c.in_contact) {
        (*mt).contact_steps += 1u;
        if (!was_in_contact) {
            (*mt).contact_episodes += 1u;
            if ((*mt).first_contact_step == NO_STEP) {
                (*mt).first_contact_step = step;
            }
        }
    }
    (*mt).max_penetration = max((*mt).max_penetration, c.penetration);
    (*mt).slider_min = min((*mt).slider_min, lambda);
    (*mt).slider_max = max((*mt).slider_max, lambda);
    (*mt).peak_base_rate = max((*mt).peak_base_rate, base_rate_deg);
    if ((*mt).first_contact_step != NO_STEP) {
        (*mt).peak_base_rate_from_contact = max((*mt).peak_base_rate_from_contact, base_rate_deg);
        // Its RMS, rms_base_rate_from_contact_degps = sqrt(sum / (steps - first_contact_step)),
        // as a compensated sum (as observe_slider_force's).
        let sum = kahan((*mt).base_rate_sq_hi, (*mt).base_rate_sq_lo, base_rate_deg * base_rate_deg);
        (*mt).base_rate_sq_hi = sum.x;
        (*mt).base_rate_sq_lo = sum.y;
    }
    (*mt).steps += 1u;
    observe_slider_force(mt, applied[SLIDER], c.in_contact);
}

// Add the slider force `u` [N] of a step in contact to the sum of its squares (the RMS over the
// contact, slider_force_rms_contact_N, is sqrt(sum / contact steps)); compensated, as a sum over
// up to millions of steps.
fn observe_slider_force(mt: ptr<function, Metrics>, u: f32, in_contact: bool) {
    if (in_contact) {
        let sum = kahan((*mt).slider_force_sq_hi, (*mt).slider_force_sq_lo, u * u);
        (*mt).slider_force_sq_hi = sum.x;
        (*mt).slider_force_sq_lo = sum.y;
    }
}

// Final values at state `s` (kinematics `k`, contact `c`).
fn finalize(mt: ptr<function, Metrics>, s: ptr<function, State>, k: Kinematics, c: Contact, target_enabled: bool) {
    let lin = k.rot0 * vec3<f32>((*s).vel_hi[0], (*s).vel_hi[1], (*s).vel_hi[2]);
    let ang = k.rot0 * vec3<f32>((*s).vel_hi[3], (*s).vel_hi[4], (*s).vel_hi[5]) * RAD_TO_DEG;
    (*mt).final_base_velocity = array<f32, 3>(lin.x, lin.y, lin.z);
    (*mt).final_base_rate = array<f32, 3>(ang.x, ang.y, ang.z);
    if (target_enabled) {
        let v = target_velocity(s);
        (*mt).final_target_velocity = array<f32, 3>(v.x, v.y, v.z);
    }
    (*mt).end_flags = select(0u, END_IN_CONTACT, c.in_contact) | END_FINALIZED;
}
