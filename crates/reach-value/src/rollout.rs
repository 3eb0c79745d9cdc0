//! V for any DS by numerical rollout (paper, Secs. "Neural ODE" and "LPV-DS").

use crate::ode::{integrate, DenseStep, Failure, OdeState, Tolerances};
use crate::scan::{bracketed_root, Candidate, Tracker};
use crate::{
    check_minimiser_tolerances, check_state, check_tolerance, validate_common, BoundHorizon, Error,
    Horizon, HorizonCap, MinimiserKind, ValueFunction, ValueSample,
};
use ds_models::DynamicalSystem;
use geometry::SafetyFunction;
use nalgebra::{SMatrix, SVector};
use std::ops::ControlFlow;

/// Settings of [`RolloutValue`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RolloutSettings {
    /// The truncation horizon T(x).
    pub horizon: Horizon,
    /// Whether V is capped at h_eta.
    pub cap: HorizonCap,
    /// Relative error tolerance of the Dormand-Prince steps (on the state and the sensitivity).
    pub relative_tolerance: f64,
    /// Absolute error tolerance of the Dormand-Prince steps (state length unit).
    pub absolute_tolerance: f64,
    /// Dense-output samples per accepted step on which sign changes of d/dtau h are looked for.
    pub samples_per_step: usize,
    /// Absolute tolerance on the minimiser time tau* (seconds).
    pub time_tolerance: f64,
    /// Two local minima whose values differ by at most this are a tie (length unit).
    pub tie_tolerance: f64,
    /// The integration fails with a typed error past this many steps.
    pub max_steps: usize,
}

impl Default for RolloutSettings {
    fn default() -> Self {
        Self {
            horizon: Horizon::default(),
            cap: HorizonCap::default(),
            relative_tolerance: 1e-8,
            absolute_tolerance: 1e-10,
            samples_per_step: 4,
            time_tolerance: 1e-12,
            tie_tolerance: 1e-9,
            max_steps: 100_000,
        }
    }
}

/// V(x) = min over tau in [0, T(x)] of h(phi_tau(x)) for any DS, by integrating the augmented
/// system x' = f(x), S' = J_f(x) S, S(0) = I (the variational equation, for grad V) with adaptive
/// Dormand-Prince 5(4). Minima are bracketed on the dense output (`samples_per_step` points per
/// step) by sign changes of grad h . f and refined on the interpolant with Brent's root finder.
/// With the h_eta cap (the default) the integration stops as soon as the Lyapunov sublevel set the
/// rollout has entered provably keeps h above the minimum found (at the latest in the eta-ball),
/// which gives the same V exactly and is usually much shorter than T(x).
#[derive(Clone, Debug)]
pub struct RolloutValue<D, S> {
    ds: D,
    safety: S,
    settings: RolloutSettings,
    bound: BoundHorizon,
    cap: f64,
}

/// The augmented state (x, S) of the variational equation.
#[derive(Clone, Copy, Debug)]
struct Augmented<const N: usize> {
    x: SVector<f64, N>,
    s: SMatrix<f64, N, N>,
}

impl<const N: usize> OdeState for Augmented<N> {
    #[inline]
    fn scale(&self, a: f64) -> Self {
        Self {
            x: self.x * a,
            s: self.s * a,
        }
    }
    #[inline]
    fn add_scaled(&self, a: f64, o: &Self) -> Self {
        Self {
            x: self.x + o.x * a,
            s: self.s + o.s * a,
        }
    }
    fn len() -> usize {
        N + N * N
    }
    #[inline]
    fn scaled_sum_squares(err: &Self, y0: &Self, y1: &Self, atol: f64, rtol: f64) -> f64 {
        let mut sum = 0.0;
        for i in 0..N {
            let sc = atol + rtol * y0.x[i].abs().max(y1.x[i].abs());
            sum += (err.x[i] / sc).powi(2);
        }
        for i in 0..N * N {
            let sc = atol + rtol * y0.s[i].abs().max(y1.s[i].abs());
            sum += (err.s[i] / sc).powi(2);
        }
        sum
    }
    #[inline]
    fn weighted_sum_squares(v: &Self, y: &Self, atol: f64, rtol: f64) -> f64 {
        Self::scaled_sum_squares(v, y, y, atol, rtol)
    }
}

impl<D, S> RolloutValue<D, S> {
    /// The rollout value function; checks the settings and Assumption 3.
    pub fn new<const N: usize>(ds: D, safety: S, settings: RolloutSettings) -> Result<Self, Error>
    where
        D: DynamicalSystem<N>,
        S: SafetyFunction<N>,
    {
        check_tolerance("relative_tolerance", settings.relative_tolerance)?;
        check_tolerance("absolute_tolerance", settings.absolute_tolerance)?;
        if settings.samples_per_step == 0 || settings.max_steps == 0 {
            return Err(Error::NotPositive {
                what: "samples_per_step and max_steps",
                value: 0.0,
            });
        }
        check_minimiser_tolerances(settings.time_tolerance, settings.tie_tolerance)?;
        let (bound, cap) = validate_common(&ds, &safety, &settings.horizon, settings.cap)?;
        Ok(Self {
            ds,
            safety,
            settings,
            bound,
            cap,
        })
    }

    /// The DS.
    pub fn ds(&self) -> &D {
        &self.ds
    }

    /// The safety function.
    pub fn safety(&self) -> &S {
        &self.safety
    }

    /// The settings.
    pub fn settings(&self) -> &RolloutSettings {
        &self.settings
    }

    /// The cap h_eta (+infinity with [`HorizonCap::Off`]).
    pub fn cap(&self) -> f64 {
        self.cap
    }
}

impl<const N: usize, D: DynamicalSystem<N>, S: SafetyFunction<N>> ValueFunction<N>
    for RolloutValue<D, S>
{
    fn evaluate(&self, x: &SVector<f64, N>) -> Result<ValueSample<N>, Error> {
        check_state(x)?;
        let (ds, safety, settings) = (&self.ds, &self.safety, &self.settings);
        let horizon = self.bound.time(ds.certificate(), x);
        let t_end = horizon.time;
        let mut tracker = Tracker::new(settings.tie_tolerance);
        let candidate = |time: f64, y: &Augmented<N>, kind: MinimiserKind| {
            let s = safety.evaluate(&y.x);
            Candidate {
                time,
                value: s.value,
                grad_h: s.gradient,
                velocity: ds.velocity(&y.x),
                sensitivity: y.s,
                kind,
            }
        };
        let rate = |y: &SVector<f64, N>| safety.evaluate(y).gradient.dot(&ds.velocity(y));
        let start = Augmented {
            x: *x,
            s: SMatrix::identity(),
        };
        let mut previous = rate(x);
        if previous >= 0.0 || t_end == 0.0 {
            tracker.offer(candidate(0.0, &start, MinimiserKind::Start));
        }
        if t_end == 0.0 {
            return Ok(tracker.finish(&horizon, self.cap));
        }
        let m = settings.samples_per_step;
        // With the h_eta cap the integration can stop early, exactly: from a state y the rollout
        // stays in {V_L <= V_L(y)} (V_L decreases), inside the ball of radius
        // r = sqrt(V_L(y) / c1) around x*, where h >= lower_bound_on_ball(x*, r). Once that bound
        // reaches h_eta or exceeds the best minimum so far (by the tie tolerance), nothing later
        // can lower V or tie with it. At r = eta this is
        // the eta-ball itself. The certified horizon T(x) is only a bound on that time and can be
        // far longer (alpha_L is conservative for learned DS).
        let certificate = ds.certificate();
        let stop_early = settings.cap == HorizonCap::EtaBall;
        let cap = self.cap;
        let mut entered = false;
        let tolerances = Tolerances {
            rtol: settings.relative_tolerance,
            atol: settings.absolute_tolerance,
            max_steps: settings.max_steps,
        };
        let rhs = |y: &Augmented<N>| {
            let (f, j) = ds.velocity_and_jacobian(&y.x);
            Augmented { x: f, s: j * y.s }
        };
        let observe = |step: &DenseStep<Augmented<N>>| {
            let mut theta_prev = 0.0;
            for j in 1..=m {
                let theta = j as f64 / m as f64;
                let y = if j == m { step.y1 } else { step.at(theta) };
                let d = rate(&y.x);
                if previous < 0.0 && d >= 0.0 {
                    let tol = settings.time_tolerance / step.h;
                    let th = bracketed_root(
                        |th| rate(&step.at(th).x),
                        theta_prev,
                        theta,
                        previous,
                        d,
                        tol,
                    );
                    let y = step.at(th);
                    tracker.offer(candidate(
                        step.t0 + th * step.h,
                        &y,
                        MinimiserKind::Interior,
                    ));
                }
                previous = d;
                theta_prev = theta;
            }
            if stop_early {
                let r = (certificate.lyapunov(&step.y1.x).max(0.0) / certificate.c1()).sqrt();
                let floor = if r <= settings.horizon.eta {
                    cap
                } else {
                    safety.lower_bound_on_ball(ds.attractor(), r)
                };
                // Past the tie tolerance, so that a later tie would still be seen.
                if floor >= cap || floor > tracker.best_value() + settings.tie_tolerance {
                    entered = true;
                    return ControlFlow::Break(());
                }
            }
            ControlFlow::Continue(())
        };
        let end = integrate(rhs, start, t_end, &tolerances, observe).map_err(|f| match f {
            Failure::StepLimit { time } => Error::IntegrationFailed {
                time,
                reason: "step limit reached",
            },
            Failure::StepTooSmall { time } => Error::IntegrationFailed {
                time,
                reason: "step size underflow",
            },
            Failure::NotFinite { time } => Error::IntegrationFailed {
                time,
                reason: "state became non-finite",
            },
        })?;
        if previous < 0.0 && !entered {
            tracker.offer(candidate(t_end, &end, MinimiserKind::HorizonEnd));
        }
        Ok(tracker.finish(&horizon, self.cap))
    }
}
