//! Arm maths for the robot half of the paper (Sec. "SE(3) LieFlow on the Franka Arm"): the
//! kinematics and joint limits of a 7-joint serial arm.
//!
//! - [`SerialChain`]: forward kinematics (flange and TCP poses) and the 6 x 7 geometric Jacobian
//!   of the TCP (docs/math.md, "Arm: kinematics"), from the FR3's built-in modified DH table
//!   ([`SerialChain::fr3`], [`fr3`]) or from a URDF's text ([`SerialChain::from_urdf`], parsed
//!   with urdf-rs; the caller reads the file).
//! - [`JointLimits`]: position and velocity from the chain, acceleration and jerk from
//!   [`DynamicLimits`] (FR3 datasheet values by default), shrunk by [`LimitMargins`].
//!
//! Pure maths: no I/O, no clock, no environment, no thread. Kinematics do not allocate; bad input
//! (NaN, a bad URDF, limits out of range) is a typed [`Error`]. Units are SI and radians.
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
mod limits;

pub use chain::{fr3_hand_tcp, Jacobian, JointFrame, JointVector, Kinematics, SerialChain, JOINTS};
pub use error::Error;
pub use limits::{DynamicLimits, JointLimits, LimitMargins};
