//! The two integrators of the closed loop and the trace they record.

use ds_models::DynamicalSystem;
use geometry::SafetyFunction;
use nalgebra::SVector;
use safety_qp::{FilterOutcome, FilterStatus, SafetyFilter};

/// Why a simulation could not start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A step, duration or tolerance is not finite.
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
    /// The control period is not a whole number of plant steps.
    #[error("control period {period} s is not a multiple of the plant step {step} s")]
    PeriodNotMultiple {
        /// The control period.
        period: f64,
        /// The plant step.
        step: f64,
    },
}

/// Settings of [`simulate`] (RK4, filter at every stage).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSettings {
    /// Integration step (s).
    pub step: f64,
    /// Simulated time (s).
    pub duration: f64,
    /// The goal counts as reached within this distance of the attractor (state length unit).
    pub goal_tolerance: f64,
    /// End the run when the goal is reached.
    pub stop_at_goal: bool,
    /// A run that ends away from the goal having approached it over its last second by less than
    /// this rate (state units / s) is reported as [`RunOutcome::Stalled`] (a spurious equilibrium,
    /// smooth or chattering) rather than timed out.
    pub stall_speed: f64,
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
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampledSettings {
    /// Plant integration step (s), e.g. 0.001 for 1 kHz.
    pub plant_step: f64,
    /// Filter period (s), a whole number of plant steps, e.g. 0.01 for 100 Hz.
    pub control_period: f64,
    /// What is held between ticks.
    pub hold: Hold,
    /// Simulated time (s).
    pub duration: f64,
    /// Goal distance (state length unit).
    pub goal_tolerance: f64,
    /// End the run when the goal is reached.
    pub stop_at_goal: bool,
    /// Speed below which a run that misses the goal is reported as stalled (state units / s).
    pub stall_speed: f64,
}

/// One recorded step: the state at `time` and the filter's tick there (for sampled runs, the
/// tick in force, i.e. the last one at or before `time`).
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

/// The checks every run shares.
fn check_run<const N: usize>(
    duration: f64,
    goal_tolerance: f64,
    x0: &SVector<f64, N>,
) -> Result<(), Error> {
    check_positive("duration", duration)?;
    check_positive("goal tolerance", goal_tolerance)?;
    if x0.iter().any(|v| !v.is_finite()) {
        return Err(Error::NotFinite {
            what: "initial state",
        });
    }
    Ok(())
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

fn finish<const N: usize>(
    samples: Vec<Sample<N>>,
    reached: Option<f64>,
    attractor: &SVector<f64, N>,
    stall_speed: f64,
    infeasible_ticks: usize,
) -> Trace<N> {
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
    Trace {
        samples,
        outcome,
        infeasible_ticks,
    }
}

/// Integrates x_dot = filter(x).command from x0 with RK4 at `settings.step`, the filter evaluated
/// at every stage; records the state and the filter's tick at the start of every step.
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
    check_positive("step", settings.step)?;
    check_run(settings.duration, settings.goal_tolerance, &x0)?;
    let attractor = *ds.attractor();
    let steps = (settings.duration / settings.step).round() as usize;
    let h = settings.step;
    let mut samples = Vec::with_capacity(steps + 1);
    let mut x = x0;
    let mut reached = None;
    let mut infeasible = 0;
    for k in 0..=steps {
        let t = k as f64 * h;
        let tick = match filter.filter(&x) {
            Ok(tick) => tick,
            Err(error) => return Ok(failed(samples, t, error, infeasible)),
        };
        if matches!(tick.status, FilterStatus::Infeasible { .. }) {
            infeasible += 1;
        }
        samples.push(sample(t, x, &tick));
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
        let stage = |y: SVector<f64, N>| filter.filter(&y).map(|o| o.command);
        let step = (|| {
            let k2 = stage(x + 0.5 * h * k1)?;
            let k3 = stage(x + 0.5 * h * k2)?;
            let k4 = stage(x + h * k3)?;
            Ok(x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
        })();
        match step {
            Ok(next) => x = next,
            Err(error) => return Ok(failed(samples, t, error, infeasible)),
        }
    }
    Ok(finish(
        samples,
        reached,
        &attractor,
        settings.stall_speed,
        infeasible,
    ))
}

fn failed<const N: usize>(
    samples: Vec<Sample<N>>,
    time: f64,
    error: safety_qp::Error,
    infeasible_ticks: usize,
) -> Trace<N> {
    Trace {
        samples,
        outcome: RunOutcome::Failed { time, error },
        infeasible_ticks,
    }
}

/// The sampled-data loop: the filter runs every `control_period` at the current state; between
/// ticks the held quantity ([`Hold`]) drives an RK4 plant at `plant_step`. Every plant step is
/// recorded (with the tick in force).
/// `safety` gives the h recorded at every plant step (the filter only sees the tick states).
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
    check_positive("plant step", settings.plant_step)?;
    check_positive("control period", settings.control_period)?;
    check_run(settings.duration, settings.goal_tolerance, &x0)?;
    let ratio = settings.control_period / settings.plant_step;
    if (ratio - ratio.round()).abs() > 1e-9 * ratio || ratio.round() < 1.0 {
        return Err(Error::PeriodNotMultiple {
            period: settings.control_period,
            step: settings.plant_step,
        });
    }
    let per_tick = ratio.round() as usize;
    let attractor = *ds.attractor();
    let h = settings.plant_step;
    let steps = (settings.duration / h).round() as usize;
    let mut samples = Vec::with_capacity(steps + 1);
    let mut x = x0;
    let mut reached = None;
    let mut infeasible = 0;
    let mut tick: Option<FilterOutcome<N>> = None;
    for k in 0..=steps {
        let t = k as f64 * h;
        if k % per_tick == 0 {
            match filter.filter(&x) {
                Ok(o) => {
                    if matches!(o.status, FilterStatus::Infeasible { .. }) {
                        infeasible += 1;
                    }
                    tick = Some(o);
                }
                Err(error) => return Ok(failed(samples, t, error, infeasible)),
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
        samples.push(Sample {
            time: t,
            state: x,
            command,
            nominal: f,
            correction: command - f,
            status: held.status,
            value: held.value,
            safety: safety.value(&x),
        });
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
    }
    Ok(finish(
        samples,
        reached,
        &attractor,
        settings.stall_speed,
        infeasible,
    ))
}
