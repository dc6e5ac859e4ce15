// ffsweep GPU probes (not part of the simulation kernel): appended to common.wgsl by
// src/backend/gpu/shader.rs (probe_source) for the tests that check what the kernel relies on
// in the driver: that the compensated sum of common.wgsl survives the optimiser, and that the
// canary loop detects lavapipe's silent loop cap.

struct ProbeInput {
    // Number of terms / loop iterations.
    n: u32,
    // The term, as f32 bits.
    term: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(5) var<storage, read_write> probe_out: array<f32>;
@group(0) @binding(6) var<uniform> probe_in: ProbeInput;

// probe_out = [naive sum, compensated value hi - lo, hi] of n copies of the term.
@compute @workgroup_size(1)
fn probe_sum() {
    let x = bitcast<f32>(probe_in.term);
    var naive = 0.0;
    var s = vec2<f32>(0.0, 0.0);
    for (var i = 0u; i < probe_in.n; i++) {
        naive += x;
        s = kahan(s.x, s.y, x);
    }
    probe_out[0] = naive;
    probe_out[1] = s.x - s.y;
    probe_out[2] = s.x;
}

// probe_out = [iterations done of a loop of n, canary count (params.canary when intact)].
@compute @workgroup_size(1)
fn probe_loop_cap() {
    var count = 0u;
    for (var i = 0u; i < probe_in.n; i++) {
        count += 1u;
    }
    var canary = 0u;
    for (var i = 0u; i < params.canary; i++) {
        canary += 1u;
    }
    probe_out[0] = f32(count);
    probe_out[1] = f32(canary);
}
