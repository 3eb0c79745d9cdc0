//! What reference-direction modulation (Huber et al.) needs from an obstacle.
//!
//! Convention (the one of the public reference library, docs/math.md, "Modulation"):
//! Gamma is a *linear* distance, Gamma(x) = 1 + (rho - R(phi)) outside and rho / R(phi) inside, with
//! rho = ||x - c|| and R(phi) the boundary radius in the direction of x; so Gamma = 1 on the
//! boundary, Gamma < 1 inside and Gamma - 1 equals the radial margin h outside. The reference
//! direction points from x towards the reference point (the centre), the normal is the outward
//! unit normal of the boundary at the polar angle of x.
//!
//! Non-finite values (docs/math.md, "Non-finite values"): at a state with a NaN or infinite entry
//! Gamma, the normal and the reference direction are NaN; at a finite state they are finite, or
//! NaN where an intermediate overflowed, never a wrong direction.

use crate::finite::{all_finite, norm, unit};
use crate::{Ball, StarShape};
use nalgebra::{SVector, Vector2};

/// The geometry of an obstacle as seen by modulation (paper, Sec. "Modulation").
///
/// Implementations follow the crate's non-finite rule: NaN in, NaN out.
pub trait ModulationGeometry<const N: usize>: Send + Sync {
    /// Gamma(x): 1 on the boundary, > 1 outside, < 1 inside (linear-distance convention); NaN at a
    /// non-finite state.
    fn gamma(&self, x: &SVector<f64, N>) -> f64;
    /// The outward unit normal of the boundary associated with x; NaN at a non-finite state.
    fn normal(&self, x: &SVector<f64, N>) -> SVector<f64, N>;
    /// The reference point x^r inside the obstacle.
    fn reference_point(&self) -> SVector<f64, N>;
    /// The unit vector from x towards the reference point (zero at the reference point); NaN at a
    /// non-finite state.
    fn reference_direction(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        direction_with(x, |x| unit(&(self.reference_point() - x)).1)
    }
}

macro_rules! forward_modulation {
    ($($wrapper:ty),*) => {$(
        impl<const N: usize, T: ModulationGeometry<N> + ?Sized> ModulationGeometry<N> for $wrapper {
            fn gamma(&self, x: &SVector<f64, N>) -> f64 {
                (**self).gamma(x)
            }
            fn normal(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
                (**self).normal(x)
            }
            fn reference_point(&self) -> SVector<f64, N> {
                (**self).reference_point()
            }
            fn reference_direction(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
                (**self).reference_direction(x)
            }
        }
    )*};
}

forward_modulation!(&T, Box<T>, std::sync::Arc<T>);

/// The rule for Gamma: NaN at a non-finite state or where the formula overflowed.
#[inline]
fn gamma_with<const N: usize>(x: &SVector<f64, N>, f: impl FnOnce(&SVector<f64, N>) -> f64) -> f64 {
    if !all_finite(x) {
        return f64::NAN;
    }
    let g = f(x);
    if g.is_finite() {
        g
    } else {
        f64::NAN
    }
}

/// The rule for directions: NaN at a non-finite state or where the formula overflowed.
#[inline]
fn direction_with<const N: usize>(
    x: &SVector<f64, N>,
    f: impl FnOnce(&SVector<f64, N>) -> SVector<f64, N>,
) -> SVector<f64, N> {
    if !all_finite(x) {
        return SVector::repeat(f64::NAN);
    }
    let d = f(x);
    if all_finite(&d) {
        d
    } else {
        SVector::repeat(f64::NAN)
    }
}

fn linear_gamma(rho: f64, boundary_radius: f64) -> f64 {
    if rho >= boundary_radius {
        1.0 + (rho - boundary_radius)
    } else {
        rho / boundary_radius
    }
}

impl<const N: usize> ModulationGeometry<N> for Ball<N> {
    fn gamma(&self, x: &SVector<f64, N>) -> f64 {
        gamma_with(x, |x| {
            linear_gamma(norm(&(x - self.centre())), self.radius())
        })
    }
    /// The radial direction (x - c) / ||x - c||; zero at the centre, where it is undefined.
    fn normal(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        direction_with(x, |x| unit(&(x - self.centre())).1)
    }
    fn reference_point(&self) -> SVector<f64, N> {
        *self.centre()
    }
}

impl ModulationGeometry<2> for StarShape {
    fn gamma(&self, x: &Vector2<f64>) -> f64 {
        gamma_with(x, |x| {
            let (rho, phi) = self.polar(x);
            linear_gamma(rho, self.profile().radius(phi))
        })
    }
    /// The boundary normal at the polar angle of x (at the centre, the angle 0).
    fn normal(&self, x: &Vector2<f64>) -> Vector2<f64> {
        direction_with(x, |x| {
            let (_, phi) = self.polar(x);
            self.boundary_normal(phi)
        })
    }
    fn reference_point(&self) -> Vector2<f64> {
        *self.centre()
    }
}
