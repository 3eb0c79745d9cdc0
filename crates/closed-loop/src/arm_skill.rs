//! A pose skill on the simulated arm (paper, Sec. "SE(3) LieFlow on the Franka Arm"): a filter on
//! the SE(3) goal chart at the control rate, its chart velocity turned into the end-effector
//! twist, and the 1 kHz twist shaper, resolution, joint shaper and plant of the `arm` crate
//! (docs/math.md, "SE(3) skills on the simulated arm").

use crate::sim::{RunOutcome, Sample, Trace, MAX_STEPS};
use arm::{ArmShaper, ArmShaperSettings, JointLimits, JointVector, SerialChain, SimulatedArm};
use geometry::SafetyFunction;
use nalgebra::{Vector3, Vector6};
use safety_qp::{FilterStatus, SafetyFilter};
use se3::{BaseTwist, GoalChart};

/// Settings of [`simulate_arm`]. Units: s, m, rad.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct ArmRunSettings {
    /// The filter's period, s: a whole number of plant steps (`shaper.twist.period`).
    pub control_period: f64,
    /// Simulated time, s.
    pub duration: f64,
    /// The goal is reached when the TCP is within this distance of the goal position, m ...
    pub goal_position_tolerance: f64,
    /// ... and its orientation within this angle of the goal's, rad.
    pub goal_orientation_tolerance: f64,
    /// End the run at the first control tick within both goal tolerances.
    pub stop_at_goal: bool,
    /// Command latency, s: a tick's twist becomes the 1 kHz path's target this long after the
    /// state it was computed from was measured (a whole number of plant steps, at most one
    /// control period; 0: at once). The real loop has at least the value evaluation's time.
    pub latency: f64,
    /// The 1 kHz path's settings; `shaper.twist.period` is the plant step.
    pub shaper: ArmShaperSettings,
}

impl Default for ArmRunSettings {
    /// The paper's deployment: filter at 100 Hz, plant and shaper at 1 kHz
    /// ([`ArmShaperSettings::default`]), 40 s, goal within 1 cm and 0.05 rad, stop there.
    fn default() -> Self {
        Self {
            control_period: 0.01,
            duration: 40.0,
            goal_position_tolerance: 0.01,
            goal_orientation_tolerance: 0.05,
            stop_at_goal: true,
            latency: 0.0,
            shaper: ArmShaperSettings::default(),
        }
    }
}

impl ArmRunSettings {
    /// These settings with [`ArmRunSettings::control_period`] set to `control_period`.
    pub fn with_control_period(mut self, control_period: f64) -> Self {
        self.control_period = control_period;
        self
    }

    /// These settings with [`ArmRunSettings::duration`] set to `duration`.
    pub fn with_duration(mut self, duration: f64) -> Self {
        self.duration = duration;
        self
    }

    /// These settings with [`ArmRunSettings::goal_position_tolerance`] set to
    /// `goal_position_tolerance`.
    pub fn with_goal_position_tolerance(mut self, goal_position_tolerance: f64) -> Self {
        self.goal_position_tolerance = goal_position_tolerance;
        self
    }

    /// These settings with [`ArmRunSettings::goal_orientation_tolerance`] set to
    /// `goal_orientation_tolerance`.
    pub fn with_goal_orientation_tolerance(mut self, goal_orientation_tolerance: f64) -> Self {
        self.goal_orientation_tolerance = goal_orientation_tolerance;
        self
    }

    /// These settings with [`ArmRunSettings::stop_at_goal`] set to `stop_at_goal`.
    pub fn with_stop_at_goal(mut self, stop_at_goal: bool) -> Self {
        self.stop_at_goal = stop_at_goal;
        self
    }

    /// These settings with [`ArmRunSettings::latency`] set to `latency`.
    pub fn with_latency(mut self, latency: f64) -> Self {
        self.latency = latency;
        self
    }

    /// These settings with [`ArmRunSettings::shaper`] set to `shaper`.
    pub fn with_shaper(mut self, shaper: ArmShaperSettings) -> Self {
        self.shaper = shaper;
        self
    }

    /// (plant steps of the run, plant steps per control tick, plant steps of latency), or the
    /// setting that is wrong.
    fn steps(&self) -> Result<(usize, usize, usize), ArmRunError> {
        let plant = self.shaper.twist.period;
        for (what, value) in [
            ("control period", self.control_period),
            ("duration", self.duration),
            ("goal position tolerance", self.goal_position_tolerance),
            (
                "goal orientation tolerance",
                self.goal_orientation_tolerance,
            ),
            ("plant step (shaper period)", plant),
        ] {
            if !value.is_finite() {
                return Err(ArmRunError::Setting(crate::Error::NotFinite { what }));
            }
            if value <= 0.0 {
                return Err(ArmRunError::Setting(crate::Error::NotPositive {
                    what,
                    value,
                }));
            }
        }
        let ratio = self.control_period / plant;
        let divider = ratio.round();
        if divider < 1.0 || (ratio - divider).abs() > 1e-9 * ratio.max(1.0) {
            return Err(ArmRunError::Setting(crate::Error::PeriodNotMultiple {
                period: self.control_period,
                step: plant,
            }));
        }
        if !self.latency.is_finite() {
            return Err(ArmRunError::Setting(crate::Error::NotFinite {
                what: "latency",
            }));
        }
        if self.latency < 0.0 {
            return Err(ArmRunError::Setting(crate::Error::Negative {
                what: "latency",
                value: self.latency,
            }));
        }
        let delay_ratio = self.latency / plant;
        let delay = delay_ratio.round();
        if (delay_ratio - delay).abs() > 1e-9 * delay_ratio.max(1.0) || delay > divider {
            return Err(ArmRunError::Setting(crate::Error::PeriodNotMultiple {
                period: self.latency,
                step: plant,
            }));
        }
        let steps = (self.duration / plant).round();
        if steps > MAX_STEPS as f64 {
            return Err(ArmRunError::Setting(crate::Error::TooManySteps {
                what: "duration",
                span: self.duration,
                step: plant,
                steps,
                limit: MAX_STEPS,
            }));
        }
        Ok((steps as usize, divider as usize, delay as usize))
    }
}

/// Why an arm run could not start or stopped early.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ArmRunError {
    /// A run setting is out of range.
    #[error("arm run setting: {0}")]
    Setting(crate::Error),
    /// The arm refused (a start outside the limits, a bad shaper setting, a non-finite command).
    #[error("arm: {0}")]
    Arm(#[from] arm::Error),
    /// The goal chart refused a pose or velocity (not finite).
    #[error("goal chart: {0}")]
    Chart(#[from] se3::Error),
    /// The filter failed.
    #[error("filter: {0}")]
    Filter(#[from] safety_qp::Error),
    /// The scene could not move its obstacle (e.g. a value function refused the new pose).
    #[error("scene: {0}")]
    Scene(String),
    /// h of the true obstacle is NaN or infinite at the TCP (never read as safe).
    #[error("h is not finite at the TCP")]
    SafetyNotFinite,
}

/// The obstacle of an arm run: its truth in base-frame positions at every plant step, and how
/// the filter learns of it before each control tick.
pub trait ArmScene<F> {
    /// The position-space safety function h_3 (m) of the obstacle.
    type Obstacle: SafetyFunction<3>;

    /// The obstacle at time `time` (s): the run measures h_3 of the TCP against it at every plant
    /// step. An error ends the run ([`ArmOutcome::Failed`]): a scene that cannot say where its
    /// obstacle is must not be read as safe.
    fn obstacle(&self, time: f64) -> Result<Self::Obstacle, ArmRunError>;

    /// Called before the filter's tick at `time`: moves the obstacle inside the filter (the
    /// paper's quasi-static use). A static scene does nothing.
    fn update(&mut self, time: f64, filter: &mut F) -> Result<(), ArmRunError> {
        let _ = (time, filter);
        Ok(())
    }
}

/// A scene whose obstacle never moves (the filter was built with it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StaticObstacle<H>(pub H);

impl<F, H: SafetyFunction<3> + Clone> ArmScene<F> for StaticObstacle<H> {
    type Obstacle = H;

    fn obstacle(&self, _time: f64) -> Result<H, ArmRunError> {
        Ok(self.0.clone())
    }
}

/// One control tick of an arm run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmSample {
    /// Time, s.
    pub time: f64,
    /// The measured joint positions, rad.
    pub joints: JointVector,
    /// x_hat = Log(H_o^-1 H) of the measured TCP pose.
    pub chart: Vector6<f64>,
    /// The TCP position p_ee, m, base frame.
    pub position: Vector3<f64>,
    /// The nominal chart velocity f(x_hat) as a base-frame twist.
    pub nominal: BaseTwist,
    /// The filtered chart velocity f + u as a base-frame twist: the target of the 1 kHz path
    /// from [`ArmRunSettings::latency`] after this tick until the same after the next.
    pub command: BaseTwist,
    /// The filter's chart correction u.
    pub correction: Vector6<f64>,
    /// What the filter did.
    pub status: FilterStatus,
    /// V(x_hat) where the filter computes it.
    pub value: Option<f64>,
    /// h_3(p_ee) of the true obstacle at this time, m.
    pub safety: f64,
}

impl ArmSample {
    /// The task-space correction: the commanded minus the nominal TCP velocity, m/s.
    pub fn linear_correction(&self) -> Vector3<f64> {
        self.command.linear - self.nominal.linear
    }
}

/// How an arm run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum ArmOutcome {
    /// Within both goal tolerances at this tick, s.
    Reached {
        /// First time within tolerance.
        time: f64,
    },
    /// The duration ran out away from the goal.
    TimedOut {
        /// The final TCP position error, m.
        position_error: f64,
        /// The final orientation error, rad.
        orientation_error: f64,
    },
    /// The run stopped at `time` on an error; the trace keeps everything before.
    Failed {
        /// When, s.
        time: f64,
        /// What failed.
        error: ArmRunError,
    },
}

/// An arm run.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmTrace {
    /// One sample per control tick, in time order (the first at t = 0).
    pub samples: Vec<ArmSample>,
    /// How the run ended.
    pub outcome: ArmOutcome,
    /// The lowest h_3 of the TCP over every plant step (1 kHz), with its time (s) and the TCP
    /// position there; `None` if no step was measured.
    pub lowest_safety: Option<(f64, f64, Vector3<f64>)>,
    /// Plant steps whose joint command broke a joint limit (the shapers should keep this 0).
    pub limit_violations: u64,
    /// Ticks whose constraints were infeasible (a fallback applied).
    pub infeasible_ticks: usize,
}

impl ArmTrace {
    /// The run as a position trace for [`crate::Metrics`]: per tick the TCP position, the
    /// commanded and nominal TCP point velocities (m/s), their difference as the correction, the
    /// filter's status and V, and h_3. The outcome keeps whether and when the goal was reached
    /// (any other ending is `TimedOut` with the final distance to the goal position; the
    /// arm-specific ending is [`ArmTrace::outcome`]).
    pub fn position_trace(&self, goal: &Vector3<f64>) -> Trace<3> {
        let samples = self
            .samples
            .iter()
            .map(|s| Sample {
                time: s.time,
                state: s.position,
                command: s.command.linear,
                nominal: s.nominal.linear,
                correction: s.linear_correction(),
                status: s.status,
                value: s.value,
                safety: s.safety,
            })
            .collect();
        let outcome = match self.outcome {
            ArmOutcome::Reached { time } => RunOutcome::Reached { time },
            _ => RunOutcome::TimedOut {
                distance: self
                    .samples
                    .last()
                    .map_or(f64::INFINITY, |s| (s.position - goal).norm()),
            },
        };
        Trace {
            samples,
            outcome,
            infeasible_ticks: self.infeasible_ticks,
            lowest_safety: self
                .lowest_safety
                .map(|(value, time, state)| crate::LowestSafety { value, time, state }),
        }
    }
}

/// The arm the skill runs on: its chain, the joint limits the run keeps (apply any
/// `arm::LimitMargins` before: `JointLimits::with_margins`) and the start configuration (e.g.
/// `arm::solve_pose` of the demonstration's first pose).
#[derive(Clone, Debug, PartialEq)]
pub struct ArmSetup {
    /// Kinematics of the arm and its TCP.
    pub chain: SerialChain,
    /// Joint limits the shaper keeps and the plant checks.
    pub limits: JointLimits,
    /// The start configuration, rad.
    pub start: JointVector,
}

/// Runs a pose skill on the simulated arm (docs/math.md, "SE(3) skills on the simulated arm"):
/// every control period the measured TCP pose H is read on the goal chart, x_hat = Log(H_o^-1 H),
/// `scene.update` moves the obstacle in the filter, the filter projects f(x_hat), and its command
/// f + u becomes the base-frame twist (p_dot_ee, w) ([`GoalChart::base_twist`]), after
/// [`ArmRunSettings::latency`] held as the
/// target of the 1 kHz [`ArmShaper`] (twist shaper, damped least-squares resolution, joint
/// shaper) that drives the [`SimulatedArm`]. h_3 of the TCP is measured against the scene's
/// obstacle at every plant step ([`ArmTrace::lowest_safety`]).
///
/// Settings and the start are checked first (an error, no trace); a failure during the run ends
/// it with [`ArmOutcome::Failed`], keeping the samples recorded before. The per-tick work
/// allocates only to grow the trace.
pub fn simulate_arm<F, S>(
    chart: &GoalChart,
    filter: &mut F,
    scene: &mut S,
    setup: &ArmSetup,
    settings: &ArmRunSettings,
) -> Result<ArmTrace, ArmRunError>
where
    F: SafetyFilter<6>,
    S: ArmScene<F>,
{
    let (steps, divider, delay) = settings.steps()?;
    let plant_step = settings.shaper.twist.period;
    let mut plant = SimulatedArm::new(&setup.limits, &setup.start, plant_step)?;
    let mut shaper = ArmShaper::new(
        setup.chain.clone(),
        &setup.limits,
        &settings.shaper,
        &setup.start,
    )?;
    let goal = *chart.goal();
    let mut trace = ArmTrace {
        samples: Vec::with_capacity(steps / divider + 1),
        outcome: ArmOutcome::TimedOut {
            position_error: f64::INFINITY,
            orientation_error: f64::INFINITY,
        },
        lowest_safety: None,
        limit_violations: 0,
        infeasible_ticks: 0,
    };
    let mut target = arm::Twist::zero();
    // The latest tick's twist and the plant step from which it is the target.
    let mut pending: Option<(usize, arm::Twist)> = None;
    let mut reached = None;
    let mut last_errors = (f64::INFINITY, f64::INFINITY);
    trace.outcome = 'run: {
        for k in 0..=steps {
            let time = k as f64 * plant_step;
            let q = plant.state().position;
            let pose = match setup.chain.tcp_pose(&q) {
                Ok(pose) => pose,
                Err(e) => {
                    break 'run ArmOutcome::Failed {
                        time,
                        error: e.into(),
                    }
                }
            };
            let p = pose.translation.vector;
            let h = match scene.obstacle(time) {
                Ok(obstacle) => obstacle.value(&p),
                Err(error) => break 'run ArmOutcome::Failed { time, error },
            };
            if !h.is_finite() {
                break 'run ArmOutcome::Failed {
                    time,
                    error: ArmRunError::SafetyNotFinite,
                };
            }
            if trace.lowest_safety.is_none_or(|(lowest, _, _)| h < lowest) {
                trace.lowest_safety = Some((h, time, p));
            }
            // A twist whose latency ends at this tick takes effect before the tick makes the next
            // (latency <= one control period: at most one is pending).
            if let Some(twist) = due(&mut pending, k) {
                target = twist;
            }
            if k % divider == 0 {
                let sample = match tick(chart, filter, scene, &pose, q, time, h) {
                    Ok(sample) => sample,
                    Err(error) => break 'run ArmOutcome::Failed { time, error },
                };
                if matches!(sample.status, FilterStatus::Infeasible { .. }) {
                    trace.infeasible_ticks += 1;
                }
                pending = Some((
                    k + delay,
                    arm::Twist {
                        linear: sample.command.linear,
                        angular: sample.command.angular,
                    },
                ));
                trace.samples.push(sample);
                last_errors = (
                    (p - goal.translation.vector).norm(),
                    pose.rotation.angle_to(&goal.rotation),
                );
                if last_errors.0 <= settings.goal_position_tolerance
                    && last_errors.1 <= settings.goal_orientation_tolerance
                    && reached.is_none()
                {
                    reached = Some(time);
                    if settings.stop_at_goal {
                        break 'run ArmOutcome::Reached { time };
                    }
                }
            }
            if k == steps {
                break;
            }
            // The latest twist, once its latency has passed (for a latency of 0, this tick's).
            if let Some(twist) = due(&mut pending, k) {
                target = twist;
            }
            let stepped = shaper
                .step(&target, &q)
                .map_err(ArmRunError::from)
                .and_then(|shaped| Ok(plant.step(&shaped.command.velocity)?));
            match stepped {
                Ok(step) => trace.limit_violations += u64::from(step.violation.is_some()),
                Err(error) => break 'run ArmOutcome::Failed { time, error },
            }
        }
        match reached {
            Some(time) => ArmOutcome::Reached { time },
            None => ArmOutcome::TimedOut {
                position_error: last_errors.0,
                orientation_error: last_errors.1,
            },
        }
    };
    Ok(trace)
}

/// The pending twist if its latency has passed at plant step `k` (it is then no longer pending).
fn due(pending: &mut Option<(usize, arm::Twist)>, k: usize) -> Option<arm::Twist> {
    match *pending {
        Some((from, twist)) if k >= from => {
            *pending = None;
            Some(twist)
        }
        _ => None,
    }
}

/// One control tick at the measured pose: the scene's update, the filter on the chart, the
/// twists of f and f + u.
fn tick<F, S>(
    chart: &GoalChart,
    filter: &mut F,
    scene: &mut S,
    pose: &nalgebra::Isometry3<f64>,
    joints: JointVector,
    time: f64,
    safety: f64,
) -> Result<ArmSample, ArmRunError>
where
    F: SafetyFilter<6>,
    S: ArmScene<F>,
{
    let x_hat = chart.chart(pose)?;
    scene.update(time, filter)?;
    let outcome = filter.filter(&x_hat)?;
    Ok(ArmSample {
        time,
        joints,
        chart: x_hat,
        position: pose.translation.vector,
        nominal: chart.base_twist(&x_hat, &outcome.nominal)?,
        command: chart.base_twist(&x_hat, &outcome.command)?,
        correction: outcome.correction,
        status: outcome.status,
        value: outcome.value,
        safety,
    })
}
