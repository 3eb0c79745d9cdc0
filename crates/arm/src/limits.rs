//! Joint limits: position and velocity from the chain (URDF or built-in), acceleration and jerk
//! from a config, and margins that shrink them.

use crate::chain::{JointVector, SerialChain, JOINTS};
use crate::error::Error;
use crate::fr3;

/// Position, velocity, acceleration and jerk limits of every joint. Position limits are
/// [lower, upper]; the others are symmetric bounds on |dq|, |ddq| and |dddq|.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limits, rad.
    pub lower: JointVector,
    /// Upper position limits, rad.
    pub upper: JointVector,
    /// Velocity limits, rad/s.
    pub velocity: JointVector,
    /// Acceleration limits, rad/s^2.
    pub acceleration: JointVector,
    /// Jerk limits, rad/s^3.
    pub jerk: JointVector,
}

/// The joint acceleration and jerk limits, which a URDF (before 1.2) does not carry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DynamicLimits {
    /// Acceleration limits, rad/s^2.
    pub acceleration: JointVector,
    /// Jerk limits, rad/s^3.
    pub jerk: JointVector,
}

impl Default for DynamicLimits {
    /// The FR3's published limits ([`fr3::ACCELERATION`] 10 rad/s^2, [`fr3::JERK`] 5000 rad/s^3
    /// on every joint: Franka's FR3 datasheet, "Robot and interface specifications"; libfranka's
    /// FR3 `rate_limiting.h` uses the same numbers less 1e-3). A documented exception to
    /// "no `Default` for robot limits": the FR3 is this crate's built-in arm.
    fn default() -> Self {
        Self {
            acceleration: JointVector::from(fr3::ACCELERATION),
            jerk: JointVector::from(fr3::JERK),
        }
    }
}

/// How far inside the limits a command must stay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitMargins {
    /// Distance kept from each position limit, rad (>= 0, less than half of every range).
    pub position: f64,
    /// Fraction of the velocity limit allowed, in (0, 1].
    pub velocity: f64,
    /// Fraction of the acceleration limit allowed, in (0, 1].
    pub acceleration: f64,
    /// Fraction of the jerk limit allowed, in (0, 1].
    pub jerk: f64,
}

impl Default for LimitMargins {
    /// No margin: the limits as given. The bridge's configuration sets real margins.
    fn default() -> Self {
        Self {
            position: 0.0,
            velocity: 1.0,
            acceleration: 1.0,
            jerk: 1.0,
        }
    }
}

impl JointLimits {
    /// The limits of `chain` (position and velocity) with `dynamic`'s acceleration and jerk.
    pub fn new(chain: &SerialChain, dynamic: &DynamicLimits) -> Result<Self, Error> {
        let limits = Self {
            lower: *chain.position_lower(),
            upper: *chain.position_upper(),
            velocity: *chain.velocity_limits(),
            acceleration: dynamic.acceleration,
            jerk: dynamic.jerk,
        };
        limits.validate()?;
        Ok(limits)
    }

    /// The FR3's built-in limits ([`SerialChain::fr3`] with [`DynamicLimits::default`]).
    pub fn fr3() -> Self {
        Self {
            lower: JointVector::from(fr3::POSITION_LOWER),
            upper: JointVector::from(fr3::POSITION_UPPER),
            velocity: JointVector::from(fr3::VELOCITY),
            acceleration: JointVector::from(fr3::ACCELERATION),
            jerk: JointVector::from(fr3::JERK),
        }
    }

    /// Checks that every joint of `q` lies within its position range ([`Error::OutsideLimits`]
    /// naming the first that does not).
    pub fn check_position(&self, q: &JointVector) -> Result<(), Error> {
        for i in 0..JOINTS {
            if !(self.lower[i] <= q[i] && q[i] <= self.upper[i]) {
                return Err(Error::OutsideLimits {
                    joint: i + 1,
                    position: q[i],
                    lower: self.lower[i],
                    upper: self.upper[i],
                });
            }
        }
        Ok(())
    }

    /// Checks every limit is finite, every range non-empty and every bound positive.
    pub fn validate(&self) -> Result<(), Error> {
        for i in 0..JOINTS {
            let joint = || format!("{}", i + 1);
            let bad = |what, value| Error::InvalidLimit {
                joint: joint(),
                what,
                value,
            };
            if !self.lower[i].is_finite() {
                return Err(bad("lower", self.lower[i]));
            }
            if !self.upper[i].is_finite() || self.upper[i] <= self.lower[i] {
                return Err(bad("upper", self.upper[i]));
            }
            for (what, value) in [
                ("velocity", self.velocity[i]),
                ("acceleration", self.acceleration[i]),
                ("jerk", self.jerk[i]),
            ] {
                if !value.is_finite() || value <= 0.0 {
                    return Err(bad(what, value));
                }
            }
        }
        Ok(())
    }

    /// These limits shrunk by `margins`: positions moved inwards by `margins.position`, the other
    /// bounds scaled by their fractions.
    pub fn with_margins(&self, margins: &LimitMargins) -> Result<Self, Error> {
        let fraction = |what, value: f64| {
            if !value.is_finite() {
                Err(Error::NotFinite { what })
            } else if value <= 0.0 || value > 1.0 {
                Err(Error::InvalidSetting {
                    what,
                    value,
                    range: "(0, 1]",
                })
            } else {
                Ok(value)
            }
        };
        let velocity = fraction("velocity margin", margins.velocity)?;
        let acceleration = fraction("acceleration margin", margins.acceleration)?;
        let jerk = fraction("jerk margin", margins.jerk)?;
        let position = margins.position;
        if !position.is_finite() {
            return Err(Error::NotFinite {
                what: "position margin",
            });
        }
        let narrowest = (self.upper - self.lower).min();
        if position < 0.0 || 2.0 * position >= narrowest {
            return Err(Error::InvalidSetting {
                what: "position margin",
                value: position,
                range: "[0, half the narrowest joint range)",
            });
        }
        let limits = Self {
            lower: self.lower.add_scalar(position),
            upper: self.upper.add_scalar(-position),
            velocity: self.velocity * velocity,
            acceleration: self.acceleration * acceleration,
            jerk: self.jerk * jerk,
        };
        limits.validate()?;
        Ok(limits)
    }

    /// Whether `q` is within the position limits (inclusive).
    pub fn contains(&self, q: &JointVector) -> bool {
        (0..JOINTS).all(|i| self.lower[i] <= q[i] && q[i] <= self.upper[i])
    }
}
