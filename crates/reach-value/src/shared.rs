//! V for several obstacles on one shared rollout: one integration, one certified minimum search
//! per obstacle (docs/math.md, "One rollout for k obstacles").

use crate::moving::Static;
use crate::rollout::{
    check_settings, integrate_rollout, lyapunov_radius, search_one, ObstacleSearch,
    RolloutSettings, StepPolynomial,
};
use crate::{
    check_horizon, check_limit, check_state, eta_cap, BoundHorizon, Error, HorizonCap, Minimiser,
    MinimiserKind, ValueFunction, ValueInputs, ValueSample,
};
use ds_models::DynamicalSystem;
use geometry::SafetyFunction;
use nalgebra::SVector;
use std::ops::ControlFlow;

/// The most obstacles one [`RolloutValues`] holds: each obstacle's search state lives on the
/// stack during an evaluation (no allocation), and this bounds that and the work of one
/// evaluation. The same limit as a filter's (`safety_qp::MAX_OBSTACLES`).
pub const MAX_OBSTACLES: usize = 16;

/// V_i(x) = min over tau in [0, T(x)] of h_i(phi_tau(x)) for k obstacles h_1..h_k (1 to
/// [`MAX_OBSTACLES`]) of one DS, from a single rollout (paper, Eq. truncated-value, per obstacle;
/// docs/math.md, "One rollout for k obstacles").
///
/// The rollout phi_tau(x) and its sensitivity S(tau) do not depend on the obstacle, and the
/// adaptive integrator's steps do not depend on who observes them. So one integration of the
/// augmented system (x, S) is run, and every accepted step, with its dense output, is handed to
/// each obstacle's own certified minimum search (docs/math.md, "Minimum search"): the same probes,
/// brackets, bounds, Assumption 3 check and h_eta cap as a [`crate::RolloutValue`] with the same
/// settings, and with the cap the same early stop per obstacle. The integration ends at T(x) or
/// as soon as every obstacle's search has stopped early (at the latest obstacle's stop).
/// Each V_i, grad V_i and minimiser is therefore exactly (bit for bit) the sample of
/// `RolloutValue::new(ds, h_i, settings)`, at the cost of one rollout instead of k.
///
/// Static obstacles only: an obstacle is moved between evaluations by [`Self::set_safety`] (the
/// paper's quasi-static use); a predicted motion inside the rollout is [`crate::MovingObstacle`]'s,
/// one obstacle at a time.
///
/// # Examples
/// ```
/// use ds_models::{SpiralDs, SpiralSettings};
/// use geometry::Ball;
/// use nalgebra::Vector2;
/// use reach_value::{RolloutSettings, RolloutValue, RolloutValues, ValueFunction};
///
/// let ds = SpiralDs::new(SpiralSettings::default().with_decay_rate(0.5).with_angular_rate(2.0))?;
/// let balls = vec![
///     Ball::new(Vector2::new(0.0, -1.0), 0.3)?,
///     Ball::new(Vector2::new(1.2, 0.6), 0.3)?,
/// ];
/// let values = RolloutValues::new(&ds, balls.clone(), RolloutSettings::default())?;
/// let x = Vector2::new(1.2, 0.0);
/// let samples = values.evaluate(&x)?;
/// // The same as one rollout value function per obstacle, bit for bit.
/// for (ball, sample) in balls.iter().zip(samples.iter()) {
///     let alone = RolloutValue::new(&ds, *ball, RolloutSettings::default())?.evaluate(&x)?;
///     assert_eq!(sample.value.to_bits(), alone.value.to_bits());
/// }
/// // The clockwise spiral from (1.2, 0) runs through the first ball.
/// assert!(samples[0].value < 0.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug)]
pub struct RolloutValues<D, S> {
    ds: D,
    safeties: Vec<S>,
    /// caps[i]: the cap h_eta of obstacle i (+infinity with [`HorizonCap::Off`]).
    caps: Vec<f64>,
    settings: RolloutSettings,
    bound: BoundHorizon,
}

impl<D, S> RolloutValues<D, S> {
    /// The value functions of the obstacles `safeties` (1 to [`MAX_OBSTACLES`]) on one DS; checks
    /// the settings as [`crate::RolloutValue::new`] does, and Assumption 3 for each obstacle.
    ///
    /// Errors: [`Error::OutOfRange`] (`what: "obstacles"`) for no obstacle or more than
    /// [`MAX_OBSTACLES`]; [`Error::ObstacleNotClear`] naming the first obstacle that reaches into
    /// the eta-ball around x*; the settings' errors of [`crate::RolloutValue::new`].
    pub fn new<const N: usize>(
        ds: D,
        safeties: Vec<S>,
        settings: RolloutSettings,
    ) -> Result<Self, Error>
    where
        D: DynamicalSystem<N>,
        S: SafetyFunction<N>,
    {
        check_limit("obstacles", safeties.len(), 1, MAX_OBSTACLES)?;
        check_settings(&settings)?;
        let bound = settings.horizon.bind(ds.certificate())?;
        let caps = safeties
            .iter()
            .enumerate()
            .map(|(i, s)| obstacle_cap(&ds, s, &settings, i))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            ds,
            safeties,
            caps,
            settings,
            bound,
        })
    }

    /// The number of obstacles k (1 to [`MAX_OBSTACLES`]).
    pub fn len(&self) -> usize {
        self.safeties.len()
    }

    /// Always false: there is at least one obstacle.
    pub fn is_empty(&self) -> bool {
        self.safeties.is_empty()
    }

    /// The DS.
    pub fn ds(&self) -> &D {
        &self.ds
    }

    /// The safety function h_i of obstacle `index` (`None` past the last).
    pub fn safety(&self, index: usize) -> Option<&S> {
        self.safeties.get(index)
    }

    /// The safety functions h_1..h_k, in order.
    pub fn safeties(&self) -> &[S] {
        &self.safeties
    }

    /// The cap h_eta of obstacle `index` (+infinity with [`HorizonCap::Off`]; `None` past the
    /// last).
    pub fn cap(&self, index: usize) -> Option<f64> {
        self.caps.get(index).copied()
    }

    /// The settings (shared by every obstacle).
    pub fn settings(&self) -> &RolloutSettings {
        &self.settings
    }

    /// Replaces obstacle `index` (a moving obstacle in the paper's quasi-static use, as
    /// [`crate::RolloutValue::set_safety`]; docs/math.md, "Moving obstacles"): re-checks
    /// Assumption 3 and recomputes that obstacle's cap h_eta as [`Self::new`] does, so the value
    /// functions afterwards equal ones built with `safety` there. On error the old obstacle
    /// stays: [`Error::NoObstacle`] for an index past the last, [`Error::ObstacleNotClear`] for an
    /// obstacle reaching into the eta-ball around x*. Allocates nothing.
    pub fn set_safety<const N: usize>(&mut self, index: usize, safety: S) -> Result<(), Error>
    where
        D: DynamicalSystem<N>,
        S: SafetyFunction<N>,
    {
        let obstacles = self.safeties.len();
        if index >= obstacles {
            return Err(Error::NoObstacle { index, obstacles });
        }
        self.caps[index] = obstacle_cap(&self.ds, &safety, &self.settings, index)?;
        self.safeties[index] = safety;
        Ok(())
    }

    /// The value function of obstacle `index` alone (`None` past the last): a [`ValueFunction`]
    /// and [`ValueInputs`] whose `evaluate` runs that obstacle's own rollout, equal to
    /// [`crate::RolloutValue`] built with its safety function. For a filter that wants one row
    /// per obstacle from one integration, [`Self::evaluate_into`] is the cheap path.
    pub fn obstacle(&self, index: usize) -> Option<ObstacleValue<'_, D, S>> {
        (index < self.safeties.len()).then_some(ObstacleValue {
            values: self,
            index,
        })
    }

    /// V_i, grad V_i and the minimiser of every obstacle at x, written to `out[i]` (docs/math.md,
    /// "One rollout for k obstacles"): one integration, each obstacle's certified search on its
    /// steps; each `out[i]` equals the sample of a [`crate::RolloutValue`] of obstacle i with the
    /// same settings, bit for bit. Allocates nothing.
    ///
    /// Errors: [`Error::DimensionMismatch`] unless `out.len()` is the number of obstacles; and an
    /// error exactly when at least one of the k separate evaluations fails (a non-finite state,
    /// horizon, h, grad h or f, a failed integration before every search is done), with the
    /// error of one of them; `out` is then partly overwritten, and nothing in it is certified.
    pub fn evaluate_into<const N: usize>(
        &self,
        x: &SVector<f64, N>,
        out: &mut [ValueSample<N>],
    ) -> Result<(), Error>
    where
        D: DynamicalSystem<N>,
        S: SafetyFunction<N>,
    {
        let k = self.safeties.len();
        if out.len() != k {
            return Err(Error::DimensionMismatch {
                what: "output samples (one per obstacle)",
                expected: k,
                found: out.len(),
            });
        }
        check_state(x)?;
        let ds = &self.ds;
        let settings = &self.settings;
        let horizon = self.bound.time(ds.certificate(), x);
        check_horizon(&horizon)?;
        let t_end = horizon.time;
        let velocity = ds.velocity(x);
        // One search per obstacle, on the stack (k <= MAX_OBSTACLES).
        let mut searches: [Option<ObstacleSearch<'_, D, S, Static, N>>; MAX_OBSTACLES] =
            std::array::from_fn(|_| None);
        for ((search, safety), &cap) in searches.iter_mut().zip(&self.safeties).zip(&self.caps) {
            *search = Some(ObstacleSearch::start(
                ds, safety, settings, cap, Static, x, &velocity, t_end,
            )?);
        }
        let searches = &mut searches[..k];
        if t_end == 0.0 {
            for (search, slot) in searches.iter_mut().zip(out.iter_mut()) {
                if let Some(search) = search.take() {
                    *slot = search.conclude(&horizon)?.0;
                }
            }
            return Ok(());
        }
        let stop_early = settings.cap == HorizonCap::EtaBall;
        let mut running = k;
        let mut fault = None;
        let observe = |step: &_| {
            let polynomial = StepPolynomial::of(step);
            let radius = stop_early.then(|| lyapunov_radius(ds, step));
            for search in searches.iter_mut().flatten() {
                if search.stopped() {
                    continue;
                }
                match search.observe(step, &polynomial, radius) {
                    Ok(ControlFlow::Continue(())) => {}
                    Ok(ControlFlow::Break(())) => running -= 1,
                    Err(e) => {
                        fault = Some(e);
                        return ControlFlow::Break(());
                    }
                }
            }
            // The integration ends at the latest obstacle's early stop.
            if running == 0 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        };
        let end = integrate_rollout(ds, x, t_end, settings, observe)?;
        if let Some(e) = fault {
            return Err(e);
        }
        for (search, slot) in searches.iter_mut().zip(out.iter_mut()) {
            if let Some(search) = search.take() {
                *slot = search.finish(&end, &horizon)?.0;
            }
        }
        Ok(())
    }

    /// [`Self::evaluate_into`] into a fixed buffer returned by value (no allocation): one sample
    /// per obstacle, in order.
    pub fn evaluate<const N: usize>(&self, x: &SVector<f64, N>) -> Result<ValueSamples<N>, Error>
    where
        D: DynamicalSystem<N>,
        S: SafetyFunction<N>,
    {
        let mut samples = ValueSamples {
            samples: [ValueSamples::<N>::UNSET; MAX_OBSTACLES],
            len: self.safeties.len(),
        };
        self.evaluate_into(x, &mut samples.samples[..self.safeties.len()])?;
        Ok(samples)
    }
}

/// Assumption 3 and the cap h_eta of obstacle `index` (the check of [`crate::RolloutValue`]),
/// its failure naming the obstacle.
fn obstacle_cap<const N: usize>(
    ds: &impl DynamicalSystem<N>,
    safety: &impl SafetyFunction<N>,
    settings: &RolloutSettings,
    index: usize,
) -> Result<f64, Error> {
    eta_cap(ds, safety, settings.horizon.eta, settings.cap).map_err(|e| match e {
        Error::AttractorNotClear { clearance } => Error::ObstacleNotClear {
            obstacle: index,
            clearance,
        },
        other => other,
    })
}

/// One sample per obstacle of a [`RolloutValues`], in a fixed buffer (no allocation); derefs to
/// the slice of the k samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueSamples<const N: usize> {
    samples: [ValueSample<N>; MAX_OBSTACLES],
    len: usize,
}

impl<const N: usize> ValueSamples<N> {
    /// The filler of the unused entries (never handed out: NaN, so it could never read as safe).
    const UNSET: ValueSample<N> = ValueSample {
        value: f64::NAN,
        gradient: SVector::from_array_storage(nalgebra::ArrayStorage([[f64::NAN; N]; 1])),
        minimiser: Minimiser {
            time: f64::NAN,
            kind: MinimiserKind::Bound,
            tie: false,
            head_on: false,
        },
        horizon: f64::NAN,
    };

    /// The samples, obstacle i at index i.
    pub fn as_slice(&self) -> &[ValueSample<N>] {
        &self.samples[..self.len]
    }
}

impl<const N: usize> std::ops::Deref for ValueSamples<N> {
    type Target = [ValueSample<N>];
    fn deref(&self) -> &[ValueSample<N>] {
        self.as_slice()
    }
}

/// One obstacle of a [`RolloutValues`] as a value function of its own ([`RolloutValues::obstacle`]):
/// evaluating it integrates its own rollout, exactly as a [`crate::RolloutValue`] of that
/// obstacle with the same settings.
#[derive(Clone, Copy, Debug)]
pub struct ObstacleValue<'a, D, S> {
    values: &'a RolloutValues<D, S>,
    index: usize,
}

impl<D, S> ObstacleValue<'_, D, S> {
    /// The index of this obstacle in its [`RolloutValues`].
    pub fn index(&self) -> usize {
        self.index
    }

    /// The cap h_eta of this obstacle (+infinity with [`HorizonCap::Off`]).
    pub fn cap(&self) -> f64 {
        self.values.caps[self.index]
    }
}

impl<const N: usize, D: DynamicalSystem<N>, S: SafetyFunction<N>> ValueFunction<N>
    for ObstacleValue<'_, D, S>
{
    fn evaluate(&self, x: &SVector<f64, N>) -> Result<ValueSample<N>, Error> {
        let v = self.values;
        search_one(
            &v.ds,
            &v.safeties[self.index],
            &v.settings,
            &v.bound,
            v.caps[self.index],
            x,
            Static,
        )
        .map(|(sample, _)| sample)
    }
}

impl<const N: usize, D: DynamicalSystem<N>, S: SafetyFunction<N>> ValueInputs<N>
    for ObstacleValue<'_, D, S>
{
    type Ds = D;
    type Safety = S;
    fn ds(&self) -> &D {
        &self.values.ds
    }
    fn safety(&self) -> &S {
        &self.values.safeties[self.index]
    }
}
