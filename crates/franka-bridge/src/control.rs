//! The control loop: the 100 Hz policy tick and the 1 kHz shaper step on one thread.
//!
//! Every control step ([`BridgeLoop::step`], one backend period):
//!
//! 1. `backend.read()`: q, dq, the TCP pose and the step's time `now`;
//! 2. the obstacle stream: `source.poll(now, ...)`, each accepted sample of the watched body to
//!    `watchdog.observe` and every accepted sample to `log.log_obstacle`; then
//!    `watchdog.update(now)` (a fixed sphere stands for a stream that is always fresh);
//! 3. every `policy_divider`-th step (10: 100 Hz at 1 kHz), the policy tick
//!    ([`TaskPolicy::tick`]: V, grad V, the filter, the orientation hold) on the measured TCP pose
//!    and the watchdog's sphere, and `log.log_tick` of its [`TickRecord`];
//! 4. the motion scale: the watchdog's scale (zero while stopping); the target twist is the
//!    latest filtered twist, held between policy ticks, times it;
//! 5. `shaper.step_with_posture(target, q, scale)` ([`ArmShaper`]: twist shaper, DLS resolution
//!    with its null-space posture term weighted by the scale, joint shaper, which keeps every
//!    joint limit), and `backend.command` of its joint velocities. At scale 0 the resolved joint
//!    velocity is zero, so the watchdog's and the loop's stops bring every joint to rest.
//!
//! Stopping is always a ramp: [`BridgeLoop::request_stop`] (Ctrl-C, the end of the run), or an
//! error of the policy, the shaper or the log, sets the target twist to zero; the shaper brings
//! the arm to rest within its acceleration and jerk limits, and once every commanded joint speed
//! is below `rest_velocity` the loop answers with `backend.finish` and is done. Only a backend
//! error ends the loop at once (the robot has stopped on its own then). The watchdog's stop is
//! the same ramp, through its scale, and resumes on its own after fresh frames.
//!
//! The step's own computation time (from the read's return to the command) is measured with the
//! wall clock into a fixed histogram ([`StepTimes`]); nothing on the step path allocates except
//! the log's amortised chunk index.

use crate::backend::{ArmBackend, ArmReading, BackendError};
use crate::log::{LogError, McapLog, Pose, TickRecord, Twist as LogTwist};
use crate::policy::{status_record, PolicyError, PolicyTick, TaskPolicy};
use crate::stream::ObstacleSource;
use crate::watchdog::{SphereEstimate, Watchdog, WatchdogOutput, WatchdogState};
use arm::{ArmShaper, JointVector, Twist};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Where the obstacle comes from.
#[derive(Debug)]
pub enum Obstacles<S> {
    /// A stream (UDP or a replayed log) through its watchdog; only samples of `body` reach the
    /// watchdog (every accepted sample is logged).
    Stream {
        /// The source.
        source: S,
        /// The watchdog of the watched body.
        watchdog: Watchdog,
        /// The watched body's id.
        body: u32,
    },
    /// A fixed sphere, always fresh (scale 1).
    Fixed(SphereEstimate),
}

/// Settings of [`BridgeLoop`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct LoopSettings {
    /// Control steps per policy tick (>= 1): 10 runs the policy at 100 Hz on a 1 kHz arm.
    pub policy_divider: u32,
    /// The joint speed under which a stopping arm counts as at rest, rad/s (> 0).
    pub rest_velocity: f64,
    /// The longest a ramped stop may take; past it the loop finishes anyway and reports
    /// [`StopReason::Timeout`].
    pub stop_timeout: Duration,
    /// Loop time between status reports ([`BridgeLoop::take_status`]).
    pub status_period: Duration,
}

impl Default for LoopSettings {
    /// 100 Hz policy ticks at 1 kHz, rest under 1e-3 rad/s, a stop within 2 s, a status each
    /// second.
    fn default() -> Self {
        Self {
            policy_divider: 10,
            rest_velocity: 1e-3,
            stop_timeout: Duration::from_secs(2),
            status_period: Duration::from_secs(1),
        }
    }
}

impl LoopSettings {
    /// These settings with [`LoopSettings::policy_divider`] set to `policy_divider`.
    pub fn with_policy_divider(mut self, policy_divider: u32) -> Self {
        self.policy_divider = policy_divider;
        self
    }
    /// These settings with [`LoopSettings::rest_velocity`] set to `rest_velocity`.
    pub fn with_rest_velocity(mut self, rest_velocity: f64) -> Self {
        self.rest_velocity = rest_velocity;
        self
    }
    /// These settings with [`LoopSettings::stop_timeout`] set to `stop_timeout`.
    pub fn with_stop_timeout(mut self, stop_timeout: Duration) -> Self {
        self.stop_timeout = stop_timeout;
        self
    }
    /// These settings with [`LoopSettings::status_period`] set to `status_period`.
    pub fn with_status_period(mut self, status_period: Duration) -> Self {
        self.status_period = status_period;
        self
    }
}

/// Why the loop stopped.
#[derive(Clone, Debug, PartialEq)]
pub enum StopReason {
    /// [`BridgeLoop::request_stop`] (Ctrl-C, the end of the run).
    Requested,
    /// An error on the loop's side; the arm was ramped to rest.
    Error(String),
    /// The ramped stop took longer than `stop_timeout` (the first reason is kept).
    Timeout(Box<StopReason>),
}

/// A loop that cannot be built or cannot go on.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LoopError {
    /// The backend failed: the loop ended at once.
    #[error("backend: {0}")]
    Backend(#[from] BackendError),
    /// The policy could not be built.
    #[error("{0}")]
    Policy(#[from] PolicyError),
    /// The shaper could not be built.
    #[error("shaper: {0}")]
    Arm(#[from] arm::Error),
    /// The log could not be written.
    #[error("{0}")]
    Log(#[from] LogError),
    /// A setting is out of range.
    #[error("loop setting {what} is out of range: {why}")]
    BadSetting {
        /// Which setting.
        what: &'static str,
        /// Why.
        why: &'static str,
    },
    /// `step` after the loop finished.
    #[error("the loop has finished")]
    Finished,
}

/// A fixed histogram of step computation times: 1 us bins up to 10 ms, the rest counted as
/// over; p50 / p99 to the bin, max exact. Allocates once, at creation.
#[derive(Clone, Debug)]
pub struct StepTimes {
    bins: Vec<u32>,
    over: u64,
    count: u64,
    max: Duration,
}

/// p50 / p99 / max of a window of step times.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeSummary {
    /// Steps in the window.
    pub count: u64,
    /// Median (upper edge of its 1 us bin).
    pub p50: Duration,
    /// 99th percentile (upper edge of its bin).
    pub p99: Duration,
    /// Longest.
    pub max: Duration,
}

impl StepTimes {
    const BINS: usize = 10_000;

    /// An empty histogram.
    pub fn new() -> Self {
        Self {
            bins: vec![0; Self::BINS],
            over: 0,
            count: 0,
            max: Duration::ZERO,
        }
    }

    /// Adds one time.
    pub fn record(&mut self, time: Duration) {
        let us = usize::try_from(time.as_micros()).unwrap_or(usize::MAX);
        match self.bins.get_mut(us) {
            Some(bin) => *bin = bin.saturating_add(1),
            None => self.over += 1,
        }
        self.count += 1;
        self.max = self.max.max(time);
    }

    /// The summary so far (`None` when empty).
    pub fn summary(&self) -> Option<TimeSummary> {
        if self.count == 0 {
            return None;
        }
        let quantile = |q: f64| {
            let rank = ((q * self.count as f64).ceil() as u64).max(1);
            let mut seen = 0u64;
            for (us, n) in self.bins.iter().enumerate() {
                seen += u64::from(*n);
                if seen >= rank {
                    return Duration::from_micros(us as u64 + 1).min(self.max);
                }
            }
            self.max
        };
        Some(TimeSummary {
            count: self.count,
            p50: quantile(0.5),
            p99: quantile(0.99),
            max: self.max,
        })
    }

    /// Empties the histogram.
    pub fn clear(&mut self) {
        self.bins.iter_mut().for_each(|b| *b = 0);
        self.over = 0;
        self.count = 0;
        self.max = Duration::ZERO;
    }
}

impl Default for StepTimes {
    fn default() -> Self {
        Self::new()
    }
}

/// What the status line shows (about once per `status_period` of loop time).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Status {
    /// Loop time.
    pub time: Duration,
    /// Step computation times over the window since the last status.
    pub steps: Option<TimeSummary>,
    /// The last policy tick's V, m.
    pub value: f64,
    /// The last policy tick's h, m.
    pub safety: f64,
    /// The last policy tick's distance to the goal, m.
    pub distance_to_goal: f64,
    /// The watchdog's state and scale at the last step.
    pub watchdog: WatchdogState,
    /// The watchdog's scale.
    pub scale: f64,
    /// Whether the loop is stopping.
    pub stopping: bool,
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let us = |d: Duration| d.as_secs_f64() * 1e6;
        write!(f, "t {:8.3} s | step", self.time.as_secs_f64())?;
        match self.steps {
            Some(s) => write!(
                f,
                " p50 {:5.0} us p99 {:5.0} us max {:5.0} us",
                us(s.p50),
                us(s.p99),
                us(s.max)
            )?,
            None => write!(f, " -")?,
        }
        let watchdog = match self.watchdog {
            WatchdogState::Fresh => "fresh".to_string(),
            WatchdogState::Aging => "aging".to_string(),
            WatchdogState::Stale { fresh_frames } => format!("stale ({fresh_frames} fresh)"),
        };
        write!(
            f,
            " | V {:+.4} m h {:+.4} m goal {:.4} m | watchdog {watchdog} x{:.2}{}",
            self.value,
            self.safety,
            self.distance_to_goal,
            self.scale,
            if self.stopping { " | stopping" } else { "" }
        )
    }
}

/// What one step did (for tests and the binary).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    /// The measurement the step acted on.
    pub reading: ArmReading,
    /// The watchdog's answer at the step.
    pub watchdog: WatchdogOutput,
    /// The policy tick, if the step ran one.
    pub tick: Option<PolicyTick>,
    /// The index of the tick record logged at this step (every `policy_divider`-th step,
    /// also when the policy failed), if any.
    pub logged_tick: Option<u64>,
    /// The joint velocity commanded, rad/s.
    pub command: JointVector,
    /// Whether this step finished the loop.
    pub finished: bool,
}

enum Mode {
    Running,
    Stopping { since: Duration, reason: StopReason },
    Finished(StopReason),
}

/// The loop (module docs).
pub struct BridgeLoop<B, S> {
    backend: B,
    obstacles: Obstacles<S>,
    policy: TaskPolicy,
    shaper: ArmShaper,
    log: Option<McapLog>,
    settings: LoopSettings,
    mode: Mode,
    steps: u64,
    ticks: u64,
    /// The latest filtered twist.
    twist: Twist,
    last_tick: Option<PolicyTick>,
    last_tick_time: Option<Duration>,
    last_watchdog: Option<WatchdogOutput>,
    /// The last step's time.
    time: Duration,
    times: StepTimes,
    next_status: Duration,
    status: Option<Status>,
}

impl<B, S> std::fmt::Debug for BridgeLoop<B, S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BridgeLoop")
            .field("settings", &self.settings)
            .field("steps", &self.steps)
            .field("ticks", &self.ticks)
            .finish_non_exhaustive()
    }
}

fn log_twist(t: &Twist) -> LogTwist {
    LogTwist {
        linear: t.linear.into(),
        angular: t.angular.into(),
    }
}

impl<B: ArmBackend, S: ObstacleSource> BridgeLoop<B, S> {
    /// A loop over `backend` whose shaper starts at rest at `q0` (the arm's measured start).
    pub fn new(
        backend: B,
        obstacles: Obstacles<S>,
        policy: TaskPolicy,
        shaper: ArmShaper,
        log: Option<McapLog>,
        settings: LoopSettings,
    ) -> Result<Self, LoopError> {
        if settings.policy_divider == 0 {
            return Err(LoopError::BadSetting {
                what: "policy_divider",
                why: "must be at least 1",
            });
        }
        if !(settings.rest_velocity.is_finite() && settings.rest_velocity > 0.0) {
            return Err(LoopError::BadSetting {
                what: "rest_velocity",
                why: "must be finite and > 0 rad/s",
            });
        }
        if settings.status_period.is_zero() {
            return Err(LoopError::BadSetting {
                what: "status_period",
                why: "must be positive",
            });
        }
        let shaper_period = shaper.twist().settings().period;
        if (shaper_period - backend.period().as_secs_f64()).abs() > 1e-9 {
            return Err(LoopError::BadSetting {
                what: "shaper period",
                why: "must equal the backend's control period",
            });
        }
        Ok(Self {
            backend,
            obstacles,
            policy,
            shaper,
            log,
            next_status: settings.status_period,
            settings,
            mode: Mode::Running,
            steps: 0,
            ticks: 0,
            twist: Twist::zero(),
            last_tick: None,
            last_tick_time: None,
            last_watchdog: None,
            time: Duration::ZERO,
            times: StepTimes::new(),
            status: None,
        })
    }

    /// The backend.
    pub fn backend(&self) -> &B {
        &self.backend
    }

    /// The policy.
    pub fn policy(&self) -> &TaskPolicy {
        &self.policy
    }

    /// The obstacle input.
    pub fn obstacles(&self) -> &Obstacles<S> {
        &self.obstacles
    }

    /// Steps run so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Why the loop finished, once it has.
    pub fn finished(&self) -> Option<&StopReason> {
        match &self.mode {
            Mode::Finished(reason) => Some(reason),
            _ => None,
        }
    }

    /// Whether a stop is under way or done.
    pub fn stopping(&self) -> bool {
        !matches!(self.mode, Mode::Running)
    }

    /// Starts the ramped stop (no effect if one is under way).
    pub fn request_stop(&mut self) {
        self.stop_at(StopReason::Requested, self.time);
    }

    fn stop_at(&mut self, reason: StopReason, since: Duration) {
        if matches!(self.mode, Mode::Running) {
            self.mode = Mode::Stopping { since, reason };
        }
    }

    /// The status, once per `status_period` of loop time (then `None` until the next).
    pub fn take_status(&mut self) -> Option<Status> {
        self.status.take()
    }

    /// The log, to finish it after the loop (`None` once taken or when there is none).
    pub fn take_log(&mut self) -> Option<McapLog> {
        self.log.take()
    }

    /// One control step (module docs). A backend error ends the loop and is returned; every
    /// other error starts the ramped stop and is reported by [`BridgeLoop::finished`].
    pub fn step(&mut self) -> Result<StepReport, LoopError> {
        if matches!(self.mode, Mode::Finished(_)) {
            return Err(LoopError::Finished);
        }
        let reading = match self.backend.read() {
            Ok(r) => r,
            Err(e) => {
                self.mode = Mode::Finished(StopReason::Error(e.to_string()));
                return Err(e.into());
            }
        };
        let started = Instant::now();
        let now = reading.time;
        self.time = now;

        // The obstacle stream, then its watchdog.
        let mut log_error = None;
        let watchdog = match &mut self.obstacles {
            Obstacles::Stream {
                source,
                watchdog,
                body,
            } => {
                let log = &mut self.log;
                source.poll(now, &mut |r| {
                    if r.obstacle.body == *body {
                        watchdog.observe(r);
                    }
                    if let Some(log) = log.as_mut() {
                        if let Err(e) = log.log_obstacle(r) {
                            log_error.get_or_insert(e);
                        }
                    }
                });
                watchdog.update(now)
            }
            Obstacles::Fixed(sphere) => WatchdogOutput {
                state: WatchdogState::Fresh,
                scale: 1.0,
                obstacle: Some(*sphere),
            },
        };
        self.last_watchdog = Some(watchdog);
        if let Some(e) = log_error {
            self.stop_at(StopReason::Error(format!("log: {e}")), now);
        }

        // The policy tick.
        let mut tick = None;
        let mut logged_tick = None;
        if self
            .steps
            .is_multiple_of(u64::from(self.settings.policy_divider))
        {
            match self.policy.tick(&reading.tcp, watchdog.obstacle.as_ref()) {
                Ok(t) => {
                    self.twist = t.filtered;
                    tick = Some(t);
                    self.last_tick = Some(t);
                }
                Err(e) => {
                    self.twist = Twist::zero();
                    self.stop_at(StopReason::Error(e.to_string()), now);
                }
            }
            match self.log_tick(&reading, &watchdog, tick.as_ref(), started) {
                Ok(()) => logged_tick = self.log.as_ref().map(|_| self.ticks),
                Err(e) => self.stop_at(StopReason::Error(format!("log: {e}")), now),
            }
            self.ticks += 1;
            self.last_tick_time = Some(now);
        }

        // The target twist and the shaper. The motion scale (the watchdog's, 0 while stopping)
        // also weighs the shaper's null-space posture term, so that a stop brings every joint
        // to rest, not only the TCP.
        let scale = match self.mode {
            Mode::Running => watchdog.scale,
            _ => 0.0,
        };
        let target = Twist {
            linear: self.twist.linear * scale,
            angular: self.twist.angular * scale,
        };
        let command = match self
            .shaper
            .step_with_posture(&target, &reading.position, scale)
        {
            Ok(shaped) => shaped.command.velocity,
            Err(e) => {
                // The shaper refuses only non-finite input; its own state is still within
                // the limits, so hold its last commanded velocity toward a stop.
                self.stop_at(StopReason::Error(format!("shaper: {e}")), now);
                self.shaper.joints().state().velocity
            }
        };

        let mut finished = false;
        if let Mode::Stopping { since, reason } = &self.mode {
            let state = self.shaper.joints().state();
            let at_rest = state
                .velocity
                .iter()
                .all(|v| v.abs() < self.settings.rest_velocity);
            let late = now.saturating_sub(*since) > self.settings.stop_timeout;
            if at_rest || late {
                let reason = if at_rest {
                    reason.clone()
                } else {
                    StopReason::Timeout(Box::new(reason.clone()))
                };
                finished = true;
                let result = self.backend.finish(&command);
                self.mode = Mode::Finished(reason);
                result?;
            }
        }
        if !finished {
            if let Err(e) = self.backend.command(&command) {
                self.mode = Mode::Finished(StopReason::Error(e.to_string()));
                return Err(e.into());
            }
        }
        self.times.record(started.elapsed());
        self.steps += 1;
        if now >= self.next_status || finished {
            self.next_status = now + self.settings.status_period;
            let last = self.last_tick;
            self.status = Some(Status {
                time: now,
                steps: self.times.summary(),
                value: last.map_or(f64::NAN, |t| t.value),
                safety: last.map_or(f64::NAN, |t| t.safety),
                distance_to_goal: last.map_or(f64::NAN, |t| t.distance_to_goal),
                watchdog: watchdog.state,
                scale: watchdog.scale,
                stopping: self.stopping(),
            });
            self.times.clear();
        }
        Ok(StepReport {
            reading,
            watchdog,
            tick,
            logged_tick,
            command,
            finished,
        })
    }

    fn log_tick(
        &mut self,
        reading: &ArmReading,
        watchdog: &WatchdogOutput,
        tick: Option<&PolicyTick>,
        started: Instant,
    ) -> Result<(), LogError> {
        let Some(log) = self.log.as_mut() else {
            return Ok(());
        };
        let now = reading.time;
        let q = reading.tcp.rotation.coords;
        let (nominal, filtered, value, safety, filter) = match tick {
            Some(t) => (
                log_twist(&t.nominal),
                log_twist(&t.filtered),
                t.value,
                t.safety,
                status_record(t.status),
            ),
            None => {
                let zero = log_twist(&Twist::zero());
                let last = self.last_tick;
                (
                    zero,
                    zero,
                    last.map_or(0.0, |t| t.value),
                    last.map_or(0.0, |t| t.safety),
                    crate::log::FilterStatusRecord::Failed,
                )
            }
        };
        let record = TickRecord {
            tick: self.ticks,
            time: now,
            period: self
                .last_tick_time
                .map_or(Duration::ZERO, |t| now.saturating_sub(t)),
            compute: started.elapsed(),
            end_effector: Pose {
                position: reading.tcp.translation.vector.into(),
                orientation: [q.x, q.y, q.z, q.w],
            },
            nominal_twist: nominal,
            filtered_twist: filtered,
            value,
            safety,
            filter,
            watchdog: *watchdog,
        };
        log.log_tick(&record)
    }

    /// Runs steps until the loop finishes: a stop is requested when `stop` becomes true or
    /// when the loop time reaches `duration` (if given); each step's report goes to `on_step`
    /// with the status when one is due. Returns why the loop stopped.
    pub fn run(
        &mut self,
        stop: &AtomicBool,
        duration: Option<Duration>,
        on_step: &mut dyn FnMut(&StepReport, Option<&Status>),
    ) -> Result<StopReason, LoopError> {
        loop {
            let report = self.step()?;
            let status = self.take_status();
            on_step(&report, status.as_ref());
            if report.finished {
                break;
            }
            let over = duration.is_some_and(|d| report.reading.time >= d);
            if stop.load(Ordering::Relaxed) || over {
                self.stop_at(StopReason::Requested, report.reading.time);
            }
        }
        Ok(self.finished().cloned().unwrap_or(StopReason::Requested))
    }
}
