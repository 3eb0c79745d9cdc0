//! What reference-direction modulation (Huber et al.) needs from an obstacle.
//!
//! Convention (the one of the public reference library, recorded in MATH-NOTES, "Modulation"):
//! Gamma is a *linear* distance, Gamma(x) = 1 + (rho - R(phi)) outside and rho / R(phi) inside, with
//! rho = ||x - c|| and R(phi) the boundary radius in the direction of x; so Gamma = 1 on the
//! boundary, Gamma < 1 inside and Gamma - 1 equals the radial margin h outside. The reference
//! direction points from x towards the reference point (the centre), the normal is the outward
//! unit normal of the boundary at the polar angle of x.

use crate::{Ball, StarShape};
use nalgebra::{SVector, Vector2};

/// The geometry of an obstacle as seen by modulation (paper, Sec. "Modulation").
pub trait ModulationGeometry<const N: usize>: Send + Sync {
    /// Gamma(x): 1 on the boundary, > 1 outside, < 1 inside (linear-distance convention).
    fn gamma(&self, x: &SVector<f64, N>) -> f64;
    /// The outward unit normal of the boundary associated with x.
    fn normal(&self, x: &SVector<f64, N>) -> SVector<f64, N>;
    /// The reference point x^r inside the obstacle.
    fn reference_point(&self) -> SVector<f64, N>;
    /// The unit vector from x towards the reference point (zero at the reference point).
    fn reference_direction(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        let d = self.reference_point() - x;
        let n = d.norm();
        if n > 0.0 {
            d / n
        } else {
            SVector::zeros()
        }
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
        linear_gamma((x - self.centre()).norm(), self.radius())
    }
    fn normal(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        let d = x - self.centre();
        let n = d.norm();
        if n > 0.0 {
            d / n
        } else {
            SVector::zeros()
        }
    }
    fn reference_point(&self) -> SVector<f64, N> {
        *self.centre()
    }
}

impl ModulationGeometry<2> for StarShape {
    fn gamma(&self, x: &Vector2<f64>) -> f64 {
        let (rho, phi) = self.polar(x);
        linear_gamma(rho, self.profile().radius(phi))
    }
    fn normal(&self, x: &Vector2<f64>) -> Vector2<f64> {
        let (_, phi) = self.polar(x);
        self.boundary_normal(phi)
    }
    fn reference_point(&self) -> Vector2<f64> {
        *self.centre()
    }
}
