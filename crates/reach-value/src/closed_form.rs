//! V for a DS with a closed-form flow (paper, Sec. "Analytical DS").

use crate::moving::{check_uncapped, Constant, Motion, Predictive, Static};
use crate::scan::{bracketed_root, Candidate, Tracker};
use crate::search::{certify, Path, Probe, Search};
use crate::{
    check_horizon, check_limit, check_search, check_state, eta_cap, validate_common, BoundHorizon,
    Error, Horizon, HorizonCap, MinimiserKind, TimedSample, ValueFunction, ValueSample,
};
use ds_models::{all_finite, DynamicalSystem, Flow, RolloutOrigin, RolloutPoint, ROLLOUT_DATA};
use geometry::{SafetyFunction, SafetyValue};
use nalgebra::{SMatrix, SVector};
use std::ops::ControlFlow;

/// The most initial intervals of [`ClosedFormValue`]'s search (`grid_intervals`, and the count
/// it derives from the flow's time scale, are capped here).
pub const MAX_GRID_INTERVALS: usize = 1 << 20;

/// The early stop (with the h_eta cap) is checked at every this many grid points.
const STOP_CHECK: usize = 4;

/// The most grid points the first pass keeps for the second where rollout points are costly
/// (`Flow::costly_points`); longer grids compute them again.
const KEPT_POINTS: usize = 128;

/// The largest refinement budget accepted (`max_refinements`).
pub const MAX_REFINEMENTS: usize = 1 << 24;

/// Settings of [`ClosedFormValue`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct ClosedFormSettings {
    /// The truncation horizon T(x).
    pub horizon: Horizon,
    /// Whether V is capped at h_eta.
    pub cap: HorizonCap,
    /// The fewest intervals of the initial tau grid on [0, T(x)] (at most
    /// [`MAX_GRID_INTERVALS`]); the search uses more where the horizon spans many of the flow's
    /// time scales (`Flow::time_scale`), and refines further where it must.
    pub grid_intervals: usize,
    /// Absolute tolerance on the minimiser time tau* (seconds).
    pub time_tolerance: f64,
    /// Two local minima whose values differ by at most this are a tie (length unit).
    pub tie_tolerance: f64,
    /// The search guarantee (length unit): no tau in [0, T(x)] has h(phi_tau x) below V by more
    /// than this (docs/math.md, "Minimum search").
    pub value_tolerance: f64,
    /// Probes the search may add to the initial grid per evaluation (at most
    /// [`MAX_REFINEMENTS`]); past it, V is a certified lower bound ([`MinimiserKind::Bound`]).
    pub max_refinements: usize,
}

impl Default for ClosedFormSettings {
    fn default() -> Self {
        Self {
            horizon: Horizon::default(),
            cap: HorizonCap::default(),
            grid_intervals: 16,
            time_tolerance: 1e-12,
            tie_tolerance: 1e-9,
            value_tolerance: 1e-7,
            max_refinements: 10_000,
        }
    }
}

impl ClosedFormSettings {
    /// These settings with [`ClosedFormSettings::horizon`] set to `horizon`.
    pub fn with_horizon(mut self, horizon: Horizon) -> Self {
        self.horizon = horizon;
        self
    }
    /// These settings with [`ClosedFormSettings::cap`] set to `cap`.
    pub fn with_cap(mut self, cap: HorizonCap) -> Self {
        self.cap = cap;
        self
    }
    /// These settings with [`ClosedFormSettings::grid_intervals`] set to `grid_intervals`.
    pub fn with_grid_intervals(mut self, grid_intervals: usize) -> Self {
        self.grid_intervals = grid_intervals;
        self
    }
    /// These settings with [`ClosedFormSettings::time_tolerance`] set to `time_tolerance`.
    pub fn with_time_tolerance(mut self, time_tolerance: f64) -> Self {
        self.time_tolerance = time_tolerance;
        self
    }
    /// These settings with [`ClosedFormSettings::tie_tolerance`] set to `tie_tolerance`.
    pub fn with_tie_tolerance(mut self, tie_tolerance: f64) -> Self {
        self.tie_tolerance = tie_tolerance;
        self
    }
    /// These settings with [`ClosedFormSettings::value_tolerance`] set to `value_tolerance`.
    pub fn with_value_tolerance(mut self, value_tolerance: f64) -> Self {
        self.value_tolerance = value_tolerance;
        self
    }
    /// These settings with [`ClosedFormSettings::max_refinements`] set to `max_refinements`.
    pub fn with_max_refinements(mut self, max_refinements: usize) -> Self {
        self.max_refinements = max_refinements;
        self
    }
}

/// V(x) = min over tau in [0, T(x)] of h(phi_tau(x)) (Eq. truncated-value; capped at h_eta by
/// default) for a DS whose flow is known in closed form (linear, spiral).
///
/// The minimum search is certified (docs/math.md, "Minimum search"): V is a value of h attained
/// on the rollout (to the rounding of h and the flow), and no tau in [0, T(x)] has
/// h(phi_tau x) < V - `value_tolerance`; while V >= 0 no part of the window is left uncertified,
/// so a state is never reported safe whose rollout enters the obstacle. The rate
/// d/dtau h(phi_tau x) = grad h . f is probed on a grid of intervals no longer than the flow's time
/// scale; every sign change from - to + brackets a local minimum, refined by Brent's root finder
/// to `time_tolerance`; every other interval is certified by a lower bound of h over it (the
/// flow's window bounds and the safety function's smoothness, or its bound over a ball) or
/// bisected. tau = 0 and tau = T are candidates when h increases at 0 or decreases at T.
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
        check_limit(
            "grid_intervals",
            settings.grid_intervals,
            1,
            MAX_GRID_INTERVALS,
        )?;
        check_search(
            settings.max_refinements,
            settings.time_tolerance,
            settings.tie_tolerance,
            settings.value_tolerance,
        )?;
        let scale = ds.time_scale();
        if !(scale.is_finite() && scale > 0.0) {
            return Err(Error::NotPositive {
                what: "flow time scale",
                value: scale,
            });
        }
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
    pub fn settings(&self) -> &ClosedFormSettings {
        &self.settings
    }

    /// The cap h_eta (+infinity with [`HorizonCap::Off`]).
    pub fn cap(&self) -> f64 {
        self.cap
    }
}

/// The rollout of a closed-form flow from x, as the minimum search sees it: g(tau) = h(z(tau))
/// on the relative path z(tau) = phi_tau(x) - v tau of the obstacle's motion (z = phi_tau(x) for
/// a static obstacle; docs/math.md, "Moving obstacles"). States come from the flow's rollout API
/// (`Flow::rollout_point`): what the flow computes once per rollout (the LieFlow DS: psi(x)) is
/// in `origin`, and each probe keeps its point (`Probe::extra`: velocity and window data).
struct FlowPath<'a, D, S, M, const N: usize> {
    ds: &'a D,
    safety: &'a S,
    origin: RolloutOrigin<N>,
    tracker: &'a mut Tracker<N>,
    time_tolerance: f64,
    /// The start of the grid interval being refined: states inside it may be computed from
    /// there, over a short time (for a spiral, a small rotation angle, which libm evaluates far
    /// faster than the angle from tau = 0).
    base: RolloutPoint<N>,
    motion: M,
}

/// The rollout point of the initial state, for a flow's `rollout_point` (the flow's defaults
/// return x and f(x) from it).
#[inline]
fn initial_point<const N: usize>(x: &SVector<f64, N>) -> RolloutPoint<N> {
    RolloutPoint {
        time: 0.0,
        state: *x,
        velocity: SVector::zeros(),
        data: [0.0; ROLLOUT_DATA],
    }
}

impl<D: Flow<N>, S: SafetyFunction<N>, M: Motion<N>, const N: usize> FlowPath<'_, D, S, M, N> {
    /// The rollout point at t, from the current grid interval's start.
    #[inline]
    fn point(&self, t: f64) -> RolloutPoint<N> {
        self.ds.rollout_point(&self.origin, &self.base, t)
    }

    /// The probe at a rollout point, labelled with time t.
    #[inline]
    fn probe_at(&self, t: f64, p: &RolloutPoint<N>) -> Result<Probe<N, RolloutPoint<N>>, Error> {
        let s = self.safety.evaluate(&self.motion.relative(&p.state, t));
        let f = self.motion.relative_velocity(&p.velocity);
        let d = s.gradient.dot(&f);
        if !(s.value.is_finite() && d.is_finite()) {
            return Err(non_finite(&s.value, &s.gradient, &f));
        }
        Ok(Probe {
            t,
            g: s.value,
            d,
            y: p.state,
            minimiser: false,
            extra: RolloutPoint { time: t, ..*p },
        })
    }

    fn offer(&mut self, p: &Probe<N, RolloutPoint<N>>, kind: MinimiserKind) -> Result<(), Error> {
        let sensitivity = if p.t == 0.0 {
            SMatrix::identity()
        } else {
            self.ds.rollout_sensitivity(&self.origin, &p.extra)
        };
        let s = self.safety.evaluate(&self.motion.relative(&p.y, p.t));
        let f = self.motion.relative_velocity(&p.extra.velocity);
        self.offer_with(p.t, &s, f, sensitivity, kind)
    }

    fn offer_with(
        &mut self,
        t: f64,
        s: &SafetyValue<N>,
        velocity: SVector<f64, N>,
        sensitivity: SMatrix<f64, N, N>,
        kind: MinimiserKind,
    ) -> Result<(), Error> {
        let candidate = Candidate {
            time: t,
            value: s.value,
            grad_h: s.gradient,
            velocity,
            sensitivity,
            kind,
        };
        candidate.check()?;
        self.tracker.offer(candidate);
        Ok(())
    }
}

/// Which input of a probe is not finite.
pub(crate) fn non_finite<const N: usize>(
    h: &f64,
    grad_h: &SVector<f64, N>,
    f: &SVector<f64, N>,
) -> Error {
    let what = if !h.is_finite() || !all_finite(grad_h) {
        "safety function h or grad h along the rollout"
    } else if !all_finite(f) {
        "velocity f along the rollout"
    } else {
        "rate of h along the rollout (grad h . f overflows)"
    };
    Error::NotFinite { what }
}

impl<D: Flow<N>, S: SafetyFunction<N>, M: Motion<N>, const N: usize> Path<N>
    for FlowPath<'_, D, S, M, N>
{
    type Extra = RolloutPoint<N>;

    #[inline]
    fn probe(&mut self, t: f64) -> Result<Probe<N, RolloutPoint<N>>, Error> {
        let p = self.point(t);
        self.probe_at(t, &p)
    }

    /// A window of half-width b - a around phi_a covers [a, b]; with y = phi_t and
    /// z = phi_s in it, h(z) >= h(y) + g . (z - y) - c/2 ||z - y||^2 and
    /// ||z - y - f(y)(s - t)|| <= A (s - t)^2 / 2 give the bend G A + c F^2. On the relative
    /// path the ball is centred on z(a) with radius R + |v| (b - a), F is F + |v| and A unchanged.
    fn bend(&self, a: &Probe<N, RolloutPoint<N>>, b: &Probe<N, RolloutPoint<N>>) -> (f64, f64) {
        let width = b.t - a.t;
        let window = self.ds.rollout_window(&self.origin, &a.extra, width);
        let radius = self.motion.widen(window.radius, width);
        let speed = self.motion.faster(window.speed);
        let centre = self.motion.relative(&a.y, a.t);
        let bend = match self.safety.curvature_on_ball(&centre, radius) {
            Some(c) => c.gradient * window.acceleration + c.concavity * speed * speed,
            None => f64::INFINITY,
        };
        (bend, radius)
    }

    fn ball_bound(&self, a: &Probe<N, RolloutPoint<N>>, radius: f64) -> f64 {
        self.safety
            .lower_bound_on_ball(&self.motion.relative(&a.y, a.t), radius)
    }

    /// Brent's iterates keep what they computed, so that the minimiser's state, h and f are not
    /// computed again.
    fn locate(
        &mut self,
        a: &Probe<N, RolloutPoint<N>>,
        b: &Probe<N, RolloutPoint<N>>,
    ) -> Result<Probe<N, RolloutPoint<N>>, Error> {
        let (safety, motion) = (self.safety, self.motion);
        let mut last = None;
        let t = bracketed_root(
            |t| {
                let p = self.point(t);
                let s = safety.evaluate(&motion.relative(&p.state, t));
                let f = motion.relative_velocity(&p.velocity);
                last = Some((t, p, s, f));
                s.gradient.dot(&f)
            },
            a.t,
            b.t,
            a.d,
            b.d,
            self.time_tolerance,
        );
        let (p, s, f) = match last {
            Some((at, p, s, f)) if at == t => (p, s, f),
            _ => {
                let p = self.point(t);
                let s = safety.evaluate(&motion.relative(&p.state, t));
                let f = motion.relative_velocity(&p.velocity);
                (p, s, f)
            }
        };
        let sensitivity = self.ds.rollout_sensitivity(&self.origin, &p);
        let d = s.gradient.dot(&f);
        if !(s.value.is_finite() && d.is_finite()) {
            return Err(non_finite(&s.value, &s.gradient, &f));
        }
        self.offer_with(t, &s, f, sensitivity, MinimiserKind::Interior)?;
        Ok(Probe {
            t,
            g: s.value,
            d,
            y: p.state,
            minimiser: true,
            extra: p,
        })
    }
}

impl<const N: usize, D: Flow<N>, S: SafetyFunction<N>> ValueFunction<N> for ClosedFormValue<D, S> {
    fn evaluate(&self, x: &SVector<f64, N>) -> Result<ValueSample<N>, Error> {
        self.search(x, Static).map(|(sample, _)| sample)
    }
}

impl<const N: usize, D: Flow<N>, S: SafetyFunction<N>> Predictive<N> for ClosedFormValue<D, S> {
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

impl<D, S> ClosedFormValue<D, S> {
    /// The certified search on the path z(tau) = phi_tau(x) - v tau of `motion` (docs/math.md,
    /// "Minimum search", "Moving obstacles"): the sample and the gradient of h used at the
    /// minimiser.
    #[inline]
    fn search<const N: usize, M: Motion<N>>(
        &self,
        x: &SVector<f64, N>,
        motion: M,
    ) -> Result<(ValueSample<N>, SVector<f64, N>), Error>
    where
        D: Flow<N>,
        S: SafetyFunction<N>,
    {
        check_state(x)?;
        let settings = &self.settings;
        let horizon = self.bound.time(self.ds.certificate(), x);
        check_horizon(&horizon)?;
        let t_end = horizon.time;
        let mut tracker = Tracker::new(settings.tie_tolerance);
        let origin = self.ds.rollout_origin(x, false);
        let initial = self.ds.rollout_point(&origin, &initial_point(x), 0.0);
        let mut path = FlowPath {
            ds: &self.ds,
            safety: &self.safety,
            origin,
            tracker: &mut tracker,
            time_tolerance: settings.time_tolerance,
            base: initial,
            motion,
        };
        let mut search = Search::new(
            self.cap,
            settings.value_tolerance,
            settings.tie_tolerance,
            settings.max_refinements,
        );
        let start = path.probe_at(0.0, &initial)?;
        search.attained(start.g);
        if start.d >= 0.0 || t_end == 0.0 {
            path.offer(&start, MinimiserKind::Start)?;
        }
        if t_end > 0.0 {
            // Intervals no longer than the flow's time scale, so that the window bounds stay
            // tight (docs/math.md, "Minimum search").
            let by_scale = (t_end / self.ds.time_scale()).ceil();
            let n = if by_scale < MAX_GRID_INTERVALS as f64 {
                (by_scale as usize).max(settings.grid_intervals)
            } else {
                MAX_GRID_INTERVALS
            };
            let dt = t_end / n as f64;
            // With the h_eta cap the scan stops early, exactly (as the rollout does): from a
            // state y the rollout stays in {V_L <= V_L(y)}, inside the ball of radius
            // sqrt(V_L(y) / c1) around x*, where h >= lower_bound_on_ball(x*, r); where the flow
            // bounds the rest of the rollout by a ball around y (`Flow::rollout_future_radius`),
            // h's bound over that ball is a second floor. Once the larger is at least the cap, or
            // above the best value attained by more than the tie tolerance, nothing later
            // matters (docs/math.md, "The h_eta cap"). Checked every few points.
            let certificate = self.ds.certificate();
            let eta = settings.horizon.eta;
            let cap = self.cap;
            // The cap and its early stop hold for a static obstacle only (docs/math.md, "Moving
            // obstacles"); a moving one is refused the cap.
            let stop_early = M::STATIC && settings.cap == HorizonCap::EtaBall;
            let tie = settings.tie_tolerance;
            let origin = path.origin;
            let beyond =
                |tau: f64, y: &SVector<f64, N>, point: Option<&RolloutPoint<N>>, best: f64| {
                    let level = self.ds.rollout_lyapunov(&origin, tau, y);
                    let r = (level.max(0.0) / certificate.c1()).sqrt();
                    let mut floor = if r <= eta {
                        cap
                    } else {
                        self.safety.lower_bound_on_ball(self.ds.attractor(), r)
                    };
                    if let Some(p) = point {
                        let future = self.ds.rollout_future_radius(&origin, p);
                        if future.is_finite() {
                            // NaN (an unusable bound) never raises the floor.
                            let near = self.safety.lower_bound_on_ball(y, future);
                            if near > floor {
                                floor = near;
                            }
                        }
                    }
                    floor >= cap || floor > best + tie
                };
            // Pass 1: the smallest h on the grid, an attained value, so that pass 2 certifies
            // against (and skips brackets far above) a level close to V from the start. Where
            // a rollout point is costly (a network pass) and the grid is short, pass 1 keeps its
            // points, and pass 2 reads them instead of computing them again; the points are the
            // same either way (`Flow::sample_rollout`).
            let mut kept: Option<[RolloutPoint<N>; KEPT_POINTS]> =
                if self.ds.costly_points() && n < KEPT_POINTS {
                    Some([initial; KEPT_POINTS])
                } else {
                    None
                };
            // The grid points pass 1 kept (0..filled, in order; fewer than n + 1 where its
            // early stop fired).
            let mut filled = 0;
            if let Some(kept) = kept.as_mut() {
                self.ds.sample_rollout(&origin, dt, n + 1, &mut |k, point| {
                    match kept.get_mut(k) {
                        Some(slot) if k == filled => {
                            *slot = *point;
                            filled += 1;
                        }
                        // Not the next grid point (a `sample_rollout` that broke its
                        // contract): keep nothing more; pass 2 computes the rest.
                        _ => return ControlFlow::Break(()),
                    }
                    search.attained(
                        self.safety
                            .value(&motion.relative(&point.state, point.time)),
                    );
                    if stop_early
                        && k.is_multiple_of(STOP_CHECK)
                        && beyond(point.time, &point.state, Some(point), search.best)
                    {
                        return ControlFlow::Break(());
                    }
                    ControlFlow::Continue(())
                });
            } else {
                self.ds.sample_flow(x, dt, n + 1, &mut |k, y| {
                    search.attained(self.safety.value(&motion.relative(y, k as f64 * dt)));
                    if stop_early
                        && k.is_multiple_of(STOP_CHECK)
                        && beyond(k as f64 * dt, y, None, search.best)
                    {
                        return ControlFlow::Break(());
                    }
                    ControlFlow::Continue(())
                });
            }
            let mut previous = start;
            let mut fault = None;
            let mut stopped = false;
            let mut visit = |k: usize, point: &RolloutPoint<N>| {
                if k == 0 {
                    return ControlFlow::Continue(());
                }
                let t = if k == n { t_end } else { k as f64 * dt };
                let probe = match path.probe_at(t, point) {
                    Ok(p) => p,
                    Err(e) => {
                        fault = Some(e);
                        return ControlFlow::Break(());
                    }
                };
                search.attained(probe.g);
                path.base = previous.extra;
                if let Err(e) = certify(&mut path, &mut search, previous, probe) {
                    fault = Some(e);
                    return ControlFlow::Break(());
                }
                previous = probe;
                if stop_early
                    && k.is_multiple_of(STOP_CHECK)
                    && beyond(point.time, &point.state, Some(point), search.best)
                {
                    stopped = true;
                    return ControlFlow::Break(());
                }
                ControlFlow::Continue(())
            };
            match &kept {
                // Pass 2 stops at pass 1's last point at the latest: its best is no higher than
                // pass 1's there, so the same check stops it.
                Some(kept) => {
                    let done = kept[..filled]
                        .iter()
                        .enumerate()
                        .any(|(k, point)| visit(k, point).is_break());
                    // Past the kept points (never, by the argument above, but the rest of the
                    // grid must be examined all the same) the points are computed.
                    if !done {
                        let hint = filled.checked_sub(1).map_or(initial, |last| kept[last]);
                        for k in filled..=n {
                            let point = self.ds.rollout_point(&origin, &hint, k as f64 * dt);
                            if visit(k, &point).is_break() {
                                break;
                            }
                        }
                    }
                }
                None => self.ds.sample_rollout(&origin, dt, n + 1, &mut visit),
            }
            if let Some(e) = fault {
                return Err(e);
            }
            if previous.d < 0.0 && !stopped {
                path.offer(&previous, MinimiserKind::HorizonEnd)?;
            }
        }
        tracker.finish(&horizon, self.cap, &search)
    }
}

impl<const N: usize, D: Flow<N>, S: SafetyFunction<N>> crate::ValueInputs<N>
    for ClosedFormValue<D, S>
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

    /// The bounds the search certifies with, on the relative path z(t) = phi_t(x) - v t of a
    /// moving obstacle (docs/math.md, "Moving obstacles"): z stays in the ball `bend` returns,
    /// g(t) = h(z(t)) stays above both Taylor envelopes with its bend, and `ball_bound` is below
    /// g there; checked on fine samples of random intervals, for a ball and a star shape (whose
    /// concavity makes the speed bound count).
    fn relative_path_bounds_hold<S: SafetyFunction<2>>(
        ds: &impl Flow<2>,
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
        let mut checked = 0;
        for _ in 0..300 {
            let x = Vector2::new(uniform(-3.0, 3.0), uniform(-3.0, 3.0));
            let v = Vector2::new(uniform(-2.0, 2.0), uniform(-2.0, 2.0));
            let motion = Constant::new(&v).unwrap();
            let mut tracker = Tracker::new(1e-9);
            let origin = ds.rollout_origin(&x, false);
            let mut path = FlowPath {
                ds,
                safety,
                origin,
                tracker: &mut tracker,
                time_tolerance: 1e-12,
                base: ds.rollout_point(&origin, &initial_point(&x), 0.0),
                motion,
            };
            let ta = uniform(0.0, 5.0);
            let tb = ta + uniform(0.01, 1.0) * ds.time_scale();
            let (a, b) = (path.probe(ta).unwrap(), path.probe(tb).unwrap());
            let (bend, radius) = path.bend(&a, &b);
            if !bend.is_finite() {
                continue;
            }
            let za = motion.relative(&a.y, a.t);
            let ball = path.ball_bound(&a, radius);
            for k in 0..=200 {
                let t = ta + (tb - ta) * k as f64 / 200.0;
                let z = motion.relative(&ds.flow(&x, t), t);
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
        assert_eq!(relative_path_bounds_hold(&spiral, &ball, 1), 300);
        assert_eq!(relative_path_bounds_hold(&linear, &ball, 2), 300);
        // Near the star's centre no curvature bound exists; most intervals have one.
        assert!(relative_path_bounds_hold(&spiral, &star, 3) > 200);
        assert!(relative_path_bounds_hold(&linear, &star, 4) > 200);
    }
}
