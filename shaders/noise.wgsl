// ffsweep GPU kernel, stage "noise": counter-based random numbers for the sensor models, the
// same streams as src/sim/noise.rs bit for bit. Philox4x32-10 (Salmon, Moraes, Dror, Shaw,
// "Parallel random numbers: as easy as 1, 2, 3", SC 2011), its 32 x 32 -> 64-bit products
// split into 16-bit halves (WGSL has no 64-bit integers). A stream is keyed by (instance seed,
// stream, control-update index): key = (seed lo, seed hi), counter = (index lo, index hi,
// stream, block), the words of block 0, then block 1, ...; uniforms in (0, 1) from the top 24
// bits of a word, normals by Box-Muller on two uniforms (f32; the CPU's are f64). The sensors'
// channels 4g .. 4g + 3 are the four normals of block 0 of stream g (noise_group_normals).

const PHILOX_M0: u32 = 0xD2511F53u;
const PHILOX_M1: u32 = 0xCD9E8D57u;
const PHILOX_W0: u32 = 0x9E3779B9u;
const PHILOX_W1: u32 = 0xBB67AE85u;

// The 64-bit product a b as (hi, lo) words.
fn mulhilo(a: u32, b: u32) -> vec2<u32> {
    let a_lo = a & 0xffffu;
    let a_hi = a >> 16u;
    let b_lo = b & 0xffffu;
    let b_hi = b >> 16u;
    let ll = a_lo * b_lo;
    let lh = a_lo * b_hi;
    let hl = a_hi * b_lo;
    let hh = a_hi * b_hi;
    let mid = (ll >> 16u) + (lh & 0xffffu) + (hl & 0xffffu);
    return vec2<u32>(hh + (lh >> 16u) + (hl >> 16u) + (mid >> 16u), (mid << 16u) | (ll & 0xffffu));
}

fn philox4x32_10(counter: vec4<u32>, key: vec2<u32>) -> vec4<u32> {
    var c = counter;
    var k = key;
    for (var round = 0u; round < 10u; round++) { // @unroll
        if (round > 0u) {
            k += vec2<u32>(PHILOX_W0, PHILOX_W1);
        }
        let p0 = mulhilo(PHILOX_M0, c.x);
        let p1 = mulhilo(PHILOX_M1, c.z);
        c = vec4<u32>(p1.x ^ c.y ^ k.x, p1.y, p0.x ^ c.w ^ k.y, p0.y);
    }
    return c;
}

struct NoiseStream {
    key: vec2<u32>,
    counter: vec4<u32>,
    block: vec4<u32>,
    // Words of `block` used so far (4: the next word starts a new block).
    used: u32,
}

// The stream of (seed, channel, control-update index), seed and index as (lo, hi) words.
fn noise_stream(seed: vec2<u32>, channel: u32, index: vec2<u32>) -> NoiseStream {
    return NoiseStream(seed, vec4<u32>(index.x, index.y, channel, 0u), vec4<u32>(0u), 4u);
}

fn noise_next_u32(n: ptr<function, NoiseStream>) -> u32 {
    if ((*n).used == 4u) {
        (*n).block = philox4x32_10((*n).counter, (*n).key);
        (*n).counter.w += 1u;
        (*n).used = 0u;
    }
    let w = (*n).block;
    let u = (*n).used;
    (*n).used = u + 1u;
    return select(select(w.w, w.z, u == 2u), select(w.y, w.x, u == 0u), u < 2u);
}

// A uniform in (0, 1) from the top 24 bits of a word.
fn noise_uniform(word: u32) -> f32 {
    return (f32(word >> 8u) + 0.5) * (1.0 / 16777216.0);
}

// The two standard normals (Box-Muller: cosine, sine) of the words w1, w2.
fn noise_box_muller(w1: u32, w2: u32) -> vec2<f32> {
    let u1 = noise_uniform(w1);
    let u2 = noise_uniform(w2);
    let radius = sqrt(-2.0 * log(u1));
    let angle = 6.283185307179586 * u2;
    let sc = mf_sincos(angle);
    return vec2<f32>(radius * sc.y, radius * sc.x);
}

// Two standard normals (Box-Muller) from the next two words.
fn noise_normal_pair(n: ptr<function, NoiseStream>) -> vec2<f32> {
    let w1 = noise_next_u32(n);
    let w2 = noise_next_u32(n);
    return noise_box_muller(w1, w2);
}

// The four standard normals of noise group `group` (the sensors' channels 4 group ..
// 4 group + 3) at control update `index`: Box-Muller on words (0, 1) and (2, 3) of block 0 of
// stream `group` (src/sim/noise.rs, group_normals).
fn noise_group_normals(seed: vec2<u32>, group: u32, index: vec2<u32>) -> vec4<f32> {
    let w = philox4x32_10(vec4<u32>(index.x, index.y, group, 0u), seed);
    return vec4<f32>(noise_box_muller(w.x, w.y), noise_box_muller(w.z, w.w));
}
