//! The scalar the physics is written over. Every algorithm of `dynamics`, `control` and `sim`
//! is generic over a [`Real`]: `f64` for the reference path (one instance, traces), a lane
//! vector [`Lanes<W>`](lanes::Lanes) for the batch backend (W instances at once, one per SIMD
//! lane), and [`Counting`](counting::Counting) to count the step's floating-point operations.
//!
//! A `Real` offers only IEEE operations that are exact per lane (add, sub, mul, div, sqrt,
//! comparisons, selects), so an instance computed in any lane of any width gives the same bits
//! as computed alone in `f64`. Transcendentals ([`math`]) are built from those operations, not
//! taken from the platform's libm, for the same reason. No operation is fused (no FMA).
//!
//! Branches on values become masks: a comparison gives a [`Mask`], and [`Real::select`] picks
//! per lane. For `f64` the mask is a `bool` and a select is an `if`.

pub mod counting;
pub mod lanes;
pub mod lanewise;
pub mod math;

use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

pub use lanes::Lanes;
pub use lanewise::Lanewise;

/// A per-lane boolean: the result of comparing two [`Real`]s.
pub trait Mask: Copy + Debug + Send + Sync + 'static {
    /// Number of lanes.
    const LANES: usize;
    fn splat(b: bool) -> Self;
    fn from_fn(f: impl FnMut(usize) -> bool) -> Self;
    fn and(self, o: Self) -> Self;
    fn or(self, o: Self) -> Self;
    fn not(self) -> Self;
    /// At least one lane is set.
    fn any(self) -> bool;
    /// Every lane is set.
    fn all(self) -> bool;
    /// Lane `i`.
    fn lane(self, i: usize) -> bool;
}

impl Mask for bool {
    const LANES: usize = 1;
    #[inline(always)]
    fn splat(b: bool) -> Self {
        b
    }
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> bool) -> Self {
        f(0)
    }
    #[inline(always)]
    fn and(self, o: Self) -> Self {
        self & o
    }
    #[inline(always)]
    fn or(self, o: Self) -> Self {
        self | o
    }
    #[inline(always)]
    fn not(self) -> Self {
        !self
    }
    #[inline(always)]
    fn any(self) -> bool {
        self
    }
    #[inline(always)]
    fn all(self) -> bool {
        self
    }
    #[inline(always)]
    fn lane(self, _i: usize) -> bool {
        self
    }
}

/// The scalar of the physics: `f64`, or W `f64` lanes computed together.
pub trait Real:
    nalgebra::Scalar
    + Copy
    + Default
    + Send
    + Sync
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
    + num_traits::Zero
    + num_traits::One
{
    type Mask: Mask;
    /// Number of lanes (instances computed at once).
    const LANES: usize;

    /// Every lane `x`.
    fn splat(x: f64) -> Self;
    /// Lane `i` is `f(i)`.
    fn from_fn(f: impl FnMut(usize) -> f64) -> Self;
    /// Lane `i`.
    fn lane(self, i: usize) -> f64;
    /// Set lane `i` to `x`.
    fn set_lane(&mut self, i: usize, x: f64);

    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    /// Round to the nearest integer, halfway cases away from zero.
    fn round(self) -> Self;
    fn floor(self) -> Self;

    fn lt(self, o: Self) -> Self::Mask;
    fn le(self, o: Self) -> Self::Mask;
    fn gt(self, o: Self) -> Self::Mask;
    fn ge(self, o: Self) -> Self::Mask;
    fn eq_mask(self, o: Self) -> Self::Mask;
    /// Not NaN and not infinite.
    fn is_finite(self) -> Self::Mask;
    /// Per lane: `a` where `m` is set, else `b` (bit for bit: the lane not picked may hold NaN).
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;

    /// The larger of two values: `self` where `self > o`, else `o` (so a NaN `self` gives `o`).
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        Self::select(self.gt(o), self, o)
    }
    /// The smaller of two values: `self` where `self < o`, else `o`.
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        Self::select(self.lt(o), self, o)
    }
    /// `self` limited to `[lo, hi]`.
    #[inline(always)]
    fn clamp_to(self, lo: Self, hi: Self) -> Self {
        self.max(lo).min(hi)
    }
    /// (sin x, cos x), within about one ulp (see [`math::sin_cos`]).
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        math::sin_cos(self)
    }
    /// atan2(self, x), within about two ulp (see [`math::atan2`]).
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        math::atan2(self, x)
    }
    /// `x * x`.
    #[inline(always)]
    fn square(self) -> Self {
        self * self
    }
    /// Mark the start of a stage of the step (named `stage`): a no-op except for the operation
    /// counter, which attributes the operations that follow to it.
    #[inline(always)]
    fn mark(_stage: &'static str) {}
}

impl Real for f64 {
    type Mask = bool;
    const LANES: usize = 1;

    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
        f(0)
    }
    #[inline(always)]
    fn lane(self, _i: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn set_lane(&mut self, _i: usize, x: f64) {
        *self = x;
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn round(self) -> Self {
        f64::round(self)
    }
    #[inline(always)]
    fn floor(self) -> Self {
        f64::floor(self)
    }
    #[inline(always)]
    fn lt(self, o: Self) -> bool {
        self < o
    }
    #[inline(always)]
    fn le(self, o: Self) -> bool {
        self <= o
    }
    #[inline(always)]
    fn gt(self, o: Self) -> bool {
        self > o
    }
    #[inline(always)]
    fn ge(self, o: Self) -> bool {
        self >= o
    }
    #[inline(always)]
    fn eq_mask(self, o: Self) -> bool {
        self == o
    }
    #[inline(always)]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m {
            a
        } else {
            b
        }
    }
}

/// Degrees per radian, the constant `f64::to_degrees` multiplies by.
#[allow(clippy::excessive_precision)]
pub const DEG_PER_RAD: f64 = 57.295_779_513_082_320_876_798_154_814_105_170_3;

/// `x` in degrees, as `f64::to_degrees` computes it.
#[inline(always)]
pub fn to_degrees<S: Real>(x: S) -> S {
    x * S::splat(DEG_PER_RAD)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn to_degrees_matches_the_standard_library() {
        for &x in &[0.1, -2.5, 1e-9, 3.0, 123.456] {
            assert_eq!(to_degrees(x), f64::to_degrees(x));
        }
    }

    #[test]
    fn max_and_min_pick_like_f64_on_numbers() {
        for &(a, b) in &[(1.0, 2.0), (-3.0, -4.0), (5.0, 5.0), (0.0, 1e-300)] {
            assert_eq!(Real::max(a, b), f64::max(a, b));
            assert_eq!(Real::min(a, b), f64::min(a, b));
        }
        // A NaN on the left gives the right operand, as f64::max does.
        assert_eq!(Real::max(f64::NAN, 0.0), 0.0);
    }
}
