//! The obstacles of a scene: balls, oriented boxes and flower stars of `geometry`, one type for
//! the value functions, the geometric filters and modulation.

use crate::Error;
use geometry::{
    Ball, Cuboid, Curvature, Flower, ModulationGeometry, SafetyFunction, SafetyValue, StarShape,
};
use nalgebra::{Matrix2, SVector, Vector2};

/// An oriented box in the plane, with what modulation needs besides its signed distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxObstacle {
    cuboid: Cuboid<2>,
    centre: Vector2<f64>,
    half_extents: Vector2<f64>,
    /// Counter-clockwise rotation of the box axes (radians).
    angle: f64,
}

impl BoxObstacle {
    /// A box with `half_extents` (length unit) along its axes, rotated by `angle` (radians,
    /// counter-clockwise) about `centre`.
    pub fn new(
        centre: Vector2<f64>,
        half_extents: Vector2<f64>,
        angle: f64,
    ) -> Result<Self, Error> {
        if !angle.is_finite() {
            return Err(Error::NotFinite { what: "box angle" });
        }
        let (s, c) = angle.sin_cos();
        let cuboid = Cuboid::new(centre, half_extents, Matrix2::new(c, -s, s, c))?;
        Ok(Self {
            cuboid,
            centre,
            half_extents,
            angle,
        })
    }

    /// The centre.
    pub fn centre(&self) -> &Vector2<f64> {
        &self.centre
    }

    /// The half extents along the box axes.
    pub fn half_extents(&self) -> &Vector2<f64> {
        &self.half_extents
    }

    /// The rotation of the box axes (radians).
    pub fn angle(&self) -> f64 {
        self.angle
    }

    /// x - c in the box frame.
    fn local(&self, x: &Vector2<f64>) -> Vector2<f64> {
        let (s, c) = self.angle.sin_cos();
        let d = x - self.centre;
        Vector2::new(c * d.x + s * d.y, -s * d.x + c * d.y)
    }

    /// A box-frame vector in the world frame.
    fn world(&self, v: &Vector2<f64>) -> Vector2<f64> {
        let (s, c) = self.angle.sin_cos();
        Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y)
    }

    /// The face the ray from the centre through x leaves by (0: the x faces, 1: the y faces), and
    /// the boundary radius R along that ray for a local point `u` at distance `rho` > 0: R =
    /// rho min_i (half_i / |u_i|).
    fn ray(&self, u: &Vector2<f64>, rho: f64) -> (usize, f64) {
        let along = |i: usize| {
            if u[i] == 0.0 {
                f64::INFINITY
            } else {
                self.half_extents[i] * rho / u[i].abs()
            }
        };
        let (rx, ry) = (along(0), along(1));
        if rx <= ry {
            (0, rx)
        } else {
            (1, ry)
        }
    }
}

/// One obstacle of a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Obstacle {
    /// A disc: h is the signed distance.
    Ball(Ball<2>),
    /// An oriented box: h is the signed distance.
    Box(BoxObstacle),
    /// A flower star r(phi) = r0 + a cos(k (phi - phi0)): h is the radial margin
    /// ||x - c|| - r(phi) (`geometry::StarShape`).
    Star(StarShape),
}

impl Obstacle {
    /// The centre (the reference point of modulation).
    pub fn centre(&self) -> Vector2<f64> {
        match self {
            Obstacle::Ball(b) => *b.centre(),
            Obstacle::Box(b) => b.centre,
            Obstacle::Star(s) => *s.centre(),
        }
    }

    /// The radius of the smallest disc about the centre that contains the obstacle (length unit).
    pub fn outer_radius(&self) -> f64 {
        match self {
            Obstacle::Ball(b) => b.radius(),
            Obstacle::Box(b) => b.half_extents.norm(),
            Obstacle::Star(s) => s.profile().max_radius(),
        }
    }

    /// The same obstacle with its centre at `centre`.
    pub fn moved_to(&self, centre: Vector2<f64>) -> Result<Self, Error> {
        Ok(match self {
            Obstacle::Ball(b) => Obstacle::Ball(b.moved_to(centre)?),
            Obstacle::Box(b) => Obstacle::Box(BoxObstacle::new(centre, b.half_extents, b.angle)?),
            Obstacle::Star(s) => Obstacle::Star(StarShape::flower(centre, *s.profile())?),
        })
    }

    /// A flower star (a convenience over `StarShape::flower`).
    pub fn star(centre: Vector2<f64>, profile: Flower) -> Result<Self, Error> {
        Ok(Obstacle::Star(StarShape::flower(centre, profile)?))
    }

    /// Which kind of shape, as a word.
    pub fn kind(&self) -> &'static str {
        match self {
            Obstacle::Ball(_) => "ball",
            Obstacle::Box(_) => "box",
            Obstacle::Star(_) => "star",
        }
    }
}

impl SafetyFunction<2> for Obstacle {
    fn evaluate(&self, x: &SVector<f64, 2>) -> SafetyValue<2> {
        match self {
            Obstacle::Ball(b) => b.evaluate(x),
            Obstacle::Box(b) => b.cuboid.evaluate(x),
            Obstacle::Star(s) => s.evaluate(x),
        }
    }
    fn value(&self, x: &SVector<f64, 2>) -> f64 {
        match self {
            Obstacle::Ball(b) => b.value(x),
            Obstacle::Box(b) => b.cuboid.value(x),
            Obstacle::Star(s) => s.value(x),
        }
    }
    fn lower_bound_on_ball(&self, centre: &SVector<f64, 2>, radius: f64) -> f64 {
        match self {
            Obstacle::Ball(b) => b.lower_bound_on_ball(centre, radius),
            Obstacle::Box(b) => b.cuboid.lower_bound_on_ball(centre, radius),
            Obstacle::Star(s) => s.lower_bound_on_ball(centre, radius),
        }
    }
    fn curvature_on_ball(&self, centre: &SVector<f64, 2>, radius: f64) -> Option<Curvature> {
        match self {
            Obstacle::Ball(b) => b.curvature_on_ball(centre, radius),
            Obstacle::Box(b) => b.cuboid.curvature_on_ball(centre, radius),
            Obstacle::Star(s) => s.curvature_on_ball(centre, radius),
        }
    }
}

/// The box's modulation geometry, in the convention `geometry` uses for balls and stars
/// (docs/math.md, "Modulation"): with rho = ||x - c|| and R the boundary radius along the ray
/// from the centre through x, Gamma = 1 + (rho - R) outside and rho / R inside; the normal is the
/// outward normal of the face that ray leaves by; the reference point is the centre. Non-finite
/// states give NaN, as everywhere in `geometry`.
impl ModulationGeometry<2> for BoxObstacle {
    fn gamma(&self, x: &Vector2<f64>) -> f64 {
        if !(x.x.is_finite() && x.y.is_finite()) {
            return f64::NAN;
        }
        let u = self.local(x);
        let rho = u.norm();
        if rho == 0.0 {
            return 0.0;
        }
        let (_, boundary) = self.ray(&u, rho);
        let gamma = if rho >= boundary {
            1.0 + (rho - boundary)
        } else {
            rho / boundary
        };
        if gamma.is_finite() {
            gamma
        } else {
            f64::NAN
        }
    }
    fn normal(&self, x: &Vector2<f64>) -> Vector2<f64> {
        if !(x.x.is_finite() && x.y.is_finite()) {
            return Vector2::repeat(f64::NAN);
        }
        let u = self.local(x);
        let rho = u.norm();
        if !rho.is_finite() {
            return Vector2::repeat(f64::NAN);
        }
        // At the centre, the +x face (the angle 0, as the star does).
        let (face, sign) = if rho == 0.0 {
            (0, 1.0)
        } else {
            let (face, _) = self.ray(&u, rho);
            (face, u[face].signum())
        };
        let mut n = Vector2::zeros();
        n[face] = sign;
        self.world(&n)
    }
    fn reference_point(&self) -> Vector2<f64> {
        self.centre
    }
}

impl ModulationGeometry<2> for Obstacle {
    fn gamma(&self, x: &Vector2<f64>) -> f64 {
        match self {
            Obstacle::Ball(b) => b.gamma(x),
            Obstacle::Box(b) => b.gamma(x),
            Obstacle::Star(s) => s.gamma(x),
        }
    }
    fn normal(&self, x: &Vector2<f64>) -> Vector2<f64> {
        match self {
            Obstacle::Ball(b) => b.normal(x),
            Obstacle::Box(b) => b.normal(x),
            Obstacle::Star(s) => s.normal(x),
        }
    }
    fn reference_point(&self) -> Vector2<f64> {
        self.centre()
    }
    fn reference_direction(&self, x: &Vector2<f64>) -> Vector2<f64> {
        match self {
            Obstacle::Ball(b) => b.reference_direction(x),
            Obstacle::Box(b) => b.reference_direction(x),
            Obstacle::Star(s) => s.reference_direction(x),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// The box's Gamma - 1 is the radial margin: 0 on the boundary, equal to h on the axes
    /// outside, and its normal is the face normal.
    #[test]
    fn box_gamma_is_the_radial_margin_and_the_normal_the_face_normal() {
        let angle = 0.4;
        let b = BoxObstacle::new(Vector2::new(1.0, -2.0), Vector2::new(0.5, 0.2), angle).unwrap();
        let axis = b.world(&Vector2::new(1.0, 0.0));
        let up = b.world(&Vector2::new(0.0, 1.0));
        // On the +x face's centre and beyond it along the axis: Gamma - 1 = h.
        for d in [0.5, 0.7, 2.0] {
            let x = b.centre + d * axis;
            let h = b.cuboid.value(&x);
            assert!((b.gamma(&x) - 1.0 - h).abs() < 1e-12, "{d}");
            assert!((b.normal(&x) - axis).norm() < 1e-12);
        }
        // Inside along the short axis: rho / R.
        let x = b.centre - 0.1 * up;
        assert!((b.gamma(&x) - 0.5).abs() < 1e-12);
        assert!((b.normal(&x) + up).norm() < 1e-12);
        // A corner is on the boundary.
        let corner = b.centre + 0.5 * axis + 0.2 * up;
        assert!((b.gamma(&corner) - 1.0).abs() < 1e-12);
        assert!(b.gamma(&Vector2::new(f64::NAN, 0.0)).is_nan());
        assert!(b.normal(&Vector2::new(0.0, f64::INFINITY))[0].is_nan());
        assert_eq!(b.gamma(&b.centre), 0.0);
    }

    #[test]
    fn moving_an_obstacle_keeps_its_shape() {
        let star = Obstacle::star(
            Vector2::new(0.0, 1.0),
            Flower {
                mean_radius: 0.4,
                amplitude: 0.1,
                lobes: 4,
                orientation: 0.3,
            },
        )
        .unwrap();
        let boxed = Obstacle::Box(
            BoxObstacle::new(Vector2::new(0.0, 1.0), Vector2::new(0.3, 0.1), 1.0).unwrap(),
        );
        let ball = Obstacle::Ball(Ball::new(Vector2::new(0.0, 1.0), 0.3).unwrap());
        let shift = Vector2::new(-2.0, 0.5);
        for o in [star, boxed, ball] {
            let moved = o.moved_to(o.centre() + shift).unwrap();
            assert_eq!(moved.outer_radius(), o.outer_radius());
            for p in [
                Vector2::new(0.3, 0.9),
                Vector2::new(-1.0, 2.0),
                Vector2::new(0.1, 1.05),
            ] {
                assert!(
                    (moved.value(&(p + shift)) - o.value(&p)).abs() < 1e-12,
                    "{o:?}"
                );
                assert!(
                    (moved.gamma(&(p + shift)) - o.gamma(&p)).abs() < 1e-12,
                    "{o:?}"
                );
            }
        }
        assert!(matches!(
            ball.moved_to(Vector2::new(f64::NAN, 0.0)),
            Err(Error::Geometry(_))
        ));
    }
}
