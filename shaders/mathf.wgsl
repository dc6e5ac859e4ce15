// f32 sin, cos and atan2 of the kernel's own, so that its accuracy does not depend on the
// driver's builtins. WGSL requires of the builtin sin and cos only 2^-11 absolute error on
// [-pi, pi] (and nothing outside it) and of atan2 4096 ulp; section 9's f32 budget (the stage
// tests' tolerances) takes 2^-21 absolute. Asserted on the device against f64 over
// [-4 pi, 4 pi] and at larger angles (tests/suite/gpu_stages.rs, `mathf_*`): sin and cos within
// 2^-23 absolute and, for |x| <= pi/4, 2^-23 relative (lavapipe: 2^-23.4 and 2^-24.1); atan2
// within 2^-21 absolute and, for |atan2| <= pi/4, 2^-21 relative (lavapipe: 2^-21.9, 2^-22.2).
// The builtins left to the driver are those whose WGSL bound is within the budget (docs/gpu.md,
// "Precision"): sqrt and inverseSqrt (2 + 2.5 ulp), log (2^-21 absolute on [0.5, 2], 3 ulp
// elsewhere), length and normalize (through sqrt).
//
// The shaders call no builtin sin, cos, tan, asin, acos, atan or atan2 (a test reads them).

// 2 / pi, and pi / 2 in three parts (Cody-Waite): 8, 11 and 24 significant bits, so that
// k * MF_PIO2_1 and k * MF_PIO2_2 are exact for |k| < 2^13 and the reduction is accurate for
// |x| <= 2^13 pi / 2 (about 1.29e4 rad); the parts sum to pi / 2 within 2e-15.
const MF_TWO_OVER_PI: f32 = 0.63661977236758134;
const MF_PIO2_1: f32 = 1.5703125;
const MF_PIO2_2: f32 = 4.837512969970703125e-4;
const MF_PIO2_3: f32 = 7.54978995489188216e-8;
const MF_PI: f32 = 3.14159265358979323846;
const MF_PI_2: f32 = 1.57079632679489661923;
const MF_PI_4: f32 = 0.78539816339744830962;
// pi and pi/2 less their f32 roundings.
const MF_PI_LO: f32 = -8.742278e-8;
const MF_PI_2_LO: f32 = -4.371139e-8;

// sin(r) for |r| <= pi/4 (minimax polynomial, ~1 ulp relative).
fn mf_sin_poly(r: f32) -> f32 {
    let z = r * r;
    return r + r * z * (-1.6666654611e-1 + z * (8.3321608736e-3 + z * -1.9515295891e-4));
}

// cos(r) for |r| <= pi/4 (minimax polynomial, ~1 ulp).
fn mf_cos_poly(r: f32) -> f32 {
    let z = r * r;
    return 1.0 - 0.5 * z + z * z * (4.166664568298827e-2 + z * (-1.388731625493765e-3 + z * 2.443315711809948e-5));
}

// (sin x, cos x) [x in rad]: x = k pi/2 + r with |r| <= pi/4, then the quadrant k mod 4 picks
// the polynomial and the sign. The partial differences are hidden from the optimiser
// (`opaque`, common.wgsl), so that no reassociation folds the three parts of pi/2 together.
fn mf_sincos(x: f32) -> vec2<f32> {
    let k = round(x * MF_TWO_OVER_PI);
    let r = opaque(opaque(x - k * MF_PIO2_1) - k * MF_PIO2_2) - k * MF_PIO2_3;
    let s = mf_sin_poly(r);
    let c = mf_cos_poly(r);
    let q = u32(i32(k) & 3);
    var out = vec2<f32>(s, c);
    if (q == 1u) {
        out = vec2<f32>(c, -s);
    } else if (q == 2u) {
        out = vec2<f32>(-s, -c);
    } else if (q == 3u) {
        out = vec2<f32>(-c, s);
    }
    return out;
}

fn mf_sin(x: f32) -> f32 {
    return mf_sincos(x).x;
}

fn mf_cos(x: f32) -> f32 {
    return mf_sincos(x).y;
}

// atan(t) for 0 <= t <= 1: t > tan(pi/8) reduced to pi/4 + atan((t - 1) / (t + 1)), then a
// minimax polynomial on [0, tan(pi/8)] (~2 ulp).
fn mf_atan01(t: f32) -> f32 {
    var a = t;
    var base = 0.0;
    if (t > 0.41421356237309503) {
        a = (t - 1.0) / (t + 1.0);
        base = MF_PI_4;
    }
    let z = a * a;
    let p = (((8.05374449538e-2 * z - 1.38776856032e-1) * z + 1.99777106478e-1) * z - 3.33329491539e-1) * z * a + a;
    return base + p;
}

// atan2(y, x) [rad, in [-pi, pi]]: the octant from the signs and the larger of |x| and |y|,
// then atan of their ratio in [0, 1], added to 0, pi/2 or pi in one rounding (each constant
// as an f32 and its remainder). atan2(0, 0) is 0 (WGSL leaves it undefined).
fn mf_atan2(y: f32, x: f32) -> f32 {
    let ax = abs(x);
    let ay = abs(y);
    let hi = max(ax, ay);
    if (hi == 0.0) {
        return 0.0;
    }
    let t = mf_atan01(min(ax, ay) / hi);
    var a = t;
    if (ay > ax) {
        // pi/2 -+ t
        a = (MF_PI_2 + select(-t, t, x < 0.0)) + MF_PI_2_LO;
    } else if (x < 0.0) {
        a = (MF_PI - t) + MF_PI_LO;
    }
    return select(a, -a, y < 0.0);
}
