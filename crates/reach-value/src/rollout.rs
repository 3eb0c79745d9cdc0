//! V for any DS by numerical rollout (paper, Secs. "Neural ODE" and "LPV-DS").

use crate::closed_form::non_finite;
use crate::moving::{check_uncapped, Constant, Motion, Predictive, Static};
use crate::ode::{integrate, DenseStep, Failure, OdeState, Tolerances};
use crate::scan::{bracketed_root, Candidate, Tracker};
use crate::search::{certify, Path, Probe, Search};
use crate::{
    check_horizon, check_limit, check_search, check_state, check_tolerance, eta_cap,
    validate_common, BoundHorizon, Error, Horizon, HorizonCap, HorizonTime, MinimiserKind,
    TimedSample, ValueFunction, ValueSample,
};
use ds_models::DynamicalSystem;
use geometry::SafetyFunction;
use nalgebra::{SMatrix, SVector};
use std::ops::ControlFlow;

/// The most dense-output samples per step (`samples_per_step`).
pub const MAX_SAMPLES_PER_STEP: usize = 1024;

/// The largest step limit accepted (`max_steps`).
pub const MAX_STEPS: usize = 10_000_000;

/// Settings of [`RolloutValue`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct RolloutSettings {
    /// The truncation horizon T(x).
    pub horizon: Horizon,
    /// Whether V is capped at h_eta.
    pub cap: HorizonCap,
    /// Relative error tolerance of the Dormand-Prince steps (on the state and the sensitivity).
    pub relative_tolerance: f64,
    /// Absolute error tolerance of the Dormand-Prince steps (state length unit).
    pub absolute_tolerance: f64,
    /// Dense-output samples per accepted step on which sign changes of d/dtau h are looked for
    /// first (1 to [`MAX_SAMPLES_PER_STEP`]); the search refines further where it must.
    pub samples_per_step: usize,
    /// Absolute tolerance on the minimiser time tau* (seconds).
    pub time_tolerance: f64,
    /// Two local minima whose values differ by at most this are a tie (length unit).
    pub tie_tolerance: f64,
    /// The search guarantee (length unit): no point of the computed rollout (the dense output)
    /// has h below V by more than this (docs/math.md, "Minimum search").
    pub value_tolerance: f64,
    /// Probes the search may add to the dense-output samples per evaluation (at most
    /// [`crate::MAX_REFINEMENTS`]); past it, V is a certified lower bound
    /// ([`MinimiserKind::Bound`]).
    pub max_refinements: usize,
    /// The integration fails with a typed error past this many steps (1 to [`MAX_STEPS`]).
    pub max_steps: usize,
}

impl Default for RolloutSettings {
    fn default() -> Self {
        Self {
            horizon: Horizon::default(),
            cap: HorizonCap::default(),
            relative_tolerance: 1e-8,
            absolute_tolerance: 1e-10,
            samples_per_step: 1,
            time_tolerance: 1e-12,
            tie_tolerance: 1e-9,
            value_tolerance: 1e-7,
            max_refinements: 10_000,
            max_steps: 100_000,
        }
    }
}

impl RolloutSettings {
    /// These settings with [`RolloutSettings::horizon`] set to `horizon`.
    pub fn with_horizon(mut self, horizon: Horizon) -> Self {
        self.horizon = horizon;
        self
    }
    /// These settings with [`RolloutSettings::cap`] set to `cap`.
    pub fn with_cap(mut self, cap: HorizonCap) -> Self {
        self.cap = cap;
        self
    }
    /// These settings with [`RolloutSettings::relative_tolerance`] set to `relative_tolerance`.
    pub fn with_relative_tolerance(mut self, relative_tolerance: f64) -> Self {
        self.relative_tolerance = relative_tolerance;
        self
    }
    /// These settings with [`RolloutSettings::absolute_tolerance`] set to `absolute_tolerance`.
    pub fn with_absolute_tolerance(mut self, absolute_tolerance: f64) -> Self {
        self.absolute_tolerance = absolute_tolerance;
        self
    }
    /// These settings with [`RolloutSettings::samples_per_step`] set to `samples_per_step`.
    pub fn with_samples_per_step(mut self, samples_per_step: usize) -> Self {
        self.samples_per_step = samples_per_step;
        self
    }
    /// These settings with [`RolloutSettings::time_tolerance`] set to `time_tolerance`.
    pub fn with_time_tolerance(mut self, time_tolerance: f64) -> Self {
        self.time_tolerance = time_tolerance;
        self
    }
    /// These settings with [`RolloutSettings::tie_tolerance`] set to `tie_tolerance`.
    pub fn with_tie_tolerance(mut self, tie_tolerance: f64) -> Self {
        self.tie_tolerance = tie_tolerance;
        self
    }
    /// These settings with [`RolloutSettings::value_tolerance`] set to `value_tolerance`.
    pub fn with_value_tolerance(mut self, value_tolerance: f64) -> Self {
        self.value_tolerance = value_tolerance;
        self
    }
    /// These settings with [`RolloutSettings::max_refinements`] set to `max_refinements`.
    pub fn with_max_refinements(mut self, max_refinements: usize) -> Self {
        self.max_refinements = max_refinements;
        self
    }
    /// These settings with [`RolloutSettings::max_steps`] set to `max_steps`.
    pub fn with_max_steps(mut self, max_steps: usize) -> Self {
        self.max_steps = max_steps;
        self
    }
}

/// V(x) = min over tau in [0, T(x)] of h(phi_tau(x)) for any DS, by integrating the augmented
/// system x' = f(x), S' = J_f(x) S, S(0) = I (the variational equation, for grad V) with adaptive
/// Dormand-Prince 5(4). The minimum search runs on the dense output y(tau), a quartic per step
/// (docs/math.md, "Minimum search"): sign changes of d/dtau h(y(tau)) on `samples_per_step`
/// points per step bracket local minima, refined with Brent's root finder; every other interval
/// is certified by a lower bound of h from the polynomial's speed and acceleration bounds and the
/// safety function's smoothness (or its bound over a ball), or bisected. The guarantee: V is
/// attained on the computed rollout, and no point of it has h below V - `value_tolerance`; the
/// computed rollout follows the true one to the integration tolerances.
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
pub(crate) struct Augmented<const N: usize> {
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
        check_settings(&settings)?;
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

    /// Replaces the obstacle (a moving obstacle, in the paper's quasi-static use: its pose
    /// updated at each control tick, e.g. a [`geometry::Translated`] shape moved, and V
    /// re-evaluated, with no rebuild; docs/math.md, "Moving obstacles"). Re-checks Assumption 3 and recomputes the cap h_eta exactly
    /// as [`Self::new`] does, so the value function afterwards equals one built with `safety`;
    /// on error ([`Error::AttractorNotClear`]: the obstacle reaches into the eta-ball around
    /// x*) the old obstacle stays. Allocates nothing (for a `Translated<Ball<N>, N>`, it copies
    /// the shape).
    pub fn set_safety<const N: usize>(&mut self, safety: S) -> Result<(), Error>
    where
        D: DynamicalSystem<N>,
        S: SafetyFunction<N>,
    {
        self.cap = eta_cap(
            &self.ds,
            &safety,
            self.settings.horizon.eta,
            self.settings.cap,
        )?;
        self.safety = safety;
        Ok(())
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

/// Checks every setting of a rollout value function against its documented range (shared by
/// [`RolloutValue`] and [`crate::RolloutValues`]).
pub(crate) fn check_settings(settings: &RolloutSettings) -> Result<(), Error> {
    check_tolerance("relative_tolerance", settings.relative_tolerance)?;
    check_tolerance("absolute_tolerance", settings.absolute_tolerance)?;
    check_limit(
        "samples_per_step",
        settings.samples_per_step,
        1,
        MAX_SAMPLES_PER_STEP,
    )?;
    check_limit("max_steps", settings.max_steps, 1, MAX_STEPS)?;
    check_search(
        settings.max_refinements,
        settings.time_tolerance,
        settings.tie_tolerance,
        settings.value_tolerance,
    )
}

/// One accepted step's dense output, as the minimum search sees it: the state part of the
/// interpolant in the monomial basis, y(theta) = sum_k c_k theta^k, tau = t0 + theta h, and
/// g(tau) = h(z(tau)) on the relative path z(tau) = y(tau) - v tau of the obstacle's motion
/// (z = y for a static obstacle; docs/math.md, "Moving obstacles").
struct StepPath<'a, D, S, M, const N: usize> {
    ds: &'a D,
    safety: &'a S,
    tracker: &'a mut Tracker<N>,
    step: &'a DenseStep<Augmented<N>>,
    polynomial: &'a StepPolynomial<N>,
    time_tolerance: f64,
    motion: M,
}

/// The state part of one step's interpolant in the monomial basis and the norms of its
/// coefficients: computed once per accepted step, whichever obstacles search it.
pub(crate) struct StepPolynomial<const N: usize> {
    c: [SVector<f64, N>; 5],
    /// ||c_k|| for k >= 1.
    norms: [f64; 5],
}

impl<const N: usize> StepPolynomial<N> {
    #[inline]
    pub(crate) fn of(step: &DenseStep<Augmented<N>>) -> Self {
        let c = step.monomial_of(|y| y.x);
        Self {
            c,
            // ||c_0|| never enters the speed or acceleration bounds.
            norms: [0.0, c[1].norm(), c[2].norm(), c[3].norm(), c[4].norm()],
        }
    }
}

impl<'a, D: DynamicalSystem<N>, S: SafetyFunction<N>, M: Motion<N>, const N: usize>
    StepPath<'a, D, S, M, N>
{
    fn new(
        ds: &'a D,
        safety: &'a S,
        tracker: &'a mut Tracker<N>,
        step: &'a DenseStep<Augmented<N>>,
        polynomial: &'a StepPolynomial<N>,
        time_tolerance: f64,
        motion: M,
    ) -> Self {
        Self {
            ds,
            safety,
            tracker,
            step,
            polynomial,
            time_tolerance,
            motion,
        }
    }

    /// y(tau) and dy/dtau of the interpolant.
    #[inline]
    fn state(&self, t: f64) -> (SVector<f64, N>, SVector<f64, N>) {
        let th = (t - self.step.t0) / self.step.h;
        let c = &self.polynomial.c;
        let y = c[0] + (c[1] + (c[2] + (c[3] + c[4] * th) * th) * th) * th;
        let dy = c[1] + (c[2] * 2.0 + (c[3] * 3.0 + c[4] * (4.0 * th)) * th) * th;
        (y, dy / self.step.h)
    }

    fn probe_state(
        &self,
        t: f64,
        y: &SVector<f64, N>,
        dy: &SVector<f64, N>,
    ) -> Result<Probe<N>, Error> {
        let s = self.safety.evaluate(&self.motion.relative(y, t));
        let dz = self.motion.relative_velocity(dy);
        let d = s.gradient.dot(&dz);
        if !(s.value.is_finite() && d.is_finite()) {
            return Err(non_finite(&s.value, &s.gradient, &dz));
        }
        Ok(Probe {
            t,
            g: s.value,
            d,
            y: *y,
            minimiser: false,
            extra: (),
        })
    }
}

impl<D: DynamicalSystem<N>, S: SafetyFunction<N>, M: Motion<N>, const N: usize> Path<N>
    for StepPath<'_, D, S, M, N>
{
    type Extra = ();

    fn probe(&mut self, t: f64) -> Result<Probe<N>, Error> {
        let (y, dy) = self.state(t);
        self.probe_state(t, &y, &dy)
    }

    /// On [a, b] (theta <= theta_b <= 1): ||dy/dtheta|| <= sum_k k ||c_k|| theta_b^(k-1) and
    /// ||d^2y/dtheta^2|| <= sum_k k (k-1) ||c_k|| theta_b^(k-2). On the relative path the speed
    /// bound grows by |v|, the acceleration bound is unchanged and the ball is centred on z(a).
    fn bend(&self, a: &Probe<N>, b: &Probe<N>) -> (f64, f64) {
        let h = self.step.h;
        let th = ((b.t - self.step.t0) / h).clamp(0.0, 1.0);
        let n = &self.polynomial.norms;
        let speed = self
            .motion
            .faster((n[1] + th * (2.0 * n[2] + th * (3.0 * n[3] + th * 4.0 * n[4]))) / h);
        let acceleration = (2.0 * n[2] + th * (6.0 * n[3] + th * 12.0 * n[4])) / (h * h);
        let radius = speed * (b.t - a.t);
        let centre = self.motion.relative(&a.y, a.t);
        let bend = match self.safety.curvature_on_ball(&centre, radius) {
            Some(c) => c.gradient * acceleration + c.concavity * speed * speed,
            None => f64::INFINITY,
        };
        (bend, radius)
    }

    fn ball_bound(&self, a: &Probe<N>, radius: f64) -> f64 {
        self.safety
            .lower_bound_on_ball(&self.motion.relative(&a.y, a.t), radius)
    }

    fn locate(&mut self, a: &Probe<N>, b: &Probe<N>) -> Result<Probe<N>, Error> {
        let t = bracketed_root(
            |t| {
                let (y, dy) = self.state(t);
                let s = self.safety.evaluate(&self.motion.relative(&y, t));
                s.gradient.dot(&self.motion.relative_velocity(&dy))
            },
            a.t,
            b.t,
            a.d,
            b.d,
            self.time_tolerance,
        );
        let (y, dy) = self.state(t);
        let probe = self.probe_state(t, &y, &dy)?;
        let at = self.step.at((t - self.step.t0) / self.step.h);
        let s = self.safety.evaluate(&self.motion.relative(&at.x, t));
        let candidate = Candidate {
            time: t,
            value: s.value,
            grad_h: s.gradient,
            velocity: self.motion.relative_velocity(&self.ds.velocity(&at.x)),
            sensitivity: at.s,
            kind: MinimiserKind::Interior,
        };
        candidate.check()?;
        self.tracker.offer(candidate);
        Ok(Probe {
            minimiser: true,
            ..probe
        })
    }
}

impl<const N: usize, D: DynamicalSystem<N>, S: SafetyFunction<N>> ValueFunction<N>
    for RolloutValue<D, S>
{
    fn evaluate(&self, x: &SVector<f64, N>) -> Result<ValueSample<N>, Error> {
        self.search(x, Static).map(|(sample, _)| sample)
    }
}

impl<const N: usize, D: DynamicalSystem<N>, S: SafetyFunction<N>> Predictive<N>
    for RolloutValue<D, S>
{
    fn evaluate_translating(
        &self,
        x: &SVector<f64, N>,
        velocity: &SVector<f64, N>,
    ) -> Result<TimedSample<N>, Error> {
        check_uncapped(self.settings.cap)?;
        let motion = Constant::new(velocity)?;
        let (sample, slope) = self.search(x, motion)?;
        Ok(TimedSample {
            sample,
            time_derivative: motion.rate(&slope),
        })
    }

    fn horizon_cap(&self) -> HorizonCap {
        self.settings.cap
    }
}

impl<D, S> RolloutValue<D, S> {
    /// The certified search on the path z(tau) = y(tau) - v tau of `motion` (docs/math.md,
    /// "Minimum search", "Moving obstacles"): the sample and the gradient of h used at the
    /// minimiser.
    #[inline]
    fn search<const N: usize, M: Motion<N>>(
        &self,
        x: &SVector<f64, N>,
        motion: M,
    ) -> Result<(ValueSample<N>, SVector<f64, N>), Error>
    where
        D: DynamicalSystem<N>,
        S: SafetyFunction<N>,
    {
        search_one(
            &self.ds,
            &self.safety,
            &self.settings,
            &self.bound,
            self.cap,
            x,
            motion,
        )
    }
}

/// The certified search of one obstacle along its own rollout from x (docs/math.md, "Minimum
/// search"): what [`RolloutValue`] evaluates, and [`crate::RolloutValues`]' view of one obstacle.
#[inline]
pub(crate) fn search_one<const N: usize, D, S, M>(
    ds: &D,
    safety: &S,
    settings: &RolloutSettings,
    bound: &BoundHorizon,
    cap: f64,
    x: &SVector<f64, N>,
    motion: M,
) -> Result<(ValueSample<N>, SVector<f64, N>), Error>
where
    D: DynamicalSystem<N>,
    S: SafetyFunction<N>,
    M: Motion<N>,
{
    check_state(x)?;
    let horizon = bound.time(ds.certificate(), x);
    check_horizon(&horizon)?;
    let t_end = horizon.time;
    let velocity = ds.velocity(x);
    let mut obstacle =
        ObstacleSearch::start(ds, safety, settings, cap, motion, x, &velocity, t_end)?;
    if t_end == 0.0 {
        return obstacle.conclude(&horizon);
    }
    let stop_early = M::STATIC && settings.cap == HorizonCap::EtaBall;
    let mut fault = None;
    let observe = |step: &DenseStep<Augmented<N>>| {
        let polynomial = StepPolynomial::of(step);
        let radius = stop_early.then(|| lyapunov_radius(ds, step));
        match obstacle.observe(step, &polynomial, radius) {
            Ok(flow) => flow,
            Err(e) => {
                fault = Some(e);
                ControlFlow::Break(())
            }
        }
    };
    let end = integrate_rollout(ds, x, t_end, settings, observe)?;
    if let Some(e) = fault {
        return Err(e);
    }
    obstacle.finish(&end, &horizon)
}

/// The radius r = sqrt(V_L(y) / c1) of the ball around x* that holds the Lyapunov sublevel set
/// {V_L <= V_L(y)} at the end y of an accepted step: the rollout never leaves it (docs/math.md,
/// "The h_eta cap", early stop).
#[inline]
pub(crate) fn lyapunov_radius<const N: usize, D: DynamicalSystem<N>>(
    ds: &D,
    step: &DenseStep<Augmented<N>>,
) -> f64 {
    let certificate = ds.certificate();
    (certificate.lyapunov(&step.y1.x).max(0.0) / certificate.c1()).sqrt()
}

/// Integrates the augmented system (x, S) from (x, I) to `t_end` > 0, handing every accepted step
/// to `observe` until it breaks; the state reached.
#[inline]
pub(crate) fn integrate_rollout<const N: usize, D: DynamicalSystem<N>>(
    ds: &D,
    x: &SVector<f64, N>,
    t_end: f64,
    settings: &RolloutSettings,
    observe: impl FnMut(&DenseStep<Augmented<N>>) -> ControlFlow<()>,
) -> Result<Augmented<N>, Error> {
    let tolerances = Tolerances {
        rtol: settings.relative_tolerance,
        atol: settings.absolute_tolerance,
        max_steps: settings.max_steps,
    };
    let rhs = |y: &Augmented<N>| {
        let (f, j) = ds.velocity_and_jacobian(&y.x);
        Augmented { x: f, s: j * y.s }
    };
    let start = Augmented {
        x: *x,
        s: SMatrix::identity(),
    };
    integrate(rhs, start, t_end, &tolerances, observe).map_err(|f| match f {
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
    })
}

/// One obstacle's certified minimum search along a rollout (docs/math.md, "Minimum search"), fed
/// the accepted steps of the integration in order. [`RolloutValue`] runs one; [`crate::RolloutValues`]
/// runs one per obstacle on the steps of a single shared integration. The steps of the integrator
/// do not depend on who observes them, so each obstacle's search sees exactly the steps, and does
/// exactly the arithmetic, of its own [`RolloutValue`]: the same V, bit for bit.
pub(crate) struct ObstacleSearch<'a, D, S, M, const N: usize> {
    ds: &'a D,
    safety: &'a S,
    settings: &'a RolloutSettings,
    /// The cap h_eta of this obstacle (+infinity without).
    cap: f64,
    motion: M,
    tracker: Tracker<N>,
    search: Search,
    /// The last probe (the end of the last step searched).
    previous: Probe<N>,
    /// The state where the early stop ended this search (with the h_eta cap), if it did.
    stopped: Option<Augmented<N>>,
}

impl<'a, D: DynamicalSystem<N>, S: SafetyFunction<N>, M: Motion<N>, const N: usize>
    ObstacleSearch<'a, D, S, M, N>
{
    /// The search at tau = 0: h and its rate at x (f = `velocity`, f(x)); tau = 0 is a candidate
    /// when h does not decrease there or the window is empty.
    #[inline]
    pub(crate) fn start(
        ds: &'a D,
        safety: &'a S,
        settings: &'a RolloutSettings,
        cap: f64,
        motion: M,
        x: &SVector<f64, N>,
        velocity: &SVector<f64, N>,
        t_end: f64,
    ) -> Result<Self, Error> {
        let s0 = safety.evaluate(&motion.relative(x, 0.0));
        let f0 = motion.relative_velocity(velocity);
        let d0 = s0.gradient.dot(&f0);
        if !(s0.value.is_finite() && d0.is_finite()) {
            return Err(non_finite(&s0.value, &s0.gradient, &f0));
        }
        let mut this = Self {
            ds,
            safety,
            settings,
            cap,
            motion,
            tracker: Tracker::new(settings.tie_tolerance),
            search: Search::new(
                cap,
                settings.value_tolerance,
                settings.tie_tolerance,
                settings.max_refinements,
            ),
            previous: Probe {
                t: 0.0,
                g: s0.value,
                d: d0,
                y: *x,
                minimiser: false,
                extra: (),
            },
            stopped: None,
        };
        this.search.attained(s0.value);
        if d0 >= 0.0 || t_end == 0.0 {
            let start = Augmented {
                x: *x,
                s: SMatrix::identity(),
            };
            let c = this.candidate(0.0, &start, velocity, MinimiserKind::Start)?;
            this.tracker.offer(c);
        }
        Ok(this)
    }

    /// The candidate minimiser at time `time`, state `y` (f(y) = `velocity`).
    #[inline]
    fn candidate(
        &self,
        time: f64,
        y: &Augmented<N>,
        velocity: &SVector<f64, N>,
        kind: MinimiserKind,
    ) -> Result<Candidate<N>, Error> {
        let s = self.safety.evaluate(&self.motion.relative(&y.x, time));
        let c = Candidate {
            time,
            value: s.value,
            grad_h: s.gradient,
            velocity: self.motion.relative_velocity(velocity),
            sensitivity: y.s,
            kind,
        };
        c.check().map(|()| c)
    }

    /// Whether the early stop has ended this search.
    #[inline]
    pub(crate) fn stopped(&self) -> bool {
        self.stopped.is_some()
    }

    /// Searches one accepted step (the next in order): `samples_per_step` probes, each interval
    /// between them certified (docs/math.md, "Minimum search"). With `radius` (the cap's early
    /// stop: r of [`lyapunov_radius`] at the step's end), the search ends here
    /// (`ControlFlow::Break`) once the sublevel set the rollout has entered provably keeps h
    /// above the minimum found.
    #[inline]
    pub(crate) fn observe(
        &mut self,
        step: &DenseStep<Augmented<N>>,
        polynomial: &StepPolynomial<N>,
        radius: Option<f64>,
    ) -> Result<ControlFlow<()>, Error> {
        let m = self.settings.samples_per_step;
        let mut path = StepPath::new(
            self.ds,
            self.safety,
            &mut self.tracker,
            step,
            polynomial,
            self.settings.time_tolerance,
            self.motion,
        );
        for j in 1..=m {
            let t = if j == m {
                step.t0 + step.h
            } else {
                step.t0 + step.h * (j as f64 / m as f64)
            };
            let probe = path.probe(t)?;
            self.search.attained(probe.g);
            certify(&mut path, &mut self.search, self.previous, probe)?;
            self.previous = probe;
        }
        // With the h_eta cap the search can stop early, exactly: from a state y the rollout
        // stays in {V_L <= V_L(y)} (V_L decreases), inside the ball of radius
        // r = sqrt(V_L(y) / c1) around x*, where h >= lower_bound_on_ball(x*, r). Once that bound
        // reaches h_eta or exceeds the best minimum so far (by the tie tolerance), nothing later
        // can lower V or tie with it. At r = eta this is the eta-ball itself. The certified
        // horizon T(x) is only a bound on that time and can be far longer (alpha_L is
        // conservative for learned DS). The cap and its early stop hold for a static obstacle
        // only (docs/math.md, "Moving obstacles"): the caller passes no radius for a moving one.
        if let Some(r) = radius {
            let floor = if r <= self.settings.horizon.eta {
                self.cap
            } else {
                self.safety.lower_bound_on_ball(self.ds.attractor(), r)
            };
            // Past the tie tolerance, so that a later tie would still be seen.
            if floor >= self.cap || floor > self.tracker.best_value() + self.settings.tie_tolerance
            {
                self.stopped = Some(step.y1);
                return Ok(ControlFlow::Break(()));
            }
        }
        Ok(ControlFlow::Continue(()))
    }

    /// V, grad V and the minimiser once the integration has ended at `end` (the state at the
    /// window's end, unless this search stopped early), with the gradient of h used at the
    /// minimiser.
    #[inline]
    pub(crate) fn finish(
        mut self,
        end: &Augmented<N>,
        horizon: &HorizonTime<N>,
    ) -> Result<(ValueSample<N>, SVector<f64, N>), Error> {
        if self.previous.d < 0.0 {
            let c = match &self.stopped {
                // Stopped early while h still decreases: everything from here on is at least the
                // stopping bound, which is at least the cap or above the best minimum, so this
                // point is never the minimiser of an uncapped V (it only makes the cap explicit
                // when no minimum was found before).
                Some(stop) => self.candidate(
                    self.previous.t,
                    stop,
                    &self.ds.velocity(&stop.x),
                    MinimiserKind::Capped,
                )?,
                None => self.candidate(
                    horizon.time,
                    end,
                    &self.ds.velocity(&end.x),
                    MinimiserKind::HorizonEnd,
                )?,
            };
            self.tracker.offer(c);
        }
        self.conclude(horizon)
    }

    /// V, grad V and the minimiser from the candidates so far (an empty window: T(x) = 0).
    #[inline]
    pub(crate) fn conclude(
        self,
        horizon: &HorizonTime<N>,
    ) -> Result<(ValueSample<N>, SVector<f64, N>), Error> {
        self.tracker.finish(horizon, self.cap, &self.search)
    }
}

impl<const N: usize, D: DynamicalSystem<N>, S: SafetyFunction<N>> crate::ValueInputs<N>
    for RolloutValue<D, S>
{
    type Ds = D;
    type Safety = S;
    fn ds(&self) -> &D {
        &self.ds
    }
    fn safety(&self) -> &S {
        &self.safety
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use ds_models::{LinearDs, SpiralDs, SpiralSettings};
    use geometry::{Ball, Flower, StarShape};
    use nalgebra::{Matrix2, Vector2};

    /// As for the closed form: on the dense output's relative path z(t) = y(t) - v t of a moving
    /// obstacle (docs/math.md, "Moving obstacles"), z stays in the ball `bend` returns, g stays
    /// above both Taylor envelopes, and `ball_bound` is below g, on fine samples of random
    /// sub-intervals of every accepted step.
    fn relative_path_bounds_hold<D: DynamicalSystem<2>, S: SafetyFunction<2>>(
        ds: &D,
        safety: &S,
        seed: u64,
    ) -> usize {
        let mut state = seed;
        let mut uniform = move |lo: f64, hi: f64| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            lo + (hi - lo) * ((state >> 11) as f64 / (1u64 << 53) as f64)
        };
        let tolerances = Tolerances {
            rtol: 1e-8,
            atol: 1e-10,
            max_steps: 100_000,
        };
        let rhs = |y: &Augmented<2>| {
            let (f, j) = ds.velocity_and_jacobian(&y.x);
            Augmented { x: f, s: j * y.s }
        };
        let mut checked = 0;
        for _ in 0..20 {
            let x = Vector2::new(uniform(-3.0, 3.0), uniform(-3.0, 3.0));
            let v = Vector2::new(uniform(-2.0, 2.0), uniform(-2.0, 2.0));
            let motion = Constant::new(&v).unwrap();
            let start = Augmented {
                x,
                s: SMatrix::identity(),
            };
            let mut tracker = Tracker::new(1e-9);
            let mut pick = [uniform(0.0, 1.0), uniform(0.0, 1.0)];
            pick.sort_by(f64::total_cmp);
            integrate(rhs, start, 5.0, &tolerances, |step| {
                let polynomial = StepPolynomial::of(step);
                let mut path =
                    StepPath::new(ds, safety, &mut tracker, step, &polynomial, 1e-12, motion);
                let ta = step.t0 + pick[0] * step.h;
                let tb = step.t0 + (pick[1].max(pick[0] + 1e-3)).min(1.0) * step.h;
                let (a, b) = (path.probe(ta).unwrap(), path.probe(tb).unwrap());
                let (bend, radius) = path.bend(&a, &b);
                if bend.is_finite() && tb > ta {
                    let za = motion.relative(&a.y, a.t);
                    let ball = path.ball_bound(&a, radius);
                    for k in 0..=100 {
                        let t = ta + (tb - ta) * k as f64 / 100.0;
                        let (y, _) = path.state(t);
                        let z = motion.relative(&y, t);
                        let g = safety.value(&z);
                        assert!((z - za).norm() <= radius * (1.0 + 1e-12) + 1e-12);
                        assert!(ball <= g + 1e-12, "ball bound {ball} > {g}");
                        let (sa, sb) = (t - a.t, t - b.t);
                        let from_a = a.g + a.d * sa - 0.5 * bend * sa * sa;
                        let from_b = b.g + b.d * sb - 0.5 * bend * sb * sb;
                        assert!(from_a <= g + 1e-9, "envelope from a {from_a} > {g}");
                        assert!(from_b <= g + 1e-9, "envelope from b {from_b} > {g}");
                    }
                    checked += 1;
                }
                ControlFlow::Continue(())
            })
            .unwrap();
        }
        checked
    }

    #[test]
    fn relative_path_bounds_are_bounds() {
        let spiral = SpiralDs::new(
            SpiralSettings::default()
                .with_decay_rate(0.3)
                .with_angular_rate(2.0)
                .with_attractor(Vector2::zeros()),
        )
        .unwrap();
        let linear = LinearDs::new(Matrix2::new(-1.0, 3.0, 0.0, -2.0), Vector2::zeros()).unwrap();
        let ball = Ball::new(Vector2::new(1.0, -0.5), 0.4).unwrap();
        let star = StarShape::flower(
            Vector2::new(-0.5, 1.0),
            Flower {
                mean_radius: 0.5,
                amplitude: 0.15,
                lobes: 5,
                orientation: 0.2,
            },
        )
        .unwrap();
        for (ds, seed) in [(&spiral as &dyn DynamicalSystem<2>, 1), (&linear, 2)] {
            assert!(relative_path_bounds_hold(&ds, &ball, seed) > 200);
            assert!(relative_path_bounds_hold(&ds, &star, seed + 10) > 150);
        }
    }
}
