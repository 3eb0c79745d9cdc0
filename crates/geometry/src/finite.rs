//! The one rule for non-finite values, the coordinate range, and the overflow-free norm every
//! shape uses (docs/math.md, "Non-finite values").
//!
//! Every [`SafetyFunction`](crate::SafetyFunction) and
//! [`ModulationGeometry`](crate::ModulationGeometry) of this crate answers through the wrappers
//! below, so that the contract is stated and enforced once:
//!
//! - at a state with a NaN or infinite entry the answer is NaN (value and gradient);
//! - at a finite state the answer is finite, or NaN where it cannot be computed (an intermediate
//!   overflowed): a shape's formula never leaks an infinity or a half-NaN answer;
//! - a ball bound with a non-finite centre, or a radius that is negative or not finite, is NaN
//!   (`lower_bound_on_ball`) or `None` (`curvature_on_ball`).

use crate::{Curvature, Error, SafetyValue};
use nalgebra::SVector;

/// The largest coordinate, length or margin (in the state's length unit) a shape accepts.
///
/// Inside this range the crate is exact to rounding: squared norms never overflow (norms are
/// computed with scaling), and the differences of coordinates that the signed distances need
/// stay finite. States need not lie in the range: at any finite state h is the signed distance
/// to rounding, or NaN where the distance or a difference of coordinates exceeds `f64::MAX` (a
/// state within about `MAX_COORDINATE` of `±f64::MAX`, on the far side of the shape).
pub const MAX_COORDINATE: f64 = 1e300;

/// Squared norms in this range are computed directly; outside it (possible overflow or loss of
/// precision to underflow) the vector is rescaled first.
const DIRECT_NORM_SQUARED: std::ops::RangeInclusive<f64> = 1e-280..=1e280;

/// Whether every entry is finite.
#[inline]
pub(crate) fn all_finite<const N: usize>(v: &SVector<f64, N>) -> bool {
    // On the slice: nalgebra's strided matrix iterator does not unroll, and this is on every
    // evaluation.
    v.as_slice().iter().all(|c| c.is_finite())
}

/// The Euclidean norm without overflow or underflow: bit-identical to `v.norm()` whenever the
/// squared norm lies in [1e-280, 1e280], and otherwise computed on `v / max |v_i|`. NaN if an entry
/// is NaN, +inf if an entry is infinite.
#[inline]
pub(crate) fn norm<const N: usize>(v: &SVector<f64, N>) -> f64 {
    let squared = v.norm_squared();
    if DIRECT_NORM_SQUARED.contains(&squared) {
        return squared.sqrt();
    }
    let mut largest: f64 = 0.0;
    for c in v.iter() {
        if c.is_nan() {
            return f64::NAN;
        }
        largest = largest.max(c.abs());
    }
    if largest == 0.0 || largest.is_infinite() {
        return largest;
    }
    (v / largest).norm() * largest
}

/// The norm of `v` and the unit vector along it (zero for the zero vector, NaN if an entry is
/// NaN or infinite). Outside the direct range the direction is taken from `v / max |v_i|`, so
/// that it is a unit vector even for subnormal entries.
#[inline]
pub(crate) fn unit<const N: usize>(v: &SVector<f64, N>) -> (f64, SVector<f64, N>) {
    let squared = v.norm_squared();
    if DIRECT_NORM_SQUARED.contains(&squared) {
        let n = squared.sqrt();
        return (n, v / n);
    }
    let mut largest: f64 = 0.0;
    for c in v.iter() {
        if !c.is_finite() {
            return (f64::NAN, SVector::repeat(f64::NAN));
        }
        largest = largest.max(c.abs());
    }
    if largest == 0.0 {
        return (0.0, SVector::zeros());
    }
    let w = v / largest;
    let n = w.norm();
    (n * largest, w / n)
}

/// The smaller of two values, NaN if either is NaN (`f64::min` drops NaN, which would let a
/// member that cannot be evaluated vanish from a union).
#[inline]
pub(crate) fn min_or_nan(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.min(b)
    }
}

/// A NaN value with a NaN gradient.
#[inline]
pub(crate) fn nan_value<const N: usize>() -> SafetyValue<N> {
    SafetyValue {
        value: f64::NAN,
        gradient: SVector::repeat(f64::NAN),
    }
}

/// The rule for `evaluate`: NaN at a non-finite state; at a finite state `f(x)` if its value and
/// gradient are finite, NaN otherwise.
#[inline]
pub(crate) fn evaluate_with<const N: usize>(
    x: &SVector<f64, N>,
    f: impl FnOnce(&SVector<f64, N>) -> SafetyValue<N>,
) -> SafetyValue<N> {
    if !all_finite(x) {
        return nan_value();
    }
    let s = f(x);
    if s.value.is_finite() && all_finite(&s.gradient) {
        s
    } else {
        nan_value()
    }
}

/// The rule for `value`: NaN at a non-finite state; at a finite state `f(x)` if finite, NaN
/// otherwise.
#[inline]
pub(crate) fn value_with<const N: usize>(
    x: &SVector<f64, N>,
    f: impl FnOnce(&SVector<f64, N>) -> f64,
) -> f64 {
    if !all_finite(x) {
        return f64::NAN;
    }
    let v = f(x);
    if v.is_finite() {
        v
    } else {
        f64::NAN
    }
}

/// Whether a ball is one the bounds can speak about: finite centre, finite radius >= 0.
#[inline]
fn proper_ball<const N: usize>(centre: &SVector<f64, N>, radius: f64) -> bool {
    all_finite(centre) && radius.is_finite() && radius >= 0.0
}

/// The rule for `lower_bound_on_ball`: NaN for an improper ball (non-finite centre, radius
/// negative or not finite) and for a non-finite bound.
#[inline]
pub(crate) fn bound_with<const N: usize>(
    centre: &SVector<f64, N>,
    radius: f64,
    f: impl FnOnce() -> f64,
) -> f64 {
    if !proper_ball(centre, radius) {
        return f64::NAN;
    }
    let b = f();
    if b.is_finite() {
        b
    } else {
        f64::NAN
    }
}

/// The rule for `curvature_on_ball`: `None` for an improper ball and for a bound that is not
/// finite (an infinite bound says nothing; `None` is the sound answer).
#[inline]
pub(crate) fn curvature_with<const N: usize>(
    centre: &SVector<f64, N>,
    radius: f64,
    f: impl FnOnce() -> Option<Curvature>,
) -> Option<Curvature> {
    if !proper_ball(centre, radius) {
        return None;
    }
    f().filter(|s| {
        s.gradient.is_finite() && s.concavity.is_finite() && s.gradient >= 0.0 && s.concavity >= 0.0
    })
}

/// Checks that a point is finite and within [`MAX_COORDINATE`].
pub(crate) fn check_point<const N: usize>(
    what: &'static str,
    v: &SVector<f64, N>,
) -> Result<(), Error> {
    for c in v.iter() {
        check_coordinate(what, *c)?;
    }
    Ok(())
}

/// Checks that a scalar is finite and at most [`MAX_COORDINATE`] in magnitude.
pub(crate) fn check_coordinate(what: &'static str, value: f64) -> Result<(), Error> {
    if !value.is_finite() {
        Err(Error::NotFinite { what })
    } else if value.abs() > MAX_COORDINATE {
        Err(Error::TooLarge {
            what,
            value,
            limit: MAX_COORDINATE,
        })
    } else {
        Ok(())
    }
}

/// Checks that a length is finite, strictly positive and at most [`MAX_COORDINATE`].
pub(crate) fn check_positive(what: &'static str, value: f64) -> Result<(), Error> {
    check_coordinate(what, value)?;
    if value <= 0.0 {
        Err(Error::NotPositive { what, value })
    } else {
        Ok(())
    }
}

/// The exponent e with 2^(e-1) <= m < 2^e for a normal, positive, finite m.
fn binary_exponent(m: f64) -> i32 {
    debug_assert!(m.is_normal() && m > 0.0);
    // Bits 52..63 hold the biased exponent of a normal number: m = 1.f * 2^(biased - 1023).
    let biased = ((m.to_bits() >> 52) & 0x7ff) as i32;
    biased - 1022
}

/// 2^e for -1022 <= e <= 1023 (a normal number), exactly.
fn power_of_two(e: i32) -> f64 {
    debug_assert!((-1022..=1023).contains(&e));
    f64::from_bits(((e + 1023) as u64) << 52)
}

/// The power of two s with m / s in [1/2, 1), for a normal, positive m below 2^1023: dividing
/// by it is exact (no rounding) for every normal number.
pub(crate) fn power_of_two_scale(m: f64) -> f64 {
    power_of_two(binary_exponent(m))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector3};

    #[test]
    fn norm_is_the_plain_norm_in_range_and_scales_outside() {
        let v = Vector3::new(0.3, -1.7, 2.2);
        assert_eq!(norm(&v).to_bits(), v.norm().to_bits());
        for k in [-300, -200, -160, 160, 200, 300, 307] {
            let s = 10f64.powi(k);
            let w = Vector2::new(3.0, 4.0) * s;
            assert!((norm(&w) / (5.0 * s) - 1.0).abs() < 1e-12, "scale {s}");
        }
        assert!(norm(&Vector2::new(f64::MAX, f64::MAX)).is_infinite());
        assert!(norm(&Vector2::new(f64::NAN, 1e300)).is_nan());
        assert_eq!(norm(&Vector2::new(0.0, 0.0)), 0.0);
    }

    #[test]
    fn scales_are_exact_powers_of_two() {
        for m in [
            f64::MIN_POSITIVE,
            1e-300,
            0.5,
            1.0,
            3.0,
            1e300,
            2f64.powi(1022) * 1.5,
        ] {
            let s = power_of_two_scale(m);
            assert!((0.5..1.0).contains(&(m / s)), "{m}: {s}");
            assert_eq!(
                s.to_bits() & ((1 << 52) - 1),
                0,
                "{s} is not a power of two"
            );
        }
    }

    #[test]
    fn min_or_nan_keeps_nan() {
        assert!(min_or_nan(f64::NAN, 1.0).is_nan());
        assert!(min_or_nan(1.0, f64::NAN).is_nan());
        assert_eq!(min_or_nan(1.0, -2.0), -2.0);
    }
}
