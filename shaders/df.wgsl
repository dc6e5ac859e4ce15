// ffsweep GPU kernel: double-f32 ("df") arithmetic, value = hi + lo, about 48 significant bits.
// Used once per dispatch to compute the reference pose of the chain (reference.wgsl) precisely
// enough that the tracking errors and the contact gap, which
// are differences of millimetre displacements, keep about 1e-13 m.
//
// The error-free transformations are protected from the optimiser with `opaque` (common.wgsl):
// WGSL allows reassociation, which folds (a + b) - a back to b. Products use Dekker's split,
// not fma: lavapipe's fma is not fused.

struct Df3 {
    hi: vec3<f32>,
    lo: vec3<f32>,
}

// A 3x3 df matrix (columns).
struct DfM3 {
    hi: mat3x3<f32>,
    lo: mat3x3<f32>,
}

fn opaque3(x: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(opaque(x.x), opaque(x.y), opaque(x.z));
}

// a + b exactly as (s, e).
fn two_sum(a: f32, b: f32) -> vec2<f32> {
    let s = opaque(a + b);
    let bb = opaque(s - a);
    return vec2<f32>(s, (a - (s - bb)) + (b - bb));
}

fn two_sum3(a: vec3<f32>, b: vec3<f32>) -> Df3 {
    let s = opaque3(a + b);
    let bb = opaque3(s - a);
    return Df3(s, (a - (s - bb)) + (b - bb));
}

// Dekker's split of a into 12 + 12 significant bits: a = hi + lo exactly.
fn split(a: f32) -> vec2<f32> {
    let c = opaque(4097.0 * a);
    let t = opaque(c - a);
    let hi = c - t;
    return vec2<f32>(hi, a - hi);
}

fn split3(a: vec3<f32>) -> Df3 {
    let c = opaque3(4097.0 * a);
    let t = opaque3(c - a);
    let hi = c - t;
    return Df3(hi, a - hi);
}

// a * b exactly as (p, e).
fn two_prod(a: f32, b: f32) -> vec2<f32> {
    let p = opaque(a * b);
    let x = split(a);
    let y = split(b);
    return vec2<f32>(p, ((x.x * y.x - p) + x.x * y.y + x.y * y.x) + x.y * y.y);
}

// Componentwise a * b exactly.
fn two_prod3(a: vec3<f32>, b: vec3<f32>) -> Df3 {
    let p = opaque3(a * b);
    let x = split3(a);
    let y = split3(b);
    return Df3(p, ((x.hi * y.hi - p) + x.hi * y.lo + x.lo * y.hi) + x.lo * y.lo);
}

fn df_norm(hi: f32, lo: f32) -> vec2<f32> {
    let s = opaque(hi + lo);
    return vec2<f32>(s, lo - (s - hi));
}

fn df3_norm(hi: vec3<f32>, lo: vec3<f32>) -> Df3 {
    let s = opaque3(hi + lo);
    return Df3(s, lo - (s - hi));
}

fn df(x: f32) -> vec2<f32> {
    return vec2<f32>(x, 0.0);
}

fn df_add(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    let s = two_sum(a.x, b.x);
    return df_norm(s.x, s.y + a.y + b.y);
}

fn df_neg(a: vec2<f32>) -> vec2<f32> {
    return -a;
}

fn df_mul(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    let p = two_prod(a.x, b.x);
    return df_norm(p.x, p.y + (a.x * b.y + a.y * b.x));
}

fn df3(v: vec3<f32>) -> Df3 {
    return Df3(v, vec3<f32>(0.0));
}

fn df3_add(a: Df3, b: Df3) -> Df3 {
    let s = two_sum3(a.hi, b.hi);
    return df3_norm(s.hi, s.lo + a.lo + b.lo);
}

fn df3_sub(a: Df3, b: Df3) -> Df3 {
    return df3_add(a, Df3(-b.hi, -b.lo));
}

// A df vector times a df scalar.
fn df3_scale(a: Df3, s: vec2<f32>) -> Df3 {
    let p = two_prod3(a.hi, vec3<f32>(s.x));
    return df3_norm(p.hi, p.lo + (a.hi * s.y + a.lo * s.x));
}

// m v for a df matrix and a df vector.
fn dfm3_mul_vec(m: DfM3, v: Df3) -> Df3 {
    var r = df3_scale(Df3(m.hi[0], m.lo[0]), vec2<f32>(v.hi.x, v.lo.x));
    r = df3_add(r, df3_scale(Df3(m.hi[1], m.lo[1]), vec2<f32>(v.hi.y, v.lo.y)));
    return df3_add(r, df3_scale(Df3(m.hi[2], m.lo[2]), vec2<f32>(v.hi.z, v.lo.z)));
}

fn dfm3_from_cols(a: Df3, b: Df3, c: Df3) -> DfM3 {
    return DfM3(mat3x3<f32>(a.hi, b.hi, c.hi), mat3x3<f32>(a.lo, b.lo, c.lo));
}

// a b for df matrices.
fn dfm3_mul(a: DfM3, b: DfM3) -> DfM3 {
    return dfm3_from_cols(dfm3_mul_vec(a, Df3(b.hi[0], b.lo[0])), dfm3_mul_vec(a, Df3(b.hi[1], b.lo[1])),
                          dfm3_mul_vec(a, Df3(b.hi[2], b.lo[2])));
}

fn dfm3_add(a: DfM3, b: DfM3) -> DfM3 {
    return dfm3_from_cols(df3_add(Df3(a.hi[0], a.lo[0]), Df3(b.hi[0], b.lo[0])),
                          df3_add(Df3(a.hi[1], a.lo[1]), Df3(b.hi[1], b.lo[1])),
                          df3_add(Df3(a.hi[2], a.lo[2]), Df3(b.hi[2], b.lo[2])));
}

fn dfm3_transpose(a: DfM3) -> DfM3 {
    return DfM3(transpose(a.hi), transpose(a.lo));
}

// sin(x) and 1 - cos(x) of a df angle, for the joint turns: the leading terms exact in df, the
// rest of the series in f32 (relative error ~1e-7 of terms of order x^3), so both keep ~1e-15
// absolute for the small angles that matter; large angles fall back to f32 mf_sincos
// (mathf.wgsl).
fn df_sin(x: vec2<f32>) -> vec2<f32> {
    let a = x.x;
    if (abs(a) > 0.5) {
        let sc = mf_sincos(a);
        return df_norm(sc.x, x.y * sc.y);
    }
    let a2 = a * a;
    // sin a - a = -a^3/6 (1 - a^2/20 (1 - a^2/42 (1 - a^2/72 (1 - a^2/110))))
    let tail = -a * a2 / 6.0 * (1.0 - a2 / 20.0 * (1.0 - a2 / 42.0 * (1.0 - a2 / 72.0 * (1.0 - a2 / 110.0))));
    // + lo cos(a): lo is ~1e-8 of a, cos(a) - 1 below 0.125.
    let lo_term = x.y * (1.0 - 0.5 * a2);
    let s = two_sum(a, tail);
    return df_norm(s.x, s.y + lo_term);
}

fn df_one_minus_cos(x: vec2<f32>) -> vec2<f32> {
    let a = x.x;
    if (abs(a) > 0.5) {
        let h = mf_sin(0.5 * a);
        return df_norm(2.0 * h * h, x.y * mf_sin(a));
    }
    let a2 = a * a;
    // 1 - cos a = a^2/2 - a^4/24 (1 - a^2/30 (1 - a^2/56 (1 - a^2/90)))
    let sq = two_prod(a, a);
    let half = vec2<f32>(0.5 * sq.x, 0.5 * sq.y);
    let tail = -a2 * a2 / 24.0 * (1.0 - a2 / 30.0 * (1.0 - a2 / 56.0 * (1.0 - a2 / 90.0)));
    // + lo sin(a) ~ lo a.
    let lo_term = x.y * a * (1.0 - a2 / 6.0);
    let s = two_sum(half.x, tail);
    return df_norm(s.x, s.y + half.y + lo_term);
}
