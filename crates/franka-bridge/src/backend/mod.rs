//! Arm backends: what the 1 kHz loop reads from an arm and commands to it.
//!
//! [`ArmBackend`] is the loop's view of an arm: [`ArmBackend::read`] waits for the next control
//! step and returns the measured joint positions and velocities and the TCP pose with the step's
//! time; [`ArmBackend::command`] answers that step with a joint velocity command;
//! [`ArmBackend::finish`] answers the last step and ends the motion. One read, then one command,
//! every period (1 ms on the FR3).
//!
//! - [`SimulatedBackend`]: [`arm::SimulatedArm`] stepped once per read, paced by a [`Clock`]:
//!   [`RealTimeClock`] (one step per wall-clock period, for the binary) or [`SimulatedClock`]
//!   (no waiting: as fast as the loop runs, for tests). The plant follows an admissible
//!   command exactly and reports the first joint limit a command breaks
//!   ([`SimulatedBackend::violations`]), which is what the closed-loop tests check.
//! - `FrankaArm` (cargo feature `fci`): the FR3 over the Franka Control Interface, protocol v10,
//!   through the pure-Rust `franka-rs` 0.4 (joint velocity motion generator, the robot's joint
//!   impedance controller).
//!
//! Time: a backend's [`ArmReading::time`] is the loop's clock (time since the motion's start):
//! simulated steps times the period, or the robot's own time stamps. The watchdog ages obstacle
//! samples on that clock.

#[cfg(feature = "fci")]
mod franka;

#[cfg(feature = "fci")]
pub use franka::{FrankaArm, FrankaSettings};

use arm::{JointLimits, JointVector, LimitViolation, SerialChain, SimulatedArm};
use nalgebra::Isometry3;
use std::time::{Duration, Instant};

/// One control step's measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmReading {
    /// The step's time since the motion started (the loop's clock).
    pub time: Duration,
    /// Measured joint positions q, rad.
    pub position: JointVector,
    /// Measured joint velocities dq, rad/s.
    pub velocity: JointVector,
    /// The TCP pose in the base frame (m): the backend's kinematics (simulated) or the robot's
    /// own estimate `O_T_EE` (FCI).
    pub tcp: Isometry3<f64>,
}

/// Errors of a backend.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BackendError {
    /// The arm maths refused an input (a non-finite command, a start outside the limits...).
    #[error("arm: {0}")]
    Arm(#[from] arm::Error),
    /// `command` or `finish` without a `read` before it, or a `read` after `finish`.
    #[error("backend called out of order: {what}")]
    OutOfOrder {
        /// What was called.
        what: &'static str,
    },
    /// The control period must be positive and at most 1 s.
    #[error("control period {period:?} outside (0, 1 s]")]
    BadPeriod {
        /// The period given.
        period: Duration,
    },
    /// The robot or its connection failed (FCI: a reflex, a lost connection, a refused command).
    #[error("robot: {0}")]
    Robot(String),
}

/// An arm the loop drives at its control rate (module docs).
pub trait ArmBackend {
    /// The control period (1 ms on the FR3).
    fn period(&self) -> Duration;

    /// Waits for the next control step and returns its measurement.
    fn read(&mut self) -> Result<ArmReading, BackendError>;

    /// Answers the step just read with joint velocities `velocity` (rad/s).
    fn command(&mut self, velocity: &JointVector) -> Result<(), BackendError>;

    /// Answers the step just read with `velocity` (the loop sends zero after its ramp) and ends
    /// the motion; no call may follow.
    fn finish(&mut self, velocity: &JointVector) -> Result<(), BackendError>;
}

/// The clock that paces a [`SimulatedBackend`]: the time since the start, and a wait until a
/// given time on it.
pub trait Clock {
    /// Waits until `time` since the start (returns at once if it has passed).
    fn wait_until(&mut self, time: Duration);
}

/// Wall-clock pacing: [`Clock::wait_until`] sleeps until `time` after the clock's creation
/// (sleeps to 200 us before the deadline, then spins, so a step is late by microseconds, not
/// by the scheduler's sleep granularity).
#[derive(Clone, Copy, Debug)]
pub struct RealTimeClock {
    start: Instant,
}

impl RealTimeClock {
    /// A clock whose time 0 is now.
    pub fn start() -> Self {
        Self {
            start: Instant::now(),
        }
    }
}

impl Clock for RealTimeClock {
    fn wait_until(&mut self, time: Duration) {
        const SPIN: Duration = Duration::from_micros(200);
        loop {
            let now = self.start.elapsed();
            let Some(left) = time.checked_sub(now) else {
                return;
            };
            if left > SPIN {
                std::thread::sleep(left - SPIN);
            } else {
                std::hint::spin_loop();
            }
        }
    }
}

/// No pacing: the simulation runs as fast as the loop does (tests, benchmarks).
#[derive(Clone, Copy, Debug, Default)]
pub struct SimulatedClock;

impl Clock for SimulatedClock {
    fn wait_until(&mut self, _time: Duration) {}
}

/// [`arm::SimulatedArm`] behind [`ArmBackend`] (module docs). A read returns the state after
/// the previous command (the start state first); a command steps the plant by one period.
#[derive(Debug)]
pub struct SimulatedBackend<C> {
    chain: SerialChain,
    plant: SimulatedArm,
    period: Duration,
    clock: C,
    steps: u64,
    /// Whether the step read has not been answered yet.
    pending: bool,
    finished: bool,
    first_violation: Option<(u64, LimitViolation)>,
}

impl<C: Clock> SimulatedBackend<C> {
    /// A simulated arm of `chain` at rest at `q0`, whose plant enforces (and reports breaking)
    /// `limits`, stepped every `period`, paced by `clock`.
    pub fn new(
        chain: SerialChain,
        limits: &JointLimits,
        q0: &JointVector,
        period: Duration,
        clock: C,
    ) -> Result<Self, BackendError> {
        if period.is_zero() || period > Duration::from_secs(1) {
            return Err(BackendError::BadPeriod { period });
        }
        let plant = SimulatedArm::new(limits, q0, period.as_secs_f64())?;
        Ok(Self {
            chain,
            plant,
            period,
            clock,
            steps: 0,
            pending: false,
            finished: false,
            first_violation: None,
        })
    }

    /// The plant.
    pub fn plant(&self) -> &SimulatedArm {
        &self.plant
    }

    /// Steps whose command broke a joint limit so far.
    pub fn violations(&self) -> u64 {
        self.plant.violations()
    }

    /// The first command that broke a limit: its step index and the violation.
    pub fn first_violation(&self) -> Option<(u64, LimitViolation)> {
        self.first_violation
    }

    /// Steps commanded so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    fn step(&mut self, velocity: &JointVector, what: &'static str) -> Result<(), BackendError> {
        if !self.pending || self.finished {
            return Err(BackendError::OutOfOrder { what });
        }
        let step = self.plant.step(velocity)?;
        if let (None, Some(v)) = (self.first_violation, step.violation) {
            self.first_violation = Some((self.steps, v));
        }
        self.steps += 1;
        self.pending = false;
        Ok(())
    }
}

impl<C: Clock> ArmBackend for SimulatedBackend<C> {
    fn period(&self) -> Duration {
        self.period
    }

    fn read(&mut self) -> Result<ArmReading, BackendError> {
        if self.pending || self.finished {
            return Err(BackendError::OutOfOrder { what: "read" });
        }
        let period_ns = u64::try_from(self.period.as_nanos()).unwrap_or(u64::MAX);
        let time = Duration::from_nanos(period_ns.saturating_mul(self.steps));
        self.clock.wait_until(time);
        let state = self.plant.state();
        let tcp = self.chain.tcp_pose(&state.position)?;
        self.pending = true;
        Ok(ArmReading {
            time,
            position: state.position,
            velocity: state.velocity,
            tcp,
        })
    }

    fn command(&mut self, velocity: &JointVector) -> Result<(), BackendError> {
        self.step(velocity, "command")
    }

    fn finish(&mut self, velocity: &JointVector) -> Result<(), BackendError> {
        self.step(velocity, "finish")?;
        self.finished = true;
        Ok(())
    }
}
