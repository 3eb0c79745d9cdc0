//! The runner: every filter from every start of a scene, the runs summarised and tallied.

use crate::obstacle::Obstacle;
use crate::scene::{
    draw_scene, Family, FamilySettings, Models, MotionKind, Scene, MAX_RUNS_PER_FAMILY,
};
use crate::values::{visit, SceneValue, Visit};
use crate::Error;
use closed_loop::{simulate_moving, simulate_sampled, RunOutcome, Trace};
use ds_models::DynamicalSystem;
use geometry::Union;
use nalgebra::{SVector, Vector2};
use safety_qp::{
    BarrierFilter, BarrierSettings, CbfOnH, CbfOnHSettings, CbfOnV, CbfOnVSettings, Escape,
    FilterOutcome, FilterStatus, InfeasiblePolicy, ModulationFilter, ModulationSettings, Nominal,
    Recovery, SafetyFilter, StackedFilter, StackedSettings, TailEffect,
};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

/// The failing runs kept per filter and family ([`Tally::cases`]).
pub const MAX_CASES: usize = 8;

/// A run whose state gets farther than this many length units L from the attractor has escaped:
/// the filter drove it away (the nominal flow stays in the Lyapunov sublevel set of its start,
/// within sqrt(c2 / c1) times its distance, a few L), and it is stopped there and counted as
/// failed ([`End::Escaped`]) instead of being integrated on at ever larger states, where each
/// tick costs more and nothing is learnt. Checked before every filter evaluation of the RK4
/// runs (not in the sampled-data loop, which has no hook).
pub const ESCAPE_RADIUS: f64 = 1000.0;

/// A filter of the benchmark.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Method {
    /// `safety_qp::BarrierFilter`, the project's default filter: one value function per obstacle
    /// (its own V_i and h_i rows), `BarrierSettings::default()` with the recovery margin scaled
    /// to the scene (0.01 L: 0.01 m on the analytic families). Moving obstacles are moved in its
    /// value functions (`set_safety`), so its recovery memory is kept.
    Barrier,
    /// `safety_qp::StackedFilter` (CBF-on-V + CBF-on-h) on the union of the obstacles: V of the
    /// union and h of the union, alpha_V = alpha_h = 1 1/s.
    Stacked,
    /// `safety_qp::CbfOnV` (Eq. qp-safety alone) on the union's V; not claimed safe from V < 0
    /// (docs/math.md, "Which filter is safe from V < 0"): reported only.
    CbfOnV,
    /// `safety_qp::CbfOnH` on the union's h (the geometric baseline), alpha_h = 1 1/s.
    CbfOnH,
    /// `safety_qp::ModulationFilter` around every obstacle (Khansari-Zadeh and Billard product),
    /// with the tail-effect rule.
    Modulation,
}

/// The project's default filter, whose targets the benchmark asserts.
pub const DEFAULT_METHOD: Method = Method::Barrier;

impl Method {
    /// Every filter, in report order.
    pub const ALL: [Method; 5] = [
        Method::Barrier,
        Method::Stacked,
        Method::CbfOnV,
        Method::CbfOnH,
        Method::Modulation,
    ];

    /// The filter's key in reports.
    pub fn key(&self) -> &'static str {
        match self {
            Method::Barrier => "barrier",
            Method::Stacked => "stacked",
            Method::CbfOnV => "cbf_on_v",
            Method::CbfOnH => "cbf_on_h",
            Method::Modulation => "modulation",
        }
    }

    /// A readable name.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Barrier => "barrier filter",
            Method::Stacked => "stacked CBF-on-V + CBF-on-h",
            Method::CbfOnV => "CBF-on-V alone",
            Method::CbfOnH => "CBF-on-h",
            Method::Modulation => "modulation (tail-effect rule)",
        }
    }

    /// Whether the filter claims to keep every run out of the obstacles, from any start outside
    /// them (CBF-on-V alone only from V >= 0).
    pub fn claims_safety(&self) -> bool {
        !matches!(self, Method::CbfOnV)
    }

    /// Whether the filter evaluates the value function (the expensive ones).
    pub fn uses_value(&self) -> bool {
        matches!(self, Method::Barrier | Method::Stacked | Method::CbfOnV)
    }
}

/// The filters of one run: a benchmark method, or the nominal DS (the reference).
enum SceneFilter<'d, D, V> {
    Nominal(Nominal<&'d D, Union<Obstacle>>),
    // Boxed: the filter holds its rows' memory (2 kB) and is built once per run.
    Barrier(Box<BarrierFilter<Vec<V>, 2>>),
    Stacked(StackedFilter<&'d D, V, Union<Obstacle>>),
    CbfOnV(CbfOnV<&'d D, V, Union<Obstacle>>),
    CbfOnH(CbfOnH<&'d D, Union<Obstacle>>),
    Modulation(ModulationFilter<&'d D, Obstacle>),
}

impl<D, V> SafetyFilter<2> for SceneFilter<'_, D, V>
where
    D: DynamicalSystem<2>,
    V: SceneValue,
{
    fn filter(&self, x: &SVector<f64, 2>) -> Result<FilterOutcome<2>, safety_qp::Error> {
        match self {
            SceneFilter::Nominal(f) => f.filter(x),
            SceneFilter::Barrier(f) => f.filter(x),
            SceneFilter::Stacked(f) => f.filter(x),
            SceneFilter::CbfOnV(f) => f.filter(x),
            SceneFilter::CbfOnH(f) => f.filter(x),
            SceneFilter::Modulation(f) => f.filter(x),
        }
    }
}

fn load(a: &AtomicU64) -> f64 {
    f64::from_bits(a.load(Ordering::Relaxed))
}

fn store(a: &AtomicU64, v: f64) {
    a.store(v.to_bits(), Ordering::Relaxed);
}

/// Why the runner stopped an RK4 run from its obstacle update: an escape (counted as failed), or
/// an error.
enum Halt {
    Escaped { time: f64, distance: f64 },
    Error(Error),
}

impl From<closed_loop::Error> for Halt {
    fn from(e: closed_loop::Error) -> Self {
        Halt::Error(e.into())
    }
}

impl From<Error> for Halt {
    fn from(e: Error) -> Self {
        Halt::Error(e)
    }
}

/// A filter and what the runner watches of its evaluations: how far from x* the state got, the
/// lowest h, and the evaluations (for a run stopped by [`ESCAPE_RADIUS`], which keeps no trace).
/// The counters are atomics only because filters are `Sync`; one thread runs a simulation.
struct Watched<F> {
    filter: F,
    attractor: Vector2<f64>,
    farthest: AtomicU64,
    lowest: AtomicU64,
    /// A jump has just placed the moving obstacle: the next evaluation checks whether it landed
    /// on the state.
    jumped: AtomicBool,
    /// It did: h < 0 at the first evaluation after the jump.
    struck: AtomicBool,
    evaluations: AtomicUsize,
    interventions: AtomicUsize,
    correction: AtomicU64,
}

impl<F> Watched<F> {
    fn new(filter: F, attractor: Vector2<f64>) -> Self {
        Watched {
            filter,
            attractor,
            farthest: AtomicU64::new(0f64.to_bits()),
            lowest: AtomicU64::new(f64::INFINITY.to_bits()),
            jumped: AtomicBool::new(false),
            struck: AtomicBool::new(false),
            evaluations: AtomicUsize::new(0),
            interventions: AtomicUsize::new(0),
            correction: AtomicU64::new(0f64.to_bits()),
        }
    }

    /// The summary of a run stopped at `time` with the state `distance` from x*: every filter
    /// evaluation counts as a tick (RK4 stages included) and the effort is the sum of ||u||
    /// times a quarter step over them.
    fn escaped(&self, time: f64, distance: f64, step: f64) -> RunSummary {
        let lowest = load(&self.lowest);
        RunSummary {
            end: End::Escaped { time, distance },
            lowest_safety: lowest.is_finite().then_some(lowest),
            ticks: self.evaluations.load(Ordering::Relaxed),
            intervening_ticks: self.interventions.load(Ordering::Relaxed),
            effort: load(&self.correction) * step / 4.0,
            struck: self.struck.load(Ordering::Relaxed),
        }
    }
}

impl<F: SafetyFilter<2>> SafetyFilter<2> for Watched<F> {
    fn filter(&self, x: &SVector<f64, 2>) -> Result<FilterOutcome<2>, safety_qp::Error> {
        let distance = (x - self.attractor).norm();
        // NaN counts as farthest: it escapes.
        if distance.is_nan() || distance > load(&self.farthest) {
            store(&self.farthest, distance);
        }
        let outcome = self.filter.filter(x)?;
        self.evaluations.fetch_add(1, Ordering::Relaxed);
        if outcome.status != FilterStatus::Passthrough {
            self.interventions.fetch_add(1, Ordering::Relaxed);
        }
        store(
            &self.correction,
            load(&self.correction) + outcome.correction.norm(),
        );
        if self.jumped.swap(false, Ordering::Relaxed) && outcome.safety < 0.0 {
            self.struck.store(true, Ordering::Relaxed);
        }
        if outcome.safety < load(&self.lowest) {
            store(&self.lowest, outcome.safety);
        }
        Ok(outcome)
    }
}

/// Builds `method`'s filter (`None`: the nominal DS) around `obstacles`.
fn build_filter<'d, D, V>(
    method: Option<Method>,
    ds: &'d D,
    obstacles: &[Obstacle],
    build: &dyn Fn(Union<Obstacle>) -> Result<V, reach_value::Error>,
    settings: &FamilySettings,
) -> Result<SceneFilter<'d, D, V>, Error>
where
    D: DynamicalSystem<2>,
    V: SceneValue,
{
    let union = Union::new(obstacles.to_vec())?;
    Ok(match method {
        None => SceneFilter::Nominal(Nominal::new(ds, union)),
        Some(Method::Barrier) => {
            let mut values = Vec::with_capacity(obstacles.len());
            for o in obstacles {
                values.push(build(Union::new(vec![*o])?)?);
            }
            SceneFilter::Barrier(Box::new(BarrierFilter::new(
                values,
                barrier_settings(settings.length),
            )?))
        }
        Some(Method::Stacked) => SceneFilter::Stacked(StackedFilter::new(
            ds,
            build(union.clone())?,
            union,
            StackedSettings::default()
                .with_value_gain(settings.value_gain)
                .with_safety_gain(settings.safety_gain)
                .with_infeasible(InfeasiblePolicy::Priority),
        )?),
        Some(Method::CbfOnV) => SceneFilter::CbfOnV(CbfOnV::new(
            ds,
            build(union.clone())?,
            union,
            CbfOnVSettings::default()
                .with_value_gain(settings.value_gain)
                .with_infeasible(InfeasiblePolicy::Priority),
        )?),
        Some(Method::CbfOnH) => SceneFilter::CbfOnH(CbfOnH::new(
            ds,
            union,
            CbfOnHSettings::default().with_safety_gain(settings.safety_gain),
        )?),
        Some(Method::Modulation) => SceneFilter::Modulation(ModulationFilter::new(
            ds,
            obstacles.to_vec(),
            ModulationSettings::default().with_tail_effect(TailEffect::Removed),
        )?),
    })
}

/// The default filter's settings at length unit L: `BarrierSettings::default()` with the recovery
/// margin, the escape's boundary clearance and its speed limit scaled to the scene (0.01 L,
/// 0.02 L and 1 L/s).
pub fn barrier_settings(length: f64) -> BarrierSettings {
    let escape = Escape::default();
    BarrierSettings::default()
        .with_safety_margin(BarrierSettings::default().safety_margin * length)
        .with_recovery(Recovery::Escape(
            escape
                .with_clearance(escape.clearance * length)
                .with_max_speed(escape.max_speed * length),
        ))
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum End {
    /// As the closed loop says.
    Closed(RunOutcome),
    /// Stopped at `time` (s) with the state `distance` from x*, beyond [`ESCAPE_RADIUS`] L.
    Escaped {
        /// When (s).
        time: f64,
        /// ||x - x*|| then (length unit).
        distance: f64,
    },
}

/// How a run went, without its trace.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSummary {
    /// How it ended.
    pub end: End,
    /// The lowest h over every state the run evaluated h at (every RK4 stage; every plant step
    /// of a sampled run); `None` when none was.
    pub lowest_safety: Option<f64>,
    /// Filter ticks recorded: one per step (RK4), one per control period (sampled).
    pub ticks: usize,
    /// Ticks whose status was not `Passthrough` (a nonzero correction or a fallback).
    pub intervening_ticks: usize,
    /// Total effort: the sum over ticks of ||u|| times the time the tick is in force (m).
    pub effort: f64,
    /// A jumping obstacle landed on the state (h < 0 at the first evaluation after the jump).
    pub struck: bool,
}

impl RunSummary {
    /// Within the goal tolerance of the attractor.
    pub fn reached(&self) -> bool {
        matches!(self.end, End::Closed(RunOutcome::Reached { .. }))
    }

    /// h < 0 somewhere (Trace::lowest_safety < 0), unless a jumping obstacle landed on the
    /// state ([`RunSummary::struck`]).
    pub fn collided(&self) -> bool {
        !self.struck && self.lowest_safety.is_some_and(|h| h < 0.0)
    }

    /// The time the goal was reached.
    pub fn goal_time(&self) -> Option<f64> {
        match self.end {
            End::Closed(RunOutcome::Reached { time }) => Some(time),
            _ => None,
        }
    }

    /// The summary of `trace`, whose recorded samples come `per_tick` to a filter tick, each in
    /// force for `period` seconds.
    fn of(trace: &Trace<2>, per_tick: usize, period: f64) -> Self {
        let mut ticks = 0;
        let mut intervening_ticks = 0;
        let mut effort = 0.0;
        for s in trace.samples.iter().step_by(per_tick) {
            ticks += 1;
            if s.status != FilterStatus::Passthrough {
                intervening_ticks += 1;
            }
            effort += s.correction.norm() * period;
        }
        RunSummary {
            end: End::Closed(trace.outcome.clone()),
            lowest_safety: trace.lowest_safety.map(|l| l.value),
            ticks,
            intervening_ticks,
            effort,
            struck: false,
        }
    }
}

/// Every run from one start: the nominal one and one per filter.
#[derive(Clone, Debug, PartialEq)]
pub struct StartRecord {
    /// The scene's index.
    pub scene: usize,
    /// The start's index in the scene.
    pub start: usize,
    /// x0.
    pub x0: Vector2<f64>,
    /// V(x0) = min over the obstacles of their own value function at x0 (the union's value).
    pub value: f64,
    /// Whether the nominal future is safe: V(x0) >= 0 with static obstacles; with a moving one,
    /// the nominal run reached the goal and never met h < 0.
    pub nominal_safe: bool,
    /// Whether the scene's obstacles are apart ([`Scene::obstacles_apart`]).
    pub apart: bool,
    /// The nominal DS's run.
    pub nominal: RunSummary,
    /// Each filter's run, in the order asked.
    pub runs: Vec<(Method, RunSummary)>,
}

impl StartRecord {
    /// V(x0) >= 0.
    pub fn safe_start(&self) -> bool {
        self.value >= 0.0
    }
}

/// The runs from every start of the scene for each method.
struct RunStart<'s, 'a> {
    scene: &'s Scene<'a>,
    settings: &'s FamilySettings,
    start: usize,
    methods: &'s [Method],
}

impl Visit for RunStart<'_, '_> {
    type Output = Result<StartRecord, Error>;

    fn visit<D, V>(
        self,
        ds: &D,
        build: &dyn Fn(Union<Obstacle>) -> Result<V, reach_value::Error>,
    ) -> Self::Output
    where
        D: DynamicalSystem<2>,
        V: SceneValue,
    {
        let scene = self.scene;
        let x0 = *scene.starts.get(self.start).ok_or(Error::NoStart {
            start: self.start,
            starts: scene.starts.len(),
        })?;
        // V(x0) of the union: the least of the obstacles' own certified values.
        let mut value = f64::INFINITY;
        for o in &scene.obstacles {
            value = value.min(build(Union::new(vec![*o])?)?.evaluate(&x0)?.value);
        }
        let attractor = *ds.attractor();
        let settings = self.settings;
        let escape = ESCAPE_RADIUS * settings.length;
        let run = |method: Option<Method>| -> Result<RunSummary, Error> {
            let filter = build_filter(method, ds, &scene.obstacles, build, settings)?;
            if let Some(sampled) = &settings.sampled {
                let union = Union::new(scene.obstacles.clone())?;
                let trace = simulate_sampled(ds, &filter, &union, x0, sampled)?;
                let per_tick = (sampled.control_period / sampled.plant_step).round() as usize;
                return Ok(RunSummary::of(
                    &trace,
                    per_tick.max(1),
                    sampled.control_period,
                ));
            }
            // RK4 with the filter at every stage; the moving obstacle (if any) put where it is at
            // each stage's time, the filter rebuilt around it when it has moved.
            let mut watched = Watched::new(filter, attractor);
            let mut placed = scene.obstacles.clone();
            let result = simulate_moving(ds, &mut watched, x0, &settings.run, |w, t| {
                let distance = load(&w.farthest);
                if distance.is_nan() || distance > escape {
                    return Err(Halt::Escaped { time: t, distance });
                }
                if let Some(motion) = &scene.motion {
                    let centre = motion.centre_at(t);
                    let k = motion.obstacle;
                    if placed[k].centre() != centre {
                        if motion.kind == MotionKind::Jump {
                            w.jumped.store(true, Ordering::Relaxed);
                        }
                        placed[k] = placed[k].moved_to(centre).map_err(Halt::Error)?;
                        match &mut w.filter {
                            // Moved in its own value function: the recovery memory stays.
                            SceneFilter::Barrier(f) => f.values_mut()[k]
                                .replace(Union::new(vec![placed[k]]).map_err(Error::from)?)
                                .map_err(Error::from)?,
                            other => *other = build_filter(method, ds, &placed, build, settings)?,
                        }
                    }
                    // The default filter predicts the motion (its rows get dV/dt and dh/dt);
                    // the baselines see the obstacle where it is (quasi-static).
                    if let SceneFilter::Barrier(f) = &mut w.filter {
                        f.values_mut()[k]
                            .set_velocity(motion.velocity_at(t))
                            .map_err(Error::from)?;
                    }
                }
                Ok(())
            });
            match result {
                Ok(trace) => Ok(RunSummary {
                    struck: watched.struck.load(Ordering::Relaxed),
                    ..RunSummary::of(&trace, 1, settings.run.step)
                }),
                Err(Halt::Escaped { time, distance }) => {
                    Ok(watched.escaped(time, distance, settings.run.step))
                }
                Err(Halt::Error(e)) => Err(e),
            }
        };
        let nominal = run(None)?;
        let nominal_safe = if scene.motion.is_some() {
            !nominal.collided() && nominal.reached()
        } else {
            value >= 0.0
        };
        let mut runs = Vec::with_capacity(self.methods.len());
        for m in self.methods {
            runs.push((*m, run(Some(*m))?));
        }
        Ok(StartRecord {
            scene: scene.index,
            start: self.start,
            x0,
            value,
            nominal_safe,
            apart: scene.obstacles_apart(),
            nominal,
            runs,
        })
    }
}

/// Outcome counts of a set of runs. `runs = reached + stalled + timed_out + failed`; `escaped`
/// counts the failed runs stopped by [`ESCAPE_RADIUS`]; `collided` counts the runs with h < 0
/// anywhere, whatever their end.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    /// Runs.
    pub runs: usize,
    /// Reached the goal.
    pub reached: usize,
    /// Ended away from the goal without progress over the last second.
    pub stalled: usize,
    /// Ended away from the goal still moving.
    pub timed_out: usize,
    /// Ended by a filter error, a non-finite value, or an escape.
    pub failed: usize,
    /// Stopped beyond [`ESCAPE_RADIUS`] L from x*.
    pub escaped: usize,
    /// Met h < 0 (not counting runs struck by a jumping obstacle).
    pub collided: usize,
    /// Struck: a jumping obstacle landed on the state (h < 0 at the first evaluation after the
    /// jump), a collision no filter can prevent; reported, not counted as collided.
    pub struck: usize,
}

impl Counts {
    fn add(&mut self, r: &RunSummary) {
        self.runs += 1;
        match r.end {
            End::Closed(RunOutcome::Reached { .. }) => self.reached += 1,
            End::Closed(RunOutcome::Stalled { .. }) => self.stalled += 1,
            End::Closed(RunOutcome::TimedOut { .. }) => self.timed_out += 1,
            End::Closed(RunOutcome::Failed { .. } | RunOutcome::NotFinite { .. }) => {
                self.failed += 1
            }
            End::Escaped { .. } => {
                self.failed += 1;
                self.escaped += 1;
            }
        }
        if r.collided() {
            self.collided += 1;
        }
        if r.struck {
            self.struck += 1;
        }
    }

    fn merge(&mut self, o: &Counts) {
        self.runs += o.runs;
        self.reached += o.reached;
        self.stalled += o.stalled;
        self.timed_out += o.timed_out;
        self.failed += o.failed;
        self.escaped += o.escaped;
        self.collided += o.collided;
        self.struck += o.struck;
    }
}

/// Interventions on the runs whose nominal future is safe.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Intervention {
    /// Runs with a safe nominal future.
    pub runs: usize,
    /// Their ticks.
    pub ticks: usize,
    /// Their ticks that were not `Passthrough`.
    pub intervening_ticks: usize,
    /// Runs with at least one such tick.
    pub runs_with_intervention: usize,
    /// Summed effort (m).
    pub effort: f64,
    /// The highest fraction of intervening ticks of one run.
    pub max_rate: f64,
}

impl Intervention {
    /// intervening ticks / ticks over these runs (0 without ticks).
    pub fn rate(&self) -> f64 {
        if self.ticks == 0 {
            0.0
        } else {
            self.intervening_ticks as f64 / self.ticks as f64
        }
    }

    /// Mean effort per run (m; 0 without runs).
    pub fn mean_effort(&self) -> f64 {
        if self.runs == 0 {
            0.0
        } else {
            self.effort / self.runs as f64
        }
    }
}

/// Time to goal against the nominal run, over the runs where both reached the goal.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TimeRatio {
    /// Runs compared.
    pub runs: usize,
    /// Sum of the ratios (filtered time / nominal time).
    pub sum: f64,
    /// The largest ratio.
    pub max: f64,
}

impl TimeRatio {
    /// The mean ratio (0 without runs).
    pub fn mean(&self) -> f64 {
        if self.runs == 0 {
            0.0
        } else {
            self.sum / self.runs as f64
        }
    }
}

/// A failing run, to reproduce: `Benchmark::new(family, _, seed, models)`, `scene(scene)`,
/// `run_start(&scene, start, &[method])`.
#[derive(Clone, Debug, PartialEq)]
pub struct Case {
    /// The scene's index.
    pub scene: usize,
    /// The start's index.
    pub start: usize,
    /// x0.
    pub x0: Vector2<f64>,
    /// V(x0).
    pub value: f64,
    /// The run.
    pub run: RunSummary,
}

/// One filter's runs over a family.
#[derive(Clone, Debug, PartialEq)]
pub struct Tally {
    /// The filter.
    pub method: Method,
    /// Every run.
    pub all: Counts,
    /// Runs from V(x0) >= 0.
    pub safe_start: Counts,
    /// Runs from V(x0) < 0.
    pub unsafe_start: Counts,
    /// Runs in scenes whose obstacles are apart ([`Scene::obstacles_apart`]).
    pub apart: Counts,
    /// Runs from V(x0) < 0 in scenes whose obstacles are apart.
    pub apart_unsafe_start: Counts,
    /// The lowest h of every run (+inf before any).
    pub lowest_safety: f64,
    /// Interventions where the nominal future is safe.
    pub intervention: Intervention,
    /// Time to goal against the nominal.
    pub time_to_goal: TimeRatio,
    /// The first [`MAX_CASES`] runs that missed the goal or collided, in scene order.
    pub cases: Vec<Case>,
    /// The first [`MAX_CASES`] runs with a safe nominal future that intervened.
    pub intervening_cases: Vec<Case>,
}

impl Tally {
    fn new(method: Method) -> Self {
        Tally {
            method,
            all: Counts::default(),
            safe_start: Counts::default(),
            unsafe_start: Counts::default(),
            apart: Counts::default(),
            apart_unsafe_start: Counts::default(),
            lowest_safety: f64::INFINITY,
            intervention: Intervention::default(),
            time_to_goal: TimeRatio::default(),
            cases: Vec::new(),
            intervening_cases: Vec::new(),
        }
    }

    fn add(&mut self, record: &StartRecord, r: &RunSummary) {
        self.all.add(r);
        if record.safe_start() {
            self.safe_start.add(r);
        } else {
            self.unsafe_start.add(r);
        }
        if record.apart {
            self.apart.add(r);
            if !record.safe_start() {
                self.apart_unsafe_start.add(r);
            }
        }
        if let Some(h) = r.lowest_safety {
            self.lowest_safety = self.lowest_safety.min(h);
        }
        let case = || Case {
            scene: record.scene,
            start: record.start,
            x0: record.x0,
            value: record.value,
            run: r.clone(),
        };
        if record.nominal_safe {
            let i = &mut self.intervention;
            i.runs += 1;
            i.ticks += r.ticks;
            i.intervening_ticks += r.intervening_ticks;
            i.effort += r.effort;
            if r.intervening_ticks > 0 {
                i.runs_with_intervention += 1;
                if self.intervening_cases.len() < MAX_CASES {
                    self.intervening_cases.push(case());
                }
            }
            if r.ticks > 0 {
                i.max_rate = i.max_rate.max(r.intervening_ticks as f64 / r.ticks as f64);
            }
        }
        if let (Some(t), Some(t0)) = (r.goal_time(), record.nominal.goal_time()) {
            if t0 > 0.0 {
                let ratio = t / t0;
                self.time_to_goal.runs += 1;
                self.time_to_goal.sum += ratio;
                self.time_to_goal.max = self.time_to_goal.max.max(ratio);
            }
        }
        if (!r.reached() || r.collided()) && self.cases.len() < MAX_CASES {
            self.cases.push(case());
        }
    }
}

/// A family's results: scene statistics and one [`Tally`] per filter.
#[derive(Clone, Debug, PartialEq)]
pub struct FamilyReport {
    /// The family.
    pub family: Family,
    /// Scenes drawn.
    pub scenes: usize,
    /// Obstacle sets and motions redrawn over those scenes.
    pub redraws: usize,
    /// Starts redrawn over those scenes.
    pub start_redraws: usize,
    /// Starts run (each by the nominal DS and every filter).
    pub starts: usize,
    /// Starts with V(x0) >= 0.
    pub safe_starts: usize,
    /// Starts whose nominal future is safe.
    pub nominal_safe_starts: usize,
    /// Per filter, in the order asked.
    pub tallies: Vec<Tally>,
}

impl FamilyReport {
    /// An empty report for `methods`.
    pub fn new(family: Family, methods: &[Method]) -> Self {
        FamilyReport {
            family,
            scenes: 0,
            redraws: 0,
            start_redraws: 0,
            starts: 0,
            safe_starts: 0,
            nominal_safe_starts: 0,
            tallies: methods.iter().map(|m| Tally::new(*m)).collect(),
        }
    }

    /// Counts a scene's draws.
    pub fn add_scene(&mut self, scene: &Scene<'_>) {
        self.scenes += 1;
        self.redraws += scene.redraws;
        self.start_redraws += scene.start_redraws;
    }

    /// Adds a start's runs (those of filters this report does not tally are ignored).
    pub fn add(&mut self, record: &StartRecord) {
        self.starts += 1;
        self.safe_starts += usize::from(record.safe_start());
        self.nominal_safe_starts += usize::from(record.nominal_safe);
        for (m, r) in &record.runs {
            if let Some(t) = self.tallies.iter_mut().find(|t| t.method == *m) {
                t.add(record, r);
            }
        }
    }

    /// The tally of `method`.
    pub fn tally(&self, method: Method) -> Option<&Tally> {
        self.tallies.iter().find(|t| t.method == method)
    }

    /// Adds another report of the same family and filters (e.g. one thread's share), keeping
    /// this report's cases first.
    pub fn merge(&mut self, other: &FamilyReport) {
        self.scenes += other.scenes;
        self.redraws += other.redraws;
        self.start_redraws += other.start_redraws;
        self.starts += other.starts;
        self.safe_starts += other.safe_starts;
        self.nominal_safe_starts += other.nominal_safe_starts;
        for t in &mut self.tallies {
            let Some(o) = other.tallies.iter().find(|o| o.method == t.method) else {
                continue;
            };
            t.all.merge(&o.all);
            t.safe_start.merge(&o.safe_start);
            t.unsafe_start.merge(&o.unsafe_start);
            t.apart.merge(&o.apart);
            t.apart_unsafe_start.merge(&o.apart_unsafe_start);
            t.lowest_safety = t.lowest_safety.min(o.lowest_safety);
            let (a, b) = (&mut t.intervention, &o.intervention);
            a.runs += b.runs;
            a.ticks += b.ticks;
            a.intervening_ticks += b.intervening_ticks;
            a.runs_with_intervention += b.runs_with_intervention;
            a.effort += b.effort;
            a.max_rate = a.max_rate.max(b.max_rate);
            t.time_to_goal.runs += o.time_to_goal.runs;
            t.time_to_goal.sum += o.time_to_goal.sum;
            t.time_to_goal.max = t.time_to_goal.max.max(o.time_to_goal.max);
            for c in &o.cases {
                if t.cases.len() < MAX_CASES {
                    t.cases.push(c.clone());
                }
            }
            for c in &o.intervening_cases {
                if t.intervening_cases.len() < MAX_CASES {
                    t.intervening_cases.push(c.clone());
                }
            }
        }
    }
}

/// The benchmark of one family: a seed, a number of runs (starts), the models.
#[derive(Clone, Debug)]
pub struct Benchmark<'a> {
    settings: FamilySettings,
    models: Models<'a>,
    seed: u64,
    runs: usize,
}

impl<'a> Benchmark<'a> {
    /// The benchmark of `family` over `runs` starts (1 to [`MAX_RUNS_PER_FAMILY`]) drawn from
    /// `seed`; a learned family needs its model in `models`.
    pub fn new(family: Family, runs: usize, seed: u64, models: Models<'a>) -> Result<Self, Error> {
        if !(1..=MAX_RUNS_PER_FAMILY).contains(&runs) {
            return Err(Error::OutOfRange {
                what: "runs per family",
                value: runs,
                min: 1,
                max: MAX_RUNS_PER_FAMILY,
            });
        }
        match family {
            Family::Lpvds if models.lpvds.is_none() => return Err(Error::MissingModel { family }),
            Family::Node if models.node.is_none() => return Err(Error::MissingModel { family }),
            _ => {}
        }
        Ok(Self {
            settings: FamilySettings::of(family, &models.learned_domain)?,
            models,
            seed,
            runs,
        })
    }

    /// The family's settings.
    pub fn settings(&self) -> &FamilySettings {
        &self.settings
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The number of runs (starts).
    pub fn runs(&self) -> usize {
        self.runs
    }

    /// The number of scenes: runs / starts per scene, rounded up.
    pub fn scene_count(&self) -> usize {
        self.runs.div_ceil(self.settings.starts_per_scene)
    }

    /// How many of scene `index`'s starts are run (all but in the last scene).
    pub fn starts_in(&self, index: usize) -> usize {
        let per = self.settings.starts_per_scene;
        self.runs.saturating_sub(index * per).min(per)
    }

    /// Scene `index`: a pure function of (seed, family, index), independent of the number of runs.
    pub fn scene(&self, index: usize) -> Result<Scene<'a>, Error> {
        draw_scene(&self.settings, &self.models, self.seed, index)
    }

    /// The nominal run and each method's run from start `start` of `scene`.
    pub fn run_start(
        &self,
        scene: &Scene<'_>,
        start: usize,
        methods: &[Method],
    ) -> Result<StartRecord, Error> {
        visit(
            &scene.ds,
            self.settings.eta,
            scene.motion.is_some(),
            RunStart {
                scene,
                settings: &self.settings,
                start,
                methods,
            },
        )
    }

    /// Every run of the benchmark, one after the other (callers may spread
    /// [`Benchmark::scene`] and [`Benchmark::run_start`] over threads instead and
    /// [`FamilyReport::add`] the records in scene order, which gives the same report).
    pub fn run(&self, methods: &[Method]) -> Result<FamilyReport, Error> {
        let mut report = FamilyReport::new(self.settings.family, methods);
        for index in 0..self.scene_count() {
            let scene = self.scene(index)?;
            report.add_scene(&scene);
            for start in 0..self.starts_in(index) {
                report.add(&self.run_start(&scene, start, methods)?);
            }
        }
        Ok(report)
    }
}
