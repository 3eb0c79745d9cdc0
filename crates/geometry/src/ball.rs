//! Balls (circles, spheres) of any dimension: the paper's h(x) = ||x - x_obs|| - r.

use crate::finite::{
    check_point, check_positive, curvature_with, evaluate_with, norm, unit, value_with,
};
use crate::{Curvature, Error, SafetyFunction, SafetyValue, CONVEX};
use nalgebra::SVector;

/// A ball of radius `radius` around `centre`, with the exact signed distance
/// h(x) = ||x - centre|| - radius (paper, Sec. "Linear DS").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ball<const N: usize> {
    centre: SVector<f64, N>,
    radius: f64,
}

impl<const N: usize> Ball<N> {
    /// A ball; `radius` must be positive, `centre` finite, both within
    /// [`MAX_COORDINATE`](crate::MAX_COORDINATE).
    pub fn new(centre: SVector<f64, N>, radius: f64) -> Result<Self, Error> {
        check_point("ball centre", &centre)?;
        check_positive("ball radius", radius)?;
        Ok(Self { centre, radius })
    }

    /// The centre.
    pub fn centre(&self) -> &SVector<f64, N> {
        &self.centre
    }

    /// The radius.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// The same ball moved to `centre` (for obstacles that move); `centre` must be finite.
    pub fn moved_to(&self, centre: SVector<f64, N>) -> Result<Self, Error> {
        Self::new(centre, self.radius)
    }
}

impl<const N: usize> SafetyFunction<N> for Ball<N> {
    #[inline]
    fn evaluate(&self, x: &SVector<f64, N>) -> SafetyValue<N> {
        evaluate_with(x, |x| {
            let (r, gradient) = unit(&(x - self.centre));
            SafetyValue {
                value: r - self.radius,
                gradient,
            }
        })
    }

    #[inline]
    fn value(&self, x: &SVector<f64, N>) -> f64 {
        value_with(x, |x| norm(&(x - self.centre)) - self.radius)
    }

    /// ||x - c|| - r is convex, kink at c included (its gradient there, 0, is a subgradient).
    #[inline]
    fn curvature_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Curvature> {
        curvature_with(centre, radius, || Some(CONVEX))
    }
}
