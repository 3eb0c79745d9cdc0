//! Safety functions h(x) for dsreach: signed distances to obstacles, negative inside.
//!
//! The paper (Sec. "Methodology", Assumption 3, and Sec. "Analytical DS") scores a state by a
//! safety function h with the failure region {h < 0}; the reachability value
//! V(x) = min over tau of h(phi_tau(x)) (Eq. truncated-value) is built on top of it by the
//! `reach-value` crate. This crate gives h and grad h for the shapes the paper and its follow-ups
//! use, plus what reference-direction modulation (Sec. "Modulation and CBF as DS Safety Filters")
//! needs: Gamma(x), the surface normal and the reference direction.
//!
//! Invariants:
//! - Sign convention: h(x) >= 0 is collision-free, h(x) < 0 is inside an obstacle.
//! - Units: the same length unit as the state (SI metres in the rest of dsreach).
//! - Pure maths: no I/O, no clock, no threads. Evaluation never allocates and never panics.
//! - Constructors validate their input and return a typed [`Error`]; they never panic, and parry
//!   only ever sees input it handles (a non-degenerate point set in a unit-sized frame).
//!
//! # Non-finite values (docs/math.md, "Non-finite values")
//! One rule, shared by every shape and combinator (and by [`ModulationGeometry`]):
//! - at a state with a NaN or infinite entry, h, grad h, Gamma, the normal and the reference
//!   direction are NaN; unions, smooth unions and inflations propagate a member's NaN;
//! - at a finite state the answer is the correct finite signed distance (to rounding), or NaN
//!   where it cannot be computed (an overflow): never a wrong finite value, never an infinity,
//!   never 0 for NaN;
//! - [`SafetyFunction::lower_bound_on_ball`] is NaN for a non-finite centre or a radius that is
//!   negative or not finite, and otherwise never above the minimum of h over the ball;
//!   [`SafetyFunction::curvature_on_ball`] is `None` there.
//!
//! Callers treat a non-finite h as "cannot be certified", never as safe.
//!
//! # Limits
//! - Coordinates, lengths and margins of shapes are at most [`MAX_COORDINATE`] (1e300) in
//!   magnitude ([`Error::TooLarge`]). In that range the crate is exact to rounding at every finite
//!   state, huge or tiny: h is within a small multiple of `f64::EPSILON` times the magnitude of
//!   the coordinates involved (the state's and the shape's) of the true signed distance, so a
//!   state closer to a surface than that may read with either sign. Norms are computed with
//!   scaling, and parry works on each shape in a frame where the shape has unit size (an exact
//!   power-of-two scaling, and a move to its centre when it lies far from the origin), queried
//!   only within 2^40 shape sizes; farther away h is computed from the shape's support function,
//!   with a relative error below 1e-21 (docs/math.md, "Non-finite values").
//! - At a finite state h is NaN only where the distance, or a difference between the state's and
//!   the shape's coordinates, exceeds `f64::MAX` (states within about 1e300 of `±f64::MAX`), and
//!   where grad h overflows: a star's radial margin within |a| k / `f64::MAX` of its centre.
//! - Parry-backed shapes must span at least `f64::MIN_POSITIVE`; edges shorter than 1e-140 of the
//!   shape's extent, triangles with a smaller doubled area relative to the extent squared,
//!   polyhedra thinner than parry's hull resolves, and point clusters whose parry hull leaves
//!   some of them out are rejected ([`Error::TooSmall`], [`Error::Degenerate`]).
//! - Counts are bounded ([`Error::TooMany`], checked before anything is allocated): an
//!   [`Outline`] (and [`StarShape::outline`]) has at most [`MAX_OUTLINE_VERTICES`] vertices (its
//!   validation compares edge pairs), a [`ConvexPolygon`] or [`ConvexPolyhedron`] at most
//!   [`MAX_HULL_POINTS`] points, an [`OrientedMesh`] at most [`MAX_MESH_TRIANGLES`] triangles.
//! - A [`SmoothUnion`]'s sharpness is at least 1 / [`MAX_COORDINATE`], so that its error bound
//!   stays finite.
//!
//! Shapes: [`Ball`] (any dimension), [`StarShape`] (2-D, radius r(phi), e.g. the flower
//! r = r0 + a cos(k phi)), and parry-backed [`ConvexPolygon`], [`ConvexPolyhedron`],
//! [`Cuboid`], [`Capsule`], [`Outline`] (2-D non-convex, exact inside and out) and
//! [`OrientedMesh`] (3-D closed triangle mesh). Combinators: [`Union`] (hard min),
//! [`SmoothUnion`] (softmin with its error bound), [`Inflated`] (a safety margin) and
//! [`Translated`] (a shape moved by an offset, for moving obstacles).
//!
//! Features: `dim2` (parry2d: [`ConvexPolygon`], [`Outline`], [`StarShape::outline`]) and `dim3`
//! (parry3d: [`ConvexPolyhedron`], [`OrientedMesh`]), both default; everything else is ours and
//! needs neither (`default-features = false, features = ["dim3"]` builds without parry2d).
//!
//! # Examples
//! ```
//! use geometry::{Ball, SafetyFunction};
//! use nalgebra::Vector2;
//!
//! let obstacle = Ball::new(Vector2::new(2.0, 0.0), 0.5)?;
//! let s = obstacle.evaluate(&Vector2::new(4.0, 0.0));
//! assert!((s.value - 1.5).abs() < 1e-12);
//! assert!((s.gradient - Vector2::new(1.0, 0.0)).norm() < 1e-12);
//! # Ok::<(), geometry::Error>(())
//! ```

mod ball;
mod error;
mod finite;
mod frame;
mod modulation;
mod parry_shapes;
mod star;
mod translated;
mod union;

pub use ball::Ball;
pub use error::Error;
pub use finite::MAX_COORDINATE;
pub use modulation::ModulationGeometry;
#[cfg(any(feature = "dim2", feature = "dim3"))]
pub use parry_shapes::MAX_HULL_POINTS;
pub use parry_shapes::{Capsule, Cuboid};
#[cfg(feature = "dim2")]
pub use parry_shapes::{ConvexPolygon, Outline, MAX_OUTLINE_VERTICES};
#[cfg(feature = "dim3")]
pub use parry_shapes::{ConvexPolyhedron, OrientedMesh, MAX_MESH_TRIANGLES};
pub use star::{Flower, StarShape};
pub use translated::Translated;
pub use union::{Inflated, SmoothUnion, Union};

use nalgebra::SVector;

/// The value of a safety function at one point: h(x) and grad h(x).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafetyValue<const N: usize> {
    /// h(x): signed distance (or signed margin), negative inside the obstacle.
    pub value: f64,
    /// grad h(x). Zero where h has no gradient and no one-sided choice is natural (the centre of a
    /// ball); callers that need a direction there apply their own documented tie-break.
    pub gradient: SVector<f64, N>,
}

/// Bounds on how h bends over a ball, for the minimum search of the value function (docs/math.md,
/// "Minimum search"): for every y, z in the ball, with g(y) the gradient [`SafetyFunction::evaluate`]
/// returns at y (a subgradient where h has a kink),
///
/// ||g(y)|| <= `gradient` and h(z) >= h(y) + g(y) . (z - y) - (`concavity` / 2) ||z - y||^2.
///
/// A convex h (the signed distance to a convex shape, kinks included) has concavity 0 on every
/// ball; a C^2 h has at most the largest negative eigenvalue of its Hessian there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Curvature {
    /// Upper bound of ||grad h|| on the ball (1 for a signed distance).
    pub gradient: f64,
    /// The weak-convexity constant: h + (concavity / 2) ||x||^2 is convex on the ball
    /// (1 / length unit; 0 for a convex h).
    pub concavity: f64,
}

/// A safety function h: R^N -> R with the failure region {h < 0} (paper, Sec. "Backward
/// Reachability and the Value Function").
///
/// Implementations must be allocation-free and panic-free in [`SafetyFunction::evaluate`].
/// Non-finite values (docs/math.md, "Non-finite values"): at a non-finite state h and grad h are
/// NaN; at a finite state they are finite, or NaN where h cannot be computed, never a wrong finite
/// number or an infinity; callers treat a non-finite h or grad h as "cannot be certified", never
/// as safe. Every implementation in this crate follows the rule (see the crate docs).
pub trait SafetyFunction<const N: usize>: Send + Sync {
    /// h(x) and grad h(x) together.
    fn evaluate(&self, x: &SVector<f64, N>) -> SafetyValue<N>;

    /// h(x) alone. Override when the value is cheaper than the gradient.
    fn value(&self, x: &SVector<f64, N>) -> f64 {
        self.evaluate(x).value
    }

    /// A lower bound of h over the closed ball of `radius` around `centre`.
    ///
    /// This is what Assumption 3 (attractor outside the failure set) and the h_eta cap of the
    /// value function (docs/math.md, "The h_eta cap") need: h_eta = min of h over the eta-ball.
    /// The default `h(centre) - radius` is exact for a signed distance, which is 1-Lipschitz;
    /// shapes whose h is not 1-Lipschitz override it. NaN for a non-finite centre, a radius that is
    /// negative or not finite, or a non-finite bound; never above the minimum of h over the ball.
    fn lower_bound_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> f64 {
        finite::bound_with(centre, radius, || self.value(centre) - radius)
    }

    /// Bounds of grad h and of h's concavity over the closed ball of `radius` around `centre`
    /// (see [`Curvature`]), or `None` where no bound is known (the default), e.g. across a ridge
    /// of the distance to a non-convex shape, where h bends down without limit. `None` is always
    /// sound: the minimum search then falls back to [`SafetyFunction::lower_bound_on_ball`] and
    /// finer intervals (docs/math.md, "Minimum search"). `None` for a non-finite centre or a
    /// radius that is negative or not finite.
    fn curvature_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Curvature> {
        let _ = (centre, radius);
        None
    }
}

impl<const N: usize, T: SafetyFunction<N> + ?Sized> SafetyFunction<N> for &T {
    fn evaluate(&self, x: &SVector<f64, N>) -> SafetyValue<N> {
        (**self).evaluate(x)
    }
    fn value(&self, x: &SVector<f64, N>) -> f64 {
        (**self).value(x)
    }
    fn lower_bound_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> f64 {
        (**self).lower_bound_on_ball(centre, radius)
    }
    fn curvature_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Curvature> {
        (**self).curvature_on_ball(centre, radius)
    }
}

impl<const N: usize, T: SafetyFunction<N> + ?Sized> SafetyFunction<N> for Box<T> {
    fn evaluate(&self, x: &SVector<f64, N>) -> SafetyValue<N> {
        (**self).evaluate(x)
    }
    fn value(&self, x: &SVector<f64, N>) -> f64 {
        (**self).value(x)
    }
    fn lower_bound_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> f64 {
        (**self).lower_bound_on_ball(centre, radius)
    }
    fn curvature_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Curvature> {
        (**self).curvature_on_ball(centre, radius)
    }
}

impl<const N: usize, T: SafetyFunction<N> + ?Sized> SafetyFunction<N> for std::sync::Arc<T> {
    fn evaluate(&self, x: &SVector<f64, N>) -> SafetyValue<N> {
        (**self).evaluate(x)
    }
    fn value(&self, x: &SVector<f64, N>) -> f64 {
        (**self).value(x)
    }
    fn lower_bound_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> f64 {
        (**self).lower_bound_on_ball(centre, radius)
    }
    fn curvature_on_ball(&self, centre: &SVector<f64, N>, radius: f64) -> Option<Curvature> {
        (**self).curvature_on_ball(centre, radius)
    }
}

/// A convex h: unit-Lipschitz, no concavity, on every ball (docs/math.md, "Minimum search").
pub(crate) const CONVEX: Curvature = Curvature {
    gradient: 1.0,
    concavity: 0.0,
};
