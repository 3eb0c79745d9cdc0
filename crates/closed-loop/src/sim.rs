//! The two integrators of the closed loop and the trace they record.

use ds_models::DynamicalSystem;
use geometry::SafetyFunction;
use nalgebra::SVector;
use safety_qp::{FilterOutcome, FilterStatus, SafetyFilter};

/// The most integration steps a run may take: round(duration / step) for [`simulate`],
/// round(duration / plant_step) for [`simulate_sampled`], and the plant steps in one control
/// period. A longer run is refused up front with [`Error::TooManySteps`].
///
/// The limit bounds a run's work (at most 4 filter ticks per step for [`simulate`], one per plant
/// step for [`simulate_sampled`]) and its trace: at most `MAX_STEPS + 1` samples of
/// `size_of::<Sample<N>>()` bytes (about 110 for N = 2: 110 MB), grown as the run goes, so a
/// run that stops at the goal holds only the samples it recorded. 10^6 steps cover 1,000 s of a
/// 1 kHz plant; split a longer experiment into runs.
pub const MAX_STEPS: usize = 1_000_000;

/// Why a simulation could not start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A setting or the initial state is not finite.
    #[error("{what} is not finite")]
    NotFinite {
        /// The offending input.
        what: &'static str,
    },
    /// A step, duration or tolerance that must be positive is not.
    #[error("{what} must be positive, found {value}")]
    NotPositive {
        /// The offending input.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// A setting that must not be negative (a stall speed) is.
    #[error("{what} must not be negative, found {value}")]
    Negative {
        /// The offending input.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// The control period is not a whole number of plant steps.
    #[error("control period {period} s is not a multiple of the plant step {step} s")]
    PeriodNotMultiple {
        /// The control period.
        period: f64,
        /// The plant step.
        step: f64,
    },
    /// A duration (or a control period) spans more than [`MAX_STEPS`] steps.
    #[error(
        "{what} of {span} s at a step of {step} s is {steps} steps, more than the limit of {limit}"
    )]
    TooManySteps {
        /// What spans too many steps: "duration" or "control period".
        what: &'static str,
        /// Its length (s).
        span: f64,
        /// The step (s).
        step: f64,
        /// span / step, rounded (possibly infinite).
        steps: f64,
        /// [`MAX_STEPS`].
        limit: usize,
    },
}

/// Settings of [`simulate`] (RK4, filter at every stage). [`RunSettings::validate`] lists the
/// checks.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct RunSettings {
    /// Integration step (s): finite, > 0, and at most [`MAX_STEPS`] steps in `duration`.
    pub step: f64,
    /// Simulated time (s): finite, > 0; the run takes round(duration / step) steps.
    pub duration: f64,
    /// The goal counts as reached within this distance of the attractor (state length unit):
    /// finite, > 0.
    pub goal_tolerance: f64,
    /// End the run when the goal is reached.
    pub stop_at_goal: bool,
    /// A run that ends away from the goal having approached it over its last second by less than
    /// this rate (state units / s) is reported as [`RunOutcome::Stalled`] (a spurious equilibrium,
    /// smooth or chattering) rather than timed out. Finite, >= 0 (0: stalled only when the
    /// distance to the attractor did not decrease).
    pub stall_speed: f64,
}

impl Default for RunSettings {
    /// The paper's analytical closed-loop runs: RK4 step 0.01 s for 12 s, goal within 0.05
    /// length units, not stopped at the goal, stalled below 0.01 length units / s.
    fn default() -> Self {
        Self {
            step: 0.01,
            duration: 12.0,
            goal_tolerance: 0.05,
            stop_at_goal: false,
            stall_speed: 1e-2,
        }
    }
}

impl RunSettings {
    /// These settings with [`RunSettings::step`] set to `step`.
    pub fn with_step(mut self, step: f64) -> Self {
        self.step = step;
        self
    }
    /// These settings with [`RunSettings::duration`] set to `duration`.
    pub fn with_duration(mut self, duration: f64) -> Self {
        self.duration = duration;
        self
    }
    /// These settings with [`RunSettings::goal_tolerance`] set to `goal_tolerance`.
    pub fn with_goal_tolerance(mut self, goal_tolerance: f64) -> Self {
        self.goal_tolerance = goal_tolerance;
        self
    }
    /// These settings with [`RunSettings::stop_at_goal`] set to `stop_at_goal`.
    pub fn with_stop_at_goal(mut self, stop_at_goal: bool) -> Self {
        self.stop_at_goal = stop_at_goal;
        self
    }
    /// These settings with [`RunSettings::stall_speed`] set to `stall_speed`.
    pub fn with_stall_speed(mut self, stall_speed: f64) -> Self {
        self.stall_speed = stall_speed;
        self
    }
}

impl RunSettings {
    /// Checks every field: `step`, `duration` and `goal_tolerance` finite and > 0,
    /// `stall_speed` finite and >= 0, and round(duration / step) at most [`MAX_STEPS`].
    pub fn validate(&self) -> Result<(), Error> {
        self.steps().map(|_| ())
    }

    /// The number of steps of a run, after [`RunSettings::validate`]'s checks.
    fn steps(&self) -> Result<usize, Error> {
        check_positive("step", self.step)?;
        check_run(self.duration, self.goal_tolerance, self.stall_speed)?;
        steps_in("duration", self.duration, self.step)
    }
}

/// The window over which a stall is judged (s).
const STALL_WINDOW: f64 = 1.0;

/// What is held between control ticks in [`simulate_sampled`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Hold {
    /// The commanded velocity f(x_k) + u_k is held (a velocity-controlled robot).
    Command,
    /// The correction u_k is held and f is evaluated continuously: x_dot = f(x) + u_k.
    Correction,
}

/// Settings of [`simulate_sampled`] (filter at a control rate, zero-order hold, RK4 plant).
/// [`SampledSettings::validate`] lists the checks.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct SampledSettings {
    /// Plant integration step (s), e.g. 0.001 for 1 kHz: finite, > 0, and at most
    /// [`MAX_STEPS`] steps in `duration`.
    pub plant_step: f64,
    /// Filter period (s), a whole number (1 to [`MAX_STEPS`]) of plant steps, e.g. 0.01 for
    /// 100 Hz: finite, > 0.
    pub control_period: f64,
    /// What is held between ticks.
    pub hold: Hold,
    /// Simulated time (s): finite, > 0; the run takes round(duration / plant_step) plant steps.
    pub duration: f64,
    /// Goal distance (state length unit): finite, > 0.
    pub goal_tolerance: f64,
    /// End the run when the goal is reached.
    pub stop_at_goal: bool,
    /// Speed below which a run that misses the goal is reported as stalled (state units / s), as
    /// [`RunSettings::stall_speed`]: finite, >= 0.
    pub stall_speed: f64,
}

impl Default for SampledSettings {
    /// A 1 kHz plant with the filter at 100 Hz holding the command ([`Hold::Command`]), and the
    /// rest as [`RunSettings::default`]: 12 s, goal 0.05, not stopped at the goal, stall 0.01.
    fn default() -> Self {
        let run = RunSettings::default();
        Self {
            plant_step: 0.001,
            control_period: 0.01,
            hold: Hold::Command,
            duration: run.duration,
            goal_tolerance: run.goal_tolerance,
            stop_at_goal: run.stop_at_goal,
            stall_speed: run.stall_speed,
        }
    }
}

impl SampledSettings {
    /// These settings with [`SampledSettings::plant_step`] set to `plant_step`.
    pub fn with_plant_step(mut self, plant_step: f64) -> Self {
        self.plant_step = plant_step;
        self
    }
    /// These settings with [`SampledSettings::control_period`] set to `control_period`.
    pub fn with_control_period(mut self, control_period: f64) -> Self {
        self.control_period = control_period;
        self
    }
    /// These settings with [`SampledSettings::hold`] set to `hold`.
    pub fn with_hold(mut self, hold: Hold) -> Self {
        self.hold = hold;
        self
    }
    /// These settings with [`SampledSettings::duration`] set to `duration`.
    pub fn with_duration(mut self, duration: f64) -> Self {
        self.duration = duration;
        self
    }
    /// These settings with [`SampledSettings::goal_tolerance`] set to `goal_tolerance`.
    pub fn with_goal_tolerance(mut self, goal_tolerance: f64) -> Self {
        self.goal_tolerance = goal_tolerance;
        self
    }
    /// These settings with [`SampledSettings::stop_at_goal`] set to `stop_at_goal`.
    pub fn with_stop_at_goal(mut self, stop_at_goal: bool) -> Self {
        self.stop_at_goal = stop_at_goal;
        self
    }
    /// These settings with [`SampledSettings::stall_speed`] set to `stall_speed`.
    pub fn with_stall_speed(mut self, stall_speed: f64) -> Self {
        self.stall_speed = stall_speed;
        self
    }
}

impl SampledSettings {
    /// Checks every field: `plant_step`, `control_period`, `duration` and `goal_tolerance` finite
    /// and > 0, `stall_speed` finite and >= 0, round(duration / plant_step) at most
    /// [`MAX_STEPS`], and `control_period` a whole number of plant steps, from 1 to
    /// [`MAX_STEPS`] (within a relative 1e-9).
    pub fn validate(&self) -> Result<(), Error> {
        self.steps().map(|_| ())
    }

    /// The number of plant steps of a run and of plant steps per control period, after
    /// [`SampledSettings::validate`]'s checks.
    fn steps(&self) -> Result<(usize, usize), Error> {
        check_positive("plant step", self.plant_step)?;
        check_positive("control period", self.control_period)?;
        check_run(self.duration, self.goal_tolerance, self.stall_speed)?;
        let steps = steps_in("duration", self.duration, self.plant_step)?;
        let per_tick = steps_in("control period", self.control_period, self.plant_step)?;
        let ratio = self.control_period / self.plant_step;
        if (ratio - ratio.round()).abs() > 1e-9 * ratio || per_tick < 1 {
            return Err(Error::PeriodNotMultiple {
                period: self.control_period,
                step: self.plant_step,
            });
        }
        Ok((steps, per_tick))
    }
}

/// One recorded step: the state at `time` and the filter's tick there (for sampled runs, the
/// tick in force, i.e. the last one at or before `time`). Every field is finite (`value` is the
/// filter's report).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample<const N: usize> {
    /// Time (s).
    pub time: f64,
    /// x(t).
    pub state: SVector<f64, N>,
    /// The velocity applied at this step's start.
    pub command: SVector<f64, N>,
    /// f(x) at this state.
    pub nominal: SVector<f64, N>,
    /// The correction u = command - f(x).
    pub correction: SVector<f64, N>,
    /// The filter status of the tick in force.
    pub status: FilterStatus,
    /// V of the tick in force (filters that compute it).
    pub value: Option<f64>,
    /// h(x) at this state.
    pub safety: f64,
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum RunOutcome {
    /// Within the goal tolerance at `time` (s).
    Reached {
        /// First time within tolerance.
        time: f64,
    },
    /// Ended away from the goal without approaching it over the last second: a spurious
    /// equilibrium. A commanded speed well above zero means the filter chatters in place (e.g. on
    /// a surface where grad V jumps).
    Stalled {
        /// Final distance to the attractor.
        distance: f64,
        /// Decrease of the distance to the attractor over the last second, per second.
        progress: f64,
        /// Mean commanded speed over the last second.
        commanded_speed: f64,
    },
    /// Ended away from the goal while still moving.
    TimedOut {
        /// Final distance to the attractor.
        distance: f64,
    },
    /// The filter failed at `time`; the trace holds everything before.
    Failed {
        /// When.
        time: f64,
        /// The filter's error.
        error: safety_qp::Error,
    },
    /// A state, velocity or value of h became NaN or infinite (the DS, the filter or h
    /// overflowed, e.g. from a huge initial state) in the step that starts at `time`, so the run
    /// cannot go on; the trace holds every sample before, all finite. A non-finite h is never
    /// read as safe (docs/math.md, "Non-finite values").
    NotFinite {
        /// Start of the step (s).
        time: f64,
        /// What was not finite: "state", "RK4 stage state", "command", "nominal velocity",
        /// "correction" or "safety value h"; at the end of a run (`time` the last sample's),
        /// "distance to the attractor" or "commanded speed".
        what: &'static str,
    },
}

/// The lowest h a run met, and where.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowestSafety<const N: usize> {
    /// min h (state length unit).
    pub value: f64,
    /// When (s): for an RK4 stage of the step from t to t + step, t, t + step / 2 or t + step.
    pub time: f64,
    /// The state at which h took that value (an RK4 stage state need not be a sample).
    pub state: SVector<f64, N>,
}

/// A closed-loop run.
#[derive(Clone, Debug, PartialEq)]
pub struct Trace<const N: usize> {
    /// Every recorded step, in time order (the first at t = 0).
    pub samples: Vec<Sample<N>>,
    /// How the run ended.
    pub outcome: RunOutcome,
    /// Ticks whose constraints were infeasible (a fallback was applied).
    pub infeasible_ticks: usize,
    /// The lowest h over every state at which the run evaluated h: for [`simulate`], every RK4
    /// stage state (the filter's tick there reports h), so a collision inside a step shows here
    /// even when every sample is outside the obstacle; for [`simulate_sampled`], every plant step
    /// (the samples: the plant's RK4 stages evaluate f only). `None` when no h was evaluated
    /// (the first tick failed).
    pub lowest_safety: Option<LowestSafety<N>>,
}

impl<const N: usize> Trace<N> {
    /// The final state.
    pub fn final_state(&self) -> Option<&SVector<f64, N>> {
        self.samples.last().map(|s| &s.state)
    }
}

fn check_positive(what: &'static str, value: f64) -> Result<(), Error> {
    if !value.is_finite() {
        return Err(Error::NotFinite { what });
    }
    if value <= 0.0 {
        return Err(Error::NotPositive { what, value });
    }
    Ok(())
}

/// The checks of the settings every run shares.
fn check_run(duration: f64, goal_tolerance: f64, stall_speed: f64) -> Result<(), Error> {
    check_positive("duration", duration)?;
    check_positive("goal tolerance", goal_tolerance)?;
    if !stall_speed.is_finite() {
        return Err(Error::NotFinite {
            what: "stall speed",
        });
    }
    if stall_speed < 0.0 {
        return Err(Error::Negative {
            what: "stall speed",
            value: stall_speed,
        });
    }
    Ok(())
}

/// round(span / step) as a count of steps, at most [`MAX_STEPS`] (`span`, `step` finite, > 0).
fn steps_in(what: &'static str, span: f64, step: f64) -> Result<usize, Error> {
    let steps = (span / step).round();
    // Also catches span / step = inf (a subnormal step).
    if steps.is_nan() || steps > MAX_STEPS as f64 {
        return Err(Error::TooManySteps {
            what,
            span,
            step,
            steps,
            limit: MAX_STEPS,
        });
    }
    // Exact: 0 <= steps <= MAX_STEPS is a whole number.
    Ok(steps as usize)
}

fn check_state<const N: usize>(x0: &SVector<f64, N>) -> Result<(), Error> {
    if finite(x0) {
        Ok(())
    } else {
        Err(Error::NotFinite {
            what: "initial state",
        })
    }
}

fn finite<const N: usize>(v: &SVector<f64, N>) -> bool {
    ds_models::all_finite(v)
}

/// Why a run ended early.
enum Stop {
    Filter(safety_qp::Error),
    NotFinite(&'static str),
}

/// The growing trace of a run: samples pushed as they are recorded, nothing reserved up front.
struct Recorder<const N: usize> {
    samples: Vec<Sample<N>>,
    infeasible_ticks: usize,
    lowest: Option<LowestSafety<N>>,
}

impl<const N: usize> Recorder<N> {
    fn new() -> Self {
        Recorder {
            samples: Vec::new(),
            infeasible_ticks: 0,
            lowest: None,
        }
    }

    /// Notes h = `value` (finite) at `state`, `time`.
    fn observe(&mut self, value: f64, time: f64, state: &SVector<f64, N>) {
        if self.lowest.is_none_or(|l| value < l.value) {
            self.lowest = Some(LowestSafety {
                value,
                time,
                state: *state,
            });
        }
    }

    fn count(&mut self, status: &FilterStatus) {
        if matches!(status, FilterStatus::Infeasible { .. }) {
            self.infeasible_ticks += 1;
        }
    }

    fn trace(self, outcome: RunOutcome) -> Trace<N> {
        Trace {
            samples: self.samples,
            outcome,
            infeasible_ticks: self.infeasible_ticks,
            lowest_safety: self.lowest,
        }
    }

    /// The trace of a run ended early in the step that starts at `time`.
    fn stopped(self, time: f64, stop: Stop) -> Trace<N> {
        self.trace(match stop {
            Stop::Filter(error) => RunOutcome::Failed { time, error },
            Stop::NotFinite(what) => RunOutcome::NotFinite { time, what },
        })
    }

    /// The trace of a run that went to its end (or to the goal).
    fn finish(
        self,
        reached: Option<f64>,
        attractor: &SVector<f64, N>,
        stall_speed: f64,
    ) -> Trace<N> {
        let samples = &self.samples;
        let outcome = match (reached, samples.last()) {
            (Some(time), _) => RunOutcome::Reached { time },
            (None, Some(last)) => {
                let distance = (last.state - attractor).norm();
                let from = samples
                    .iter()
                    .position(|s| s.time >= last.time - STALL_WINDOW)
                    .unwrap_or(0);
                let window = &samples[from..];
                let span = last.time - window[0].time;
                let progress = if span > 0.0 {
                    ((window[0].state - attractor).norm() - distance) / span
                } else {
                    0.0
                };
                let commanded_speed =
                    window.iter().map(|s| s.command.norm()).sum::<f64>() / window.len() as f64;
                // Finite samples far out (beyond ~1e154) can still overflow these norms.
                let end = last.time;
                if !distance.is_finite() || progress.is_nan() {
                    return self.stopped(end, Stop::NotFinite("distance to the attractor"));
                }
                if !commanded_speed.is_finite() {
                    return self.stopped(end, Stop::NotFinite("commanded speed"));
                }
                if progress < stall_speed {
                    RunOutcome::Stalled {
                        distance,
                        progress,
                        commanded_speed,
                    }
                } else {
                    RunOutcome::TimedOut { distance }
                }
            }
            (None, None) => RunOutcome::TimedOut {
                distance: f64::INFINITY,
            },
        };
        self.trace(outcome)
    }
}

/// The first non-finite field of a sample about to be recorded.
fn non_finite<const N: usize>(s: &Sample<N>) -> Option<&'static str> {
    if !finite(&s.command) {
        Some("command")
    } else if !finite(&s.nominal) {
        Some("nominal velocity")
    } else if !finite(&s.correction) {
        Some("correction")
    } else if !s.safety.is_finite() {
        Some("safety value h")
    } else {
        None
    }
}

/// Integrates x_dot = filter(x).command from x0 with RK4 at `settings.step`, the filter evaluated
/// at every stage; records the state and the filter's tick at the start of every step, and the
/// lowest h over every stage ([`Trace::lowest_safety`]).
///
/// Settings are checked first ([`RunSettings::validate`]; at most [`MAX_STEPS`] steps); the trace
/// grows as the run goes. A filter error ends the run with [`RunOutcome::Failed`], a NaN or
/// infinite stage state, command or h with [`RunOutcome::NotFinite`].
///
/// This is [`simulate_moving`] with obstacles that do not move.
pub fn simulate<const N: usize, D, F>(
    ds: &D,
    filter: &F,
    x0: SVector<f64, N>,
    settings: &RunSettings,
) -> Result<Trace<N>, Error>
where
    D: DynamicalSystem<N> + ?Sized,
    F: SafetyFilter<N> + ?Sized,
{
    let mut filter = filter;
    simulate_moving(ds, &mut filter, x0, settings, |_, _| Ok::<(), Error>(()))
}

/// [`simulate`] with obstacles that move: `move_obstacles(filter, t)` is called before every
/// filter evaluation, at the step start and at every RK4 stage with the stage's time t (t,
/// t + step / 2 twice, t + step), so that the tick sees the obstacles where they are at that time
/// (the paper's quasi-static use: the obstacle pose is updated and V re-evaluated, e.g. by the value
/// function's `set_safety`). The recorded h and [`Trace::lowest_safety`] are those of the filter's
/// ticks, so they are measured against the moved obstacles; calls come in time order, each stage
/// time at most `step / 2` after the previous one (the second stage repeats the first's time).
///
/// Settings are checked first, as by [`simulate`]; a filter error ends the run with
/// [`RunOutcome::Failed`], a non-finite state, command or h with [`RunOutcome::NotFinite`]. An
/// error of `move_obstacles` (the obstacles cannot be placed where they are at t, e.g. a value
/// function refuses an obstacle over the attractor, Assumption 3) is not an outcome of the closed
/// loop: it stops the simulation and is returned as it is.
pub fn simulate_moving<const N: usize, D, F, E>(
    ds: &D,
    filter: &mut F,
    x0: SVector<f64, N>,
    settings: &RunSettings,
    mut move_obstacles: impl FnMut(&mut F, f64) -> Result<(), E>,
) -> Result<Trace<N>, E>
where
    D: DynamicalSystem<N> + ?Sized,
    F: SafetyFilter<N> + ?Sized,
    E: From<Error>,
{
    let steps = settings.steps()?;
    check_state(&x0)?;
    let attractor = *ds.attractor();
    let h = settings.step;
    let mut run = Recorder::new();
    let mut x = x0;
    let mut reached = None;
    for k in 0..=steps {
        let t = k as f64 * h;
        move_obstacles(filter, t)?;
        let tick = match filter.filter(&x) {
            Ok(tick) => tick,
            Err(error) => return Ok(run.stopped(t, Stop::Filter(error))),
        };
        let recorded = sample(t, x, &tick);
        if let Some(what) = non_finite(&recorded) {
            return Ok(run.stopped(t, Stop::NotFinite(what)));
        }
        run.count(&tick.status);
        run.observe(tick.safety, t, &x);
        run.samples.push(recorded);
        if reached.is_none() && (x - attractor).norm() <= settings.goal_tolerance {
            reached = Some(t);
            if settings.stop_at_goal {
                break;
            }
        }
        if k == steps {
            break;
        }
        let k1 = tick.command;
        // One RK4 stage: the obstacles moved to `time`, the filter's command at y, h(y) noted as a
        // candidate minimum. An error of the move is kept apart: it is returned, not an outcome.
        let mut stage = |y: SVector<f64, N>, time: f64| -> Result<SVector<f64, N>, Moved<E>> {
            if !finite(&y) {
                return Err(Moved::Stop(Stop::NotFinite("RK4 stage state")));
            }
            move_obstacles(filter, time).map_err(Moved::Update)?;
            let o = filter
                .filter(&y)
                .map_err(|e| Moved::Stop(Stop::Filter(e)))?;
            if !finite(&o.command) {
                return Err(Moved::Stop(Stop::NotFinite("command")));
            }
            if !o.safety.is_finite() {
                return Err(Moved::Stop(Stop::NotFinite("safety value h")));
            }
            run.observe(o.safety, time, &y);
            Ok(o.command)
        };
        let step = (|| {
            let k2 = stage(x + 0.5 * h * k1, t + 0.5 * h)?;
            let k3 = stage(x + 0.5 * h * k2, t + 0.5 * h)?;
            let k4 = stage(x + h * k3, t + h)?;
            let next = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            if finite(&next) {
                Ok(next)
            } else {
                Err(Moved::Stop(Stop::NotFinite("state")))
            }
        })();
        match step {
            Ok(next) => x = next,
            Err(Moved::Stop(stop)) => return Ok(run.stopped(t, stop)),
            Err(Moved::Update(error)) => return Err(error),
        }
    }
    Ok(run.finish(reached, &attractor, settings.stall_speed))
}

/// Why an RK4 step of [`simulate_moving`] did not complete: the run stops, or the obstacles could
/// not be moved.
enum Moved<E> {
    Stop(Stop),
    Update(E),
}

fn sample<const N: usize>(time: f64, state: SVector<f64, N>, tick: &FilterOutcome<N>) -> Sample<N> {
    Sample {
        time,
        state,
        command: tick.command,
        nominal: tick.nominal,
        correction: tick.correction,
        status: tick.status,
        value: tick.value,
        safety: tick.safety,
    }
}

/// The sampled-data loop: the filter runs every `control_period` at the current state; between
/// ticks the held quantity ([`Hold`]) drives an RK4 plant at `plant_step`. Every plant step is
/// recorded (with the tick in force).
/// `safety` gives the h recorded at every plant step (the filter only sees the tick states), and
/// [`Trace::lowest_safety`] is the lowest of these.
///
/// Settings are checked first ([`SampledSettings::validate`]; at most [`MAX_STEPS`] plant
/// steps); the trace grows as the run goes. A filter error ends the run with
/// [`RunOutcome::Failed`], a NaN or infinite state, velocity or h with [`RunOutcome::NotFinite`].
pub fn simulate_sampled<const N: usize, D, F, S>(
    ds: &D,
    filter: &F,
    safety: &S,
    x0: SVector<f64, N>,
    settings: &SampledSettings,
) -> Result<Trace<N>, Error>
where
    D: DynamicalSystem<N> + ?Sized,
    F: SafetyFilter<N> + ?Sized,
    S: SafetyFunction<N> + ?Sized,
{
    let (steps, per_tick) = settings.steps()?;
    check_state(&x0)?;
    let attractor = *ds.attractor();
    let h = settings.plant_step;
    let mut run = Recorder::new();
    let mut x = x0;
    let mut reached = None;
    let mut tick: Option<FilterOutcome<N>> = None;
    for k in 0..=steps {
        let t = k as f64 * h;
        if k % per_tick == 0 {
            match filter.filter(&x) {
                Ok(o) => {
                    if !finite(&o.command) {
                        return Ok(run.stopped(t, Stop::NotFinite("command")));
                    }
                    if !finite(&o.correction) {
                        return Ok(run.stopped(t, Stop::NotFinite("correction")));
                    }
                    run.count(&o.status);
                    tick = Some(o);
                }
                Err(error) => return Ok(run.stopped(t, Stop::Filter(error))),
            }
        }
        let Some(held) = tick else {
            break; // unreachable: k = 0 is a tick
        };
        let f = ds.velocity(&x);
        let command = match settings.hold {
            Hold::Command => held.command,
            Hold::Correction => f + held.correction,
        };
        let h_x = safety.value(&x);
        let recorded = Sample {
            time: t,
            state: x,
            command,
            nominal: f,
            correction: command - f,
            status: held.status,
            value: held.value,
            safety: h_x,
        };
        if let Some(what) = non_finite(&recorded) {
            return Ok(run.stopped(t, Stop::NotFinite(what)));
        }
        run.observe(h_x, t, &x);
        run.samples.push(recorded);
        if reached.is_none() && (x - attractor).norm() <= settings.goal_tolerance {
            reached = Some(t);
            if settings.stop_at_goal {
                break;
            }
        }
        if k == steps {
            break;
        }
        x = match settings.hold {
            Hold::Command => x + h * held.command,
            Hold::Correction => {
                let u = held.correction;
                let rhs = |y: SVector<f64, N>| ds.velocity(&y) + u;
                let k1 = f + u;
                let k2 = rhs(x + 0.5 * h * k1);
                let k3 = rhs(x + 0.5 * h * k2);
                let k4 = rhs(x + h * k3);
                x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            }
        };
        if !finite(&x) {
            return Ok(run.stopped(t, Stop::NotFinite("state")));
        }
    }
    Ok(run.finish(reached, &attractor, settings.stall_speed))
}
