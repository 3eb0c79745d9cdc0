//! Predicted obstacle motion inside the rollout: an obstacle translating at a constant velocity
//! (docs/math.md, "Moving obstacles").
//!
//! With the obstacle's pose *now* given by the safety function h and its velocity v, the value is
//!
//! V(x) = min over tau in [0, T(x)] of h(phi_tau(x) - v tau),
//!
//! the minimum of h along the rollout seen from the obstacle's frame now, and its time
//! derivative at fixed x (the obstacle keeps moving) is dV/dt = -grad h(z*) . v at the minimiser
//! z* = phi_tau*(x) - v tau*. The search and the gradient are those of the static value on the
//! *relative path* z(tau): its rate is grad h . (f - v), its speed bound F + |v|, its
//! acceleration bound that of the rollout, and the balls the bounds use are centred on z.

use crate::{Error, HorizonCap, TimedSample, ValueFunction, ValueInputs, ValueSample};
use ds_models::all_finite;
use nalgebra::SVector;

/// How the obstacle moves over the rollout window, as the minimum search sees it: the rollout
/// state in the obstacle's frame now, and the bounds of that relative path. [`Static`] is the
/// identity (the static value, unchanged); [`Constant`] a constant velocity.
pub(crate) trait Motion<const N: usize>: Copy {
    /// Whether the obstacle stands still: the h_eta cap and its early stop hold only then.
    const STATIC: bool;
    /// z = y - v t: the rollout state y at prediction time t, in the obstacle's frame now.
    fn relative(&self, y: &SVector<f64, N>, t: f64) -> SVector<f64, N>;
    /// dz/dt = f - v from the rollout's velocity f.
    fn relative_velocity(&self, f: &SVector<f64, N>) -> SVector<f64, N>;
    /// A bound of ||z(s) - z(a)|| over a window of `width` from a bound `radius` of
    /// ||y(s) - y(a)||: radius + |v| width.
    fn widen(&self, radius: f64, width: f64) -> f64;
    /// A bound of ||dz/dt|| from a bound `speed` of ||dy/dt||: speed + |v|.
    fn faster(&self, speed: f64) -> f64;
}

/// The obstacle stands still: z = y.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Static;

impl<const N: usize> Motion<N> for Static {
    const STATIC: bool = true;
    #[inline(always)]
    fn relative(&self, y: &SVector<f64, N>, _t: f64) -> SVector<f64, N> {
        *y
    }
    #[inline(always)]
    fn relative_velocity(&self, f: &SVector<f64, N>) -> SVector<f64, N> {
        *f
    }
    #[inline(always)]
    fn widen(&self, radius: f64, _width: f64) -> f64 {
        radius
    }
    #[inline(always)]
    fn faster(&self, speed: f64) -> f64 {
        speed
    }
}

/// The obstacle translates at a constant velocity v: z = y - v t.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Constant<const N: usize> {
    velocity: SVector<f64, N>,
    /// |v|, rounded up so that the bounds stay bounds.
    speed: f64,
}

impl<const N: usize> Constant<N> {
    /// A finite velocity ([`Error::NotFinite`] otherwise).
    pub(crate) fn new(velocity: &SVector<f64, N>) -> Result<Self, Error> {
        check_velocity(velocity)?;
        let speed = velocity.norm();
        Ok(Self {
            velocity: *velocity,
            // One ulp up covers the rounding of the norm.
            speed: speed * (1.0 + f64::EPSILON),
        })
    }

    /// dV/dt = -g . v for the gradient g of h used at the minimiser.
    pub(crate) fn rate(&self, slope: &SVector<f64, N>) -> f64 {
        -slope.dot(&self.velocity)
    }
}

impl<const N: usize> Motion<N> for Constant<N> {
    const STATIC: bool = false;
    #[inline]
    fn relative(&self, y: &SVector<f64, N>, t: f64) -> SVector<f64, N> {
        y - self.velocity * t
    }
    #[inline]
    fn relative_velocity(&self, f: &SVector<f64, N>) -> SVector<f64, N> {
        f - self.velocity
    }
    #[inline]
    fn widen(&self, radius: f64, width: f64) -> f64 {
        radius + self.speed * width
    }
    #[inline]
    fn faster(&self, speed: f64) -> f64 {
        speed + self.speed
    }
}

/// An obstacle velocity must be finite.
fn check_velocity<const N: usize>(velocity: &SVector<f64, N>) -> Result<(), Error> {
    if all_finite(velocity) {
        Ok(())
    } else {
        Err(Error::NotFinite {
            what: "obstacle velocity",
        })
    }
}

/// The h_eta cap assumes a static obstacle (docs/math.md, "Moving obstacles").
pub(crate) fn check_uncapped(cap: HorizonCap) -> Result<(), Error> {
    match cap {
        HorizonCap::Off => Ok(()),
        HorizonCap::EtaBall => Err(Error::CapNeedsStaticObstacle),
    }
}

mod sealed {
    /// Only the value functions of this crate predict obstacle motion.
    pub trait Sealed {}
    impl<D, S> Sealed for crate::ClosedFormValue<D, S> {}
    impl<D, S> Sealed for crate::RolloutValue<D, S> {}
}

/// A value function whose rollout can follow an obstacle translating at a constant velocity
/// ([`crate::ClosedFormValue`], [`crate::RolloutValue`]; docs/math.md, "Moving obstacles").
pub trait Predictive<const N: usize>: ValueFunction<N> + sealed::Sealed {
    /// V(x) = min over tau in [0, T(x)] of h(phi_tau(x) - v tau) for the obstacle h (its pose
    /// now) translating at `velocity` v, its gradient in x, and dV/dt = -grad h(z*) . v at fixed
    /// x. The same certified search as [`ValueFunction::evaluate`], on the relative path.
    /// Needs [`HorizonCap::Off`] ([`Error::CapNeedsStaticObstacle`]) and a finite velocity
    /// ([`Error::NotFinite`]); allocation-free.
    fn evaluate_translating(
        &self,
        x: &SVector<f64, N>,
        velocity: &SVector<f64, N>,
    ) -> Result<TimedSample<N>, Error>;

    /// The cap setting the value function was built with.
    fn horizon_cap(&self) -> HorizonCap;
}

/// A value function whose obstacle translates at a constant velocity, predicted inside the
/// rollout (docs/math.md, "Moving obstacles"):
///
/// V(x) = min over tau in [0, T(x)] of h(phi_tau(x) - v tau),  dV/dt = -grad h(z*) . v,
///
/// with h the obstacle's pose now (the value function's safety function, moved by
/// `value_mut().set_safety(..)` at each tick) and v [`MovingObstacle::velocity`]. "Now" is the
/// time of that pose; a filter adds dV/dt to the barrier row,
/// grad V . (f + u) + dV/dt + alpha V >= 0 ([`ValueFunction::evaluate_timed`]).
///
/// The h_eta cap is refused ([`HorizonCap::Off`] is required): its argument needs h over the
/// eta-ball to stay above h_eta after the window, which a moving obstacle does not give. V >= 0
/// certifies the relative path over the window [0, T(x)], and only that.
#[derive(Clone, Debug)]
pub struct MovingObstacle<V, const N: usize> {
    value: V,
    velocity: Constant<N>,
}

impl<V: Predictive<N>, const N: usize> MovingObstacle<V, N> {
    /// `value` (built with [`HorizonCap::Off`], [`Error::CapNeedsStaticObstacle`] otherwise)
    /// for its obstacle translating at `velocity` (state length unit / s, finite:
    /// [`Error::NotFinite`]).
    pub fn new(value: V, velocity: SVector<f64, N>) -> Result<Self, Error> {
        check_uncapped(value.horizon_cap())?;
        Ok(Self {
            value,
            velocity: Constant::new(&velocity)?,
        })
    }

    /// The obstacle's velocity v.
    pub fn velocity(&self) -> &SVector<f64, N> {
        &self.velocity.velocity
    }

    /// Sets the velocity (a new estimate); finite, or [`Error::NotFinite`] and the old one stays.
    pub fn set_velocity(&mut self, velocity: SVector<f64, N>) -> Result<(), Error> {
        self.velocity = Constant::new(&velocity)?;
        Ok(())
    }

    /// The value function of the obstacle's pose now.
    pub fn value(&self) -> &V {
        &self.value
    }

    /// The value function, to move the obstacle (`set_safety`, which re-checks Assumption 3).
    pub fn value_mut(&mut self) -> &mut V {
        &mut self.value
    }
}

impl<V: Predictive<N>, const N: usize> ValueFunction<N> for MovingObstacle<V, N> {
    /// V and grad V of the predicted motion (dV/dt: [`ValueFunction::evaluate_timed`]).
    fn evaluate(&self, x: &SVector<f64, N>) -> Result<ValueSample<N>, Error> {
        self.evaluate_timed(x).map(|t| t.sample)
    }

    fn evaluate_timed(&self, x: &SVector<f64, N>) -> Result<TimedSample<N>, Error> {
        self.value.evaluate_translating(x, &self.velocity.velocity)
    }
}

impl<V: ValueInputs<N>, const N: usize> ValueInputs<N> for MovingObstacle<V, N> {
    type Ds = V::Ds;
    type Safety = V::Safety;
    fn ds(&self) -> &Self::Ds {
        self.value.ds()
    }
    /// The obstacle's pose now.
    fn safety(&self) -> &Self::Safety {
        self.value.safety()
    }
    fn obstacle_velocity(&self) -> SVector<f64, N> {
        self.velocity.velocity
    }
}
