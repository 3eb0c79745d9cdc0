//! The `dsreach-franka` configuration: a TOML file, every field checked before the loop starts.
//!
//! ```toml
//! [backend]
//! kind = "sim"              # "sim" (the simulated arm) or "fci" (the FR3; cargo feature fci)
//! real_time = true          # sim: pace at wall-clock time (false: as fast as possible)
//! # start = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]   # sim: the start q, rad
//!
//! [rates]
//! control_hz = 1000         # the arm's control rate (the FR3's is 1000)
//! policy_hz = 100           # the policy and filter rate; divides control_hz
//!
//! [policy]
//! goal = [0.45, 0.25, 0.40] # m, base frame
//! gain = 1.0                # 1/s
//! max_linear_speed = 0.1    # m/s
//! orientation_gain = 1.0    # 1/s
//! max_angular_speed = 0.3   # rad/s
//! safety_buffer = 0.02      # m, added to the sphere's radius
//!
//! [obstacle]
//! source = "udp"            # "udp" (port), "replay" (file) or "fixed" (centre, radius)
//! port = 9870
//! body = 0
//!
//! [limits]                  # fractions of the FR3's joint limits, and a position margin
//! position_margin = 0.1     # rad
//! velocity = 0.5
//! acceleration = 0.5
//! jerk = 0.5
//!
//! [log]
//! path = "dsreach-franka.mcap"
//! ```
//!
//! Optional sections: `[backend.fci]` (address, real-time, collision thresholds, joint
//! impedance: see `examples/fci.toml`), `[watchdog]` (the [`WatchdogSettings`] in ms and m/s),
//! `[filter]` (alpha_V, alpha_h, the recovery margin; [`BarrierSettings::default`] otherwise),
//! `[run] duration_s` (stop after this much loop time; none: until Ctrl-C). Unknown fields are
//! errors, so a misspelt setting never silently falls back to a default.

use crate::control::LoopSettings;
use crate::policy::PolicySettings;
use crate::watchdog::WatchdogSettings;
use arm::{ArmShaperSettings, JointLimits, LimitMargins, JOINTS};
use reach_value::ClosedFormSettings;
use safety_qp::BarrierSettings;
use serde::Deserialize;
use std::path::PathBuf;
use std::time::Duration;

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("config file {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The text is not valid TOML or has unknown or mistyped fields.
    #[error("config: {0}")]
    Parse(#[from] toml::de::Error),
    /// A field is out of range or missing for the chosen mode.
    #[error("config field {field}: {why}")]
    Invalid {
        /// The field (`section.name`).
        field: &'static str,
        /// What is wrong.
        why: String,
    },
}

fn invalid(field: &'static str, why: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field,
        why: why.into(),
    }
}

/// The whole configuration.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Which arm.
    pub backend: BackendConfig,
    /// Control and policy rates.
    pub rates: RatesConfig,
    /// The task-space DS and the orientation hold.
    pub policy: PolicyConfig,
    /// Where the obstacle comes from.
    pub obstacle: ObstacleConfig,
    /// Joint limit margins.
    pub limits: LimitsConfig,
    /// The watchdog's thresholds (defaults: [`WatchdogSettings::default`]).
    #[serde(default)]
    pub watchdog: WatchdogConfig,
    /// Filter gains (defaults: [`BarrierSettings::default`]).
    #[serde(default)]
    pub filter: FilterConfig,
    /// The MCAP log.
    pub log: LogConfig,
    /// How long to run.
    #[serde(default)]
    pub run: RunConfig,
}

/// `backend.kind`.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// The simulated arm.
    Sim,
    /// The FR3 over FCI (cargo feature `fci`).
    Fci,
}

/// `[backend]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BackendConfig {
    /// sim or fci.
    pub kind: BackendKind,
    /// sim: pace at wall-clock time (default true); false runs as fast as possible.
    #[serde(default = "yes")]
    pub real_time: bool,
    /// sim: the start configuration, rad (default: the FR3 home).
    pub start: Option<[f64; JOINTS]>,
    /// fci: the connection (required with `kind = "fci"`).
    pub fci: Option<FciConfig>,
}

fn yes() -> bool {
    true
}

/// `[backend.fci]`: see [`crate::backend`]'s `FrankaSettings`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FciConfig {
    /// The control box, host or IP (`:port` optional).
    pub address: String,
    /// Require a real-time kernel (true on the real arm; false against franka-sim).
    pub require_realtime: bool,
    /// Lower joint torque collision thresholds, Nm.
    pub lower_torque: [f64; 7],
    /// Upper joint torque collision thresholds (reflex), Nm.
    pub upper_torque: [f64; 7],
    /// Lower Cartesian force thresholds, N and Nm.
    pub lower_force: [f64; 6],
    /// Upper Cartesian force thresholds (reflex), N and Nm.
    pub upper_force: [f64; 6],
    /// Joint impedance stiffness, Nm/rad.
    pub joint_impedance: [f64; 7],
}

/// `[rates]`.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RatesConfig {
    /// The control rate, Hz (the FR3's is 1000; an FCI backend requires 1000).
    pub control_hz: u32,
    /// The policy rate, Hz; must divide `control_hz`.
    pub policy_hz: u32,
}

/// `[policy]`: see [`crate::policy::PolicySettings`].
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PolicyConfig {
    /// The goal of the TCP point, m, base frame.
    pub goal: [f64; 3],
    /// The DS gain, 1/s.
    pub gain: f64,
    /// The fastest TCP speed commanded, m/s.
    pub max_linear_speed: f64,
    /// The orientation hold's gain, 1/s.
    pub orientation_gain: f64,
    /// The fastest angular speed commanded, rad/s.
    pub max_angular_speed: f64,
    /// Added to the sphere's radius, m.
    pub safety_buffer: f64,
}

/// `obstacle.source`.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ObstacleKind {
    /// The UDP stream on 127.0.0.1:`port`.
    Udp,
    /// The obstacle channel of a recorded MCAP log (`file`).
    Replay,
    /// A fixed sphere (`centre`, `radius`).
    Fixed,
}

/// `[obstacle]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObstacleConfig {
    /// udp, replay or fixed.
    pub source: ObstacleKind,
    /// udp: the port on 127.0.0.1 (0: any free port, printed at start).
    pub port: Option<u16>,
    /// replay: the MCAP log.
    pub file: Option<PathBuf>,
    /// fixed: the centre, m, base frame.
    pub centre: Option<[f64; 3]>,
    /// fixed: the radius, m.
    pub radius: Option<f64>,
    /// udp and replay: the body id the watchdog follows (default 0).
    #[serde(default)]
    pub body: u32,
    /// udp and replay: where the sphere is assumed before its first sample, while the
    /// watchdog holds the arm (default: 10 m above the goal, out of the way).
    pub parked_centre: Option<[f64; 3]>,
}

/// `[limits]`: margins on the FR3's joint limits ([`LimitMargins`]).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LimitsConfig {
    /// Distance kept from each position limit, rad.
    pub position_margin: f64,
    /// Fraction of the velocity limits, (0, 1].
    pub velocity: f64,
    /// Fraction of the acceleration limits, (0, 1].
    pub acceleration: f64,
    /// Fraction of the jerk limits, (0, 1].
    pub jerk: f64,
}

impl LimitsConfig {
    /// As the arm crate's margins.
    pub fn margins(&self) -> LimitMargins {
        LimitMargins {
            position: self.position_margin,
            velocity: self.velocity,
            acceleration: self.acceleration,
            jerk: self.jerk,
        }
    }
}

/// `[watchdog]`: thresholds in ms and m/s (absent fields: [`WatchdogSettings::default`]).
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WatchdogConfig {
    /// Fresh age, ms.
    pub fresh_ms: Option<u64>,
    /// Stale age, ms.
    pub stale_ms: Option<u64>,
    /// The fastest the obstacle may move, m/s.
    pub max_obstacle_speed: Option<f64>,
    /// Ramp time, ms.
    pub ramp_ms: Option<u64>,
    /// Consecutive fresh frames that release a stop.
    pub release_frames: Option<u32>,
}

impl WatchdogConfig {
    /// The settings (validated by the watchdog itself).
    pub fn settings(&self) -> WatchdogSettings {
        let d = WatchdogSettings::default();
        WatchdogSettings {
            fresh_age: self.fresh_ms.map_or(d.fresh_age, Duration::from_millis),
            stale_age: self.stale_ms.map_or(d.stale_age, Duration::from_millis),
            max_obstacle_speed: self.max_obstacle_speed.unwrap_or(d.max_obstacle_speed),
            ramp_time: self.ramp_ms.map_or(d.ramp_time, Duration::from_millis),
            release_frames: self.release_frames.unwrap_or(d.release_frames),
        }
    }
}

/// `[filter]`: overrides of [`BarrierSettings::default`] (validated by the filter).
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FilterConfig {
    /// alpha_V, 1/s.
    pub value_gain: Option<f64>,
    /// alpha_h, 1/s.
    pub safety_gain: Option<f64>,
    /// The recovery margin, m.
    pub safety_margin: Option<f64>,
}

impl FilterConfig {
    /// The settings.
    pub fn settings(&self) -> BarrierSettings {
        let d = BarrierSettings::default();
        d.with_value_gain(self.value_gain.unwrap_or(d.value_gain))
            .with_safety_gain(self.safety_gain.unwrap_or(d.safety_gain))
            .with_safety_margin(self.safety_margin.unwrap_or(d.safety_margin))
    }
}

/// `[log]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LogConfig {
    /// The MCAP file (replaced if it exists).
    pub path: PathBuf,
    /// Flush period, ms (default 50, at most 100).
    pub flush_ms: Option<u64>,
}

/// `[run]`.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Stop (ramped) after this much loop time, s; none: until Ctrl-C.
    pub duration_s: Option<f64>,
}

impl Config {
    /// Reads and checks the file at `path`.
    pub fn load(path: &std::path::Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text)
    }

    /// Parses and checks a configuration's text.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let config: Config = toml::from_str(text)?;
        config.check()?;
        Ok(config)
    }

    /// The policy divider: control steps per policy tick.
    pub fn policy_divider(&self) -> u32 {
        self.rates.control_hz / self.rates.policy_hz
    }

    /// The control period.
    pub fn control_period(&self) -> Duration {
        Duration::from_nanos(1_000_000_000 / u64::from(self.rates.control_hz))
    }

    /// The policy's settings ([`ClosedFormSettings::default`] for the value function).
    pub fn policy_settings(&self) -> PolicySettings {
        let p = &self.policy;
        PolicySettings {
            goal: p.goal,
            gain: p.gain,
            max_linear_speed: p.max_linear_speed,
            orientation_gain: p.orientation_gain,
            max_angular_speed: p.max_angular_speed,
            safety_buffer: p.safety_buffer,
            filter: self.filter.settings(),
            value: ClosedFormSettings::default(),
        }
    }

    /// The loop's settings (the defaults with the configured policy divider).
    pub fn loop_settings(&self) -> LoopSettings {
        LoopSettings {
            policy_divider: self.policy_divider(),
            ..LoopSettings::default()
        }
    }

    /// The shaper's settings: the defaults at the control period.
    pub fn shaper_settings(&self) -> ArmShaperSettings {
        let mut s = ArmShaperSettings::default();
        s.twist.period = self.control_period().as_secs_f64();
        s
    }

    /// The FR3's joint limits less the configured margins (what the shaper keeps).
    pub fn shaper_limits(&self) -> Result<JointLimits, arm::Error> {
        JointLimits::fr3().with_margins(&self.limits.margins())
    }

    fn check(&self) -> Result<(), ConfigError> {
        let r = &self.rates;
        if !(1..=10_000).contains(&r.control_hz) {
            return Err(invalid("rates.control_hz", "must be in 1..=10000 Hz"));
        }
        if r.policy_hz == 0
            || r.policy_hz > r.control_hz
            || !r.control_hz.is_multiple_of(r.policy_hz)
        {
            return Err(invalid(
                "rates.policy_hz",
                format!("must divide control_hz = {}", r.control_hz),
            ));
        }
        if !1_000_000_000u64.is_multiple_of(u64::from(r.control_hz)) {
            return Err(invalid(
                "rates.control_hz",
                "must give a whole number of nanoseconds per step",
            ));
        }
        match self.backend.kind {
            BackendKind::Sim => {
                if self.backend.fci.is_some() {
                    return Err(invalid("backend.fci", "only with kind = \"fci\""));
                }
            }
            BackendKind::Fci => {
                if self.backend.fci.is_none() {
                    return Err(invalid("backend.fci", "required with kind = \"fci\""));
                }
                if self.backend.start.is_some() {
                    return Err(invalid(
                        "backend.start",
                        "only for the simulated arm (the real arm starts where it is)",
                    ));
                }
                if r.control_hz != 1000 {
                    return Err(invalid("rates.control_hz", "the FR3 runs at 1000 Hz"));
                }
            }
        }
        if let Some(start) = self.backend.start {
            if start.iter().any(|q| !q.is_finite()) {
                return Err(invalid("backend.start", "must be finite"));
            }
        }
        let o = &self.obstacle;
        let only = |present: bool, field: &'static str, kind: &str| {
            if present {
                Err(invalid(field, format!("only with source = \"{kind}\"")))
            } else {
                Ok(())
            }
        };
        match o.source {
            ObstacleKind::Udp => {
                if o.port.is_none() {
                    return Err(invalid("obstacle.port", "required with source = \"udp\""));
                }
                only(o.file.is_some(), "obstacle.file", "replay")?;
                only(o.centre.is_some(), "obstacle.centre", "fixed")?;
                only(o.radius.is_some(), "obstacle.radius", "fixed")?;
            }
            ObstacleKind::Replay => {
                if o.file.is_none() {
                    return Err(invalid(
                        "obstacle.file",
                        "required with source = \"replay\"",
                    ));
                }
                only(o.port.is_some(), "obstacle.port", "udp")?;
                only(o.centre.is_some(), "obstacle.centre", "fixed")?;
                only(o.radius.is_some(), "obstacle.radius", "fixed")?;
            }
            ObstacleKind::Fixed => {
                let (Some(centre), Some(radius)) = (o.centre, o.radius) else {
                    return Err(invalid(
                        "obstacle.centre",
                        "centre and radius are required with source = \"fixed\"",
                    ));
                };
                if centre.iter().any(|c| !c.is_finite()) {
                    return Err(invalid("obstacle.centre", "must be finite"));
                }
                if !(radius.is_finite() && radius > 0.0) {
                    return Err(invalid("obstacle.radius", "must be finite and > 0 m"));
                }
                only(o.port.is_some(), "obstacle.port", "udp")?;
                only(o.file.is_some(), "obstacle.file", "replay")?;
                only(o.parked_centre.is_some(), "obstacle.parked_centre", "udp")?;
            }
        }
        if let Some(c) = o.parked_centre {
            if c.iter().any(|v| !v.is_finite()) {
                return Err(invalid("obstacle.parked_centre", "must be finite"));
            }
        }
        if let Some(ms) = self.log.flush_ms {
            if ms == 0 || ms > 100 {
                return Err(invalid("log.flush_ms", "must be in 1..=100 ms"));
            }
        }
        if let Some(d) = self.run.duration_s {
            if !(d.is_finite() && d > 0.0 && d <= 1e6) {
                return Err(invalid("run.duration_s", "must be in (0, 1e6] s"));
            }
        }
        // Policy, limit, watchdog and filter values are checked by their constructors with
        // messages naming the setting.
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    const SIM: &str = include_str!("../examples/sim.toml");

    #[test]
    fn the_example_configurations_parse() {
        let c = Config::parse(SIM).unwrap();
        assert_eq!(c.backend.kind, BackendKind::Sim);
        assert_eq!(c.policy_divider(), 10);
        assert_eq!(c.control_period(), Duration::from_millis(1));
        let udp = Config::parse(include_str!("../examples/sim-udp.toml")).unwrap();
        assert_eq!(udp.obstacle.source, ObstacleKind::Udp);
        assert_eq!(udp.obstacle.port, Some(9870));
        assert_eq!(udp.run.duration_s, None);
        let fci = Config::parse(include_str!("../examples/fci.toml")).unwrap();
        assert_eq!(fci.backend.kind, BackendKind::Fci);
        assert!(fci.backend.fci.is_some());
    }

    #[test]
    fn bad_configurations_name_the_field() {
        let cases: [(&str, &str, &str); 6] = [
            ("policy_hz = 100", "policy_hz = 300", "rates.policy_hz"),
            ("radius = 0.05", "radius = -1.0", "obstacle.radius"),
            ("source = \"fixed\"", "source = \"udp\"", "obstacle.port"),
            ("kind = \"sim\"", "kind = \"fci\"", "backend.fci"),
            ("control_hz = 1000", "control_hz = 0", "rates.control_hz"),
            ("duration_s = 10.0", "duration_s = -1.0", "run.duration_s"),
        ];
        for (from, to, field) in cases {
            assert!(SIM.contains(from), "{from}");
            let text = SIM.replacen(from, to, 1);
            match Config::parse(&text) {
                Err(ConfigError::Invalid { field: f, .. }) => assert_eq!(f, field, "{to}"),
                other => panic!("{to}: {other:?}"),
            }
        }
        // A misspelt field is an error, not a default.
        let text = SIM.replacen("gain = ", "gian = ", 1);
        assert!(matches!(Config::parse(&text), Err(ConfigError::Parse(_))));
        assert!(matches!(
            Config::parse("not toml ["),
            Err(ConfigError::Parse(_))
        ));
    }
}
