//! A safety function of the end-effector position, read on the goal chart of an SE(3) policy
//! (the paper's Sec. "SE(3) Reachability": d_k = ||p(tau_k) - c|| - r; docs/math.md,
//! "End-effector position on the goal chart").

use crate::Error;
use geometry::{Curvature, SafetyFunction, SafetyValue};
use nalgebra::{Isometry3, Vector6};

/// h(x_hat) = h_3(p(x_hat)) on the goal chart x_hat = Log(H_o^-1 H) (translation first), with
/// p(x_hat) = t_o + R_o J_l(phi) rho the end-effector position of H_o Exp(x_hat)
/// (`se3::chart_position`) and h_3 any safety function of a position in the base frame (a
/// `geometry::Ball` for the paper's sphere). grad h = (dp / dx_hat)^T grad h_3 (exact).
///
/// Bounds over a chart ball B(c, r), from the proven bounds of docs/math.md ("End-effector
/// position on the goal chart"), with m = ||rho_c|| + r:
/// - p(B(c, r)) lies in the ball of radius L r around p(c), L = sqrt(1 + m^2 / 4), so
///   `lower_bound_on_ball(c, r)` is h_3's bound over that ball;
/// - where h_3 has curvature bounds (G, c_3) on that ball, h has gradient bound G L and concavity
///   G M + c_3 L^2, M = (m / 2 + sqrt(m^2 / 4 + 1)) / 2 the second-derivative bound of p
///   (Taylor: p(z) - p(y) = Dp(y)(z - y) + R, ||R|| <= M ||z - y||^2 / 2); `None` otherwise.
///
/// The shape can be moved between control ticks ([`ChartSafety::set_shape`],
/// [`ChartSafety::shape_mut`]) with no other work: the goal's rotation and translation are all
/// the chart adds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChartSafety<S> {
    goal: Isometry3<f64>,
    shape: S,
}

/// Relative slack on the image ball's radius, and absolute slack per unit of the position's
/// magnitude, for the rounding of p(c).
const RADIUS_ROUNDING: f64 = 1e-12;
const POSITION_ROUNDING: f64 = 1e-14;

impl<S> ChartSafety<S> {
    /// The chart safety function of `shape` (in base-frame positions, metres) around the goal
    /// pose `goal` (H_o); [`Error::NotFinite`] for a goal with a NaN or infinite entry.
    pub fn new(goal: Isometry3<f64>, shape: S) -> Result<Self, Error> {
        let finite = goal.translation.vector.iter().all(|v| v.is_finite())
            && goal
                .rotation
                .quaternion()
                .coords
                .iter()
                .all(|v| v.is_finite());
        if !finite {
            return Err(Error::NotFinite { what: "goal pose" });
        }
        Ok(Self { goal, shape })
    }

    /// H_o.
    pub fn goal(&self) -> &Isometry3<f64> {
        &self.goal
    }

    /// The position-space safety function h_3.
    pub fn shape(&self) -> &S {
        &self.shape
    }

    /// h_3, to move it in place (a moving obstacle; a value function built on this safety
    /// function re-checks Assumption 3 only through its own `set_safety`).
    pub fn shape_mut(&mut self) -> &mut S {
        &mut self.shape
    }

    /// Replaces h_3 (e.g. a `geometry::Ball` moved to the obstacle's measured centre).
    pub fn set_shape(&mut self, shape: S) {
        self.shape = shape;
    }

    /// The same chart with another shape (for `set_safety` of a value function, which re-checks
    /// Assumption 3).
    pub fn with_shape(&self, shape: S) -> Self {
        Self {
            goal: self.goal,
            shape,
        }
    }

    /// The base-frame twist (p_dot, w) the robot takes for a chart velocity `x_hat_dot` at
    /// `x_hat` (e.g. a filter's command f + u on this chart): `se3::GoalChart::base_twist` of the
    /// goal. Its linear part is the end-effector velocity dp/dx_hat x_hat_dot, the motion of the
    /// point this safety function measures. [`Error::NotFinite`] for a non-finite input.
    pub fn base_twist(
        &self,
        x_hat: &Vector6<f64>,
        x_hat_dot: &Vector6<f64>,
    ) -> Result<se3::BaseTwist, Error> {
        let chart = se3::GoalChart::new(self.goal).map_err(chart_error)?;
        chart.base_twist(x_hat, x_hat_dot).map_err(chart_error)
    }

    /// The image ball of the chart ball B(centre, radius): its centre p(centre), its radius L r
    /// (with rounding slack) and the translation reach m = ||rho_c|| + r.
    #[inline]
    fn image_ball(
        &self,
        centre: &Vector6<f64>,
        radius: f64,
    ) -> Option<(nalgebra::Vector3<f64>, f64, f64)> {
        if !(radius >= 0.0 && radius.is_finite() && centre.iter().all(|v| v.is_finite())) {
            return None;
        }
        let reach = se3::translation_reach(centre, radius);
        let p = se3::chart_position(&self.goal, centre);
        let slack =
            POSITION_ROUNDING * (1.0 + p.norm() + self.goal.translation.vector.norm() + reach);
        let image = se3::position_lipschitz(reach) * radius * (1.0 + RADIUS_ROUNDING) + slack;
        Some((p, image, reach))
    }
}

fn chart_error(e: se3::Error) -> Error {
    match e {
        se3::Error::NotFinite { what } => Error::NotFinite { what },
        _ => Error::NotFinite {
            what: "goal chart input",
        },
    }
}

impl<S: SafetyFunction<3>> SafetyFunction<6> for ChartSafety<S> {
    #[inline]
    fn evaluate(&self, x: &Vector6<f64>) -> SafetyValue<6> {
        let (p, j) = se3::chart_position_and_jacobian(&self.goal, x);
        let s = self.shape.evaluate(&p);
        SafetyValue {
            value: s.value,
            gradient: j.transpose() * s.gradient,
        }
    }

    #[inline]
    fn value(&self, x: &Vector6<f64>) -> f64 {
        self.shape.value(&se3::chart_position(&self.goal, x))
    }

    /// h_3's bound over the ball of radius L r around p(c) (see the type's docs); NaN for a
    /// non-finite centre or a negative or non-finite radius.
    fn lower_bound_on_ball(&self, centre: &Vector6<f64>, radius: f64) -> f64 {
        match self.image_ball(centre, radius) {
            Some((p, image, _)) => {
                let b = self.shape.lower_bound_on_ball(&p, image);
                if b.is_finite() {
                    b
                } else {
                    f64::NAN
                }
            }
            None => f64::NAN,
        }
    }

    /// Gradient bound G L and concavity G M + c_3 L^2 from h_3's bounds on the image ball (see
    /// the type's docs); `None` where h_3 has none.
    fn curvature_on_ball(&self, centre: &Vector6<f64>, radius: f64) -> Option<Curvature> {
        let (p, image, reach) = self.image_ball(centre, radius)?;
        let c = self.shape.curvature_on_ball(&p, image)?;
        let l = se3::position_lipschitz(reach);
        let m = se3::position_second_derivative_bound(reach);
        let out = Curvature {
            gradient: c.gradient * l,
            concavity: c.gradient * m + c.concavity * l * l,
        };
        (out.gradient.is_finite() && out.concavity.is_finite()).then_some(out)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use geometry::Ball;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use rand::{rngs::SmallRng, Rng, SeedableRng};

    fn chart(rng: &mut SmallRng) -> ChartSafety<Ball<3>> {
        let goal = Isometry3::from_parts(
            Translation3::new(0.5, -0.1, 0.4),
            UnitQuaternion::from_euler_angles(3.0, 0.2, -0.5),
        );
        let centre = Vector3::new(
            rng.random_range(0.0..1.0),
            rng.random_range(-0.5..0.5),
            rng.random_range(0.0..0.8),
        );
        ChartSafety::new(goal, Ball::new(centre, 0.05).unwrap()).unwrap()
    }

    fn point(rng: &mut SmallRng) -> Vector6<f64> {
        Vector6::from_fn(|k, _| {
            if k < 3 {
                rng.random_range(-0.5..0.5)
            } else {
                rng.random_range(-1.5..1.5)
            }
        })
    }

    #[test]
    fn gradient_matches_central_differences() {
        let mut rng = SmallRng::seed_from_u64(31);
        for _ in 0..500 {
            let h = chart(&mut rng);
            let x = point(&mut rng);
            let s = h.evaluate(&x);
            assert_eq!(s.value, h.value(&x));
            let step = 1e-6;
            for c in 0..6 {
                let mut e = Vector6::zeros();
                e[c] = step;
                let fd = (h.value(&(x + e)) - h.value(&(x - e))) / (2.0 * step);
                assert!(
                    (fd - s.gradient[c]).abs() < 1e-7,
                    "{c}: {fd} vs {}",
                    s.gradient[c]
                );
            }
        }
    }

    /// The twist's linear part is the end-effector velocity Dp x_hat_dot (the position Jacobian and
    /// the chart's twist map agree), and the angular part has the norm of the rotation rate.
    #[test]
    fn base_twist_moves_the_measured_point() {
        let mut rng = SmallRng::seed_from_u64(33);
        for _ in 0..500 {
            let h = chart(&mut rng);
            let x = point(&mut rng);
            let v = point(&mut rng);
            let twist = h.base_twist(&x, &v).unwrap();
            let (_, dp) = se3::chart_position_and_jacobian(h.goal(), &x);
            assert!((twist.linear - dp * v).norm() < 1e-12 * (1.0 + v.norm()));
            // Against the differentiated pose path H_o Exp(x + t v).
            let t = 1e-6;
            let pose = |s: f64| h.goal() * se3::exp(&(x + v * s));
            let dq = pose(t).rotation * pose(-t).rotation.inverse();
            let w = dq.scaled_axis() / (2.0 * t);
            assert!((twist.angular - w).norm() < 1e-6 * (1.0 + v.norm()));
        }
        let h = chart(&mut rng);
        assert!(matches!(
            h.base_twist(&Vector6::zeros(), &Vector6::repeat(f64::NAN)),
            Err(Error::NotFinite { .. })
        ));
    }

    /// The ball bound is never above h at sampled points of random chart balls, and the
    /// curvature bounds hold on sampled pairs (gradient norm, weak-convexity inequality).
    #[test]
    fn ball_and_curvature_bounds_hold() {
        let mut rng = SmallRng::seed_from_u64(32);
        let mut closest = f64::INFINITY;
        for _ in 0..2_000 {
            let h = chart(&mut rng);
            let c = point(&mut rng);
            let r = rng.random_range(0.0..0.6);
            let bound = h.lower_bound_on_ball(&c, r);
            let curvature = h.curvature_on_ball(&c, r).unwrap();
            let inside = |rng: &mut SmallRng| loop {
                let v = Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0));
                if v.norm() <= 1.0 {
                    return c + v * r;
                }
            };
            for _ in 0..50 {
                let (y, z) = (inside(&mut rng), inside(&mut rng));
                let sy = h.evaluate(&y);
                let hz = h.value(&z);
                assert!(bound <= hz + 1e-12, "ball bound {bound} > {hz}");
                closest = closest.min(hz - bound);
                assert!(sy.gradient.norm() <= curvature.gradient + 1e-12);
                let d = z - y;
                let taylor =
                    sy.value + sy.gradient.dot(&d) - 0.5 * curvature.concavity * d.norm_squared();
                assert!(taylor <= hz + 1e-12, "concavity: {taylor} > {hz}");
            }
        }
        assert!(closest < 0.05, "the ball bound is never close: {closest}");
        // Bad balls and a non-finite goal.
        let h = chart(&mut rng);
        assert!(h.lower_bound_on_ball(&Vector6::zeros(), -1.0).is_nan());
        assert!(h
            .lower_bound_on_ball(&Vector6::repeat(f64::NAN), 0.1)
            .is_nan());
        assert!(h
            .curvature_on_ball(&Vector6::zeros(), f64::INFINITY)
            .is_none());
        let bad = Isometry3::from_parts(
            Translation3::new(f64::NAN, 0.0, 0.0),
            UnitQuaternion::identity(),
        );
        assert!(matches!(
            ChartSafety::new(bad, *h.shape()),
            Err(Error::NotFinite { .. })
        ));
    }
}
