// ffsweep GPU kernel, stage "schedule": the impedance schedule (src/control/schedule.rs).
// Phases trigger in the order listed, each once, at a step, at a gap between EE and target, or
// some steps after the capture, and move some of the controllers' impedance parameters (the
// gains, indexed as GAIN_*) to new values over a ramp along the quintic s(u).
// @if schedule

const GAIN_SETPOINT: u32 = 0u;
const GAIN_STIFFNESS: u32 = 1u;
const GAIN_DAMPING: u32 = 2u;
const GAIN_MASS: u32 = 3u;
const GAIN_MASS_SCALE: u32 = 4u;
const GAIN_DAMPING_SCALE: u32 = 5u;
const GAIN_STIFFNESS_SCALE: u32 = 6u;

// The gains in force at one step, and d lambda0 / dt [m/s].
struct Gains {
    value: array<f32, N_GAINS>,
    setpoint_rate: f32,
}

// Gain `g`'s value at step `step` of length `dt`, and its rate [per s].
fn gain_at(s: ptr<function, State>, g: u32, step: u32, dt: f32) -> vec2<f32> {
    let d = (*s).ramp_duration[g];
    var u = 1.0;
    if (d > 0.0) {
        u = clamp(f32(step - (*s).ramp_start[g]) * dt / d, 0.0, 1.0);
    }
    let u2 = u * u;
    let sv = u2 * u * (10.0 - 15.0 * u + 6.0 * u2);
    let ds = 30.0 * u2 * (1.0 - 2.0 * u + u2);
    let span = (*s).ramp_to[g] - (*s).ramp_from[g];
    var rate = 0.0;
    if (d > 0.0 && u < 1.0) {
        rate = span * ds / d;
    }
    return vec2<f32>((*s).ramp_from[g] + span * sv, rate);
}

// Fire the phases of instance `i` due at step `step` (the gap `gap` [m] at the step's start),
// in order, each once (schedule::advance).
fn schedule_advance(i: u32, s: ptr<function, State>, mt: ptr<function, Metrics>, step: u32,
                    gap: f32, dt: f32, kin: Kinematics, r: Reference, pose: Pose) {
    let ins = &instances[i];
    let captured = ((*s).flags & FLAG_CAPTURED) != 0u;
    for (var k = 0u; k < MAX_PHASES; k++) { // @unroll
        let kind = (*ins).phase_kind[k];
        var due = (kind == TRIGGER_TIME && step >= (*ins).phase_step[k])
            || (kind == TRIGGER_GAP && gap <= (*ins).phase_gap[k]);
        // @if capture
        due = due || (kind == TRIGGER_CAPTURE && captured
                      && step - (*mt).capture_step >= (*ins).phase_step[k]);
        // @endif
        if ((*s).phase_next == k && due) {
            let named = (*ins).phase_named[k];
            for (var g = 0u; g < N_GAINS; g++) { // @unroll
                if ((named & (1u << g)) != 0u) {
                    let now = gain_at(s, g, step, dt).x;
                    (*s).ramp_from[g] = now;
                    (*s).ramp_to[g] = (*ins).phase_values[k * N_GAINS + g];
                    if (g == GAIN_SETPOINT && (named & PHASE_HOLD_SETPOINT) != 0u) {
                        // `setpoint = "hold"`: the slider's position at the trigger.
                        (*s).ramp_to[g] = (*s).q_hi[SLIDER];
                    }
                    (*s).ramp_start[g] = step;
                    (*s).ramp_duration[g] = (*ins).phase_ramp[k];
                }
            }
            if ((named & PHASE_TO_BASE) != 0u) {
                frame_freeze(kin, r, s, pose);
            }
            if ((named & PHASE_TO_INERTIAL) != 0u) {
                (*s).frame_on = 0u;
            }
            (*mt).phase_step[k] = step;
            (*s).phase_next = k + 1u;
        }
    }
}

// The gains in force at step `step` (schedule::gains_at).
fn gains_at(s: ptr<function, State>, step: u32, dt: f32) -> Gains {
    var out: Gains;
    for (var g = 0u; g < N_GAINS; g++) { // @unroll
        let v = gain_at(s, g, step, dt);
        out.value[g] = v.x;
        if (g == GAIN_SETPOINT) {
            out.setpoint_rate = v.y;
        }
    }
    return out;
}

// Set the step constants `*p` of a step with a schedule, at step `step` and gap `gap` [m] at the
// step's start: the phases due fire (schedule_advance), and the gains then in force replace the
// controllers' (the prismatic setpoint, its rate, E and D, the sensor ratio m_s / Md; the
// model-based factors on Md^-1, D and E, relative to their initial values). Each is written
// from the instance's constants, not from its value at the last step: `*p` holds them for the
// whole dispatch, and nothing reads them before this in a step.
fn schedule_params(p: ptr<function, StepParams>, s: ptr<function, State>, mt: ptr<function, Metrics>,
                   step: u32, gap: f32, k: Kinematics, r: Reference) {
    let dt = (*p).dt;
    let i = (*p).instance;
    schedule_advance(i, s, mt, step, gap, dt, k, r, (*p).pose);
    let gains = gains_at(s, step, dt);
    let initial = &instances[i].gain_initial;
    (*p).prismatic.setpoint = gains.value[GAIN_SETPOINT];
    (*p).prismatic.setpoint_rate = gains.setpoint_rate;
    (*p).prismatic.gains.z = gains.value[GAIN_STIFFNESS];
    (*p).prismatic.gains.w = gains.value[GAIN_DAMPING];
    (*p).prismatic.sensor_ratio = instances[i].sensor_ratio
                                  * ((*initial)[GAIN_MASS] / gains.value[GAIN_MASS]);
    (*p).model_based.factors = vec3<f32>((*initial)[GAIN_MASS_SCALE] / gains.value[GAIN_MASS_SCALE],
                                         gains.value[GAIN_DAMPING_SCALE] / (*initial)[GAIN_DAMPING_SCALE],
                                         gains.value[GAIN_STIFFNESS_SCALE] / (*initial)[GAIN_STIFFNESS_SCALE]);
}
// @endif
