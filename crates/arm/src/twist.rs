//! The end-effector twist and the 1 kHz twist shaper: a jerk-limited tracker of a first-order
//! filtered reference (docs/math.md, "Arm: twist shaping").

use crate::error::{check_finite, check_positive, Error};
use nalgebra::Vector3;

/// An end-effector twist in the base frame: the TCP point's linear velocity (m/s) and the angular
/// velocity (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Linear velocity of the TCP point, m/s.
    pub linear: Vector3<f64>,
    /// Angular velocity, rad/s.
    pub angular: Vector3<f64>,
}

impl Twist {
    /// The zero twist.
    pub fn zero() -> Self {
        Self::default()
    }
}

/// Settings of [`TwistShaper`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct TwistShaperSettings {
    /// h: the shaper's step, s (1 ms at the FR3's 1 kHz).
    pub period: f64,
    /// tau: time constant of the first-order reference filter, s.
    pub reference_time_constant: f64,
    /// k: gain of the tracker's linear zone, 1/s (the tracking bandwidth).
    pub tracking_gain: f64,
    /// Largest linear acceleration of the shaped twist, m/s^2.
    pub linear_acceleration: f64,
    /// Largest linear jerk of the shaped twist, m/s^3.
    pub linear_jerk: f64,
    /// Largest angular acceleration, rad/s^2.
    pub angular_acceleration: f64,
    /// Largest angular jerk, rad/s^3.
    pub angular_jerk: f64,
}

impl Default for TwistShaperSettings {
    /// tau = 50 ms, a_max = 1 m/s^2, j_max = 200 m/s^3: the values that kept a simulated FR3 free
    /// of `cartesian_motion_generator_joint_acceleration_discontinuity` under 100 Hz twist steps
    /// (issue 13). They are 1/9 and 1/22.5 of the FR3's Cartesian limits (9 m/s^2, 4500 m/s^3,
    /// libfranka `rate_limiting.h`); the angular channel takes about the same fractions of the
    /// FR3's 17 rad/s^2 and 8500 rad/s^3: 2 rad/s^2 and 400 rad/s^3. Tracking gain 50 1/s
    /// (20 ms, faster than the reference so that the reference's tau sets the response).
    fn default() -> Self {
        Self {
            period: 1e-3,
            reference_time_constant: 0.05,
            tracking_gain: 50.0,
            linear_acceleration: 1.0,
            linear_jerk: 200.0,
            angular_acceleration: 2.0,
            angular_jerk: 400.0,
        }
    }
}

impl TwistShaperSettings {
    /// These settings with [`TwistShaperSettings::period`] set to `period`.
    pub fn with_period(mut self, period: f64) -> Self {
        self.period = period;
        self
    }
    /// These settings with [`TwistShaperSettings::reference_time_constant`] set to `reference_time_constant`.
    pub fn with_reference_time_constant(mut self, reference_time_constant: f64) -> Self {
        self.reference_time_constant = reference_time_constant;
        self
    }
    /// These settings with [`TwistShaperSettings::tracking_gain`] set to `tracking_gain`.
    pub fn with_tracking_gain(mut self, tracking_gain: f64) -> Self {
        self.tracking_gain = tracking_gain;
        self
    }
    /// These settings with [`TwistShaperSettings::linear_acceleration`] set to `linear_acceleration`.
    pub fn with_linear_acceleration(mut self, linear_acceleration: f64) -> Self {
        self.linear_acceleration = linear_acceleration;
        self
    }
    /// These settings with [`TwistShaperSettings::linear_jerk`] set to `linear_jerk`.
    pub fn with_linear_jerk(mut self, linear_jerk: f64) -> Self {
        self.linear_jerk = linear_jerk;
        self
    }
    /// These settings with [`TwistShaperSettings::angular_acceleration`] set to `angular_acceleration`.
    pub fn with_angular_acceleration(mut self, angular_acceleration: f64) -> Self {
        self.angular_acceleration = angular_acceleration;
        self
    }
    /// These settings with [`TwistShaperSettings::angular_jerk`] set to `angular_jerk`.
    pub fn with_angular_jerk(mut self, angular_jerk: f64) -> Self {
        self.angular_jerk = angular_jerk;
        self
    }
}

/// One channel's (linear or angular) state: filtered reference r, shaped velocity v and its
/// acceleration a.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChannelState {
    /// r: the first-order filtered target.
    pub reference: Vector3<f64>,
    /// v: the shaped velocity.
    pub velocity: Vector3<f64>,
    /// a: the acceleration of the last step (v_k = v_{k-1} + h a_k).
    pub acceleration: Vector3<f64>,
}

/// The 1 kHz twist shaper (docs/math.md, "Arm: twist shaping"). Each step it moves the reference
/// r toward the target u by r += (1 - e^{-h/tau}) (u - r), then moves v toward r with
/// ||a|| <= a_max and ||a_k - a_{k-1}|| / h <= j_max (Euclidean norms per channel), braking in
/// time: the desired acceleration points along e_s = r - v - a ||a|| / (2 j_max) (the error that
/// remains once a is ramped to zero) with magnitude min(a_max, k ||e_s||, sqrt(2 j_max ||e_s||)).
/// Starts at rest; allocation-free.
#[derive(Debug, Clone, PartialEq)]
pub struct TwistShaper {
    settings: TwistShaperSettings,
    alpha: f64,
    linear: ChannelState,
    angular: ChannelState,
}

impl TwistShaper {
    /// Checks the settings (all finite and positive); the shaper starts at rest.
    pub fn new(settings: TwistShaperSettings) -> Result<Self, Error> {
        check_positive("period", settings.period)?;
        check_positive("reference_time_constant", settings.reference_time_constant)?;
        check_positive("tracking_gain", settings.tracking_gain)?;
        check_positive("linear_acceleration", settings.linear_acceleration)?;
        check_positive("linear_jerk", settings.linear_jerk)?;
        check_positive("angular_acceleration", settings.angular_acceleration)?;
        check_positive("angular_jerk", settings.angular_jerk)?;
        if settings.tracking_gain * settings.period >= 1.0 {
            return Err(Error::InvalidSetting {
                what: "tracking_gain * period",
                value: settings.tracking_gain * settings.period,
                range: "< 1 (the linear zone must not overshoot in one step)",
            });
        }
        Ok(Self {
            alpha: 1.0 - (-settings.period / settings.reference_time_constant).exp(),
            settings,
            linear: ChannelState::default(),
            angular: ChannelState::default(),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &TwistShaperSettings {
        &self.settings
    }

    /// The linear channel's state.
    pub fn linear(&self) -> &ChannelState {
        &self.linear
    }

    /// The angular channel's state.
    pub fn angular(&self) -> &ChannelState {
        &self.angular
    }

    /// The current shaped twist.
    pub fn twist(&self) -> Twist {
        Twist {
            linear: self.linear.velocity,
            angular: self.angular.velocity,
        }
    }

    /// Back to rest (reference, velocity and acceleration zero), e.g. after a stop.
    pub fn reset(&mut self) {
        self.linear = ChannelState::default();
        self.angular = ChannelState::default();
    }

    /// One step toward `target` (the latest 100 Hz twist, held between updates); returns the
    /// shaped twist. A non-finite target is [`Error::NotFinite`] and changes nothing.
    pub fn step(&mut self, target: &Twist) -> Result<Twist, Error> {
        check_finite(
            "target twist",
            target.linear.iter().chain(target.angular.iter()),
        )?;
        let s = &self.settings;
        let (h, alpha, k) = (s.period, self.alpha, s.tracking_gain);
        track(
            &mut self.linear,
            &target.linear,
            [h, alpha, k, s.linear_acceleration, s.linear_jerk],
        );
        track(
            &mut self.angular,
            &target.angular,
            [h, alpha, k, s.angular_acceleration, s.angular_jerk],
        );
        Ok(self.twist())
    }
}

/// One step of one channel; `p` = [h, alpha, k, a_max, j_max].
fn track(c: &mut ChannelState, target: &Vector3<f64>, p: [f64; 5]) {
    let [h, alpha, k, a_max, j_max] = p;
    c.reference += (target - c.reference) * alpha;
    let a = c.acceleration;
    let e = c.reference - c.velocity - a * (a.norm() / (2.0 * j_max));
    let distance = e.norm();
    let desired = if distance > 0.0 {
        let magnitude = a_max.min(k * distance).min((2.0 * j_max * distance).sqrt());
        e * (magnitude / distance)
    } else {
        Vector3::zeros()
    };
    // Jerk limit, then acceleration limit: projecting onto the ball ||a|| <= a_max moves the
    // point no farther from the previous a (inside the ball), so both bounds hold.
    let next = a + clamp_norm(desired - a, h * j_max);
    let next = clamp_norm(next, a_max);
    c.velocity += next * h;
    c.acceleration = next;
}

fn clamp_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max {
        v * (max / n)
    } else {
        v
    }
}
