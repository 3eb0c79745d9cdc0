//! A simulated arm: a deterministic plant that integrates commanded joint velocities through the
//! joint limits, one call per control step (no clock: as fast as the caller calls it).

use crate::chain::{JointVector, JOINTS};
use crate::error::{check_finite, check_positive, Error};
use crate::limits::JointLimits;
use crate::shaper::ArmState;

/// Which limit a command broke.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LimitKind {
    /// q_k = q_{k-1} + h dq_k left [lower, upper].
    Position,
    /// |dq_k| > v_max.
    Velocity,
    /// |(dq_k - dq_{k-1}) / h| > a_max.
    Acceleration,
    /// |(a_k - a_{k-1}) / h| > j_max.
    Jerk,
}

/// The first limit a command broke in one step (the real arm would stop with a reflex).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitViolation {
    /// 1-based joint index.
    pub joint: usize,
    /// Which limit.
    pub kind: LimitKind,
    /// The commanded value (position, velocity, acceleration or jerk; signed).
    pub value: f64,
    /// The limit it exceeded (for positions, the bound it crossed).
    pub limit: f64,
}

/// The outcome of one plant step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantStep {
    /// The arm's state after the step.
    pub state: ArmState,
    /// The command's first broken limit, if any (the state then comes from the saturated
    /// command).
    pub violation: Option<LimitViolation>,
}

/// The simulated arm. A command within the limits is followed exactly: dq_k = command, ddq_k =
/// (dq_k - dq_{k-1}) / h, q_k = q_{k-1} + h dq_k. A command that breaks a limit is reported
/// ([`PlantStep::violation`], counted in [`SimulatedArm::violations`]) and integrated through the
/// limits instead: jerk clamped, then acceleration, then velocity, and the position stopped at
/// its limit (velocity and acceleration zeroed there, as at an end stop).
#[derive(Debug, Clone, PartialEq)]
pub struct SimulatedArm {
    limits: JointLimits,
    period: f64,
    state: ArmState,
    steps: u64,
    violations: u64,
}

impl SimulatedArm {
    /// An arm at rest at `q0` (within the position limits), stepped every `period` s.
    pub fn new(limits: &JointLimits, q0: &JointVector, period: f64) -> Result<Self, Error> {
        limits.validate()?;
        check_positive("period", period)?;
        check_finite("start position", q0.iter())?;
        limits.check_position(q0)?;
        Ok(Self {
            limits: *limits,
            period,
            state: ArmState {
                position: *q0,
                velocity: JointVector::zeros(),
                acceleration: JointVector::zeros(),
            },
            steps: 0,
            violations: 0,
        })
    }

    /// The state (q, dq, ddq).
    pub fn state(&self) -> &ArmState {
        &self.state
    }

    /// Simulated time since the start, s.
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.period
    }

    /// Steps that broke a limit so far.
    pub fn violations(&self) -> u64 {
        self.violations
    }

    /// One step with joint velocity command `command` (rad/s). A non-finite command is
    /// [`Error::NotFinite`] and changes nothing.
    pub fn step(&mut self, command: &JointVector) -> Result<PlantStep, Error> {
        check_finite("joint velocity command", command.iter())?;
        let h = self.period;
        let l = &self.limits;
        let mut violation = None;
        let mut next = self.state;
        for i in 0..JOINTS {
            let (q, v, a) = (
                self.state.position[i],
                self.state.velocity[i],
                self.state.acceleration[i],
            );
            let vc = command[i];
            let ac = (vc - v) / h;
            let jc = (ac - a) / h;
            let qc = q + h * vc;
            let broken = if jc.abs() > l.jerk[i] {
                Some((LimitKind::Jerk, jc, l.jerk[i]))
            } else if ac.abs() > l.acceleration[i] {
                Some((LimitKind::Acceleration, ac, l.acceleration[i]))
            } else if vc.abs() > l.velocity[i] {
                Some((LimitKind::Velocity, vc, l.velocity[i]))
            } else if qc < l.lower[i] {
                Some((LimitKind::Position, qc, l.lower[i]))
            } else if qc > l.upper[i] {
                Some((LimitKind::Position, qc, l.upper[i]))
            } else {
                None
            };
            let Some((kind, value, limit)) = broken else {
                next.position[i] = qc;
                next.velocity[i] = vc;
                next.acceleration[i] = ac;
                continue;
            };
            if violation.is_none() {
                violation = Some(LimitViolation {
                    joint: i + 1,
                    kind,
                    value,
                    limit,
                });
            }
            let j = jc.clamp(-l.jerk[i], l.jerk[i]);
            let an = (a + h * j).clamp(-l.acceleration[i], l.acceleration[i]);
            let vn = (v + h * an).clamp(-l.velocity[i], l.velocity[i]);
            let qn = q + h * vn;
            if qn < l.lower[i] || qn > l.upper[i] {
                next.position[i] = qn.clamp(l.lower[i], l.upper[i]);
                next.velocity[i] = 0.0;
                next.acceleration[i] = 0.0;
            } else {
                next.position[i] = qn;
                next.velocity[i] = vn;
                next.acceleration[i] = (vn - v) / h;
            }
        }
        self.state = next;
        self.steps += 1;
        if violation.is_some() {
            self.violations += 1;
        }
        Ok(PlantStep {
            state: next,
            violation,
        })
    }
}
