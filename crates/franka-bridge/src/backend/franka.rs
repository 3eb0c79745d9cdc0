//! The FR3 over the Franka Control Interface (protocol v10) through `franka-rs` 0.4: a joint
//! velocity motion on the robot's joint impedance controller, one `read_once` / `write_once`
//! pair per 1 kHz step (cargo feature `fci`).

use super::{ArmBackend, ArmReading, BackendError};
use arm::JointVector;
use franka::{
    ActiveMotionGenerator, FrankaError, JointVelocities, MoveControllerMode, RealtimeConfig, Robot,
    RobotState,
};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};
use std::time::Duration;

/// Settings of the connection to the arm. Robot thresholds have no `Default`: they come from
/// the configuration (see `examples/fci.toml`).
#[derive(Clone, Debug, PartialEq)]
pub struct FrankaSettings {
    /// The control box's address (host or IP, optionally `:port`; FCI's 1337 by default).
    pub address: String,
    /// Whether a real-time kernel and `SCHED_FIFO` are required (`true` on the real arm;
    /// `false` against `franka-sim` or for exploration, where cycles may be missed).
    pub require_realtime: bool,
    /// Collision thresholds: joint torques, Nm (contact reported above the lower, reflex stop
    /// above the upper), for the acceleration and the constant-velocity phases alike.
    pub lower_torque: [f64; 7],
    /// Upper joint torque thresholds, Nm.
    pub upper_torque: [f64; 7],
    /// Lower Cartesian force/torque thresholds (x, y, z in N, then roll, pitch, yaw in Nm).
    pub lower_force: [f64; 6],
    /// Upper Cartesian force/torque thresholds.
    pub upper_force: [f64; 6],
    /// Stiffness of the robot's joint impedance controller, Nm/rad.
    pub joint_impedance: [f64; 7],
}

fn robot_error(e: FrankaError) -> BackendError {
    BackendError::Robot(e.to_string())
}

/// The FR3 behind [`ArmBackend`] (module docs). Borrows the [`Robot`] connection for as long as
/// the motion runs (franka-rs' motion handle holds the robot's control lock and is `!Send`:
/// read, command and finish from the thread that started it).
pub struct FrankaArm<'r> {
    motion: ActiveMotionGenerator<'r, JointVelocities>,
    time: Duration,
    pending: bool,
    finished: bool,
}

impl std::fmt::Debug for FrankaArm<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrankaArm")
            .field("time", &self.time)
            .field("finished", &self.finished)
            .finish_non_exhaustive()
    }
}

impl FrankaSettings {
    /// Connects to the control box, checks it speaks FCI v10 (franka-rs refuses another
    /// version), and sets the collision behaviour and the joint impedance. No motion starts.
    pub fn connect(&self) -> Result<Robot, BackendError> {
        let settings = self;
        let realtime = if settings.require_realtime {
            RealtimeConfig::Enforce
        } else {
            RealtimeConfig::Ignore
        };
        let robot = Robot::new(&settings.address, realtime).map_err(robot_error)?;
        robot
            .set_collision_behavior_simple(
                settings.lower_torque,
                settings.upper_torque,
                settings.lower_force,
                settings.upper_force,
            )
            .map_err(robot_error)?;
        robot
            .set_joint_impedance(settings.joint_impedance)
            .map_err(robot_error)?;
        Ok(robot)
    }
}

impl<'r> FrankaArm<'r> {
    /// The arm's state outside a motion (to start the loop's shaper at the measured q).
    pub fn read_idle(robot: &Robot) -> Result<ArmReading, BackendError> {
        let state = robot.read_once().map_err(robot_error)?;
        Ok(reading(&state, Duration::ZERO))
    }

    /// Starts a joint velocity motion on the joint impedance controller.
    pub fn start(robot: &'r Robot) -> Result<Self, BackendError> {
        let motion = robot
            .start_joint_velocity_control(MoveControllerMode::JointImpedance)
            .map_err(robot_error)?;
        Ok(Self {
            motion,
            time: Duration::ZERO,
            pending: false,
            finished: false,
        })
    }
}

/// The column-major 4 x 4 `O_T_EE` as an isometry (its rotation block re-orthonormalised).
fn pose(o_t_ee: &[f64; 16]) -> Isometry3<f64> {
    let m = Matrix3::new(
        o_t_ee[0], o_t_ee[4], o_t_ee[8], o_t_ee[1], o_t_ee[5], o_t_ee[9], o_t_ee[2], o_t_ee[6],
        o_t_ee[10],
    );
    let rotation = Rotation3::from_matrix(&m);
    Isometry3::from_parts(
        Translation3::new(o_t_ee[12], o_t_ee[13], o_t_ee[14]),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

fn reading(state: &RobotState, time: Duration) -> ArmReading {
    ArmReading {
        time,
        position: JointVector::from(state.q),
        velocity: JointVector::from(state.dq),
        tcp: pose(&state.O_T_EE),
    }
}

impl ArmBackend for FrankaArm<'_> {
    fn period(&self) -> Duration {
        Duration::from_millis(1)
    }

    fn read(&mut self) -> Result<ArmReading, BackendError> {
        if self.pending || self.finished {
            return Err(BackendError::OutOfOrder { what: "read" });
        }
        let (state, period) = self.motion.read_once().map_err(robot_error)?;
        self.time += Duration::from_secs_f64(period.as_secs_f64());
        self.pending = true;
        Ok(reading(&state, self.time))
    }

    fn command(&mut self, velocity: &JointVector) -> Result<(), BackendError> {
        if !self.pending || self.finished {
            return Err(BackendError::OutOfOrder { what: "command" });
        }
        self.pending = false;
        let dq: [f64; 7] = (*velocity).into();
        self.motion
            .write_once(&JointVelocities::new(dq), None)
            .map_err(robot_error)
    }

    fn finish(&mut self, velocity: &JointVector) -> Result<(), BackendError> {
        if !self.pending || self.finished {
            return Err(BackendError::OutOfOrder { what: "finish" });
        }
        self.pending = false;
        self.finished = true;
        let mut last = JointVelocities::new((*velocity).into());
        last.motion_finished = true;
        self.motion.write_once(&last, None).map_err(robot_error)
    }
}
