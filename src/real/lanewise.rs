//! Moving one instance in and out of a lane: a value built of [`Real`]s (a vector, an array, a
//! state struct) has an `f64` twin per lane. The batch backend sets up each instance on the
//! `f64` path, puts it into a free lane with [`Lanewise::set_lane`], and takes it out again
//! with [`Lanewise::get_lane`] when it ends.

use super::Real;
use nalgebra::SMatrix;

/// A value of `S`s whose lane `i` is a value of `f64`s ([`Lanewise::Scalar`]).
pub trait Lanewise<S: Real> {
    /// The same value with `f64` in place of `S`.
    type Scalar: Clone;
    /// Lane `lane` of this value.
    fn get_lane(&self, lane: usize) -> Self::Scalar;
    /// Set lane `lane` of this value to `value`.
    fn set_lane(&mut self, lane: usize, value: &Self::Scalar);
    /// `value` in every lane.
    fn broadcast(value: &Self::Scalar) -> Self;
}

impl<S: Real> Lanewise<S> for S {
    type Scalar = f64;
    #[inline]
    fn get_lane(&self, lane: usize) -> f64 {
        self.lane(lane)
    }
    #[inline]
    fn set_lane(&mut self, lane: usize, value: &f64) {
        Real::set_lane(self, lane, *value);
    }
    #[inline]
    fn broadcast(value: &f64) -> Self {
        S::splat(*value)
    }
}

impl<S: Real, T: Lanewise<S>, const N: usize> Lanewise<S> for [T; N] {
    type Scalar = [T::Scalar; N];
    fn get_lane(&self, lane: usize) -> Self::Scalar {
        std::array::from_fn(|k| self[k].get_lane(lane))
    }
    fn set_lane(&mut self, lane: usize, value: &Self::Scalar) {
        for (x, v) in self.iter_mut().zip(value) {
            x.set_lane(lane, v);
        }
    }
    fn broadcast(value: &Self::Scalar) -> Self {
        std::array::from_fn(|k| T::broadcast(&value[k]))
    }
}

impl<S: Real, const R: usize, const C: usize> Lanewise<S> for SMatrix<S, R, C> {
    type Scalar = SMatrix<f64, R, C>;
    fn get_lane(&self, lane: usize) -> Self::Scalar {
        self.map(|x| x.lane(lane))
    }
    fn set_lane(&mut self, lane: usize, value: &Self::Scalar) {
        for (x, v) in self.iter_mut().zip(value.iter()) {
            Real::set_lane(x, lane, *v);
        }
    }
    fn broadcast(value: &Self::Scalar) -> Self {
        value.map(S::splat)
    }
}

/// `Lanewise` for a struct generic over its scalar `S`: `lanes` fields are moved per lane,
/// `shared` fields (counts, kinds: the same in every lane of a group) are copied out and
/// checked on the way in.
#[macro_export]
macro_rules! impl_lanewise {
    ($name:ident { lanes: [$($f:ident),* $(,)?] $(, shared: [$($g:ident),* $(,)?])? $(,)? }) => {
        impl<S: $crate::real::Real> $crate::real::Lanewise<S> for $name<S> {
            type Scalar = $name<f64>;
            fn get_lane(&self, lane: usize) -> $name<f64> {
                $name {
                    $($f: $crate::real::Lanewise::<S>::get_lane(&self.$f, lane),)*
                    $($($g: self.$g.clone(),)*)?
                }
            }
            fn set_lane(&mut self, lane: usize, value: &$name<f64>) {
                $($crate::real::Lanewise::<S>::set_lane(&mut self.$f, lane, &value.$f);)*
                $($(
                    debug_assert!(
                        self.$g == value.$g,
                        concat!("lanes of a group share `", stringify!($g), "`")
                    );
                )*)?
            }
            fn broadcast(value: &$name<f64>) -> $name<S> {
                $name {
                    $($f: $crate::real::Lanewise::<S>::broadcast(&value.$f),)*
                    $($($g: value.$g.clone(),)*)?
                }
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::real::lanes::Lanes4;
    use nalgebra::Vector3;

    #[derive(Clone, Debug, PartialEq)]
    struct Pair<S> {
        a: Vector3<S>,
        b: [S; 2],
        n: usize,
    }
    impl_lanewise!(Pair {
        lanes: [a, b],
        shared: [n]
    });

    #[test]
    fn a_struct_round_trips_through_a_lane() {
        let mut group = Pair {
            a: Vector3::from_element(<Lanes4 as Real>::splat(0.0)),
            b: [<Lanes4 as Real>::splat(0.0); 2],
            n: 7,
        };
        let one = Pair {
            a: Vector3::new(1.0, 2.0, 3.0),
            b: [4.0, 5.0],
            n: 7,
        };
        group.set_lane(2, &one);
        assert_eq!(group.get_lane(2), one);
        assert_eq!(group.get_lane(1).a, Vector3::zeros());
    }
}
