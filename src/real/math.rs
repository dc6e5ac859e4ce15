//! Sine, cosine, arctangent and the logarithm written over [`Real`]'s exact operations, so that every lane
//! width gives the bits of the `f64` reference (a platform libm is not guaranteed to, and
//! per-lane libm calls would not vectorise). The algorithms and coefficients are those of
//! FDLIBM (Sun Microsystems, 1993: `k_sin.c`, `k_cos.c`, `e_rem_pio2.c`, `s_atan.c`,
//! `e_atan2.c`, `e_log.c`), with their branches turned into selects; accuracy within about one ulp of the
//! correctly rounded value for |x| up to about 1e6 (the tests compare with the standard library).

#![allow(clippy::excessive_precision, clippy::approx_constant)]

use super::Real;

// pi/2 in two parts: the first 33 bits (k * PIO2_1 is exact for |k| < 2^20) and the rest.
const PIO2_1: f64 = 1.570_796_326_734_125_614_17e+00;
const PIO2_1T: f64 = 6.077_100_506_506_192_249_32e-11;
const INV_PIO2: f64 = 6.366_197_723_675_813_824_33e-01;

const S1: f64 = -1.666_666_666_666_663_243_48e-01;
const S2: f64 = 8.333_333_333_322_489_461_24e-03;
const S3: f64 = -1.984_126_982_985_794_931_34e-04;
const S4: f64 = 2.755_731_370_707_006_767_89e-06;
const S5: f64 = -2.505_076_025_340_686_341_95e-08;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-02;
const C2: f64 = -1.388_888_888_887_410_957_49e-03;
const C3: f64 = 2.480_158_728_947_672_941_78e-05;
const C4: f64 = -2.755_731_435_139_066_330_35e-07;
const C5: f64 = 2.087_572_321_298_174_827_90e-09;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// sin(x + y) on |x + y| <= pi/4, y the tail of x (FDLIBM `__kernel_sin` with iy = 1).
#[inline(always)]
fn kernel_sin<S: Real>(x: S, y: S) -> S {
    let c = S::splat;
    let z = x * x;
    let v = z * x;
    let r = c(S2) + z * (c(S3) + z * (c(S4) + z * (c(S5) + z * c(S6))));
    x - ((z * (c(0.5) * y - v * r) - y) - v * c(S1))
}

/// cos(x + y) on |x + y| <= pi/4 (FDLIBM `__kernel_cos`, the |x| < 0.3 form; the 0.3..pi/4
/// refinement is dropped, which costs at most a fraction of an ulp there).
#[inline(always)]
fn kernel_cos<S: Real>(x: S, y: S) -> S {
    let c = S::splat;
    let z = x * x;
    let r = z * (c(C1) + z * (c(C2) + z * (c(C3) + z * (c(C4) + z * (c(C5) + z * c(C6))))));
    let hz = c(0.5) * z;
    let w = c(1.0) - hz;
    w + (((c(1.0) - w) - hz) + (z * r - x * y))
}

/// (sin x, cos x).
#[inline(always)]
pub fn sin_cos<S: Real>(x: S) -> (S, S) {
    let c = S::splat;
    // x = k pi/2 + (y0 + y1), |y0 + y1| <= pi/4.
    let k = (x * c(INV_PIO2)).round();
    let z = x - k * c(PIO2_1);
    let w = k * c(PIO2_1T);
    let y0 = z - w;
    let y1 = (z - y0) - w;
    let s = kernel_sin(y0, y1);
    let co = kernel_cos(y0, y1);
    // Quadrant n = k mod 4 in {0, 1, 2, 3}.
    let n = k - c(4.0) * (k * c(0.25)).floor();
    let q1 = n.eq_mask(c(1.0));
    let q2 = n.eq_mask(c(2.0));
    let q3 = n.eq_mask(c(3.0));
    let sin = S::select(q1, co, S::select(q2, -s, S::select(q3, -co, s)));
    let cos = S::select(q1, -s, S::select(q2, -co, S::select(q3, s, co)));
    (sin, cos)
}

const ATAN_HI: [f64; 4] = [
    4.636_476_090_008_060_935_15e-01,
    7.853_981_633_974_482_789_99e-01,
    9.827_937_232_473_290_540_82e-01,
    1.570_796_326_794_896_558_00e+00,
];
const ATAN_LO: [f64; 4] = [
    2.269_877_745_296_168_709_24e-17,
    3.061_616_997_868_383_017_93e-17,
    1.390_331_103_123_099_845_16e-17,
    6.123_233_995_736_766_035_87e-17,
];
const AT: [f64; 11] = [
    3.333_333_333_333_293_180_27e-01,
    -1.999_999_999_987_648_324_76e-01,
    1.428_571_427_250_346_637_11e-01,
    -1.111_111_040_546_235_578_80e-01,
    9.090_887_133_436_506_561_96e-02,
    -7.691_876_205_044_829_994_95e-02,
    6.661_073_137_387_531_206_69e-02,
    -5.833_570_133_790_573_486_45e-02,
    4.976_877_994_615_932_360_17e-02,
    -3.653_157_274_421_691_552_70e-02,
    1.628_582_011_536_578_236_23e-02,
];

/// atan(t) for t >= 0 (FDLIBM `atan`, its four reduction intervals picked by selects).
#[inline(always)]
fn atan_nonnegative<S: Real>(t: S) -> S {
    let c = S::splat;
    let i0 = t.ge(c(0.4375));
    let i1 = t.ge(c(0.6875));
    let i2 = t.ge(c(1.1875));
    let i3 = t.ge(c(2.4375));
    // The reduced argument of the interval t falls in.
    let x = S::select(
        i3,
        -c(1.0) / t,
        S::select(
            i2,
            (t - c(1.5)) / (c(1.0) + c(1.5) * t),
            S::select(
                i1,
                (t - c(1.0)) / (t + c(1.0)),
                S::select(i0, (c(2.0) * t - c(1.0)) / (c(2.0) + t), t),
            ),
        ),
    );
    let hi = S::select(
        i3,
        c(ATAN_HI[3]),
        S::select(
            i2,
            c(ATAN_HI[2]),
            S::select(i1, c(ATAN_HI[1]), c(ATAN_HI[0])),
        ),
    );
    let lo = S::select(
        i3,
        c(ATAN_LO[3]),
        S::select(
            i2,
            c(ATAN_LO[2]),
            S::select(i1, c(ATAN_LO[1]), c(ATAN_LO[0])),
        ),
    );
    let z = x * x;
    let w = z * z;
    let s1 = z
        * (c(AT[0])
            + w * (c(AT[2]) + w * (c(AT[4]) + w * (c(AT[6]) + w * (c(AT[8]) + w * c(AT[10]))))));
    let s2 = w * (c(AT[1]) + w * (c(AT[3]) + w * (c(AT[5]) + w * (c(AT[7]) + w * c(AT[9])))));
    let reduced = hi - ((x * (s1 + s2) - lo) - x);
    let small = x - x * (s1 + s2);
    S::select(i0, reduced, small)
}

const PI: f64 = std::f64::consts::PI;
const PI_LO: f64 = 1.224_646_799_147_353_177_2e-16;

/// atan2(y, x) in (-pi, pi], for (y, x) not both zero.
#[inline(always)]
pub fn atan2<S: Real>(y: S, x: S) -> S {
    let c = S::splat;
    let z = atan_nonnegative((y / x).abs());
    let z = S::select(x.lt(c(0.0)), c(PI) - (z - c(PI_LO)), z);
    S::select(y.lt(c(0.0)), -z, z)
}

const LG: [f64; 7] = [
    6.666_666_666_666_735_130e-01,
    3.999_999_999_940_941_908e-01,
    2.857_142_874_366_239_149e-01,
    2.222_219_843_214_978_396e-01,
    1.818_357_216_161_805_012e-01,
    1.531_383_769_920_937_332e-01,
    1.479_819_860_511_658_591e-01,
];
const LN2_HI: f64 = 6.931_471_803_691_238_164_90e-01;
const LN2_LO: f64 = 1.908_214_929_270_587_700_02e-10;

/// ln(m 2^e) for m in [1, 2) and an integer e (FDLIBM `e_log.c` after its exponent split, its
/// branch turned into a select): within one ulp of the correctly rounded value.
#[inline(always)]
pub fn ln_scaled<S: Real>(m: S, e: S) -> S {
    let c = S::splat;
    // m in [sqrt(2)/2, sqrt(2)): halve the upper part of [1, 2).
    let upper = m.gt(c(std::f64::consts::SQRT_2));
    let x = S::select(upper, m * c(0.5), m);
    let k = S::select(upper, e + c(1.0), e);
    let f = x - c(1.0);
    let s = f / (c(2.0) + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (c(LG[1]) + w * (c(LG[3]) + w * c(LG[5])));
    let t2 = z * (c(LG[0]) + w * (c(LG[2]) + w * (c(LG[4]) + w * c(LG[6]))));
    let r = t2 + t1;
    let hfsq = c(0.5) * f * f;
    k * c(LN2_HI) - ((hfsq - (s * (hfsq + r) + k * c(LN2_LO))) - f)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::real::lanes::Lanes4;

    #[test]
    fn ln_scaled_within_one_ulp_of_the_standard_library_over_the_normal_range() {
        let mut worst = 0u64;
        let mut x = f64::MIN_POSITIVE;
        while x < 1e300 {
            for y in [
                x,
                x * 1.000_1,
                x * 1.414_213_56,
                x * 1.414_213_57,
                x * 1.999_999_9,
            ] {
                let bits = y.to_bits();
                let e = ((bits >> 52) & 0x7ff) as f64 - 1023.0;
                let m = f64::from_bits((bits & ((1 << 52) - 1)) | (1023 << 52));
                let ours = ln_scaled(m, e);
                let lanes = ln_scaled(Lanes4([m; 4]), Lanes4([e; 4]));
                assert_eq!(lanes.0[3].to_bits(), ours.to_bits(), "{y}");
                worst = worst.max(ulps(ours, y.ln()));
            }
            x *= 1.37;
        }
        assert!(worst <= 1, "worst {worst} ulp");
    }

    fn ulps(a: f64, b: f64) -> u64 {
        if a == b {
            return 0;
        }
        let (ia, ib) = (a.to_bits() as i64, b.to_bits() as i64);
        if (ia < 0) != (ib < 0) {
            return (ia & i64::MAX).unsigned_abs() + (ib & i64::MAX).unsigned_abs();
        }
        (ia - ib).unsigned_abs()
    }

    /// A reproducible sequence of arguments.
    fn arguments(n: usize, scale: f64) -> Vec<f64> {
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                ((s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * scale
            })
            .collect()
    }

    #[test]
    fn sin_cos_within_one_ulp_of_the_standard_library() {
        let mut worst = 0;
        for scale in [1e-8, 0.1, 1.0, 4.0, 50.0, 1e4] {
            for x in arguments(20_000, scale) {
                let (s, c) = sin_cos(x);
                // An error relative to the result's scale, in ulp of max(|result|, tiny).
                worst = worst.max(ulps(s, x.sin())).max(ulps(c, x.cos()));
            }
        }
        assert!(worst <= 1, "worst {worst} ulp");
    }

    #[test]
    fn sin_cos_quadrant_boundaries() {
        for k in -8..=8 {
            let x = k as f64 * std::f64::consts::FRAC_PI_2;
            let (s, c) = sin_cos(x);
            assert!(
                (s - x.sin()).abs() < 1e-15 && (c - x.cos()).abs() < 1e-15,
                "{x}"
            );
        }
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
    }

    #[test]
    fn atan2_within_two_ulp_of_the_standard_library() {
        let ys = arguments(20_000, 3.0);
        let xs = arguments(20_000, 2.0);
        let mut worst = 0;
        for (&y, &x) in ys.iter().zip(&xs) {
            worst = worst.max(ulps(atan2(y, x), y.atan2(x)));
            // The rotation-log use: a small positive sine against a cosine near one.
            let small = y.abs() * 1e-6;
            worst = worst.max(ulps(atan2(small, 1.0 - small), small.atan2(1.0 - small)));
        }
        assert!(worst <= 2, "worst {worst} ulp");
    }

    #[test]
    fn lanes_give_the_scalar_bits() {
        let xs = arguments(64, 7.0);
        for chunk in xs.chunks(4) {
            let v = Lanes4::from_fn(|i| chunk[i]);
            let (s, c) = sin_cos(v);
            let a = atan2(v, Lanes4::splat(0.3));
            for i in 0..4 {
                let (s1, c1) = sin_cos(chunk[i]);
                assert_eq!(s.lane(i).to_bits(), s1.to_bits());
                assert_eq!(c.lane(i).to_bits(), c1.to_bits());
                assert_eq!(a.lane(i).to_bits(), atan2(chunk[i], 0.3).to_bits());
            }
        }
    }
}
