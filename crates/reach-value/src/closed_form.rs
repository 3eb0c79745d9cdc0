//! V for a DS with a closed-form flow (paper, Sec. "Analytical DS").

use crate::scan::{bracketed_root, Candidate, Tracker};
use crate::{
    check_minimiser_tolerances, check_state, validate_common, BoundHorizon, Error, Horizon,
    HorizonCap, MinimiserKind, ValueFunction, ValueSample,
};
use ds_models::Flow;
use geometry::SafetyFunction;
use nalgebra::{SMatrix, SVector};

/// Settings of [`ClosedFormValue`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosedFormSettings {
    /// The truncation horizon T(x).
    pub horizon: Horizon,
    /// Whether V is capped at h_eta.
    pub cap: HorizonCap,
    /// Number of intervals of the uniform tau grid on [0, T(x)] on which sign changes of
    /// d/dtau h(phi_tau x) are looked for (each bracket is then refined).
    pub grid_intervals: usize,
    /// Absolute tolerance on the minimiser time tau* (seconds).
    pub time_tolerance: f64,
    /// Two local minima whose values differ by at most this are a tie (length unit).
    pub tie_tolerance: f64,
}

impl Default for ClosedFormSettings {
    fn default() -> Self {
        Self {
            horizon: Horizon::default(),
            cap: HorizonCap::default(),
            grid_intervals: 64,
            time_tolerance: 1e-12,
            tie_tolerance: 1e-9,
        }
    }
}

/// V(x) = min over tau in [0, T(x)] of h(phi_tau(x)) (Eq. truncated-value; capped at h_eta by
/// default) for a DS whose flow is known in closed form (linear, spiral).
///
/// The minimiser is found without sampling error: d/dtau h(phi_tau x) = grad h . f is evaluated on a
/// uniform grid, every sign change from - to + brackets a local minimum, which is refined by
/// Brent's root finder on that derivative to `time_tolerance` (so a sharp minimum between grid
/// points, e.g. a path through the centre of a ball, is not missed). tau = 0 and tau = T are
/// candidates when h increases at 0 or decreases at T.
#[derive(Clone, Debug)]
pub struct ClosedFormValue<D, S> {
    ds: D,
    safety: S,
    settings: ClosedFormSettings,
    bound: BoundHorizon,
    cap: f64,
}

impl<D, S> ClosedFormValue<D, S> {
    /// The value function of `ds` for the safety function `safety`; checks the settings and
    /// Assumption 3 (the obstacle is clear of the eta-ball around x*).
    pub fn new<const N: usize>(
        ds: D,
        safety: S,
        settings: ClosedFormSettings,
    ) -> Result<Self, Error>
    where
        D: Flow<N>,
        S: SafetyFunction<N>,
    {
        if settings.grid_intervals == 0 {
            return Err(Error::NotPositive {
                what: "grid_intervals",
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
    pub fn settings(&self) -> &ClosedFormSettings {
        &self.settings
    }

    /// The cap h_eta (+infinity with [`HorizonCap::Off`]).
    pub fn cap(&self) -> f64 {
        self.cap
    }
}

impl<const N: usize, D: Flow<N>, S: SafetyFunction<N>> ValueFunction<N> for ClosedFormValue<D, S> {
    fn evaluate(&self, x: &SVector<f64, N>) -> Result<ValueSample<N>, Error> {
        check_state(x)?;
        let (ds, safety) = (&self.ds, &self.safety);
        let horizon = self.bound.time(ds.certificate(), x);
        let t_end = horizon.time;
        let mut tracker = Tracker::new(self.settings.tie_tolerance);
        let candidate = |time: f64, y: &SVector<f64, N>, kind: MinimiserKind| {
            let s = safety.evaluate(y);
            Candidate {
                time,
                value: s.value,
                grad_h: s.gradient,
                velocity: ds.velocity(y),
                sensitivity: if time == 0.0 {
                    SMatrix::identity()
                } else {
                    ds.sensitivity(x, time)
                },
                kind,
            }
        };
        let rate = |y: &SVector<f64, N>| safety.evaluate(y).gradient.dot(&ds.velocity(y));

        if t_end == 0.0 {
            tracker.offer(candidate(0.0, x, MinimiserKind::Start));
            return Ok(tracker.finish(&horizon, self.cap));
        }
        let n = self.settings.grid_intervals;
        let dt = t_end / n as f64;
        let mut previous = 0.0;
        ds.sample_flow(x, dt, n + 1, &mut |k, y| {
            let d = rate(y);
            if k == 0 {
                if d >= 0.0 {
                    tracker.offer(candidate(0.0, x, MinimiserKind::Start));
                }
            } else if previous < 0.0 && d >= 0.0 {
                let (a, b) = (
                    (k - 1) as f64 * dt,
                    if k == n { t_end } else { k as f64 * dt },
                );
                let t = bracketed_root(
                    |t| rate(&ds.flow(x, t)),
                    a,
                    b,
                    previous,
                    d,
                    self.settings.time_tolerance,
                );
                tracker.offer(candidate(t, &ds.flow(x, t), MinimiserKind::Interior));
            }
            if k == n && d < 0.0 {
                tracker.offer(candidate(
                    t_end,
                    &ds.flow(x, t_end),
                    MinimiserKind::HorizonEnd,
                ));
            }
            previous = d;
        });
        Ok(tracker.finish(&horizon, self.cap))
    }
}
