//! Arm maths for the robot half of the paper (Sec. "SE(3) LieFlow on the Franka Arm"): the
//! kinematics of a 7-joint serial arm and the 1 kHz path from a filtered end-effector twist to a
//! joint velocity command that respects every joint limit.
//!
//! - [`SerialChain`]: forward kinematics (flange and TCP poses) and the 6 x 7 geometric Jacobian
//!   of the TCP (docs/math.md, "Arm: kinematics"), from the FR3's built-in modified DH table
//!   ([`SerialChain::fr3`], [`fr3`]) or from a URDF's text ([`SerialChain::from_urdf`], parsed
//!   with urdf-rs; the caller reads the file).
//! - [`JointLimits`]: position and velocity from the chain, acceleration and jerk from
//!   [`DynamicLimits`] (FR3 datasheet values by default), shrunk by [`LimitMargins`].
//! - [`Resolver`]: damped least-squares resolution of a twist into joint velocities with a
//!   null-space posture term, scaled to the velocity limits keeping its direction (docs/math.md,
//!   "Arm: twist to joint velocities").
//! - [`TwistShaper`]: the jerk-limited tracker of the 100 Hz filtered twist (docs/math.md, "Arm:
//!   twist shaping"); [`JointShaper`]: the joint-space filter whose output never breaks a joint
//!   position, velocity, acceleration or jerk limit (docs/math.md, "Arm: joint limits that hold at
//!   every step"); [`ArmShaper`] chains the three.
//! - [`solve_pose`]: a configuration within the limits for a TCP pose (damped least squares
//!   projected onto the position limits; docs/math.md, "Arm: a configuration for a pose").
//! - [`SimulatedArm`]: a deterministic plant integrating joint velocity commands through the
//!   limits and reporting the first limit a command breaks.
//!
//! Pure maths: no I/O, no clock (time comes in as the step `period`), no environment, no thread.
//! Evaluation on the control path (kinematics, resolution, shaper and plant steps) does not
//! allocate; bad input (NaN, a bad URDF, settings out of range) is a typed [`Error`]. Units are SI
//! and radians; twists are in the base frame, linear part first.
//!
//! # Examples
//! ```
//! use arm::{fr3, JointVector, SerialChain};
//!
//! let chain = SerialChain::fr3();
//! // Joint 4 at -pi/2 and joint 6 at pi/2 put the flange straight down in front of the base.
//! let q = JointVector::from([0.0, 0.0, 0.0, -std::f64::consts::FRAC_PI_2, 0.0,
//!                            std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_4]);
//! let tcp = chain.tcp_pose(&q)?.translation.vector;
//! assert!((tcp.x - (0.0825 + 0.384 + 0.088)).abs() < 1e-12);
//! assert!((tcp.z - (0.333 + 0.316 + 0.0825 - fr3::FLANGE_OFFSET - fr3::HAND_TCP_OFFSET)).abs() < 1e-12);
//! # Ok::<(), arm::Error>(())
//! ```

mod chain;
mod error;
pub mod fr3;
mod ik;
mod limits;
mod pipeline;
mod resolve;
mod shaper;
mod sim;
mod twist;

pub use chain::{fr3_hand_tcp, Jacobian, JointFrame, JointVector, Kinematics, SerialChain, JOINTS};
pub use error::Error;
pub use ik::{solve_pose, PoseSolveSettings};
pub use limits::{DynamicLimits, JointLimits, LimitMargins};
pub use pipeline::{ArmShaper, ArmShaperSettings, ShapedCommand};
pub use resolve::{Resolution, ResolutionSettings, Resolver};
pub use shaper::{ArmState, JointCommand, JointShaper, INTERNAL_TIGHTENING};
pub use sim::{LimitKind, LimitViolation, PlantStep, SimulatedArm};
pub use twist::{ChannelState, Twist, TwistShaper, TwistShaperSettings};
