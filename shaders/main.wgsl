// ffsweep GPU kernel, the entry point: one invocation per instance, up to params.steps steps per
// dispatch, then the state goes back to its buffer for the next dispatch.
//
// The count of steps done is checked against the count due (FAULT_SHORT_COUNT), and a canary
// loop after the step loop detects lavapipe's silent loop cap (FAULT_LOOP_CAP): once the cap is
// hit every loop stops after one iteration.
// Loops: the step loop (params.steps + 1 passes at most), one more per step for step_once's
// early returns, JACOBI_SWEEPS per condition check, the canary loop (params.canary); counted in
// src/backend/gpu/budget.rs.

// Invocations per workgroup, set by the host per adapter (lavapipe: its SIMD width, so that
// small batches spread over the CPU cores; a GPU: 64).
override WORKGROUP_SIZE: u32 = 64u;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) global_id: vec3<u32>) {
    let i = global_id.x;
    if (i >= params.n_instances) {
        return;
    }
    var s = states[i];
    var mt = metrics[i];
    if ((s.flags & FLAG_FINALIZED) != 0u) {
        return;
    }
    let m = instances[i].model;
    let total = instances[i].total_steps;
    let trace_every = instances[i].trace_every;
    let r = reference(m, i, &s);
    var p = step_params(i, m);
    let c = chain(m);
    let stopped_at_entry = (s.flags & FLAG_STOPPED) != 0u;
    var expected = 0u;
    if (!stopped_at_entry && s.step < total) {
        expected = min(params.steps, total - s.step);
    }
    var done = 0u;
    for (var n = 0u; n <= params.steps; n++) {
        let k = kinematics(c, r, &s);
        let stopped = (s.flags & FLAG_STOPPED) != 0u;
        if (stopped || s.step >= total) {
            // Simulation::finish.
            if (!stopped) {
                observe_momentum(&mt, momentum(k, target_body(p.target_body, &s)), s.step == 0u);
            }
            let c_end = contact(k, r, &s, p.contact);
            finalize(&mt, &s, k, c_end, p.contact.enabled);
            // @if capture
            if (p.contact.enabled && p.capture.enabled) {
                mt.final_relative_speed = length(c_end.relative_velocity);
            }
            // @endif
            s.flags |= FLAG_FINALIZED;
            break;
        }
        if (n == params.steps) {
            break;
        }
        let rec = step_once(&p, r, k,
                            // @if sensors
                            c,
                            // @endif
                            &s, &mt);
        done += 1u;
        if (trace_every != 0u
            && (s.step % trace_every == 0u || (s.flags & FLAG_STOPPED) != 0u || s.step >= total)) {
            trace_sample(instances[i].trace_offset + s.trace_count, &s, rec);
            s.trace_count += 1u;
        }
    }
    var canary = 0u;
    for (var n = 0u; n < params.canary; n++) {
        canary += 1u;
    }
    if (canary != params.canary) {
        mt.fault |= FAULT_LOOP_CAP;
    }
    let stopped_now = !stopped_at_entry && (s.flags & FLAG_STOPPED) != 0u;
    if (done != expected && !stopped_now) {
        mt.fault |= FAULT_SHORT_COUNT;
    }
    states[i] = s;
    metrics[i] = mt;
}
