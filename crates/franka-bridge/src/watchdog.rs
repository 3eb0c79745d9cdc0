//! The obstacle stream's watchdog: how far the loop may trust the last sample of a body.
//!
//! Pure logic with injected time: the caller passes its clock (time since the run's start) to
//! [`Watchdog::update`], and the arrival times come with each [`Received`] sample; no clock is
//! read here. The age of a body's sample is `now - received_at` of its last valid sample.
//!
//! - **Fresh**, age <= `fresh_age` (25 ms): the sphere is used as is.
//! - **Aging**, age <= `stale_age` (100 ms): the radius is inflated by `max_obstacle_speed * age`,
//!   the farthest the body can have moved since (at most `max_obstacle_speed * stale_age`).
//! - **Stale** (older, or no valid sample yet): a ramped stop. The command scale goes linearly
//!   to 0 at `1 / ramp_time` per second and the state is latched: it stays Stale, even when
//!   samples are fresh again, until `release_frames` consecutive fresh frames have arrived; the
//!   scale then ramps back to 1 at the same rate. Frames are consecutive when each arrived at
//!   most `fresh_age` after the previous valid one; a frame with the valid flag cleared (the
//!   body is lost) breaks the run and is not used.
//!
//! While Stale the last sphere stays available, inflated by the aging bound at `stale_age`; the
//! loop must multiply its command by [`WatchdogOutput::scale`] in every state. The ramp runs
//! from the moment the stream became stale (the last valid sample's arrival plus `stale_age`),
//! whatever the update rate: the scale is `1 - (now - onset) / ramp_time` (from the scale it had,
//! if it was still ramping up), so it is zero `stale_age + ramp_time` after the last valid
//! sample at the latest.
//! One watchdog watches one body: the loop keeps one per body and takes the smallest scale.

use crate::stream::{Obstacle, Received};
use std::time::Duration;

/// The watchdog's thresholds. Units: durations as [`Duration`], speed in m/s.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct WatchdogSettings {
    /// The largest age at which a sample is used as is. Default 25 ms.
    pub fresh_age: Duration,
    /// The largest age at which a sample is used at all (inflated). Default 100 ms.
    pub stale_age: Duration,
    /// The fastest the obstacle is assumed to move, m/s: the aging inflation is this times the
    /// age. Default 1.0 m/s (a hand moving briskly).
    pub max_obstacle_speed: f64,
    /// The time the command scale takes from 1 to 0 (and back). Default 0.2 s.
    pub ramp_time: Duration,
    /// Consecutive fresh frames that release a latched stop. Default 5.
    pub release_frames: u32,
}

impl Default for WatchdogSettings {
    fn default() -> Self {
        Self {
            fresh_age: Duration::from_millis(25),
            stale_age: Duration::from_millis(100),
            max_obstacle_speed: 1.0,
            ramp_time: Duration::from_millis(200),
            release_frames: 5,
        }
    }
}

impl WatchdogSettings {
    /// These settings with [`WatchdogSettings::fresh_age`] set to `fresh_age`.
    pub fn with_fresh_age(mut self, fresh_age: Duration) -> Self {
        self.fresh_age = fresh_age;
        self
    }
    /// These settings with [`WatchdogSettings::stale_age`] set to `stale_age`.
    pub fn with_stale_age(mut self, stale_age: Duration) -> Self {
        self.stale_age = stale_age;
        self
    }
    /// These settings with [`WatchdogSettings::max_obstacle_speed`] set to `max_obstacle_speed`.
    pub fn with_max_obstacle_speed(mut self, max_obstacle_speed: f64) -> Self {
        self.max_obstacle_speed = max_obstacle_speed;
        self
    }
    /// These settings with [`WatchdogSettings::ramp_time`] set to `ramp_time`.
    pub fn with_ramp_time(mut self, ramp_time: Duration) -> Self {
        self.ramp_time = ramp_time;
        self
    }
    /// These settings with [`WatchdogSettings::release_frames`] set to `release_frames`.
    pub fn with_release_frames(mut self, release_frames: u32) -> Self {
        self.release_frames = release_frames;
        self
    }
}

/// A setting the watchdog refuses.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum WatchdogError {
    /// `fresh_age` must not exceed `stale_age`.
    #[error("watchdog fresh age {fresh:?} exceeds the stale age {stale:?}")]
    FreshAfterStale {
        /// `fresh_age`.
        fresh: Duration,
        /// `stale_age`.
        stale: Duration,
    },
    /// The ramp time must be positive.
    #[error("watchdog ramp time must be positive")]
    ZeroRamp,
    /// At least one fresh frame must release the stop.
    #[error("watchdog release frames must be at least 1")]
    ZeroReleaseFrames,
    /// The obstacle speed must be finite and not negative.
    #[error("watchdog obstacle speed {speed} m/s must be finite and >= 0")]
    BadSpeed {
        /// The speed given, m/s.
        speed: f64,
    },
}

impl WatchdogSettings {
    /// Checks the settings (see [`WatchdogError`]).
    pub fn validate(&self) -> Result<(), WatchdogError> {
        if self.fresh_age > self.stale_age {
            return Err(WatchdogError::FreshAfterStale {
                fresh: self.fresh_age,
                stale: self.stale_age,
            });
        }
        if self.ramp_time.is_zero() {
            return Err(WatchdogError::ZeroRamp);
        }
        if self.release_frames == 0 {
            return Err(WatchdogError::ZeroReleaseFrames);
        }
        if !(self.max_obstacle_speed.is_finite() && self.max_obstacle_speed >= 0.0) {
            return Err(WatchdogError::BadSpeed {
                speed: self.max_obstacle_speed,
            });
        }
        Ok(())
    }
}

/// What the watchdog makes of the stream (for the loop and its status line).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WatchdogState {
    /// The last sample is at most `fresh_age` old: used as is.
    Fresh,
    /// At most `stale_age` old: used with its radius inflated.
    Aging,
    /// Older, lost or missing: stopping or stopped, latched until `release_frames` consecutive
    /// fresh frames.
    Stale {
        /// Consecutive fresh frames seen so far toward the release.
        fresh_frames: u32,
    },
}

/// The sphere the loop should use: the last valid sample, inflated by the aging bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereEstimate {
    /// Which body.
    pub body: u32,
    /// Centre, m, robot base frame (the last valid sample's).
    pub centre: [f64; 3],
    /// Radius to use, m: the sample's radius plus `inflation`.
    pub radius: f64,
    /// The added radius, m: 0 when fresh, `max_obstacle_speed * age` when aging,
    /// `max_obstacle_speed * stale_age` when stale.
    pub inflation: f64,
    /// The sample's age.
    pub age: Duration,
}

/// One [`Watchdog::update`]'s answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WatchdogOutput {
    /// The state.
    pub state: WatchdogState,
    /// The factor in [0, 1] the loop multiplies its command by.
    pub scale: f64,
    /// The sphere to use; `None` before the first valid sample.
    pub obstacle: Option<SphereEstimate>,
}

/// The watchdog of one body (module docs).
#[derive(Clone, Debug)]
pub struct Watchdog {
    settings: WatchdogSettings,
    /// The last valid sample.
    last: Option<Received>,
    /// Consecutive fresh frames (reset when the stop latches).
    fresh_frames: u32,
    latched: bool,
    scale: f64,
    last_update: Option<Duration>,
}

impl Watchdog {
    /// A watchdog that starts Stale (no sample yet) with the command scale at 0.
    pub fn new(settings: WatchdogSettings) -> Result<Self, WatchdogError> {
        settings.validate()?;
        Ok(Self {
            settings,
            last: None,
            fresh_frames: 0,
            latched: true,
            scale: 0.0,
            last_update: None,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &WatchdogSettings {
        &self.settings
    }

    /// Takes one accepted sample of this watchdog's body (the loop routes by body id).
    pub fn observe(&mut self, received: &Received) {
        let Received {
            obstacle,
            received_at,
        } = *received;
        if !obstacle.valid {
            self.fresh_frames = 0;
            return;
        }
        let consecutive = self.last.is_some_and(|previous| {
            received_at.saturating_sub(previous.received_at) <= self.settings.fresh_age
        });
        self.fresh_frames = if consecutive {
            self.fresh_frames.saturating_add(1)
        } else {
            1
        };
        self.last = Some(*received);
    }

    /// The state, scale and sphere at `now` (the caller's clock, the one `received_at` is on).
    /// A `now` earlier than the previous update's counts as no time passed.
    pub fn update(&mut self, now: Duration) -> WatchdogOutput {
        let s = self.settings;
        let age = self.last.map(|r| now.saturating_sub(r.received_at));
        let stale = age.is_none_or(|a| a > s.stale_age);
        // When the stream became stale: the ramp runs from there, whatever the update rate.
        let mut ramp_from = self.last_update;
        if stale && !self.latched {
            self.latched = true;
            self.fresh_frames = 0;
            let onset = self.last.map(|r| r.received_at.saturating_add(s.stale_age));
            ramp_from = ramp_from.max(onset);
        }
        if self.latched
            && !stale
            && self.fresh_frames >= s.release_frames
            && age.is_some_and(|a| a <= s.fresh_age)
        {
            self.latched = false;
        }

        let dt = ramp_from.map_or(Duration::ZERO, |t| now.saturating_sub(t));
        self.last_update = Some(self.last_update.map_or(now, |t| t.max(now)));
        let step = dt.as_secs_f64() / s.ramp_time.as_secs_f64();
        self.scale = if self.latched {
            (self.scale - step).max(0.0)
        } else {
            (self.scale + step).min(1.0)
        };

        let state = if self.latched {
            WatchdogState::Stale {
                fresh_frames: self.fresh_frames,
            }
        } else if age.is_some_and(|a| a <= s.fresh_age) {
            WatchdogState::Fresh
        } else {
            WatchdogState::Aging
        };
        let obstacle = self.last.zip(age).map(|(r, age)| {
            let inflation = match state {
                WatchdogState::Fresh => 0.0,
                WatchdogState::Aging => s.max_obstacle_speed * age.as_secs_f64(),
                WatchdogState::Stale { .. } => {
                    s.max_obstacle_speed * age.min(s.stale_age).as_secs_f64()
                }
            };
            estimate(&r.obstacle, inflation, age)
        });
        WatchdogOutput {
            state,
            scale: self.scale,
            obstacle,
        }
    }
}

fn estimate(o: &Obstacle, inflation: f64, age: Duration) -> SphereEstimate {
    SphereEstimate {
        body: o.body,
        centre: o.centre,
        radius: o.radius + inflation,
        inflation,
        age,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn bad_settings_are_refused() {
        let d = WatchdogSettings::default();
        assert!(d.validate().is_ok());
        let bad = WatchdogSettings {
            fresh_age: Duration::from_millis(200),
            ..d
        };
        assert!(matches!(
            Watchdog::new(bad),
            Err(WatchdogError::FreshAfterStale { .. })
        ));
        let bad = WatchdogSettings {
            ramp_time: Duration::ZERO,
            ..d
        };
        assert_eq!(Watchdog::new(bad).err(), Some(WatchdogError::ZeroRamp));
        let bad = WatchdogSettings {
            release_frames: 0,
            ..d
        };
        assert_eq!(
            Watchdog::new(bad).err(),
            Some(WatchdogError::ZeroReleaseFrames)
        );
        let bad = WatchdogSettings {
            max_obstacle_speed: f64::NAN,
            ..d
        };
        assert!(matches!(
            Watchdog::new(bad),
            Err(WatchdogError::BadSpeed { .. })
        ));
    }

    #[test]
    fn starts_stopped_without_a_sample() {
        let mut w = Watchdog::new(WatchdogSettings::default()).unwrap();
        let out = w.update(Duration::from_secs(1));
        assert_eq!(out.state, WatchdogState::Stale { fresh_frames: 0 });
        assert_eq!(out.scale, 0.0);
        assert!(out.obstacle.is_none());
    }
}
