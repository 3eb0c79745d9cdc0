//! One filter over k obstacles, each with its own value function: the project's default filter
//! (docs/math.md, "One filter over k obstacles" and "Recovery from V < 0").

use crate::clarabel_qp::ClarabelQp;
use crate::filters::{
    check_gain, check_state, check_timed, nominal_velocity, outcome, safety_sample,
};
use crate::filters::{FilterOutcome, FilterStatus, InfeasiblePolicy, SafetyFilter};
use crate::qp::{solve_small, Barrier, Constraint, QpSolution, MAX_ROWS};
use crate::{Error, Fallback};
use ds_models::{all_finite, DynamicalSystem};
use nalgebra::SVector;
use reach_value::{TimedSample, ValueSample, ValueSet};
use std::sync::Mutex;

/// The most obstacles one [`BarrierFilter`] takes (a row for each V_i and h_i).
pub const MAX_OBSTACLES: usize = 16;

/// The most rows of one tick: a CBF on V and one on h per obstacle, and the two rows of the
/// Lyapunov slack.
const MAX_FILTER_ROWS: usize = 2 * MAX_OBSTACLES + 2;

/// Relative tolerance under which a row counts as satisfied by the nominal velocity (the
/// rounding of grad V . f on a grazing rollout must not read as an intervention).
const PASS_TOL: f64 = 1e-10;

/// The largest correction the filter takes with a V row in it, in units of ||f||.
const MAX_CORRECTION: f64 = 10.0;

/// The Lyapunov condition of Eq. (qp-safety1), relaxed by a slack:
/// grad V_L . (f + u) + alpha_VL V_L <= delta, delta >= 0, at a cost w delta^2.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct LyapunovSlack {
    /// alpha_VL > 0 (1/s).
    pub gain: f64,
    /// w > 0 (units of u^2 / delta^2).
    pub weight: f64,
}

impl LyapunovSlack {
    /// The slack row with alpha_VL = `gain` (1/s) and w = `weight` (checked when the filter is
    /// built).
    pub fn new(gain: f64, weight: f64) -> Self {
        Self { gain, weight }
    }
}

/// How [`BarrierFilter`] leaves {V < 0} (docs/math.md, "Recovery from V < 0").
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Recovery {
    /// The default. While some obstacle is in recovery the V rows are set aside and the state is
    /// steered to the attractor x*, near which the nominal future is safe, at the nominal speed
    /// ||f(x)|| under the h row of every obstacle: straight towards x* while that makes progress,
    /// along the boundary of the obstacles with a fixed turning direction while it is blocked,
    /// leaving the boundary once closer to x* than where it was met (a Bug2-like escape, docs/math.md
    /// "Escape from V < 0"). It cannot stall at a local maximum of V, where the V-row recoveries
    /// below can; recovery ends, and the nominal flow resumes, at V_i >= margin for every obstacle.
    Escape(Escape),
    /// The rows of the paper as they are: the V row of every obstacle at every tick. Where two
    /// local minima of h along the rollout swap (a kink of V inside {V < 0}, e.g. this pass and
    /// the next turn of a spiral), grad V flips and the state can chatter in place.
    Plain,
    /// While obstacle i is in recovery, its V row is kept only when the minimiser is imminent
    /// (tau* <= `within`); a later threat is left to the h row until it comes closer, so the
    /// filter never trades the pass it is making for the next one.
    Imminent {
        /// The look-ahead (s), finite and > 0.
        within: f64,
    },
}

impl Default for Recovery {
    fn default() -> Self {
        Recovery::Escape(Escape::default())
    }
}

/// Settings of [`Recovery::Escape`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct Escape {
    /// The clearance h (length unit) at which the boundary is followed: finite and larger than the
    /// filter's `safety_margin` (the h rows hold h_i >= margin). Default 0.02.
    pub clearance: f64,
    /// The escape's speed: the nominal speed ||f(x)||, at most this (length unit / s, finite and
    /// positive). A command held between ticks (a sampled-data loop) moves straight while the
    /// boundary curves: the cut is about s^2 kappa dt^2 / 2 for speed s, curvature kappa and
    /// period dt, so a fast escape along a sharp boundary would cut into it. Default 1.
    pub max_speed: f64,
}

impl Default for Escape {
    /// Clearance 0.02 length units, speed at most 1 length unit / s (the liveness benchmark's and
    /// the figures' escape).
    fn default() -> Self {
        Escape {
            clearance: 0.02,
            max_speed: 1.0,
        }
    }
}

impl Escape {
    /// This escape with [`Escape::clearance`] set to `clearance` (length unit).
    pub fn with_clearance(mut self, clearance: f64) -> Self {
        self.clearance = clearance;
        self
    }
    /// This escape with [`Escape::max_speed`] set to `max_speed` (length unit / s).
    pub fn with_max_speed(mut self, max_speed: f64) -> Self {
        self.max_speed = max_speed;
        self
    }
}

/// An escape tick towards x* counts as blocked, and the boundary is followed from there, when an
/// h row is active and the velocity's progress towards x* is below this fraction of the speed.
const BLOCKED_PROGRESS: f64 = 0.5;

/// Settings of [`BarrierFilter`]; `Default` is the project's default filter.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct BarrierSettings {
    /// alpha_V > 0 (1/s): grad V_i . (f + u) + alpha_V V_i >= 0 for every obstacle i.
    pub value_gain: f64,
    /// alpha_h > 0 (1/s): grad h_i . (f + u) + alpha_h h_i >= 0 where the h row is used.
    pub safety_gain: f64,
    /// The recovery margin (length unit, finite, >= 0). Obstacle i enters recovery at a tick
    /// with V_i(x) < 0 and leaves it at a tick with V_i(x) >= `safety_margin`; in recovery the
    /// filter adds the h row of obstacle i and drives V_i up to the margin (its V row is on
    /// V_i - margin), so that a recovered state's future clears the obstacle by the margin rather
    /// than grazing it (an integrator's or a held command's straight steps cut into a grazed
    /// obstacle). Outside recovery there is no h row, so a state whose nominal future is safe
    /// passes through unchanged. Default 0.01.
    pub safety_margin: f64,
    /// The optional Lyapunov row with its slack (Eq. qp-safety1).
    pub lyapunov: Option<LyapunovSlack>,
    /// How the filter leaves {V < 0}.
    pub recovery: Recovery,
    /// Fallback when the rows are infeasible (priority: the h row of every obstacle, in
    /// recovery or not, then the V rows of obstacles in recovery by their minimiser time, then
    /// the other V rows, then the Lyapunov row).
    pub infeasible: InfeasiblePolicy,
}

impl Default for BarrierSettings {
    fn default() -> Self {
        Self {
            value_gain: 1.0,
            safety_gain: 3.0,
            safety_margin: 0.01,
            lyapunov: None,
            recovery: Recovery::default(),
            infeasible: InfeasiblePolicy::Priority,
        }
    }
}

impl BarrierSettings {
    /// These settings with [`BarrierSettings::value_gain`] set to `value_gain`.
    pub fn with_value_gain(mut self, value_gain: f64) -> Self {
        self.value_gain = value_gain;
        self
    }
    /// These settings with [`BarrierSettings::safety_gain`] set to `safety_gain`.
    pub fn with_safety_gain(mut self, safety_gain: f64) -> Self {
        self.safety_gain = safety_gain;
        self
    }
    /// These settings with [`BarrierSettings::safety_margin`] set to `safety_margin`.
    pub fn with_safety_margin(mut self, safety_margin: f64) -> Self {
        self.safety_margin = safety_margin;
        self
    }
    /// These settings with [`BarrierSettings::lyapunov`] set to `lyapunov`.
    pub fn with_lyapunov(mut self, lyapunov: Option<LyapunovSlack>) -> Self {
        self.lyapunov = lyapunov;
        self
    }
    /// These settings with [`BarrierSettings::recovery`] set to `recovery`.
    pub fn with_recovery(mut self, recovery: Recovery) -> Self {
        self.recovery = recovery;
        self
    }
    /// These settings with [`BarrierSettings::infeasible`] set to `infeasible`.
    pub fn with_infeasible(mut self, infeasible: InfeasiblePolicy) -> Self {
        self.infeasible = infeasible;
        self
    }
}

/// What the filter remembers between ticks.
struct Memory<const N: usize> {
    /// Bit i: obstacle i is in recovery (entered at V_i < 0, or below margin / 2 once it has
    /// recovered; left at V_i >= margin).
    recovering: u32,
    /// Bit i: obstacle i has left recovery since the last reset.
    recovered: u32,
    /// Clarabel, set up once, for ticks whose active rows exceed the exact solver's [`MAX_ROWS`].
    clarabel: Option<ClarabelQp<N>>,
    /// The rows of a Clarabel solve (padded with rows that always hold).
    padded: Vec<Constraint<N>>,
    /// [`Recovery::Escape`]: the boundary being followed (`None`: heading for x*).
    follow: Option<Follow<N>>,
}

/// A boundary followed by [`Recovery::Escape`].
#[derive(Clone, Copy)]
struct Follow<const N: usize> {
    /// ||x - x*|| where the boundary was met (length unit).
    hit: f64,
    /// The turning direction: in 2-D the sign of the rotation (+90 degrees) of the normal that
    /// gives the tangent; in N-D the last tangent, projected onto the next tangent plane.
    turn: f64,
    tangent: SVector<f64, N>,
}

/// The project's default safety filter over k obstacles (Sec. "Saddle point removal", extended):
///
/// min ||u||^2 / 2 (+ w delta^2)  s.t. for every obstacle i
///   grad V_i . (f + u) + alpha_V V_i >= 0              (CBF on V_i, Eq. qp-safety)
///   grad h_i . (f + u) + alpha_h h_i >= 0  where V_i < margin   (CBF on h_i)
/// and optionally grad V_L . (f + u) + alpha_VL V_L <= delta, delta >= 0 (Eq. qp-safety1).
///
/// Each obstacle has its own value function V_i (built on the same DS), whose DS and safety
/// function the filter uses, so f, V and h always match: `V` is a [`ValueSet`], a `Vec` of
/// single-obstacle value functions or a `reach_value::RolloutValues` (one rollout shared by the
/// k obstacles). Guarantees (docs/math.md, "One filter
/// over k obstacles"): a state whose nominal future is safe for every obstacle passes through
/// unchanged (u = 0, `Passthrough`); from V_i >= 0 the V row keeps V_i >= 0, hence h_i >= 0; from
/// V_i < 0 outside the obstacle the h row keeps h_i >= 0, and the default recovery
/// ([`Recovery::Escape`]) sets the V rows aside and steers to x* under the h rows, following the
/// obstacles' boundary where blocked, until every V_i >= margin. The QP is solved exactly while at most
/// [`MAX_ROWS`] rows are active (active-set growth from the violated rows: the minimiser over a
/// subset of the rows that satisfies every row is the minimiser), by Clarabel (set up once, held
/// by the filter) beyond. Obstacles can be moved between ticks through [`BarrierFilter::values_mut`].
///
/// The tick allocates nothing on the exact path; the filter keeps a little state (which
/// obstacles are in recovery) behind a mutex, cleared by [`BarrierFilter::reset`].
pub struct BarrierFilter<V, const N: usize> {
    values: V,
    settings: BarrierSettings,
    memory: Mutex<Memory<N>>,
}

impl<V, const N: usize> BarrierFilter<V, N>
where
    V: ValueSet<N>,
{
    /// The filter over one value function per obstacle (1 to [`MAX_OBSTACLES`]), all built on
    /// the same DS (checked: same attractor and the same f at the attractor and one unit along
    /// each axis from it); gains positive, margin finite and >= 0.
    pub fn new(values: V, settings: BarrierSettings) -> Result<Self, Error> {
        check_gain("value gain alpha_V", settings.value_gain)?;
        check_gain("safety gain alpha_h", settings.safety_gain)?;
        if !settings.safety_margin.is_finite() {
            return Err(Error::NotFinite {
                what: "safety margin",
            });
        }
        if settings.safety_margin < 0.0 {
            return Err(Error::Negative {
                what: "safety margin",
                value: settings.safety_margin,
            });
        }
        match settings.recovery {
            Recovery::Imminent { within } => check_gain("recovery look-ahead", within)?,
            Recovery::Escape(Escape {
                clearance,
                max_speed,
            }) => {
                check_gain("escape speed", max_speed)?;
                check_gain("escape clearance", clearance)?;
                check_gain(
                    "escape clearance minus safety margin",
                    clearance - settings.safety_margin,
                )?;
            }
            Recovery::Plain => {}
        }
        if let Some(l) = settings.lyapunov {
            check_gain("Lyapunov gain alpha_VL", l.gain)?;
            check_gain("slack weight w", l.weight)?;
        }
        if values.is_empty() || values.len() > MAX_OBSTACLES {
            return Err(Error::RowCount {
                expected: MAX_OBSTACLES,
                found: values.len(),
                context: "BarrierFilter::new takes 1 to MAX_OBSTACLES value functions",
            });
        }
        check_same_ds(&values)?;
        let rows = total_rows(values.len(), settings.lyapunov.is_some());
        let clarabel = if rows > MAX_ROWS {
            Some(ClarabelQp::new(rows, settings.lyapunov.map(|l| l.weight))?)
        } else {
            None
        };
        Ok(Self {
            values,
            settings,
            memory: Mutex::new(Memory {
                recovering: 0,
                recovered: 0,
                clarabel,
                padded: Vec::with_capacity(rows),
                follow: None,
            }),
        })
    }
}

impl<V, const N: usize> BarrierFilter<V, N> {
    /// The value functions, one per obstacle.
    pub fn values(&self) -> &V {
        &self.values
    }

    /// The value functions, to move obstacle k between ticks (quasi-static moving obstacles:
    /// e.g. `ClosedFormValue::set_safety`). Replacing the DS of one of them is not checked
    /// again: keep every value function on the same DS.
    pub fn values_mut(&mut self) -> &mut V {
        &mut self.values
    }

    /// The settings.
    pub fn settings(&self) -> &BarrierSettings {
        &self.settings
    }

    /// Forgets which obstacles are in recovery: call before a new run from another state.
    pub fn reset(&self) {
        let mut memory = self.memory_lock();
        memory.recovering = 0;
        memory.recovered = 0;
        memory.follow = None;
    }

    fn memory_lock(&self) -> std::sync::MutexGuard<'_, Memory<N>> {
        // A panic while the lock was held cannot leave the memory inconsistent (it is plain
        // data, rewritten every tick), so a poisoned lock is used as it is.
        self.memory
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

fn total_rows(obstacles: usize, slack: bool) -> usize {
    2 * obstacles + if slack { 2 } else { 0 }
}

/// Every value function must be built on the same DS: same attractor, same f at the attractor
/// and one unit along each axis from it (exact for copies of one model).
fn check_same_ds<const N: usize, V: ValueSet<N>>(values: &V) -> Result<(), Error> {
    let first = values.ds_of(0);
    let attractor = first.attractor();
    for k in 1..values.len() {
        let ds = values.ds_of(k);
        let mut same = ds.attractor() == attractor;
        for j in 0..=N {
            let mut p = *attractor;
            if j < N {
                p[j] += 1.0;
            }
            same &= ds.velocity(&p) == first.velocity(&p);
        }
        if !same {
            return Err(Error::MismatchedDs { obstacle: k });
        }
    }
    Ok(())
}

/// The rows of one tick, in priority order (h rows, V rows, Lyapunov rows), on the stack.
struct Rows<const N: usize> {
    rows: [Constraint<N>; MAX_FILTER_ROWS],
    len: usize,
}

impl<const N: usize> Rows<N> {
    fn new() -> Self {
        Self {
            rows: [Constraint {
                normal: SVector::zeros(),
                slack: 0.0,
                bound: 0.0,
            }; MAX_FILTER_ROWS],
            len: 0,
        }
    }

    fn push(&mut self, row: Constraint<N>) {
        self.rows[self.len] = row;
        self.len += 1;
    }

    fn as_slice(&self) -> &[Constraint<N>] {
        &self.rows[..self.len]
    }
}

/// One obstacle's samples at the tick's state.
#[derive(Clone, Copy)]
struct Term<const N: usize> {
    value: f64,
    value_gradient: SVector<f64, N>,
    /// dV_i/dt at fixed x (a moving obstacle's prediction; 0 when static).
    value_rate: f64,
    time: f64,
    safety: f64,
    safety_gradient: SVector<f64, N>,
    /// dh_i/dt at fixed x = -grad h_i . v_i.
    safety_rate: f64,
}

impl<const N: usize, V> SafetyFilter<N> for BarrierFilter<V, N>
where
    V: ValueSet<N>,
{
    fn filter(&self, x: &SVector<f64, N>) -> Result<FilterOutcome<N>, Error> {
        check_state(x)?;
        let ds = self.values.ds_of(0);
        let f = nominal_velocity(ds, x)?;
        let s = &self.settings;
        let k = self.values.len();
        let blank = TimedSample {
            sample: ValueSample {
                value: 0.0,
                gradient: SVector::zeros(),
                minimiser: reach_value::Minimiser {
                    time: 0.0,
                    kind: reach_value::MinimiserKind::Start,
                    tie: false,
                    head_on: false,
                },
                horizon: 0.0,
            },
            time_derivative: 0.0,
        };
        let mut samples = [blank; MAX_OBSTACLES];
        self.values.evaluate_into(x, &mut samples[..k])?;
        let mut terms = [Term {
            value: 0.0,
            value_gradient: SVector::zeros(),
            value_rate: 0.0,
            time: 0.0,
            safety: 0.0,
            safety_gradient: SVector::zeros(),
            safety_rate: 0.0,
        }; MAX_OBSTACLES];
        for (i, (term, timed)) in terms.iter_mut().zip(&samples[..k]).enumerate() {
            check_timed(timed)?;
            let sample = &timed.sample;
            let h = safety_sample(self.values.safety_of(i), x)?;
            let velocity = self.values.obstacle_velocity_of(i);
            if !all_finite(&velocity) {
                return Err(Error::NotFinite {
                    what: "obstacle velocity",
                });
            }
            *term = Term {
                value: sample.value,
                value_gradient: sample.gradient,
                value_rate: timed.time_derivative,
                time: sample.minimiser.time,
                safety: h.value,
                safety_gradient: h.gradient,
                safety_rate: -h.gradient.dot(&velocity),
            };
        }
        let terms = &terms[..k];
        let value = terms.iter().fold(f64::INFINITY, |m, t| m.min(t.value));
        let safety = terms.iter().fold(f64::INFINITY, |m, t| m.min(t.safety));

        let mut memory = self.memory_lock();
        for (i, t) in terms.iter().enumerate() {
            let bit = 1 << i;
            // Once recovered, an obstacle is taken up again below margin / 2: the nominal flow
            // keeps V_i >= margin from there, so only a command that leaves the flow (held between
            // the ticks of a sampled-data loop, a moved obstacle) brings V_i down, and recovery
            // then starts before the future grazes the obstacle (docs/math.md, "Recovery from
            // V < 0").
            let entry = if memory.recovered & bit != 0 {
                s.safety_margin / 2.0
            } else {
                0.0
            };
            if t.value < entry {
                memory.recovering |= bit;
            } else if t.value >= s.safety_margin {
                if memory.recovering & bit != 0 {
                    memory.recovered |= bit;
                }
                memory.recovering &= !bit;
            }
        }
        let recovering = memory.recovering;
        if let Recovery::Escape(escape) = s.recovery {
            if recovering != 0 {
                let solved = escape_tick(&mut memory, terms, x, &f, ds.attractor(), s, escape)?;
                return outcome(f, solved, Some(value), safety);
            }
            memory.follow = None;
        }
        // The fallback's priority list: the h row of every obstacle (those in recovery on
        // h - margin), then the QP's V rows, then the Lyapunov rows. The QP's own rows are the
        // same list without the h rows of obstacles not in recovery.
        let mut fallback = Rows::new();
        let mut in_qp = [false; MAX_FILTER_ROWS];
        for (i, t) in terms.iter().enumerate() {
            let recovers = recovering & (1 << i) != 0;
            let target = if recovers {
                t.safety - s.safety_margin
            } else {
                t.safety
            };
            in_qp[fallback.len] = recovers;
            fallback.push(timed_row(
                target,
                t.safety_gradient,
                t.safety_rate,
                s.safety_gain,
                &f,
            ));
        }
        // The V rows, the most urgent first (obstacles in recovery by their minimiser time, then
        // the others): the fallback drops the least urgent first.
        let mut order = [(false, 0.0, 0usize); MAX_OBSTACLES];
        let mut count = 0;
        for (i, t) in terms.iter().enumerate() {
            let target = if recovering & (1 << i) != 0 {
                t.value - s.safety_margin
            } else {
                t.value
            };
            if let Recovery::Imminent { within } = s.recovery {
                if target < 0.0 && t.time > within {
                    continue;
                }
            }
            order[count] = (recovering & (1 << i) == 0, t.time, i);
            count += 1;
        }
        order[..count]
            .sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
        for &(_, _, i) in &order[..count] {
            let t = &terms[i];
            let target = if recovering & (1 << i) != 0 {
                t.value - s.safety_margin
            } else {
                t.value
            };
            in_qp[fallback.len] = true;
            fallback.push(timed_row(
                target,
                t.value_gradient,
                t.value_rate,
                s.value_gain,
                &f,
            ));
        }
        if let Some(l) = s.lyapunov {
            let (lyapunov, gradient) = ds.certificate().lyapunov_and_gradient(x);
            if !(lyapunov.is_finite() && all_finite(&gradient)) {
                return Err(Error::NotFinite {
                    what: "V_L(x) or grad V_L(x)",
                });
            }
            in_qp[fallback.len] = true;
            fallback.push(Constraint {
                normal: -gradient,
                slack: 1.0,
                bound: gradient.dot(&f) + l.gain * lyapunov,
            });
            in_qp[fallback.len] = true;
            fallback.push(Constraint {
                normal: SVector::zeros(),
                slack: 1.0,
                bound: 0.0,
            });
        }
        let mut rows = Rows::new();
        for (row, _) in fallback
            .as_slice()
            .iter()
            .zip(in_qp)
            .filter(|(_, used)| *used)
        {
            rows.push(*row);
        }
        // A row that overflowed (a huge gain times V or h, a huge dh/dt) would compare as
        // satisfied: an error, never a tick (docs/math.md, "Non-finite values").
        if !fallback.as_slice().iter().all(Constraint::is_finite) {
            return Err(Error::NotFinite {
                what: "a barrier row (a gain times V or h, or a rate, overflows)",
            });
        }
        let weight = s.lyapunov.map(|l| l.weight);
        let solved = solve_rows(
            &mut memory,
            rows.as_slice(),
            fallback.as_slice(),
            terms.len(),
            weight,
            s.infeasible,
            &f,
        )?;
        outcome(f, solved, Some(value), safety)
    }
}

/// The row grad b . (f + u) + db/dt + a b >= 0 of a barrier b whose obstacle may move (db/dt at
/// fixed x; 0 for a static obstacle: the row of Eq. qp-safety).
fn timed_row<const N: usize>(
    value: f64,
    gradient: SVector<f64, N>,
    rate: f64,
    gain: f64,
    nominal: &SVector<f64, N>,
) -> Constraint<N> {
    let mut row = Barrier {
        value,
        gradient,
        gain,
    }
    .constraint(nominal);
    row.bound -= rate;
    row
}

/// Solves the QP over `rows` exactly while few rows are active, by Clarabel beyond, and when it
/// is infeasible applies the policy: [`InfeasiblePolicy::Priority`] drops rows of `fallback` (the
/// h row of every obstacle first, then the V rows, then the Lyapunov rows) from the end until the
/// rest is feasible, so an obstacle whose V row is dropped keeps its h row. The V rows are listed
/// most urgent first (obstacles in recovery by their minimiser time tau*, then the others), so
/// the least urgent goes first. Returns (u, delta, status).
#[allow(clippy::too_many_arguments)]
fn solve_rows<const N: usize>(
    memory: &mut Memory<N>,
    rows: &[Constraint<N>],
    fallback: &[Constraint<N>],
    h_rows: usize,
    slack_weight: Option<f64>,
    policy: InfeasiblePolicy,
    nominal: &SVector<f64, N>,
) -> Result<(SVector<f64, N>, f64, FilterStatus), Error> {
    // Nearly parallel rows with different bounds (a V row whose gradient lies almost along the
    // h row, as on a box's medial segment) have a minimiser far away: a correction of 10^4 times
    // ||f|| was seen, which leaves the workspace in one step. A solution that needs more than
    // MAX_CORRECTION ||f|| is treated as infeasible (the fallback keeps every h row).
    let limit = MAX_CORRECTION * nominal.norm();
    let bounded = |s: &QpSolution<N>| s.correction.norm() <= limit;
    match solve_all(memory, rows, slack_weight)?.filter(bounded) {
        Some(s) => {
            let status = if s.active == 0 {
                FilterStatus::Passthrough
            } else {
                FilterStatus::Corrected
            };
            Ok((s.correction, s.slack, status))
        }
        None => match policy {
            InfeasiblePolicy::Priority => {
                for kept in (0..fallback.len()).rev() {
                    // The h rows alone are taken whatever their correction (safety first).
                    let solved = solve_all(memory, &fallback[..kept], slack_weight)?
                        .filter(|s| kept <= h_rows || bounded(s));
                    if let Some(s) = solved {
                        let fallback = Fallback::Priority { kept };
                        return Ok((s.correction, s.slack, FilterStatus::Infeasible { fallback }));
                    }
                }
                let fallback = Fallback::Priority { kept: 0 };
                Ok((SVector::zeros(), 0.0, FilterStatus::Infeasible { fallback }))
            }
            InfeasiblePolicy::Stop => Ok((
                -nominal,
                0.0,
                FilterStatus::Infeasible {
                    fallback: Fallback::Stop,
                },
            )),
        },
    }
}

/// min ||u||^2 / 2 (+ w delta^2) over `rows`: `None` when infeasible. Exact by active-set growth
/// (start from the rows the nominal violates; solve exactly over the working set; add the rows
/// its solution violates) while the working set has at most [`MAX_ROWS`] rows; Clarabel over all
/// rows beyond.
fn solve_all<const N: usize>(
    memory: &mut Memory<N>,
    rows: &[Constraint<N>],
    slack_weight: Option<f64>,
) -> Result<Option<QpSolution<N>>, Error> {
    let zero = SVector::<f64, N>::zeros();
    let mut working = [0usize; MAX_ROWS];
    let mut len = 0;
    let mut u = zero;
    let mut delta = 0.0;
    let mut active = 0;
    loop {
        let mut added = false;
        for (i, r) in rows.iter().enumerate() {
            if working[..len].contains(&i) {
                continue;
            }
            let violation = r.violation(&u, delta);
            let scale = 1.0 + r.bound.abs() + r.normal.norm() * u.norm() + (r.slack * delta).abs();
            if violation > PASS_TOL * scale {
                if len == MAX_ROWS {
                    return solve_clarabel(memory, rows);
                }
                working[len] = i;
                len += 1;
                added = true;
            }
        }
        if !added {
            return Ok(Some(QpSolution {
                correction: u,
                slack: delta,
                active,
            }));
        }
        let mut subset = [Constraint {
            normal: zero,
            slack: 0.0,
            bound: 0.0,
        }; MAX_ROWS];
        for (slot, &i) in subset.iter_mut().zip(&working[..len]) {
            *slot = rows[i];
        }
        // A subset that is infeasible makes the whole set infeasible.
        let Some(s) = solve_small(&subset[..len], slack_weight) else {
            return Ok(None);
        };
        u = s.correction;
        delta = s.slack;
        active = s.active;
    }
}

/// The QP over every row by Clarabel (set up once for the filter's full row count; missing rows
/// padded with 0 . u >= -1, which always holds).
fn solve_clarabel<const N: usize>(
    memory: &mut Memory<N>,
    rows: &[Constraint<N>],
) -> Result<Option<QpSolution<N>>, Error> {
    let Memory {
        clarabel, padded, ..
    } = memory;
    let Some(qp) = clarabel.as_mut() else {
        return Err(Error::RowCount {
            expected: MAX_ROWS,
            found: rows.len(),
            context: "the exact solver takes at most MAX_ROWS active rows",
        });
    };
    padded.clear();
    padded.extend_from_slice(rows);
    padded.resize(
        qp.rows(),
        Constraint {
            normal: SVector::zeros(),
            slack: 0.0,
            bound: -1.0,
        },
    );
    qp.solve(padded)
}

/// x / ||x||, or `None` for a zero (or non-finite) vector.
fn unit<const N: usize>(x: &SVector<f64, N>) -> Option<SVector<f64, N>> {
    let norm = x.norm();
    (norm > 0.0 && norm.is_finite()).then(|| x / norm)
}

/// The tangent of the boundary with unit normal `n` that `follow` turns along: in 2-D, n rotated
/// by +90 degrees times the turning sign (the obstacle stays on the same side at every corner);
/// in N-D, the last tangent projected onto the tangent plane of n.
fn follow_tangent<const N: usize>(
    n: &SVector<f64, N>,
    follow: &Follow<N>,
) -> Option<SVector<f64, N>> {
    if N == 2 {
        let mut t = SVector::zeros();
        t[0] = -n[1] * follow.turn;
        t[1] = n[0] * follow.turn;
        Some(t)
    } else {
        unit(&(follow.tangent - n * n.dot(&follow.tangent)))
    }
}

/// One tick of [`Recovery::Escape`] (docs/math.md, "Escape from V < 0"): a target velocity at the
/// nominal speed (towards x*, or along the boundary being followed), made safe by the h rows.
/// Returns the correction u = v - f, the slack (0) and the status.
fn escape_tick<const N: usize>(
    memory: &mut Memory<N>,
    terms: &[Term<N>],
    x: &SVector<f64, N>,
    f: &SVector<f64, N>,
    attractor: &SVector<f64, N>,
    s: &BarrierSettings,
    escape: Escape,
) -> Result<(SVector<f64, N>, f64, FilterStatus), Error> {
    let offset = x - attractor;
    let distance = offset.norm();
    let speed = f.norm().min(escape.max_speed);
    let Some(away) = unit(&offset).filter(|_| speed > 0.0) else {
        // At x* (f = 0): nothing to steer, the h rows still hold.
        let (v, _, status) = escape_solve(memory, terms, s, &SVector::zeros())?;
        return Ok((v - f, 0.0, status));
    };
    let goal = -away * speed;
    let nearest = (0..terms.len())
        .min_by(|&a, &b| terms[a].safety.total_cmp(&terms[b].safety))
        .unwrap_or(0);
    let normal = unit(&terms[nearest].safety_gradient);
    // Leave the boundary once closer to x* than where it was met (by the margin) with x*
    // not behind the nearest obstacle.
    if let (Some(follow), Some(n)) = (memory.follow, normal) {
        if distance < follow.hit - s.safety_margin && -away.dot(&n) >= 0.0 {
            memory.follow = None;
        }
    }
    let follow = if let Some(follow) = memory.follow {
        follow
    } else {
        let (v, active, status) = escape_solve(memory, terms, s, &goal)?;
        let blocked = active && -away.dot(&v) < BLOCKED_PROGRESS * speed;
        let Some(n) = normal.filter(|_| blocked) else {
            return Ok((v - f, 0.0, status));
        };
        // Blocked: follow the boundary, turning the way the projected goal velocity slides
        // (+90 degrees in 2-D when it is exactly head-on).
        let slide = goal - n * n.dot(&goal);
        let mut follow = Follow {
            hit: distance,
            turn: 1.0,
            tangent: slide,
        };
        if N == 2 {
            let left = follow_tangent(&n, &follow).unwrap_or(slide);
            follow.turn = if left.dot(&slide) < 0.0 { -1.0 } else { 1.0 };
        } else if unit(&slide).is_none() {
            // Head-on in N-D: any tangent, the least aligned axis projected.
            let axis = (0..N)
                .min_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
                .unwrap_or(0);
            let mut e = SVector::zeros();
            e[axis] = 1.0;
            follow.tangent = e;
        }
        memory.follow = Some(follow);
        follow
    };
    // Of the obstacles within the clearance of the nearest, follow the one whose tangent leads
    // away from the others: out of a concave corner where two obstacles meet.
    let band = terms[nearest].safety + escape.clearance;
    let mut best: Option<(f64, SVector<f64, N>, SVector<f64, N>, f64)> = None;
    for (i, t) in terms.iter().enumerate().filter(|(_, t)| t.safety <= band) {
        let Some(n) = unit(&t.safety_gradient) else {
            continue;
        };
        let Some(tangent) = follow_tangent(&n, &follow) else {
            continue;
        };
        let score = terms
            .iter()
            .enumerate()
            .filter(|&(j, o)| j != i && o.safety <= band)
            .filter_map(|(_, o)| unit(&o.safety_gradient))
            .fold(f64::INFINITY, |m, other| m.min(tangent.dot(&other)));
        if best.is_none_or(|b| score > b.0) {
            best = Some((score, tangent, n, t.safety));
        }
    }
    let Some((_, tangent, n, h)) = best else {
        let (v, _, status) = escape_solve(memory, terms, s, &goal)?;
        return Ok((v - f, 0.0, status));
    };
    if let Some(follow) = memory.follow.as_mut() {
        follow.tangent = tangent;
    }
    // Along the boundary at the nominal speed, pulled to the clearance along the normal.
    let pull = (s.safety_gain * (escape.clearance - h)).clamp(-speed, speed);
    let target = tangent * speed + n * pull;
    let (v, _, status) = escape_solve(memory, terms, s, &target)?;
    Ok((v - f, 0.0, status))
}

/// The velocity nearest `target` under the h row of every obstacle (on h_i - margin, with dh_i/dt
/// of a moving obstacle): whether a row is active, and the status (`Corrected`, or the
/// `Priority` fallback that drops the farthest obstacles' rows when they cannot all hold).
fn escape_solve<const N: usize>(
    memory: &mut Memory<N>,
    terms: &[Term<N>],
    s: &BarrierSettings,
    target: &SVector<f64, N>,
) -> Result<(SVector<f64, N>, bool, FilterStatus), Error> {
    let mut order = [0usize; MAX_OBSTACLES];
    for (i, slot) in order.iter_mut().enumerate().take(terms.len()) {
        *slot = i;
    }
    let order = &mut order[..terms.len()];
    order.sort_unstable_by(|&a, &b| terms[a].safety.total_cmp(&terms[b].safety));
    let mut rows = Rows::new();
    for &i in order.iter() {
        let t = &terms[i];
        rows.push(timed_row(
            t.safety - s.safety_margin,
            t.safety_gradient,
            t.safety_rate,
            s.safety_gain,
            target,
        ));
    }
    if !rows.as_slice().iter().all(Constraint::is_finite) {
        return Err(Error::NotFinite {
            what: "an escape h row (a gain times h, or a rate, overflows)",
        });
    }
    for kept in (1..=rows.len).rev() {
        if let Some(solution) = solve_all(memory, &rows.as_slice()[..kept], None)? {
            let status = if kept == rows.len {
                FilterStatus::Corrected
            } else {
                FilterStatus::Infeasible {
                    fallback: Fallback::Priority { kept },
                }
            };
            return Ok((target + solution.correction, solution.active > 0, status));
        }
    }
    Ok((
        SVector::zeros(),
        true,
        FilterStatus::Infeasible {
            fallback: Fallback::Priority { kept: 0 },
        },
    ))
}
