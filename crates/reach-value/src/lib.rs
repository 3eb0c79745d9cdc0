//! The reachability value function of a stable DS and its exact gradient.
//!
//! For an autonomous DS x_dot = f(x) and a safety function h (failure set {h < 0}), the paper's
//! value function is V(x) = min over tau in [0, T(x)] of h(phi_tau(x)) (Eq. truncated-value, Sec.
//! "Methodology"): the worst safety margin along the nominal rollout up to the horizon T(x) after
//! which the rollout stays in the eta-ball around the attractor (Assumption 2, Eq. tfin). Its
//! super-level set {V >= 0} is the maximal forward-invariant subset of {h >= 0} (Proposition 1).
//!
//! The minimum over the window is found by a certified search (docs/math.md, "Minimum search"):
//! V is attained on the rollout and no minimum deeper than the documented `value_tolerance` is
//! missed; a search cut short by its limits reports a lower bound ([`MinimiserKind::Bound`]).
//!
//! This crate computes V, grad V and the minimiser tau* for
//! - DS with a closed-form flow: [`ClosedFormValue`] (Sec. "Analytical DS");
//! - any DS: [`RolloutValue`], adaptive Dormand-Prince 5(4) with dense output and the variational
//!   equation dS/dt = J_f S for the gradient (Secs. "Neural ODE", "LPV-DS");
//! - the smooth softmin over a sampled rollout of the SE(3) section: [`SoftminValue`];
//! - the diffeomorphic latent-space DS: [`LatentValue`], closed form in latent coordinates
//!   ([`LatentCertificate`]) on a sound latent image of the obstacle ([`LatentCircle`]; Sec.
//!   "Latent-Space DS");
//! - an SE(3) policy on its goal chart (the paper's Sec. "SE(3) Reachability"): any of the above
//!   with [`ChartSafety`], a position-space obstacle read through the end-effector position
//!   p(x_hat) of the chart, e.g. [`ClosedFormValue`] or [`SoftminValue`] of the LieFlow DS;
//! - several obstacles of one DS on one shared rollout: [`RolloutValues`], each obstacle's V_i
//!   bit for bit its own [`RolloutValue`]'s, at the cost of one integration (docs/math.md, "One
//!   rollout for k obstacles").
//!
//! Following docs/math.md ("Horizon", "The h_eta cap"), the default horizon is the time-consistent Lyapunov-level one
//! ([`HorizonRule::LyapunovLevel`]) with the h_eta cap ([`HorizonCap::EtaBall`]), so V is exactly
//! non-decreasing along the nominal flow; the paper's Eq. (tfin) is [`HorizonRule::PaperTfin`].
//! The gradient is exact, including the horizon-end term the paper's formula misses, with
//! documented tie-breaks (see [`ValueFunction`]).
//!
//! Moving obstacles (docs/math.md, "Moving obstacles"): `set_safety` replaces the obstacle of a
//! [`ClosedFormValue`] or [`RolloutValue`] (e.g. a `geometry::Translated` shape moved each
//! control tick), re-checking Assumption 3 and the cap, with no rebuild. A [`MovingObstacle`]
//! also predicts the obstacle's constant-velocity motion inside the rollout,
//! V(x) = min over tau of h(phi_tau(x) - v tau), and returns dV/dt = -grad h(z*) . v for the
//! barrier row ([`ValueFunction::evaluate_timed`], [`TimedSample`]); it needs the cap off.
//!
//! Sign convention: {V >= 0} is safe; V < 0 means the nominal rollout enters the obstacle.
//! Invariants: pure maths (no I/O, clock or env); `evaluate` does not allocate and returns a typed
//! error instead of panicking; the optional `landscape` feature is the only code that spawns
//! threads (rayon), for figures, never on a control path.
//!
//! # Examples
//! ```
//! use ds_models::{SpiralDs, SpiralSettings};
//! use geometry::Ball;
//! use nalgebra::Vector2;
//! use reach_value::{ClosedFormSettings, ClosedFormValue, ValueFunction};
//!
//! let ds = SpiralDs::new(SpiralSettings::default().with_decay_rate(0.5).with_angular_rate(2.0))?;
//! let obstacle = Ball::new(Vector2::new(0.0, -1.0), 0.3)?;
//! let v = ClosedFormValue::new(ds, obstacle, ClosedFormSettings::default())?;
//! // Starting on the obstacle's far side, the clockwise spiral runs through it: unsafe.
//! let unsafe_start = v.evaluate(&Vector2::new(1.2, 0.0))?;
//! assert!(unsafe_start.value < 0.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

/// The README's library example, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
struct ReadmeExample;

mod chart;
mod closed_form;
mod error;
mod horizon;
#[cfg(feature = "landscape")]
mod landscape;
mod latent;
mod learned;
mod moving;
mod ode;
mod rollout;
mod scan;
mod search;
mod shared;
mod softmin;

pub use chart::ChartSafety;
pub use closed_form::{ClosedFormSettings, ClosedFormValue, MAX_GRID_INTERVALS, MAX_REFINEMENTS};
pub use error::Error;
pub use horizon::{BoundHorizon, Horizon, HorizonCap, HorizonRule, HorizonTime};
#[cfg(feature = "landscape")]
pub use landscape::{landscape, Grid, Landscape};
pub use latent::{
    minimum_enclosing_circle, LatentCertificate, LatentCircle, LatentObstacleSettings, LatentValue,
    MAX_BOUNDARY_SAMPLES,
};
pub use learned::LearnedValue;
pub use moving::{MovingObstacle, Predictive};
pub use rollout::{RolloutSettings, RolloutValue, MAX_SAMPLES_PER_STEP, MAX_STEPS};
pub use shared::{ObstacleValue, RolloutValues, ValueSamples, MAX_OBSTACLES};
pub use softmin::{
    softmin, Softmin, SoftminBracket, SoftminSettings, SoftminValue, MAX_SOFTMIN_SAMPLES,
};

use ds_models::DynamicalSystem;
use geometry::SafetyFunction;
use nalgebra::SVector;

/// Where the minimum of h along the rollout is attained.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MinimiserKind {
    /// tau* = 0: h increases along the flow from x; grad V = grad h(x).
    Start,
    /// 0 < tau* < T(x): grad V = S(tau*)^T grad h(phi_tau*), S = d phi / dx.
    Interior,
    /// tau* = T(x): grad V = S^T grad h + (grad h . f(phi_T)) grad T (the horizon-end term).
    HorizonEnd,
    /// The window minimum is at least h_eta, so V = h_eta (constant): grad V = 0.
    Capped,
    /// V is a regression ([`LearnedValue`]): no minimiser is known (its time is NaN).
    Learned,
    /// The minimum search could not certify part of the window within its limits (depth or
    /// probe budget; docs/math.md, "Minimum search"): V is a certified *lower bound* of the
    /// rollout minimum there, not an attained value, so it errs on the unsafe side. The gradient
    /// and time are those of the best minimiser located; where none was located (the only
    /// bracket left at the depth limit), the gradient is zero and the time 0.
    Bound,
}

/// The minimiser tau* of h(phi_tau(x)) over the horizon.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Minimiser {
    /// tau* (seconds).
    pub time: f64,
    /// Where it lies.
    pub kind: MinimiserKind,
    /// Another local minimum lies within the tie tolerance; the earliest was taken.
    pub tie: bool,
    /// The minimum is a kink (e.g. a rollout through the centre of a ball): the one-sided
    /// gradient of the head-on rule was used.
    pub head_on: bool,
}

/// V(x), grad V(x) and how they were obtained.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueSample<const N: usize> {
    /// V(x): >= 0 safe, < 0 the nominal rollout enters the obstacle.
    pub value: f64,
    /// grad V(x) (exact, one-sided at ties and kinks).
    pub gradient: SVector<f64, N>,
    /// The minimiser.
    pub minimiser: Minimiser,
    /// T(x) (seconds).
    pub horizon: f64,
}

/// A reachability value function V (paper, Eq. truncated-value). Sign convention: {V >= 0} is the
/// safe set, the maximal forward-invariant subset of {h >= 0} (Proposition 1).
///
/// Tie-breaks, deterministic and the same for every implementation:
/// - several local minima within the tie tolerance: the earliest along the rollout wins
///   ([`Minimiser::tie`] is set);
/// - an interior minimum that is a kink (the path crosses a ridge of h, e.g. a ball's centre): the
///   gradient across the path, rescaled to ||grad h||; exactly head-on (no across component), grad h
///   is replaced by f(phi_tau*) rotated +90 degrees (2-D) or a fixed perpendicular (N-D)
///   ([`Minimiser::head_on`] is set). Without this the gradient comes out parallel to f and a
///   filter drives the state backwards (docs/math.md, "Ties and head-on").
pub trait ValueFunction<const N: usize>: Send + Sync {
    /// V(x), grad V(x) and the minimiser. Fails with a typed error for a state that cannot be
    /// certified: non-finite, so far from the attractor that V_L(x) overflows, a non-finite h,
    /// grad h or f along the rollout, or a failed integration (docs/math.md, "Non-finite
    /// values"); never returns a non-finite value or gradient.
    fn evaluate(&self, x: &SVector<f64, N>) -> Result<ValueSample<N>, Error>;

    /// [`ValueFunction::evaluate`] with the partial derivative dV/dt at fixed x, which a filter
    /// adds to the barrier row: grad V . (f + u) + dV/dt + alpha V >= 0 (docs/math.md, "Moving
    /// obstacles"). Zero for a static obstacle (the default); a [`MovingObstacle`] overrides it.
    /// Wrappers must forward it.
    fn evaluate_timed(&self, x: &SVector<f64, N>) -> Result<TimedSample<N>, Error> {
        Ok(TimedSample {
            sample: self.evaluate(x)?,
            time_derivative: 0.0,
        })
    }
}

impl<const N: usize, T: ValueFunction<N> + ?Sized> ValueFunction<N> for &T {
    fn evaluate(&self, x: &SVector<f64, N>) -> Result<ValueSample<N>, Error> {
        (**self).evaluate(x)
    }
    fn evaluate_timed(&self, x: &SVector<f64, N>) -> Result<TimedSample<N>, Error> {
        (**self).evaluate_timed(x)
    }
}

impl<const N: usize, T: ValueFunction<N> + ?Sized> ValueFunction<N> for Box<T> {
    fn evaluate(&self, x: &SVector<f64, N>) -> Result<ValueSample<N>, Error> {
        (**self).evaluate(x)
    }
    fn evaluate_timed(&self, x: &SVector<f64, N>) -> Result<TimedSample<N>, Error> {
        (**self).evaluate_timed(x)
    }
}

impl<const N: usize, T: ValueFunction<N> + ?Sized> ValueFunction<N> for std::sync::Arc<T> {
    fn evaluate(&self, x: &SVector<f64, N>) -> Result<ValueSample<N>, Error> {
        (**self).evaluate(x)
    }
    fn evaluate_timed(&self, x: &SVector<f64, N>) -> Result<TimedSample<N>, Error> {
        (**self).evaluate_timed(x)
    }
}

/// V, grad V and dV/dt: a sample of a value function whose obstacle may move (docs/math.md,
/// "Moving obstacles").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimedSample<const N: usize> {
    /// V(x) now, grad V(x) in x and the minimiser.
    pub sample: ValueSample<N>,
    /// dV/dt at fixed x (length unit / s): -grad h(z*) . v at the minimiser z* for an obstacle
    /// translating at v, 0 for a static one.
    pub time_derivative: f64,
}

/// The DS and the safety function a value function is built on. A filter takes both from the
/// value function, so the f and h of its rows are always those of V (paper, Eq. qp-safety).
pub trait ValueInputs<const N: usize> {
    /// The DS f.
    type Ds: DynamicalSystem<N>;
    /// The safety function h.
    type Safety: SafetyFunction<N>;
    /// The DS whose rollout V follows.
    fn ds(&self) -> &Self::Ds;
    /// The safety function whose minimum along the rollout V is.
    fn safety(&self) -> &Self::Safety;
    /// The velocity at which the obstacle is predicted to move (state length unit / s): zero for
    /// a static obstacle (the default), [`MovingObstacle::velocity`] for a moving one. A filter's
    /// CBF on h adds dh/dt = -grad h . v (docs/math.md, "Moving obstacles").
    fn obstacle_velocity(&self) -> SVector<f64, N> {
        SVector::zeros()
    }
}

impl<const N: usize, T: ValueInputs<N> + ?Sized> ValueInputs<N> for &T {
    type Ds = T::Ds;
    type Safety = T::Safety;
    fn ds(&self) -> &Self::Ds {
        (**self).ds()
    }
    fn safety(&self) -> &Self::Safety {
        (**self).safety()
    }
    fn obstacle_velocity(&self) -> SVector<f64, N> {
        (**self).obstacle_velocity()
    }
}

impl<const N: usize, T: ValueInputs<N> + ?Sized> ValueInputs<N> for Box<T> {
    type Ds = T::Ds;
    type Safety = T::Safety;
    fn ds(&self) -> &Self::Ds {
        (**self).ds()
    }
    fn safety(&self) -> &Self::Safety {
        (**self).safety()
    }
    fn obstacle_velocity(&self) -> SVector<f64, N> {
        (**self).obstacle_velocity()
    }
}

impl<const N: usize, T: ValueInputs<N> + ?Sized> ValueInputs<N> for std::sync::Arc<T> {
    type Ds = T::Ds;
    type Safety = T::Safety;
    fn ds(&self) -> &Self::Ds {
        (**self).ds()
    }
    fn safety(&self) -> &Self::Safety {
        (**self).safety()
    }
    fn obstacle_velocity(&self) -> SVector<f64, N> {
        (**self).obstacle_velocity()
    }
}

/// The value functions of k obstacles on one DS, evaluated together: what a filter over several
/// obstacles needs (docs/math.md, "One filter over k obstacles"). Implemented by a `Vec` of
/// single-obstacle value functions (each evaluated on its own) and by [`RolloutValues`] (one
/// shared rollout).
pub trait ValueSet<const N: usize>: Send + Sync {
    /// The DS.
    type Ds: DynamicalSystem<N>;
    /// The safety function of one obstacle.
    type Safety: SafetyFunction<N>;
    /// The number of obstacles k.
    fn len(&self) -> usize;
    /// Whether there is no obstacle.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The DS that obstacle `i`'s value follows (`i < len()`; the same DS for every obstacle of a
    /// well-formed set, which a filter checks).
    fn ds_of(&self, i: usize) -> &Self::Ds;
    /// Obstacle `i`'s safety function (`i < len()`).
    fn safety_of(&self, i: usize) -> &Self::Safety;
    /// Obstacle `i`'s predicted velocity ([`ValueInputs::obstacle_velocity`]; zero when static).
    fn obstacle_velocity_of(&self, i: usize) -> SVector<f64, N>;
    /// Every obstacle's V_i, grad V_i, minimiser and dV_i/dt at x, into `out[i]`; `out.len()`
    /// must be `len()` ([`Error::DimensionMismatch`] otherwise). Allocates nothing.
    fn evaluate_into(&self, x: &SVector<f64, N>, out: &mut [TimedSample<N>]) -> Result<(), Error>;
}

fn check_out_len(expected: usize, found: usize) -> Result<(), Error> {
    if expected == found {
        Ok(())
    } else {
        Err(Error::DimensionMismatch {
            what: "output samples (one per obstacle)",
            expected,
            found,
        })
    }
}

impl<const N: usize, V: ValueFunction<N> + ValueInputs<N>> ValueSet<N> for Vec<V>
where
    V::Ds: Sync,
    V::Safety: Sync,
{
    type Ds = V::Ds;
    type Safety = V::Safety;
    fn len(&self) -> usize {
        self.as_slice().len()
    }
    fn ds_of(&self, i: usize) -> &Self::Ds {
        self[i].ds()
    }
    fn safety_of(&self, i: usize) -> &Self::Safety {
        self[i].safety()
    }
    fn obstacle_velocity_of(&self, i: usize) -> SVector<f64, N> {
        self[i].obstacle_velocity()
    }
    fn evaluate_into(&self, x: &SVector<f64, N>, out: &mut [TimedSample<N>]) -> Result<(), Error> {
        check_out_len(self.as_slice().len(), out.len())?;
        for (slot, v) in out.iter_mut().zip(self) {
            *slot = v.evaluate_timed(x)?;
        }
        Ok(())
    }
}

impl<const N: usize, D: DynamicalSystem<N> + Sync, S: SafetyFunction<N> + Sync> ValueSet<N>
    for RolloutValues<D, S>
{
    type Ds = D;
    type Safety = S;
    fn len(&self) -> usize {
        RolloutValues::len(self)
    }
    fn ds_of(&self, _: usize) -> &D {
        self.ds()
    }
    fn safety_of(&self, i: usize) -> &S {
        &self.safeties()[i]
    }
    fn obstacle_velocity_of(&self, _: usize) -> SVector<f64, N> {
        SVector::zeros()
    }
    fn evaluate_into(&self, x: &SVector<f64, N>, out: &mut [TimedSample<N>]) -> Result<(), Error> {
        check_out_len(RolloutValues::len(self), out.len())?;
        let samples = RolloutValues::evaluate(self, x)?;
        for (slot, sample) in out.iter_mut().zip(samples.as_slice()) {
            *slot = TimedSample {
                sample: *sample,
                time_derivative: 0.0,
            };
        }
        Ok(())
    }
}

/// T(x) and grad T(x) must be finite: V_L(x) overflows far from the attractor, and such a state
/// cannot be certified (docs/math.md, "Non-finite values").
pub(crate) fn check_horizon<const N: usize>(horizon: &HorizonTime<N>) -> Result<(), Error> {
    if horizon.time.is_finite() && ds_models::all_finite(&horizon.gradient) {
        Ok(())
    } else {
        Err(Error::NotFinite {
            what: "horizon T(x) (V_L(x) overflows: the state is too far from the attractor to certify)",
        })
    }
}

pub(crate) fn check_state<const N: usize>(x: &SVector<f64, N>) -> Result<(), Error> {
    if ds_models::all_finite(x) {
        Ok(())
    } else {
        Err(Error::NotFinite { what: "state x" })
    }
}

/// A count setting must lie in [min, max] (documented on the setting; `max` bounds the work of
/// one evaluation).
pub(crate) fn check_limit(
    what: &'static str,
    value: usize,
    min: usize,
    max: usize,
) -> Result<(), Error> {
    if value < min || value > max {
        return Err(Error::OutOfRange {
            what,
            value,
            min,
            max,
        });
    }
    Ok(())
}

/// The settings every minimum search shares (docs/math.md, "Minimum search"): the probe budget
/// (at most [`MAX_REFINEMENTS`]) and the time, tie and value tolerances (finite, positive).
pub(crate) fn check_search(
    max_refinements: usize,
    time_tolerance: f64,
    tie_tolerance: f64,
    value_tolerance: f64,
) -> Result<(), Error> {
    check_limit("max_refinements", max_refinements, 0, MAX_REFINEMENTS)?;
    check_tolerance("time_tolerance", time_tolerance)?;
    check_tolerance("tie_tolerance", tie_tolerance)?;
    check_tolerance("value_tolerance", value_tolerance)
}

pub(crate) fn check_tolerance(what: &'static str, value: f64) -> Result<(), Error> {
    if !value.is_finite() {
        return Err(Error::NotFinite { what });
    }
    if value <= 0.0 {
        return Err(Error::NotPositive { what, value });
    }
    Ok(())
}

/// Validates the horizon and Assumption 3, and returns the cap h_eta (+infinity without cap).
pub(crate) fn validate_common<const N: usize>(
    ds: &impl DynamicalSystem<N>,
    safety: &impl SafetyFunction<N>,
    horizon: &Horizon,
    cap: HorizonCap,
) -> Result<(BoundHorizon, f64), Error> {
    let bound = horizon.bind(ds.certificate())?;
    let cap = eta_cap(ds, safety, horizon.eta, cap)?;
    Ok((bound, cap))
}

/// Assumption 3 (the obstacle is clear of the eta-ball around x*: the safety function's lower
/// bound of h there is positive, [`Error::AttractorNotClear`] otherwise) and the cap h_eta, that
/// bound (docs/math.md, "The h_eta cap"; +infinity with [`HorizonCap::Off`]). The one check of a
/// value function's obstacle, at construction and when the obstacle is replaced
/// (`set_safety`, for moving obstacles).
pub(crate) fn eta_cap<const N: usize>(
    ds: &impl DynamicalSystem<N>,
    safety: &impl SafetyFunction<N>,
    eta: f64,
    cap: HorizonCap,
) -> Result<f64, Error> {
    let clearance = safety.lower_bound_on_ball(ds.attractor(), eta);
    if clearance.is_nan() || clearance <= 0.0 {
        return Err(Error::AttractorNotClear { clearance });
    }
    Ok(match cap {
        HorizonCap::EtaBall => clearance,
        HorizonCap::Off => f64::INFINITY,
    })
}
