//! The closed-form value of the diffeomorphic latent-space DS (paper, Sec. "Latent-Space DS"):
//! the obstacle pushed through psi and enclosed, soundly, by a latent circle, and
//! V(y0) = dist(segment [y0, 0], centre) - radius (docs/math.md, "Latent-space DS", "Latent
//! obstacle image", "Latent certificate").

use crate::{
    check_state, Error, Minimiser, MinimiserKind, ValueFunction, ValueInputs, ValueSample,
};
use ds_models::latent::{Bijection, LatentDynamics};
use ds_models::LatentDs;
use geometry::Ball;
use nalgebra::{Matrix2, Vector2};

/// The most boundary samples [`LatentCircle::enclosing_ball`] takes.
pub const MAX_BOUNDARY_SAMPLES: usize = 1 << 16;

/// Settings of the latent obstacle image.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct LatentObstacleSettings {
    /// Samples on the obstacle boundary, 3 to [`MAX_BOUNDARY_SAMPLES`]; more samples shrink
    /// the inflation (proportional to the spacing) at a construction cost linear in them.
    pub boundary_samples: usize,
}

impl Default for LatentObstacleSettings {
    /// 2048 boundary samples, the setting of Fig. "main" (d)-(e).
    fn default() -> Self {
        Self {
            boundary_samples: 2048,
        }
    }
}

impl LatentObstacleSettings {
    /// These settings with [`LatentObstacleSettings::boundary_samples`] set to `boundary_samples`.
    pub fn with_boundary_samples(mut self, boundary_samples: usize) -> Self {
        self.boundary_samples = boundary_samples;
        self
    }
}

/// A latent disc C(y_c, r_y) that contains psi(obstacle) (paper, Sec. "Latent-Space DS";
/// docs/math.md, "Latent obstacle image").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatentCircle {
    /// y_c (latent units).
    pub centre: Vector2<f64>,
    /// r_y: the sample circle's radius plus the inflation (latent units).
    pub radius: f64,
    /// The radius of the minimum enclosing circle of the pushed boundary samples.
    pub sample_radius: f64,
    /// The proven bound on how far psi of a boundary point lies from psi of its nearest sample.
    pub inflation: f64,
}

/// The minimum enclosing circle of 1, 2 or 3 points on its boundary.
fn circle_of(points: &[Vector2<f64>]) -> (Vector2<f64>, f64) {
    match points {
        [a] => (*a, 0.0),
        [a, b] => {
            let c = 0.5 * (a + b);
            (c, (a - c).norm())
        }
        [a, b, c] => {
            let (ab, ac) = (b - a, c - a);
            let d = 2.0 * (ab.x * ac.y - ab.y * ac.x);
            let scale = ab.norm_squared().max(ac.norm_squared());
            if d.abs() <= 1e-14 * scale {
                // Collinear: the circle on the farthest pair.
                let pairs = [(a, b), (a, c), (b, c)];
                let (p, q) = pairs.into_iter().fold((a, b), |best, (p, q)| {
                    if (p - q).norm() > (best.0 - best.1).norm() {
                        (p, q)
                    } else {
                        best
                    }
                });
                return circle_of(&[*p, *q]);
            }
            let (b2, c2) = (ab.norm_squared(), ac.norm_squared());
            let u = Vector2::new(ac.y * b2 - ab.y * c2, ab.x * c2 - ac.x * b2) / d;
            (a + u, u.norm())
        }
        _ => (Vector2::zeros(), 0.0),
    }
}

/// Welzl's minimum enclosing circle (the iterative form, points taken in a fixed pseudo-random
/// order, expected linear time). The returned radius is the largest distance from the centre to
/// a point, so every point is enclosed whatever the rounding.
pub fn minimum_enclosing_circle(points: &[Vector2<f64>]) -> (Vector2<f64>, f64) {
    let mut p: Vec<Vector2<f64>> = points.to_vec();
    // A fixed shuffle (SplitMix64 from seed 0): deterministic, and linear in expectation.
    let mut state: u64 = 0;
    for i in (1..p.len()).rev() {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        p.swap(i, (z % (i as u64 + 1)) as usize);
    }
    let outside = |c: &Vector2<f64>, r: f64, q: &Vector2<f64>| (q - c).norm() > r * (1.0 + 1e-12);
    let Some(first) = p.first() else {
        return (Vector2::zeros(), 0.0);
    };
    let (mut c, mut r) = (*first, 0.0);
    for i in 1..p.len() {
        if !outside(&c, r, &p[i]) {
            continue;
        }
        (c, r) = circle_of(&[p[i]]);
        for j in 0..i {
            if !outside(&c, r, &p[j]) {
                continue;
            }
            (c, r) = circle_of(&[p[i], p[j]]);
            for k in 0..j {
                if outside(&c, r, &p[k]) {
                    (c, r) = circle_of(&[p[i], p[j], p[k]]);
                }
            }
        }
    }
    let r = p.iter().map(|q| (q - c).norm()).fold(0.0, f64::max);
    (c, r)
}

impl LatentCircle {
    /// A latent disc given directly (finite centre, finite radius > 0).
    pub fn new(centre: Vector2<f64>, radius: f64) -> Result<Self, Error> {
        check_state(&centre)?;
        if !radius.is_finite() {
            return Err(Error::NotFinite {
                what: "latent circle radius",
            });
        }
        if radius <= 0.0 {
            return Err(Error::NotPositive {
                what: "latent circle radius",
                value: radius,
            });
        }
        Ok(Self {
            centre,
            radius,
            sample_radius: radius,
            inflation: 0.0,
        })
    }

    /// The sound image of a ball obstacle (docs/math.md, "Latent obstacle image"): n boundary
    /// samples p_i, every boundary point within delta = pi R / n of one; the minimum enclosing
    /// circle of psi(p_i), its radius grown by max_i L_i delta with L_i >= sup ||J_psi|| over the
    /// ball B(p_i, delta) ([`Bijection::jacobian_bound_on_ball`]). The disc then contains
    /// psi(boundary), hence psi(ball) (psi is a homeomorphism and a disc's complement is
    /// connected). Fails when the disc contains the latent origin psi(x*)
    /// ([`Error::AttractorNotClear`]: every rollout would be called unsafe).
    pub fn enclosing_ball(
        psi: &Bijection,
        obstacle: &Ball<2>,
        settings: &LatentObstacleSettings,
    ) -> Result<Self, Error> {
        crate::check_limit(
            "boundary_samples",
            settings.boundary_samples,
            3,
            MAX_BOUNDARY_SAMPLES,
        )?;
        let (c, r) = (*obstacle.centre(), obstacle.radius());
        let n = settings.boundary_samples;
        // Chord to the nearest sample <= arc = pi R / n; the absolute term covers the rounding
        // of the samples themselves.
        let delta = std::f64::consts::PI * r / n as f64 * (1.0 + 1e-12) + 1e-14 * (r + c.norm());
        let mut images = Vec::with_capacity(n);
        let mut inflation: f64 = 0.0;
        let mut rounding: f64 = 0.0;
        for i in 0..n {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            let p = c + r * Vector2::new(a.cos(), a.sin());
            let y = psi.forward(&p);
            let bound = psi.jacobian_bound_on_ball(&p, delta);
            check_state(&y)?;
            if !bound.is_finite() {
                return Err(Error::NotFinite {
                    what: "Jacobian bound of psi on the obstacle boundary",
                });
            }
            inflation = inflation.max(bound * delta);
            rounding = rounding.max(1e-12 * (1.0 + y.norm()));
            images.push(y);
        }
        let (centre, sample_radius) = minimum_enclosing_circle(&images);
        let radius = sample_radius + inflation + rounding;
        let clearance = centre.norm() - radius;
        if clearance.is_nan() {
            return Err(Error::NotFinite {
                what: "latent obstacle circle",
            });
        }
        if clearance <= 0.0 {
            return Err(Error::AttractorNotClear { clearance });
        }
        Ok(Self {
            centre,
            radius,
            sample_radius,
            inflation,
        })
    }

    /// V(y0) = ||t* y0 - y_c|| - r_y with t* = clamp(y_c . y0 / ||y0||^2, 0, 1), the closest point
    /// of the latent segment [y0, 0] to the centre (paper, Sec. "Latent-Space DS"), and its exact
    /// gradient t* (t* y0 - y_c) / ||t* y0 - y_c|| (envelope theorem; it covers the ends: 0 at
    /// t* = 0, (y0 - y_c) / ||y0 - y_c|| at t* = 1; docs/math.md, "Latent certificate"). Exactly
    /// head-on (the segment through the centre) the gradient is t* times ŷ0 rotated +90 degrees
    /// (the rule of "Ties and head-on"). V is lowered by a rounding margin of 1e-12 ||y0||.
    /// Returns (V, grad V, t*, head_on).
    #[inline]
    pub fn value(&self, y0: &Vector2<f64>) -> (f64, Vector2<f64>, f64, bool) {
        let r2 = y0.norm_squared();
        let t = if r2 > 0.0 {
            (self.centre.dot(y0) / r2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let e = t * y0 - self.centre;
        let d = e.norm();
        // The radius covers the rounding of psi on the obstacle's side; this covers it on the
        // start's side (psi(x0), t* y0 and the norm each round relative to ||y0||): V errs
        // unsafe by at most 1e-12 ||y0||, never safe (docs/math.md, "Latent certificate").
        let rounding = 1e-12 * r2.sqrt();
        if d > 0.0 {
            (d - self.radius - rounding, e * (t / d), t, false)
        } else {
            let n = Vector2::new(-y0.y, y0.x) / r2.sqrt();
            (-self.radius - rounding, n * t, t, true)
        }
    }
}

/// The minimiser of the latent segment: where along the rollout the closest approach is.
fn minimiser(dynamics: LatentDynamics, y0: &Vector2<f64>, t: f64, head_on: bool) -> Minimiser {
    let r = y0.norm();
    let kind = if t >= 1.0 {
        MinimiserKind::Start
    } else if t <= 0.0 {
        MinimiserKind::HorizonEnd
    } else {
        MinimiserKind::Interior
    };
    let time = match dynamics {
        LatentDynamics::UnitSpeed { core_radius } => {
            let closest = t * r;
            if closest >= core_radius || core_radius == 0.0 {
                (1.0 - t) * r
            } else if t > 0.0 {
                // Unit speed to the core, then e^{-s / c} inside it.
                let entry = r.min(core_radius);
                (r - entry) + core_radius * (entry / closest).ln()
            } else {
                f64::INFINITY
            }
        }
        LatentDynamics::Exponential { rate } => {
            if t > 0.0 {
                -t.ln() / rate
            } else {
                f64::INFINITY
            }
        }
    };
    Minimiser {
        time,
        kind,
        tie: false,
        head_on,
    }
}

fn horizon(dynamics: LatentDynamics, y0: &Vector2<f64>) -> f64 {
    match dynamics {
        LatentDynamics::UnitSpeed { core_radius: 0.0 } => y0.norm(),
        // The exponential decays (in the core, or everywhere) reach the origin only in the limit.
        LatentDynamics::UnitSpeed { .. } | LatentDynamics::Exponential { .. } => f64::INFINITY,
    }
}

/// The latent certificate in latent coordinates: [`ValueFunction`] of y0 for the latent flow
/// (the segment [y0, 0]), V(y0) = dist(segment, y_c) - r_y. The horizon is exact, ||y0||, for
/// the unit-speed decay without a core (infinite with a core or for the exponential decay,
/// whose path is the same segment).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatentCertificate {
    /// The latent disc.
    pub circle: LatentCircle,
    /// The latent flow (only the minimiser's time depends on it).
    pub dynamics: LatentDynamics,
}

impl ValueFunction<2> for LatentCertificate {
    fn evaluate(&self, y: &Vector2<f64>) -> Result<ValueSample<2>, Error> {
        check_state(y)?;
        let (value, gradient, t, head_on) = self.circle.value(y);
        Ok(ValueSample {
            value,
            gradient,
            minimiser: minimiser(self.dynamics, y, t, head_on),
            horizon: horizon(self.dynamics, y),
        })
    }
}

/// V(x) = V_latent(psi(x)) in task space, grad V = J_psi(x)^T grad V_latent (docs/math.md,
/// "Latent certificate"): V >= 0 implies the task-space rollout of the [`LatentDs`] never
/// enters the ball (the latent segment misses the disc, which contains psi(ball)). The filter
/// of Eq. (qp-safety) runs on this V in task space (docs/math.md, "Latent filter"). Does not
/// allocate.
///
/// # Examples
/// ```
/// use ds_models::latent::{BijectionParameters, CouplingParameters, LatentDsParameters, LatentDynamics};
/// use ds_models::LatentDs;
/// use geometry::Ball;
/// use nalgebra::Vector2;
/// use reach_value::{LatentObstacleSettings, LatentValue, ValueFunction};
///
/// let layer = CouplingParameters { rotation: 0.3, updates: 1, frequencies: vec![2.0], phases: vec![0.5], weights: vec![0.05], slope: 0.1 };
/// let ds = LatentDs::new(LatentDsParameters {
///     bijection: BijectionParameters { attractor: vec![0.0, 0.0], scale: 1.0, layers: vec![layer], latent_scales: vec![1.0, 1.0] },
///     dynamics: LatentDynamics::UnitSpeed { core_radius: 0.0 },
/// })?;
/// let obstacle = Ball::new(Vector2::new(1.0, 0.0), 0.2)?;
/// let v = LatentValue::new(ds, obstacle, &LatentObstacleSettings::default())?;
/// // Behind the obstacle the path to x* runs through it; beside x* it does not.
/// assert!(v.evaluate(&Vector2::new(2.0, 0.1))?.value < 0.0);
/// assert!(v.evaluate(&Vector2::new(-0.5, 0.5))?.value > 0.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug)]
pub struct LatentValue {
    ds: LatentDs,
    obstacle: Ball<2>,
    certificate: LatentCertificate,
}

impl LatentValue {
    /// The latent value of `ds` for a ball obstacle, its latent disc from
    /// [`LatentCircle::enclosing_ball`].
    pub fn new(
        ds: LatentDs,
        obstacle: Ball<2>,
        settings: &LatentObstacleSettings,
    ) -> Result<Self, Error> {
        let circle = LatentCircle::enclosing_ball(ds.bijection(), &obstacle, settings)?;
        let dynamics = ds.dynamics();
        Ok(Self {
            ds,
            obstacle,
            certificate: LatentCertificate { circle, dynamics },
        })
    }

    /// The latent certificate (latent coordinates).
    pub fn certificate(&self) -> &LatentCertificate {
        &self.certificate
    }

    /// psi(x), J_psi(x) and the latent sample at psi(x).
    pub fn evaluate_latent(
        &self,
        x: &Vector2<f64>,
    ) -> Result<(Vector2<f64>, Matrix2<f64>, ValueSample<2>), Error> {
        check_state(x)?;
        let (y, j) = self.ds.bijection().forward_with_jacobian(x);
        if !(ds_models::all_finite(&y) && ds_models::all_finite(&j)) {
            return Err(Error::NotFinite {
                what: "psi(x) or its Jacobian",
            });
        }
        Ok((y, j, self.certificate.evaluate(&y)?))
    }
}

impl ValueFunction<2> for LatentValue {
    fn evaluate(&self, x: &Vector2<f64>) -> Result<ValueSample<2>, Error> {
        let (_, j, latent) = self.evaluate_latent(x)?;
        let gradient = j.transpose() * latent.gradient;
        if !ds_models::all_finite(&gradient) {
            return Err(Error::NotFinite {
                what: "gradient of the latent value",
            });
        }
        Ok(ValueSample { gradient, ..latent })
    }
}

impl ValueInputs<2> for LatentValue {
    type Ds = LatentDs;
    type Safety = Ball<2>;
    fn ds(&self) -> &LatentDs {
        &self.ds
    }
    fn safety(&self) -> &Ball<2> {
        &self.obstacle
    }
}
