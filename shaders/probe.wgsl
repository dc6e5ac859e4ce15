// ffsweep GPU probes (not part of the simulation kernel): what the kernel relies on in the
// driver, appended to the kernel for the tests only (src/backend/gpu/shader.rs, test_source):
// that the compensated sum of common.wgsl survives the optimiser, and that the canary loop
// detects lavapipe's silent loop cap. Input test_in = [n, term bits]; they use the bindings of
// stage_tests.wgsl.

// test_out = [naive sum, compensated value hi - lo, hi] of n copies of the term.
@compute @workgroup_size(1)
fn probe_sum() {
    let n = test_in[0];
    let x = bitcast<f32>(test_in[1]);
    var naive = 0.0;
    var s = vec2<f32>(0.0, 0.0);
    for (var i = 0u; i < n; i++) {
        naive += x;
        s = kahan(s.x, s.y, x);
    }
    test_out[0] = bitcast<u32>(naive);
    test_out[1] = bitcast<u32>(s.x - s.y);
    test_out[2] = bitcast<u32>(s.x);
}

// test_out = [iterations done of a loop of n, canary count (params.canary when intact)].
@compute @workgroup_size(1)
fn probe_loop_cap() {
    let n = test_in[0];
    var count = 0u;
    for (var i = 0u; i < n; i++) {
        count += 1u;
    }
    var canary = 0u;
    for (var i = 0u; i < params.canary; i++) {
        canary += 1u;
    }
    test_out[0] = count;
    test_out[1] = canary;
}
