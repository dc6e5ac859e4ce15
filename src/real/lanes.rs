//! Lane vectors: W `f64` values computed together, one instance per lane. Each operation is
//! written out lane by lane (the macro expands one expression per lane, no loop), and the
//! compiler packs those W scalar operations into SIMD instructions of the width the enclosing
//! function is compiled for (SSE2 by default; AVX2 or AVX-512 inside the batch backend's
//! `#[target_feature]` entry points, chosen at run time). Every operation is the IEEE operation
//! of `f64` applied per lane, so a lane gives the bits `f64` gives.
//!
//! Why plain per-lane code rather than a SIMD crate: `wide` picks its instructions when the
//! crate is compiled (so one binary cannot use AVX-512 where it exists and AVX2 elsewhere),
//! `pulp` passes the instruction set as a token to every operation (no operator overloading, so
//! the physics could not be written once over a scalar type), and `std::simd` is nightly-only.
//! Per-lane expressions inlined into a function compiled with `#[target_feature]` vectorise to
//! exactly the instructions wanted, and stay bit-identical to the scalar reference because no
//! operation is fused or reassociated.
//!
//! Why no loop over the lanes: the whole step is inlined into each entry point, and a loop per
//! lane operation made tens of thousands of tiny loops in one function, which the optimiser's
//! loop passes (rotation, full unrolling) handle in time that grows with the function's size:
//! seven of the nine minutes of the crate's clean release build. Written out, the same
//! instructions come out and the loop passes have nothing to do.

use super::{Mask, Real};
use std::fmt;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

macro_rules! lanes_type {
    ($name:ident, $mask:ident, $w:literal, $align:literal, [$($i:literal)+], $doc:literal) => {
        #[doc = $doc]
        #[derive(Clone, Copy, PartialEq)]
        #[repr(C, align($align))]
        pub struct $name(pub [f64; $w]);

        /// A per-lane boolean of the lane vector of the same width: all bits set or clear.
        #[derive(Clone, Copy, PartialEq, Eq)]
        #[repr(C, align($align))]
        pub struct $mask(pub [u64; $w]);

        impl fmt::Debug for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "{:?}", self.0)
            }
        }

        impl fmt::Debug for $mask {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                let bits: Vec<bool> = self.0.iter().map(|&b| b != 0).collect();
                write!(f, "{bits:?}")
            }
        }

        impl Default for $name {
            #[inline(always)]
            fn default() -> Self {
                $name([0.0; $w])
            }
        }

        impl $name {
            #[inline(always)]
            fn map(self, f: impl Fn(f64) -> f64) -> Self {
                $name([$(f(self.0[$i])),+])
            }

            #[inline(always)]
            fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
                $name([$(f(self.0[$i], o.0[$i])),+])
            }

            #[inline(always)]
            fn compare(self, o: Self, f: impl Fn(f64, f64) -> bool) -> $mask {
                $mask([$(if f(self.0[$i], o.0[$i]) { u64::MAX } else { 0 }),+])
            }
        }

        impl Mask for $mask {
            const LANES: usize = $w;
            #[inline(always)]
            fn splat(b: bool) -> Self {
                $mask([if b { u64::MAX } else { 0 }; $w])
            }
            #[inline(always)]
            fn from_fn(mut f: impl FnMut(usize) -> bool) -> Self {
                $mask([$(if f($i) { u64::MAX } else { 0 }),+])
            }
            #[inline(always)]
            fn and(self, o: Self) -> Self {
                $mask([$(self.0[$i] & o.0[$i]),+])
            }
            #[inline(always)]
            fn or(self, o: Self) -> Self {
                $mask([$(self.0[$i] | o.0[$i]),+])
            }
            #[inline(always)]
            fn not(self) -> Self {
                $mask([$(!self.0[$i]),+])
            }
            #[inline(always)]
            fn any(self) -> bool {
                (0u64 $(| self.0[$i])+) != 0
            }
            #[inline(always)]
            fn all(self) -> bool {
                (u64::MAX $(& self.0[$i])+) != 0
            }
            #[inline(always)]
            fn lane(self, i: usize) -> bool {
                self.0[i] != 0
            }
        }

        impl Add for $name {
            type Output = Self;
            #[inline(always)]
            fn add(self, o: Self) -> Self {
                self.zip(o, |a, b| a + b)
            }
        }
        impl Sub for $name {
            type Output = Self;
            #[inline(always)]
            fn sub(self, o: Self) -> Self {
                self.zip(o, |a, b| a - b)
            }
        }
        impl Mul for $name {
            type Output = Self;
            #[inline(always)]
            fn mul(self, o: Self) -> Self {
                self.zip(o, |a, b| a * b)
            }
        }
        impl Div for $name {
            type Output = Self;
            #[inline(always)]
            fn div(self, o: Self) -> Self {
                self.zip(o, |a, b| a / b)
            }
        }
        impl Neg for $name {
            type Output = Self;
            #[inline(always)]
            fn neg(self) -> Self {
                self.map(|a| -a)
            }
        }
        impl AddAssign for $name {
            #[inline(always)]
            fn add_assign(&mut self, o: Self) {
                *self = *self + o;
            }
        }
        impl SubAssign for $name {
            #[inline(always)]
            fn sub_assign(&mut self, o: Self) {
                *self = *self - o;
            }
        }
        impl MulAssign for $name {
            #[inline(always)]
            fn mul_assign(&mut self, o: Self) {
                *self = *self * o;
            }
        }
        impl DivAssign for $name {
            #[inline(always)]
            fn div_assign(&mut self, o: Self) {
                *self = *self / o;
            }
        }
        impl num_traits::Zero for $name {
            #[inline(always)]
            fn zero() -> Self {
                $name([0.0; $w])
            }
            /// Every lane is zero.
            #[inline(always)]
            fn is_zero(&self) -> bool {
                true $(& (self.0[$i] == 0.0))+
            }
        }
        impl num_traits::One for $name {
            #[inline(always)]
            fn one() -> Self {
                $name([1.0; $w])
            }
        }

        impl Real for $name {
            type Mask = $mask;
            const LANES: usize = $w;

            #[inline(always)]
            fn splat(x: f64) -> Self {
                $name([x; $w])
            }
            #[inline(always)]
            fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
                $name([$(f($i)),+])
            }
            #[inline(always)]
            fn lane(self, i: usize) -> f64 {
                self.0[i]
            }
            #[inline(always)]
            fn set_lane(&mut self, i: usize, x: f64) {
                self.0[i] = x;
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                self.map(f64::sqrt)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                self.map(f64::abs)
            }
            #[inline(always)]
            fn round(self) -> Self {
                self.map(f64::round)
            }
            #[inline(always)]
            fn floor(self) -> Self {
                self.map(f64::floor)
            }
            #[inline(always)]
            fn lt(self, o: Self) -> $mask {
                self.compare(o, |a, b| a < b)
            }
            #[inline(always)]
            fn le(self, o: Self) -> $mask {
                self.compare(o, |a, b| a <= b)
            }
            #[inline(always)]
            fn gt(self, o: Self) -> $mask {
                self.compare(o, |a, b| a > b)
            }
            #[inline(always)]
            fn ge(self, o: Self) -> $mask {
                self.compare(o, |a, b| a >= b)
            }
            #[inline(always)]
            fn eq_mask(self, o: Self) -> $mask {
                self.compare(o, |a, b| a == b)
            }
            #[inline(always)]
            fn is_finite(self) -> $mask {
                // Finite: the exponent bits are not all set.
                const EXPONENT: u64 = 0x7ff0_0000_0000_0000;
                $mask([$(if self.0[$i].to_bits() & EXPONENT != EXPONENT { u64::MAX } else { 0 }),+])
            }
            #[inline(always)]
            fn select(m: $mask, a: Self, b: Self) -> Self {
                $name([$(f64::from_bits(
                    (a.0[$i].to_bits() & m.0[$i]) | (b.0[$i].to_bits() & !m.0[$i]),
                )),+])
            }
        }
    };
}

lanes_type!(Lanes2, Mask2, 2, 16, [0 1], "Two `f64` lanes (one SSE2 register).");
lanes_type!(
    Lanes4,
    Mask4,
    4,
    32,
    [0 1 2 3],
    "Four `f64` lanes (one AVX2 register)."
);
lanes_type!(
    Lanes8,
    Mask8,
    8,
    64,
    [0 1 2 3 4 5 6 7],
    "Eight `f64` lanes (one AVX-512 register)."
);

/// The lane vector of `W` lanes, for code that names the width.
pub type Lanes<const W: usize> = <Width<W> as HasLanes>::Type;

/// A lane width that has a lane vector type.
pub struct Width<const W: usize>;

/// Maps a width to its lane vector type.
pub trait HasLanes {
    type Type: Real;
}
impl HasLanes for Width<1> {
    type Type = f64;
}
impl HasLanes for Width<2> {
    type Type = Lanes2;
}
impl HasLanes for Width<4> {
    type Type = Lanes4;
}
impl HasLanes for Width<8> {
    type Type = Lanes8;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lanes_agree<S: Real>() {
        let xs = [0.3, -1.7, 2.5, 1e-300, -0.0, 7.0, f64::NAN, 1e308];
        let ys = [1.1, 0.2, -2.5, 3.0, 0.0, -7.0, 1.0, 1e308];
        let x = S::from_fn(|i| xs[i]);
        let y = S::from_fn(|i| ys[i]);
        type BinaryOp = fn(f64, f64) -> f64;
        let checks: [(S, BinaryOp); 6] = [
            (x + y, |a, b| a + b),
            (x - y, |a, b| a - b),
            (x * y, |a, b| a * b),
            (x / y, |a, b| a / b),
            (x.max(y), |a, b| Real::max(a, b)),
            (x.min(y), |a, b| Real::min(a, b)),
        ];
        // Bit for bit, except that a NaN may carry another sign or payload.
        let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
        for (v, f) in checks {
            for i in 0..S::LANES {
                assert!(same(v.lane(i), f(xs[i], ys[i])), "lane {i}");
            }
        }
        let s = S::select(x.gt(y), x, y);
        for i in 0..S::LANES {
            let expected = if xs[i] > ys[i] { xs[i] } else { ys[i] };
            assert!(same(s.lane(i), expected));
            assert_eq!(x.is_finite().lane(i), xs[i].is_finite());
            assert!(same(x.sqrt().lane(i), xs[i].sqrt()));
        }
    }

    #[test]
    fn every_lane_is_the_f64_operation() {
        lanes_agree::<f64>();
        lanes_agree::<Lanes2>();
        lanes_agree::<Lanes4>();
        lanes_agree::<Lanes8>();
    }

    #[test]
    fn masks_reduce() {
        let m = Mask4::from_fn(|i| i == 2);
        assert!(m.any() && !m.all() && m.lane(2) && !m.lane(1));
        assert!(Mask4::splat(true).all());
        assert!(!Mask4::splat(false).any());
        assert!(m.not().lane(0) && !m.not().lane(2));
    }
}
