//! The joint-space shaper: a 1 kHz filter of desired joint velocities whose output never exceeds
//! the joint position, velocity, acceleration or jerk limits (docs/math.md, "Arm: joint limits
//! that hold at every step").

use crate::chain::{JointVector, JOINTS};
use crate::error::{check_finite, check_positive, Error};
use crate::limits::JointLimits;

/// Relative amount by which the shaper tightens the velocity, acceleration and jerk limits it is
/// given, so that a checker that forms the finite differences in another order (rounding of a
/// few ulp) still finds every command inside the configured limits.
pub const INTERNAL_TIGHTENING: f64 = 1e-6;

/// The state of a commanded (or simulated) trajectory: q, dq and ddq at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmState {
    /// q, rad.
    pub position: JointVector,
    /// dq, rad/s.
    pub velocity: JointVector,
    /// ddq, rad/s^2.
    pub acceleration: JointVector,
}

/// One step of [`JointShaper`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointCommand {
    /// The joint velocity command dq_k, rad/s.
    pub velocity: JointVector,
    /// The position it leads to, q_k = q_{k-1} + h dq_k, rad.
    pub position: JointVector,
    /// (dq_k - dq_{k-1}) / h, rad/s^2.
    pub acceleration: JointVector,
    /// How many joints did not get their tracking step (a limit ahead made the shaper brake).
    pub limited_joints: usize,
}

/// The joint-space shaper (docs/math.md, "Arm: joint limits that hold at every step").
///
/// Each joint's command sequence dq_k defines a_k = (dq_k - dq_{k-1}) / h, j_k = (a_k -
/// a_{k-1}) / h and q_k = q_{k-1} + h dq_k. A step is admissible when |j_k| <= j_max, |a_k| <=
/// a_max, |dq_k| <= v_max and q_k is within the position limits. The shaper keeps every state
/// *viable*: the braking policy (a deterministic feedback law toward rest) started there reaches
/// rest (dq = a = 0) in admissible steps. Each step it takes the jerk-limited tracking step toward
/// the desired velocity if that leads to a viable state, else the viable point nearest to it on
/// the segment toward the braking step (bisection). The braking step itself always leads to a
/// viable state (the braking run from the next state is the rest of the braking run from this
/// one), so every step is admissible, whatever the desired velocities.
#[derive(Debug, Clone, PartialEq)]
pub struct JointShaper {
    axes: [Axis; JOINTS],
    state: [Sample; JOINTS],
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Axis {
    lower: f64,
    upper: f64,
    velocity: f64,
    acceleration: f64,
    jerk: f64,
    period: f64,
    /// Most braking steps simulated before a state is called not viable.
    horizon: usize,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    q: f64,
    v: f64,
    a: f64,
}

/// Bisection steps between the braking and the tracking step.
const BISECTION_STEPS: usize = 12;

impl JointShaper {
    /// A shaper at rest at `q0` (within `limits`' positions) with step `period` (s).
    pub fn new(limits: &JointLimits, q0: &JointVector, period: f64) -> Result<Self, Error> {
        limits.validate()?;
        check_positive("period", period)?;
        check_finite("start position", q0.iter())?;
        let keep = 1.0 - INTERNAL_TIGHTENING;
        let mut axes = [Axis {
            lower: 0.0,
            upper: 0.0,
            velocity: 0.0,
            acceleration: 0.0,
            jerk: 0.0,
            period,
            horizon: 0,
        }; JOINTS];
        limits.check_position(q0)?;
        for i in 0..JOINTS {
            let (velocity, acceleration, jerk) = (
                limits.velocity[i] * keep,
                limits.acceleration[i] * keep,
                limits.jerk[i] * keep,
            );
            // Braking from full speed takes about v/a + a/j; twice that plus slack.
            let steps = (velocity / acceleration + 2.0 * acceleration / jerk) / period;
            if steps.is_nan() || steps >= 1e7 {
                return Err(Error::InvalidSetting {
                    what: "braking steps (v_max / a_max + 2 a_max / j_max) / period",
                    value: steps,
                    range: "< 1e7",
                });
            }
            axes[i] = Axis {
                lower: limits.lower[i],
                upper: limits.upper[i],
                velocity,
                acceleration,
                jerk,
                period,
                horizon: 2 * steps.ceil() as usize + 100,
            };
        }
        let state = core::array::from_fn(|i| Sample {
            q: q0[i],
            v: 0.0,
            a: 0.0,
        });
        Ok(Self { axes, state })
    }

    /// The commanded state (q, dq, ddq) after the last step.
    pub fn state(&self) -> ArmState {
        ArmState {
            position: JointVector::from_fn(|i, _| self.state[i].q),
            velocity: JointVector::from_fn(|i, _| self.state[i].v),
            acceleration: JointVector::from_fn(|i, _| self.state[i].a),
        }
    }

    /// One step toward the desired joint velocities (rad/s; clamped to the velocity limits).
    /// A non-finite input is [`Error::NotFinite`] and changes nothing. Allocation-free.
    pub fn step(&mut self, desired: &JointVector) -> Result<JointCommand, Error> {
        check_finite("desired joint velocity", desired.iter())?;
        let mut limited_joints = 0;
        for i in 0..JOINTS {
            let (next, limited) = self.axes[i].step(self.state[i], desired[i]);
            self.state[i] = next;
            limited_joints += usize::from(limited);
        }
        let s = self.state();
        Ok(JointCommand {
            velocity: s.velocity,
            position: s.position,
            acceleration: s.acceleration,
            limited_joints,
        })
    }
}

impl Axis {
    /// The state after commanding `v` from `s`, and whether that step is admissible.
    fn advance(&self, s: Sample, v: f64) -> (Sample, bool) {
        let h = self.period;
        let a = (v - s.v) / h;
        let j = (a - s.a) / h;
        let q = s.q + h * v;
        let ok = j.abs() <= self.jerk
            && a.abs() <= self.acceleration
            && v.abs() <= self.velocity
            && self.lower <= q
            && q <= self.upper;
        (Sample { q, v, a }, ok)
    }

    /// The jerk-limited tracking step from `s` toward velocity `target`: the target itself when
    /// it can be reached and held (next step a = 0), else the acceleration along the braking curve
    /// a = sign(e) min(a_max, sqrt(2 j_max |e|)) with e the error left once a is ramped to zero,
    /// limited to what the jerk and acceleration bounds allow in one step.
    fn track(&self, s: Sample, target: f64) -> f64 {
        let h = self.period;
        let target = target.clamp(-self.velocity, self.velocity);
        let (reached, ok) = self.advance(s, target);
        if ok && self.advance(reached, target).1 {
            return target;
        }
        let e = target - (s.v + s.a * s.a.abs() / (2.0 * self.jerk));
        let desired = e.signum() * self.acceleration.min((2.0 * self.jerk * e.abs()).sqrt());
        // A hair inside the window, so that rounding in (v - v_prev) / h stays inside too.
        let slack = 1.0 - 1e-9;
        let low = (s.a - h * self.jerk * slack).max(-self.acceleration * slack);
        let high = (s.a + h * self.jerk * slack).min(self.acceleration * slack);
        s.v + h * desired.clamp(low, high)
    }

    /// Whether the braking policy from `s` reaches rest in admissible steps within the horizon.
    fn viable(&self, mut s: Sample) -> bool {
        for _ in 0..self.horizon {
            if s.v == 0.0 && s.a == 0.0 {
                return true;
            }
            let (next, ok) = self.advance(s, self.track(s, 0.0));
            if !ok {
                return false;
            }
            s = next;
        }
        false
    }

    /// One shaped step toward `desired`: the next state and whether the tracking step was refused.
    fn step(&self, s: Sample, desired: f64) -> (Sample, bool) {
        let tracking = self.track(s, desired);
        let (next, ok) = self.advance(s, tracking);
        if ok && self.viable(next) {
            return (next, false);
        }
        // The braking step leads to a viable state when s is viable (the invariant); search the
        // segment toward the tracking step for the viable point nearest to it.
        let braking = self.track(s, 0.0);
        let (mut good, mut bad) = (0.0_f64, 1.0_f64);
        let mut best = self.advance(s, braking).0;
        for _ in 0..BISECTION_STEPS {
            let mid = 0.5 * (good + bad);
            let (candidate, ok) = self.advance(s, braking + mid * (tracking - braking));
            if ok && self.viable(candidate) {
                good = mid;
                best = candidate;
            } else {
                bad = mid;
            }
        }
        debug_assert!(
            good > 0.0 || {
                let (n, ok) = self.advance(s, braking);
                ok && self.viable(n)
            }
        );
        (best, true)
    }
}
