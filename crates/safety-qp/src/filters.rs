//! Safety filters over a DS, a value function and obstacles: one call per control tick.

use crate::qp::{project_one, solve_small, Barrier, Constraint};
use crate::Error;
use ds_models::{all_finite, DynamicalSystem};
use geometry::{SafetyFunction, SafetyValue};
use nalgebra::SVector;
use reach_value::{TimedSample, ValueFunction, ValueSample};

/// What a filter did this tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FilterStatus {
    /// Every constraint holds for the nominal velocity: u = 0.
    Passthrough,
    /// The nominal velocity was corrected by the minimum-norm u (or modulated).
    Corrected,
    /// The constraints cannot all hold; the documented fallback was applied.
    Infeasible {
        /// What was commanded instead.
        fallback: Fallback,
    },
}

/// The command applied when the constraints are infeasible.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fallback {
    /// The minimum-norm correction for the first `kept` constraints in priority order (the stacked
    /// filter lists CBF-on-h first: not entering the obstacle wins over raising V). `kept = 0`
    /// means u = 0.
    Priority {
        /// How many of the highest-priority constraints are enforced.
        kept: usize,
    },
    /// Stop: u = -f, a zero velocity command.
    Stop,
}

/// Which fallback to apply when the constraints are infeasible.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum InfeasiblePolicy {
    /// Drop constraints from the lowest priority up until the rest is feasible ([`Fallback::Priority`]).
    #[default]
    Priority,
    /// Command zero velocity ([`Fallback::Stop`]).
    Stop,
}

/// The result of one filter tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilterOutcome<const N: usize> {
    /// The filtered velocity f(x) + u.
    pub command: SVector<f64, N>,
    /// The nominal velocity f(x).
    pub nominal: SVector<f64, N>,
    /// The correction u.
    pub correction: SVector<f64, N>,
    /// Slack delta of the Lyapunov constraint (0 for the other filters).
    pub slack: f64,
    /// What the filter did.
    pub status: FilterStatus,
    /// V(x) where the filter evaluates it.
    pub value: Option<f64>,
    /// h(x).
    pub safety: f64,
}

/// A safety filter: maps the state to a safe velocity command. `filter` does not allocate.
pub trait SafetyFilter<const N: usize>: Send + Sync {
    /// One control tick at state x.
    fn filter(&self, x: &SVector<f64, N>) -> Result<FilterOutcome<N>, Error>;
}

impl<const N: usize, T: SafetyFilter<N> + ?Sized> SafetyFilter<N> for &T {
    fn filter(&self, x: &SVector<f64, N>) -> Result<FilterOutcome<N>, Error> {
        (**self).filter(x)
    }
}

impl<const N: usize, T: SafetyFilter<N> + ?Sized> SafetyFilter<N> for Box<T> {
    fn filter(&self, x: &SVector<f64, N>) -> Result<FilterOutcome<N>, Error> {
        (**self).filter(x)
    }
}

impl<const N: usize, T: SafetyFilter<N> + ?Sized> SafetyFilter<N> for std::sync::Arc<T> {
    fn filter(&self, x: &SVector<f64, N>) -> Result<FilterOutcome<N>, Error> {
        (**self).filter(x)
    }
}

pub(crate) fn check_gain(what: &'static str, gain: f64) -> Result<(), Error> {
    if !gain.is_finite() {
        return Err(Error::NotFinite { what });
    }
    if gain <= 0.0 {
        return Err(Error::NotPositive { what, value: gain });
    }
    Ok(())
}

pub(crate) fn check_state<const N: usize>(x: &SVector<f64, N>) -> Result<(), Error> {
    if ds_models::all_finite(x) {
        Ok(())
    } else {
        Err(Error::NotFinite { what: "state x" })
    }
}

/// Solves the rows (priority order) with the exact small QP and applies the policy when they are
/// infeasible. Returns (u, delta, status).
fn solve_with_policy<const N: usize>(
    rows: &[Constraint<N>],
    slack_weight: Option<f64>,
    policy: InfeasiblePolicy,
    nominal: &SVector<f64, N>,
) -> (SVector<f64, N>, f64, FilterStatus) {
    let solved = if rows.len() == 1 && slack_weight.is_none() {
        project_one(&rows[0])
    } else {
        solve_small(rows, slack_weight)
    };
    if let Some(s) = solved {
        let status = if s.active == 0 {
            FilterStatus::Passthrough
        } else {
            FilterStatus::Corrected
        };
        return (s.correction, s.slack, status);
    }
    match policy {
        InfeasiblePolicy::Priority => {
            for kept in (0..rows.len()).rev() {
                if let Some(s) = solve_small(&rows[..kept], slack_weight) {
                    let fallback = Fallback::Priority { kept };
                    return (s.correction, s.slack, FilterStatus::Infeasible { fallback });
                }
            }
            let fallback = Fallback::Priority { kept: 0 };
            (SVector::zeros(), 0.0, FilterStatus::Infeasible { fallback })
        }
        InfeasiblePolicy::Stop => (
            -nominal,
            0.0,
            FilterStatus::Infeasible {
                fallback: Fallback::Stop,
            },
        ),
    }
}

/// The tick's outcome, checked: a command, correction, slack, V or h that is not finite is an
/// error, never a `Passthrough` or `Corrected` tick (docs/math.md, "Non-finite values").
pub(crate) fn outcome<const N: usize>(
    nominal: SVector<f64, N>,
    (correction, slack, status): (SVector<f64, N>, f64, FilterStatus),
    value: Option<f64>,
    safety: f64,
) -> Result<FilterOutcome<N>, Error> {
    let command = nominal + correction;
    if !(all_finite(&command) && all_finite(&correction) && slack.is_finite()) {
        return Err(Error::NotFinite {
            what: "filtered command",
        });
    }
    if !(safety.is_finite() && value.is_none_or(f64::is_finite)) {
        return Err(Error::NotFinite {
            what: "h(x) or V(x) of the tick",
        });
    }
    Ok(FilterOutcome {
        command,
        nominal,
        correction,
        slack,
        status,
        value,
        safety,
    })
}

/// The nominal velocity f(x), which every row is built from, must be finite.
pub(crate) fn nominal_velocity<const N: usize>(
    ds: &(impl DynamicalSystem<N> + ?Sized),
    x: &SVector<f64, N>,
) -> Result<SVector<f64, N>, Error> {
    let f = ds.velocity(x);
    if all_finite(&f) {
        Ok(f)
    } else {
        Err(Error::NotFinite {
            what: "nominal velocity f(x)",
        })
    }
}

/// V(x) and grad V(x) from the value function, checked finite (a NaN row would read as satisfied).
pub(crate) fn value_sample<const N: usize>(
    value: &(impl ValueFunction<N> + ?Sized),
    x: &SVector<f64, N>,
) -> Result<ValueSample<N>, Error> {
    timed_value_sample(value, x).map(|t| t.sample)
}

/// V(x), grad V(x) and dV/dt at fixed x (a moving obstacle's; 0 for a static one), checked finite.
pub(crate) fn timed_value_sample<const N: usize>(
    value: &(impl ValueFunction<N> + ?Sized),
    x: &SVector<f64, N>,
) -> Result<TimedSample<N>, Error> {
    let t = value.evaluate_timed(x)?;
    check_timed(&t)?;
    Ok(t)
}

/// A V(x), grad V(x) and dV/dt that are not all finite are an error (a NaN row would read as
/// satisfied).
pub(crate) fn check_timed<const N: usize>(t: &TimedSample<N>) -> Result<(), Error> {
    let v = &t.sample;
    if v.value.is_finite() && all_finite(&v.gradient) && t.time_derivative.is_finite() {
        Ok(())
    } else {
        Err(Error::NotFinite {
            what: "V(x), grad V(x) or dV/dt",
        })
    }
}

/// h(x) and grad h(x), checked finite.
pub(crate) fn safety_sample<const N: usize>(
    safety: &(impl SafetyFunction<N> + ?Sized),
    x: &SVector<f64, N>,
) -> Result<SafetyValue<N>, Error> {
    let h = safety.evaluate(x);
    if h.value.is_finite() && all_finite(&h.gradient) {
        Ok(h)
    } else {
        Err(Error::NotFinite {
            what: "h(x) or grad h(x)",
        })
    }
}

/// The nominal DS, unfiltered (the reference trajectory of the metrics).
pub struct Nominal<D, S> {
    ds: D,
    safety: S,
}

impl<D, S> Nominal<D, S> {
    /// The DS, with the safety function whose h is reported.
    pub fn new(ds: D, safety: S) -> Self {
        Self { ds, safety }
    }
}

impl<const N: usize, D: DynamicalSystem<N>, S: SafetyFunction<N>> SafetyFilter<N>
    for Nominal<D, S>
{
    fn filter(&self, x: &SVector<f64, N>) -> Result<FilterOutcome<N>, Error> {
        check_state(x)?;
        let f = nominal_velocity(&self.ds, x)?;
        let zero = (SVector::zeros(), 0.0, FilterStatus::Passthrough);
        outcome(f, zero, None, self.safety.value(x))
    }
}

/// Settings of [`CbfOnV`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct CbfOnVSettings {
    /// alpha_V > 0 (1/s): the barrier gain of grad V . (f + u) + alpha_V V >= 0.
    pub value_gain: f64,
    /// Fallback when grad V = 0 and the constraint is violated.
    pub infeasible: InfeasiblePolicy,
}

impl Default for CbfOnVSettings {
    /// The paper's experiments: alpha_V = 1 1/s, [`InfeasiblePolicy::Priority`].
    fn default() -> Self {
        Self {
            value_gain: 1.0,
            infeasible: InfeasiblePolicy::Priority,
        }
    }
}

impl CbfOnVSettings {
    /// These settings with [`CbfOnVSettings::value_gain`] set to `value_gain`.
    pub fn with_value_gain(mut self, value_gain: f64) -> Self {
        self.value_gain = value_gain;
        self
    }
    /// These settings with [`CbfOnVSettings::infeasible`] set to `infeasible`.
    pub fn with_infeasible(mut self, infeasible: InfeasiblePolicy) -> Self {
        self.infeasible = infeasible;
        self
    }
}

/// The paper's filter, Eq. (qp-safety): min ||u||^2 s.t. grad V . (f + u) + alpha_V V >= 0, by the
/// exact closed-form projection.
///
/// Caution (docs/math.md, "Which filter is safe from V < 0"): started from V < 0 outside the obstacle, this filter only
/// drives V up towards 0 and *can* collide (min h = -0.15 was seen). Use [`StackedFilter`] (the
/// default of the project) unless you know the state starts in {V >= 0}.
pub struct CbfOnV<D, V, S> {
    ds: D,
    value: V,
    safety: S,
    settings: CbfOnVSettings,
}

impl<D, V, S> CbfOnV<D, V, S> {
    /// The filter; the gain must be positive.
    pub fn new(ds: D, value: V, safety: S, settings: CbfOnVSettings) -> Result<Self, Error> {
        check_gain("value gain alpha_V", settings.value_gain)?;
        Ok(Self {
            ds,
            value,
            safety,
            settings,
        })
    }
}

impl<const N: usize, D, V, S> SafetyFilter<N> for CbfOnV<D, V, S>
where
    D: DynamicalSystem<N>,
    V: ValueFunction<N>,
    S: SafetyFunction<N>,
{
    fn filter(&self, x: &SVector<f64, N>) -> Result<FilterOutcome<N>, Error> {
        check_state(x)?;
        let f = nominal_velocity(&self.ds, x)?;
        let v = value_sample(&self.value, x)?;
        let row = Barrier {
            value: v.value,
            gradient: v.gradient,
            gain: self.settings.value_gain,
        }
        .constraint(&f);
        let solved = solve_with_policy(&[row], None, self.settings.infeasible, &f);
        outcome(f, solved, Some(v.value), self.safety.value(x))
    }
}

/// Settings of [`StackedFilter`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct StackedSettings {
    /// alpha_V > 0 (1/s) of the CBF on V.
    pub value_gain: f64,
    /// alpha_h > 0 (1/s) of the CBF on h.
    pub safety_gain: f64,
    /// Fallback when the two constraints are incompatible (default: keep CBF-on-h).
    pub infeasible: InfeasiblePolicy,
}

impl Default for StackedSettings {
    /// The paper's figures: alpha_V = alpha_h = 1 1/s, [`InfeasiblePolicy::Priority`].
    fn default() -> Self {
        Self {
            value_gain: 1.0,
            safety_gain: 1.0,
            infeasible: InfeasiblePolicy::Priority,
        }
    }
}

impl StackedSettings {
    /// These settings with [`StackedSettings::value_gain`] set to `value_gain`.
    pub fn with_value_gain(mut self, value_gain: f64) -> Self {
        self.value_gain = value_gain;
        self
    }
    /// These settings with [`StackedSettings::safety_gain`] set to `safety_gain`.
    pub fn with_safety_gain(mut self, safety_gain: f64) -> Self {
        self.safety_gain = safety_gain;
        self
    }
    /// These settings with [`StackedSettings::infeasible`] set to `infeasible`.
    pub fn with_infeasible(mut self, infeasible: InfeasiblePolicy) -> Self {
        self.infeasible = infeasible;
        self
    }
}

/// The stacked filter of Sec. "Saddle point removal": min ||u||^2 s.t. grad h . (f + u) +
/// alpha_h h >= 0 and grad V . (f + u) + alpha_V V >= 0, solved exactly by active-set enumeration.
/// The project's default filter: CBF-on-h keeps the state out of the obstacle even from V < 0,
/// CBF-on-V removes the head-on stall (tangential escape).
pub struct StackedFilter<D, V, S> {
    ds: D,
    value: V,
    safety: S,
    settings: StackedSettings,
}

impl<D, V, S> StackedFilter<D, V, S> {
    /// The filter; both gains must be positive.
    pub fn new(ds: D, value: V, safety: S, settings: StackedSettings) -> Result<Self, Error> {
        check_gain("value gain alpha_V", settings.value_gain)?;
        check_gain("safety gain alpha_h", settings.safety_gain)?;
        Ok(Self {
            ds,
            value,
            safety,
            settings,
        })
    }
}

impl<const N: usize, D, V, S> SafetyFilter<N> for StackedFilter<D, V, S>
where
    D: DynamicalSystem<N>,
    V: ValueFunction<N>,
    S: SafetyFunction<N>,
{
    fn filter(&self, x: &SVector<f64, N>) -> Result<FilterOutcome<N>, Error> {
        check_state(x)?;
        let f = nominal_velocity(&self.ds, x)?;
        let v = value_sample(&self.value, x)?;
        let h = safety_sample(&self.safety, x)?;
        let rows = [
            Barrier {
                value: h.value,
                gradient: h.gradient,
                gain: self.settings.safety_gain,
            }
            .constraint(&f),
            Barrier {
                value: v.value,
                gradient: v.gradient,
                gain: self.settings.value_gain,
            }
            .constraint(&f),
        ];
        let solved = solve_with_policy(&rows, None, self.settings.infeasible, &f);
        outcome(f, solved, Some(v.value), h.value)
    }
}

/// Settings of [`LyapunovSlackFilter`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct LyapunovSlackSettings {
    /// alpha_V > 0 (1/s) of the CBF on V.
    pub value_gain: f64,
    /// alpha_VL > 0 (1/s) of the Lyapunov condition grad V_L . (f + u) + alpha_VL V_L <= delta.
    pub lyapunov_gain: f64,
    /// w > 0: cost w delta^2 of the slack (units of u^2 / delta^2).
    pub slack_weight: f64,
    /// Fallback when the CBF on V cannot hold.
    pub infeasible: InfeasiblePolicy,
}

impl Default for LyapunovSlackSettings {
    /// The paper's LASA panel (b): alpha_V = 1 1/s, w = 10, [`InfeasiblePolicy::Priority`];
    /// alpha_VL = 1 1/s here, where the panel takes the DS's certified decay rate alpha_L (set
    /// `lyapunov_gain` to it: [`LyapunovSlackSettings::with_lyapunov_gain`]).
    fn default() -> Self {
        Self {
            value_gain: 1.0,
            lyapunov_gain: 1.0,
            slack_weight: 10.0,
            infeasible: InfeasiblePolicy::Priority,
        }
    }
}

impl LyapunovSlackSettings {
    /// These settings with [`LyapunovSlackSettings::value_gain`] set to `value_gain`.
    pub fn with_value_gain(mut self, value_gain: f64) -> Self {
        self.value_gain = value_gain;
        self
    }
    /// These settings with [`LyapunovSlackSettings::lyapunov_gain`] set to `lyapunov_gain`.
    pub fn with_lyapunov_gain(mut self, lyapunov_gain: f64) -> Self {
        self.lyapunov_gain = lyapunov_gain;
        self
    }
    /// These settings with [`LyapunovSlackSettings::slack_weight`] set to `slack_weight`.
    pub fn with_slack_weight(mut self, slack_weight: f64) -> Self {
        self.slack_weight = slack_weight;
        self
    }
    /// These settings with [`LyapunovSlackSettings::infeasible`] set to `infeasible`.
    pub fn with_infeasible(mut self, infeasible: InfeasiblePolicy) -> Self {
        self.infeasible = infeasible;
        self
    }
}

/// Eq. (qp-safety1): min ||u||^2 / 2 + w delta^2 s.t. grad V . (f + u) + alpha_V V >= 0,
/// grad V_L . (f + u) + alpha_VL V_L <= delta, delta >= 0, with V_L the DS's certificate. Solved
/// exactly by active-set enumeration (checked against Clarabel in the tests).
pub struct LyapunovSlackFilter<D, V, S> {
    ds: D,
    value: V,
    safety: S,
    settings: LyapunovSlackSettings,
}

impl<D, V, S> LyapunovSlackFilter<D, V, S> {
    /// The filter; gains and weight must be positive.
    pub fn new(ds: D, value: V, safety: S, settings: LyapunovSlackSettings) -> Result<Self, Error> {
        check_gain("value gain alpha_V", settings.value_gain)?;
        check_gain("Lyapunov gain alpha_VL", settings.lyapunov_gain)?;
        check_gain("slack weight w", settings.slack_weight)?;
        Ok(Self {
            ds,
            value,
            safety,
            settings,
        })
    }
}

/// The rows of Eq. (qp-safety1) in priority order: CBF on V, Lyapunov with slack, delta >= 0.
pub fn lyapunov_slack_rows<const N: usize>(
    nominal: &SVector<f64, N>,
    value: &Barrier<N>,
    lyapunov: f64,
    lyapunov_gradient: &SVector<f64, N>,
    lyapunov_gain: f64,
) -> [Constraint<N>; 3] {
    [
        value.constraint(nominal),
        // grad V_L . (f + u) + alpha V_L <= delta  <=>  -grad V_L . u + delta >= grad V_L . f + alpha V_L
        Constraint {
            normal: -lyapunov_gradient,
            slack: 1.0,
            bound: lyapunov_gradient.dot(nominal) + lyapunov_gain * lyapunov,
        },
        Constraint {
            normal: SVector::zeros(),
            slack: 1.0,
            bound: 0.0,
        },
    ]
}

impl<const N: usize, D, V, S> SafetyFilter<N> for LyapunovSlackFilter<D, V, S>
where
    D: DynamicalSystem<N>,
    V: ValueFunction<N>,
    S: SafetyFunction<N>,
{
    fn filter(&self, x: &SVector<f64, N>) -> Result<FilterOutcome<N>, Error> {
        check_state(x)?;
        let f = nominal_velocity(&self.ds, x)?;
        let v = value_sample(&self.value, x)?;
        let (lyapunov, lyapunov_gradient) = self.ds.certificate().lyapunov_and_gradient(x);
        if !(lyapunov.is_finite() && all_finite(&lyapunov_gradient)) {
            return Err(Error::NotFinite {
                what: "V_L(x) or grad V_L(x)",
            });
        }
        let rows = lyapunov_slack_rows(
            &f,
            &Barrier {
                value: v.value,
                gradient: v.gradient,
                gain: self.settings.value_gain,
            },
            lyapunov,
            &lyapunov_gradient,
            self.settings.lyapunov_gain,
        );
        let solved = solve_with_policy(
            &rows,
            Some(self.settings.slack_weight),
            self.settings.infeasible,
            &f,
        );
        outcome(f, solved, Some(v.value), self.safety.value(x))
    }
}

/// Settings of [`CbfOnH`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct CbfOnHSettings {
    /// alpha_h > 0 (1/s) of grad h . (f + u) + alpha_h h >= 0.
    pub safety_gain: f64,
}

impl Default for CbfOnHSettings {
    /// The paper's figures: alpha_h = 1 1/s.
    fn default() -> Self {
        Self { safety_gain: 1.0 }
    }
}

impl CbfOnHSettings {
    /// These settings with [`CbfOnHSettings::safety_gain`] set to `safety_gain`.
    pub fn with_safety_gain(mut self, safety_gain: f64) -> Self {
        self.safety_gain = safety_gain;
        self
    }
}

/// The geometric baseline (Sec. "Geometric CBF"): min ||u||^2 s.t. grad h . (f + u) + alpha_h h >= 0,
/// by the closed-form projection. It removes only the inward normal component of f, so it stalls
/// on the boundary in a head-on approach.
pub struct CbfOnH<D, S> {
    ds: D,
    safety: S,
    settings: CbfOnHSettings,
}

impl<D, S> CbfOnH<D, S> {
    /// The filter; the gain must be positive.
    pub fn new(ds: D, safety: S, settings: CbfOnHSettings) -> Result<Self, Error> {
        check_gain("safety gain alpha_h", settings.safety_gain)?;
        Ok(Self {
            ds,
            safety,
            settings,
        })
    }
}

impl<const N: usize, D: DynamicalSystem<N>, S: SafetyFunction<N>> SafetyFilter<N> for CbfOnH<D, S> {
    fn filter(&self, x: &SVector<f64, N>) -> Result<FilterOutcome<N>, Error> {
        check_state(x)?;
        let f = nominal_velocity(&self.ds, x)?;
        let h = safety_sample(&self.safety, x)?;
        let row = Barrier {
            value: h.value,
            gradient: h.gradient,
            gain: self.settings.safety_gain,
        }
        .constraint(&f);
        let solved = solve_with_policy(&[row], None, InfeasiblePolicy::Priority, &f);
        outcome(f, solved, None, h.value)
    }
}
