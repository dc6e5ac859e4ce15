// ffsweep GPU kernel, stage "actuators": torque and force limits and the computation delay
// (src/sim/actuators.rs and the limits of src/sim/integrator.rs). Only in the kernels of a
// batch with actuator models.
//
// Limits: a joint whose force in the implicit form of the step, explicit - C (v + dt a), would
// pass its limit is held at the limit for that step with its implicit term dropped, and the
// system is solved again, until no further joint passes (at most N_JOINTS passes).
// Delay: the command computed at control update k is applied from update k + n (n whole
// control periods; zero before the first is due).
// Loops: the passes of `limited_solve`, N_JOINTS at most per step (counted in
// src/backend/gpu/budget.rs).

// @if actuators
// What the actuators read of the instance.
struct ActuatorParams {
    // Some joint has a limit.
    limited: bool,
    // The computation delay [control periods].
    delay: u32,
}

fn actuator_params(i: u32) -> ActuatorParams {
    let ins = &instances[i];
    return ActuatorParams((*ins).limited != 0u, (*ins).delay_periods);
}

// Push the fresh command `fresh` into the delay line of instance `i` (in place in its buffer)
// and return the command due: the one computed `delay` updates ago (DelayLine::push; zero
// before the first is due: the line starts zero, and the slot read was not yet written). A
// ring: a push writes one slot and reads one, whatever the delay.
fn delay_push(i: u32, fresh: Command, delay: u32) -> Command {
    let line = &delays[i];
    let n = (*line).pushes;
    let slots = MAX_DELAY + 1u;
    let newest = (n % slots) * MAX_JOINTS;
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        (*line).force[newest + j] = fresh.force[j];
        (*line).damping[newest + j] = fresh.damping[j];
    }
    (*line).pushes = n + 1u;
    var due = fresh;
    let back = min(delay, MAX_DELAY);
    if (back > 0u) {
        let slot = ((n + slots - back) % slots) * MAX_JOINTS;
        for (var j = 0u; j < N_JOINTS; j++) { // @unroll
            due.force[j] = (*line).force[slot + j];
            due.damping[j] = (*line).damping[slot + j];
        }
    }
    return due;
}

// The implicit solve with the limits of instance `i`: the held command of `s` is changed in
// place where a joint is held at its limit (the caller puts the held command back after the
// step). `saturated`: some joint was held.
struct LimitedSolve {
    sol: Solve,
    saturated: bool,
}

fn limited_solve(i: u32, mm: MassMatrix, bias: array<f32, NV>, genf: array<f32, NV>,
                 s: ptr<function, State>, c: Coupling, dt: f32, locked: bool) -> LimitedSolve {
    let limit = &instances[i].force_limit;
    var out = LimitedSolve(implicit_solve(mm, bias, genf, s, c, dt, locked), false);
    var held = 0u;
    for (var attempt = 0u; attempt < N_JOINTS; attempt++) {
        // A system that is not positive definite stays so with less damping: the step stops.
        if (!out.sol.ok) {
            break;
        }
        var newly = 0u;
        for (var j = 0u; j < N_JOINTS; j++) { // @unroll
            let applied = (*s).cmd_explicit[j]
                - (*s).cmd_damping[j] * ((*s).vel_hi[6u + j] + dt * out.sol.accel[6u + j]);
            let bound = (*limit)[j];
            if (abs(applied) > bound && (held & (1u << j)) == 0u && !(locked && j == SLIDER)) {
                (*s).cmd_explicit[j] = select(bound, -bound, applied < 0.0);
                (*s).cmd_damping[j] = 0.0;
                newly |= 1u << j;
            }
        }
        if (newly == 0u) {
            break;
        }
        held |= newly;
        out.sol = implicit_solve(mm, bias, genf, s, c, dt, locked);
    }
    out.saturated = held != 0u;
    return out;
}
// @endif
