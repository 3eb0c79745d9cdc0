//! 2-D star-shaped obstacles with a boundary radius r(phi) around a centre.

use crate::finite::{
    bound_with, check_coordinate, check_point, check_positive, curvature_with, evaluate_with, norm,
    unit, value_with,
};
use crate::{Curvature, Error, SafetyFunction, SafetyValue};
#[cfg(feature = "dim2")]
use crate::{Outline, MAX_OUTLINE_VERTICES};
use nalgebra::{SVector, Vector2};

/// The "flower" radius profile r(phi) = mean + amplitude cos(lobes (phi - orientation)), the
/// star obstacle of the paper's head-on figure and of the reference modulation library.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Flower {
    /// r0: mean radius (length unit of the state).
    pub mean_radius: f64,
    /// a: amplitude of the lobes (length unit); `|a| < r0` keeps r(phi) > 0.
    pub amplitude: f64,
    /// k: number of lobes.
    pub lobes: u32,
    /// Rotation of the profile (radians, counter-clockwise).
    pub orientation: f64,
}

impl Flower {
    /// r(phi).
    #[inline]
    pub fn radius(&self, phi: f64) -> f64 {
        self.mean_radius + self.amplitude * (f64::from(self.lobes) * (phi - self.orientation)).cos()
    }

    /// dr/dphi.
    #[inline]
    pub fn radius_derivative(&self, phi: f64) -> f64 {
        let k = f64::from(self.lobes);
        -self.amplitude * k * (k * (phi - self.orientation)).sin()
    }

    /// max over phi of r(phi).
    pub fn max_radius(&self) -> f64 {
        self.mean_radius + self.amplitude.abs()
    }

    /// max over phi of |dr/dphi| = |a| k.
    pub fn max_slope(&self) -> f64 {
        self.amplitude.abs() * f64::from(self.lobes)
    }

    /// max over phi of |d^2 r/dphi^2| = |a| k^2.
    pub fn max_bend(&self) -> f64 {
        self.amplitude.abs() * f64::from(self.lobes).powi(2)
    }

    /// min over phi of r(phi).
    pub fn min_radius(&self) -> f64 {
        if self.lobes == 0 {
            self.mean_radius + self.amplitude
        } else {
            self.mean_radius - self.amplitude.abs()
        }
    }
}

/// A 2-D star-shaped obstacle {x : ||x - c|| <= r(phi)}, phi the polar angle of x - c.
///
/// Its safety function is the *radial margin* h(x) = ||x - c|| - r(phi): zero exactly on the
/// boundary, negative inside, equal to Gamma(x) - 1 outside (the paper's h = Gamma - 1 for the star
/// of Fig. "saddle"). It is not a Euclidean distance (its gradient is not unit length), so
/// [`SafetyFunction::lower_bound_on_ball`] is overridden with a bound that holds for it. For the
/// exact signed distance to a polygonal approximation of the same boundary use
/// [`StarShape::outline`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StarShape {
    centre: Vector2<f64>,
    profile: Flower,
}

impl StarShape {
    /// A flower-shaped star obstacle; its radius must stay positive for every angle, and its
    /// centre, mean radius and amplitude lie within [`MAX_COORDINATE`](crate::MAX_COORDINATE).
    pub fn flower(centre: Vector2<f64>, profile: Flower) -> Result<Self, Error> {
        check_point("star centre", &centre)?;
        check_positive("star mean radius", profile.mean_radius)?;
        check_coordinate("star amplitude", profile.amplitude)?;
        if !profile.orientation.is_finite() {
            return Err(Error::NotFinite {
                what: "star orientation",
            });
        }
        if profile.min_radius() <= 0.0 {
            return Err(Error::RadiusNotPositive {
                min_radius: profile.min_radius(),
            });
        }
        Ok(Self { centre, profile })
    }

    /// The centre (also the default reference point of modulation).
    pub fn centre(&self) -> &Vector2<f64> {
        &self.centre
    }

    /// The radius profile.
    pub fn profile(&self) -> &Flower {
        &self.profile
    }

    /// The boundary point at polar angle `phi`.
    pub fn boundary_point(&self, phi: f64) -> Vector2<f64> {
        self.centre + self.profile.radius(phi) * Vector2::new(phi.cos(), phi.sin())
    }

    /// The outward unit normal of the boundary at polar angle `phi`: proportional to
    /// r(phi) e_rho - r'(phi) e_phi.
    pub fn boundary_normal(&self, phi: f64) -> Vector2<f64> {
        let (s, c) = phi.sin_cos();
        let e_rho = Vector2::new(c, s);
        let e_phi = Vector2::new(-s, c);
        let n = self.profile.radius(phi) * e_rho - self.profile.radius_derivative(phi) * e_phi;
        unit(&n).1
    }

    /// A counter-clockwise polygon through `vertices` boundary points at equal angles, with the
    /// exact signed distance of [`Outline`]; `vertices` is at most [`MAX_OUTLINE_VERTICES`]
    /// ([`Error::TooMany`], checked before anything is allocated). Feature `dim2`.
    #[cfg(feature = "dim2")]
    pub fn outline(&self, vertices: usize) -> Result<Outline, Error> {
        if vertices > MAX_OUTLINE_VERTICES {
            return Err(Error::TooMany {
                what: "star outline",
                items: "vertices",
                limit: MAX_OUTLINE_VERTICES,
                found: vertices,
            });
        }
        let points: Vec<Vector2<f64>> = (0..vertices)
            .map(|i| self.boundary_point(std::f64::consts::TAU * i as f64 / vertices as f64))
            .collect();
        Outline::new(&points)
    }

    /// Polar coordinates (rho, phi) of x around the centre.
    #[inline]
    pub(crate) fn polar(&self, x: &Vector2<f64>) -> (f64, f64) {
        let d = x - self.centre;
        (norm(&d), d.y.atan2(d.x))
    }
}

impl SafetyFunction<2> for StarShape {
    #[inline]
    fn evaluate(&self, x: &SVector<f64, 2>) -> SafetyValue<2> {
        evaluate_with(x, |x| {
            let (rho, phi) = self.polar(x);
            let value = rho - self.profile.radius(phi);
            if rho == 0.0 {
                return SafetyValue {
                    value,
                    gradient: Vector2::zeros(),
                };
            }
            let (s, c) = phi.sin_cos();
            let e_rho = Vector2::new(c, s);
            let e_phi = Vector2::new(-s, c);
            SafetyValue {
                value,
                gradient: e_rho - (self.profile.radius_derivative(phi) / rho) * e_phi,
            }
        })
    }

    /// Equal to `evaluate(x).value`: so where grad h overflows (|r'(phi)| / rho above f64::MAX,
    /// within |a| k / f64::MAX of the centre) h is NaN here too.
    fn value(&self, x: &SVector<f64, 2>) -> f64 {
        value_with(x, |x| {
            let (rho, phi) = self.polar(x);
            // Only where |a| k / rho may overflow is the gradient needed to decide.
            if rho > 0.0 && self.profile.max_slope() > rho * 1e300 {
                return self.evaluate(x).value;
            }
            rho - self.profile.radius(phi)
        })
    }

    /// On a ball that does not contain the star's centre, rho >= rho_c - radius and the polar
    /// angle stays within asin(radius / rho_c) of phi_c, where r(phi) <= r(phi_c) + |a| k dphi; on
    /// one that does, rho >= 0 and r(phi) <= r_max. NaN propagates.
    fn lower_bound_on_ball(&self, centre: &SVector<f64, 2>, radius: f64) -> f64 {
        bound_with(centre, radius, || {
            let (rho_c, phi_c) = self.polar(centre);
            let max_radius = self.profile.max_radius();
            if rho_c <= radius {
                return -max_radius;
            }
            let spread = (radius / rho_c).asin();
            let reach =
                (self.profile.radius(phi_c) + self.profile.max_slope() * spread).min(max_radius);
            rho_c - radius - reach
        })
    }

    /// Away from the centre (rho >= rho_min > 0 on the ball) h = rho - r(phi) is C^2:
    /// ||grad h|| <= sqrt(1 + (|a| k / rho_min)^2), and with ||Hess rho|| = 1 / rho,
    /// ||grad phi|| = 1 / rho, ||Hess phi|| = 1 / rho^2,
    /// ||Hess h|| <= 1 / rho_min + (|a| k^2 + |a| k) / rho_min^2, which bounds its concavity.
    fn curvature_on_ball(&self, centre: &SVector<f64, 2>, radius: f64) -> Option<Curvature> {
        curvature_with(centre, radius, || {
            let rho_min = norm(&(centre - self.centre)) - radius;
            if rho_min <= 0.0 {
                return None;
            }
            let slope = self.profile.max_slope();
            let bend = self.profile.max_bend();
            Some(Curvature {
                gradient: (1.0 + (slope / rho_min).powi(2)).sqrt(),
                concavity: 1.0 / rho_min + (bend + slope) / (rho_min * rho_min),
            })
        })
    }
}
