// ffsweep GPU kernel, stage "trace": time histories at the trace rate (src/sim/trace.rs). After
// a step whose index is a multiple of the instance's trace_every, or after its last, the state
// and what the step applied go to the instance's next slot of the traces buffer; the host turns
// the samples into the CPU's trace rows (the initial row comes from the host).

fn trace_sample(slot: u32, s: ptr<function, State>, rec: StepRecord) {
    let t = &traces[slot];
    (*t).step = (*s).step;
    (*t).contact_force = rec.contact_force;
    (*t).penetration = rec.penetration;
    for (var k = 0u; k < NV; k++) { // @unroll
        (*t).vel[k] = (*s).vel_hi[k];
    }
    for (var j = 0u; j < N_JOINTS; j++) { // @unroll
        (*t).q_hi[j] = (*s).q_hi[j];
        (*t).q_lo[j] = (*s).q_lo[j];
        (*t).applied[j] = rec.applied[j];
    }
    (*t).cont_hi = (*s).cont_hi;
    (*t).cont_lo = (*s).cont_lo;
}
