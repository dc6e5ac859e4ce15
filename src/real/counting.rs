//! A scalar that counts the floating-point operations done on it: the physics, generic over
//! [`Real`], run once on [`Counting`] values gives the exact operation count of a step.
//!
//! Counted, one each: add, subtract, multiply, divide, square root, negation, comparison and
//! select (a select is a blend instruction on SIMD hardware); `abs`, `round` and `floor`
//! count one each too. Transcendentals are built from these (see [`super::math`]), so they are
//! counted by what they execute.

use super::{Mask, Real};
use std::cell::Cell;
use std::fmt;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

/// Operation counts by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OpCounts {
    pub add: u64,
    pub mul: u64,
    pub div: u64,
    pub sqrt: u64,
    /// Negation, abs, round, floor.
    pub other: u64,
    /// Comparisons and selects.
    pub compare_select: u64,
}

impl OpCounts {
    /// Arithmetic floating-point operations: add/sub, mul, div, sqrt.
    pub fn flops(&self) -> u64 {
        self.add + self.mul + self.div + self.sqrt
    }

    /// Every counted operation.
    pub fn total(&self) -> u64 {
        self.flops() + self.other + self.compare_select
    }
}

impl std::ops::Add for OpCounts {
    type Output = OpCounts;
    fn add(self, o: OpCounts) -> OpCounts {
        OpCounts {
            add: self.add + o.add,
            mul: self.mul + o.mul,
            div: self.div + o.div,
            sqrt: self.sqrt + o.sqrt,
            other: self.other + o.other,
            compare_select: self.compare_select + o.compare_select,
        }
    }
}

impl std::ops::Sub for OpCounts {
    type Output = OpCounts;
    fn sub(self, o: OpCounts) -> OpCounts {
        OpCounts {
            add: self.add - o.add,
            mul: self.mul - o.mul,
            div: self.div - o.div,
            sqrt: self.sqrt - o.sqrt,
            other: self.other - o.other,
            compare_select: self.compare_select - o.compare_select,
        }
    }
}

thread_local! {
    static COUNTS: Cell<OpCounts> = const { Cell::new(OpCounts {
        add: 0, mul: 0, div: 0, sqrt: 0, other: 0, compare_select: 0,
    }) };
}

fn bump(f: impl FnOnce(&mut OpCounts)) {
    COUNTS.with(|c| {
        let mut v = c.get();
        f(&mut v);
        c.set(v);
    });
}

/// The operations counted on this thread so far.
pub fn counts() -> OpCounts {
    COUNTS.with(|c| c.get())
}

thread_local! {
    static STAGES: std::cell::RefCell<Vec<(&'static str, OpCounts)>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// Forget the stage marks recorded on this thread.
pub fn clear_stages() {
    STAGES.with(|s| s.borrow_mut().clear());
}

/// Operations by stage since [`clear_stages`]: each stage's total over every time it ran, in
/// order of first appearance.
pub fn stage_counts() -> Vec<(&'static str, OpCounts)> {
    STAGES.with(|s| {
        let marks = s.borrow();
        let mut out: Vec<(&'static str, OpCounts)> = Vec::new();
        for w in marks.windows(2) {
            let (name, start) = w[0];
            let done = w[1].1 - start;
            match out.iter_mut().find(|(n, _)| *n == name) {
                Some((_, c)) => *c = *c + done,
                None => out.push((name, done)),
            }
        }
        out
    })
}

/// An `f64` whose operations are counted (on the current thread).
#[derive(Clone, Copy, Default, PartialEq, PartialOrd)]
pub struct Counting(pub f64);

impl fmt::Debug for Counting {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.0)
    }
}

#[allow(clippy::suspicious_arithmetic_impl, clippy::suspicious_op_assign_impl)]
mod ops {
    use super::*;
    macro_rules! binary {
    ($tr:ident, $f:ident, $op:tt, $field:ident, $atr:ident, $af:ident) => {
        impl $tr for Counting {
            type Output = Counting;
            fn $f(self, o: Counting) -> Counting {
                bump(|c| c.$field += 1);
                Counting(self.0 $op o.0)
            }
        }
        impl $atr for Counting {
            fn $af(&mut self, o: Counting) {
                *self = $tr::$f(*self, o);
            }
        }
    };
}

    binary!(Add, add, +, add, AddAssign, add_assign);
    binary!(Sub, sub, -, add, SubAssign, sub_assign);
    binary!(Mul, mul, *, mul, MulAssign, mul_assign);
    binary!(Div, div, /, div, DivAssign, div_assign);
}

impl Neg for Counting {
    type Output = Counting;
    fn neg(self) -> Counting {
        bump(|c| c.other += 1);
        Counting(-self.0)
    }
}

impl num_traits::Zero for Counting {
    fn zero() -> Self {
        Counting(0.0)
    }
    fn is_zero(&self) -> bool {
        self.0 == 0.0
    }
}

impl num_traits::One for Counting {
    fn one() -> Self {
        Counting(1.0)
    }
}

/// The mask of [`Counting`]: one lane.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CountingMask(pub bool);

impl Mask for CountingMask {
    const LANES: usize = 1;
    fn splat(b: bool) -> Self {
        CountingMask(b)
    }
    fn from_fn(mut f: impl FnMut(usize) -> bool) -> Self {
        CountingMask(f(0))
    }
    fn and(self, o: Self) -> Self {
        CountingMask(self.0 & o.0)
    }
    fn or(self, o: Self) -> Self {
        CountingMask(self.0 | o.0)
    }
    fn not(self) -> Self {
        CountingMask(!self.0)
    }
    fn any(self) -> bool {
        self.0
    }
    fn all(self) -> bool {
        self.0
    }
    fn lane(self, _i: usize) -> bool {
        self.0
    }
}

fn compare(f: impl FnOnce() -> bool) -> CountingMask {
    bump(|c| c.compare_select += 1);
    CountingMask(f())
}

impl Real for Counting {
    type Mask = CountingMask;
    const LANES: usize = 1;
    fn splat(x: f64) -> Self {
        Counting(x)
    }
    fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
        Counting(f(0))
    }
    fn lane(self, _i: usize) -> f64 {
        self.0
    }
    fn set_lane(&mut self, _i: usize, x: f64) {
        self.0 = x;
    }
    fn sqrt(self) -> Self {
        bump(|c| c.sqrt += 1);
        Counting(self.0.sqrt())
    }
    fn abs(self) -> Self {
        bump(|c| c.other += 1);
        Counting(self.0.abs())
    }
    fn round(self) -> Self {
        bump(|c| c.other += 1);
        Counting(self.0.round())
    }
    fn floor(self) -> Self {
        bump(|c| c.other += 1);
        Counting(self.0.floor())
    }
    fn lt(self, o: Self) -> CountingMask {
        compare(|| self.0 < o.0)
    }
    fn le(self, o: Self) -> CountingMask {
        compare(|| self.0 <= o.0)
    }
    fn gt(self, o: Self) -> CountingMask {
        compare(|| self.0 > o.0)
    }
    fn ge(self, o: Self) -> CountingMask {
        compare(|| self.0 >= o.0)
    }
    fn eq_mask(self, o: Self) -> CountingMask {
        compare(|| self.0 == o.0)
    }
    fn is_finite(self) -> CountingMask {
        compare(|| self.0.is_finite())
    }
    fn select(m: CountingMask, a: Self, b: Self) -> Self {
        bump(|c| c.compare_select += 1);
        if m.0 {
            a
        } else {
            b
        }
    }
    fn mark(stage: &'static str) {
        let now = counts();
        STAGES.with(|s| s.borrow_mut().push((stage, now)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_what_it_executes() {
        let before = counts();
        let a = Counting(2.0);
        let b = Counting(3.0);
        let c = (a * b + a) / b - a.sqrt();
        assert!((c.0 - (8.0 / 3.0 - 2f64.sqrt())).abs() < 1e-15);
        let d = counts() - before;
        assert_eq!((d.add, d.mul, d.div, d.sqrt), (2, 1, 1, 1));
        assert_eq!(d.flops(), 5);
    }
}
