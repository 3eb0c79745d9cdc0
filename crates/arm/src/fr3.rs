//! The Franka Research 3's built-in constants: kinematics (modified DH), the hand's TCP, the home
//! posture and the joint limits, so that the default chain needs no file.
//!
//! Sources: the modified Denavit-Hartenberg table and the flange offset are Franka's published
//! FR3 kinematics ("Robot and interface specifications", FR3, "Denavit-Hartenberg parameters";
//! the same numbers as the joint origins of franka_description's `fr3.urdf`). The hand's TCP is
//! 0.1034 m along the flange z axis with the hand rotated -45 degrees about it (franka_description
//! `franka_hand`: `fr3_hand_joint` rpy = (0, 0, -pi/4), `fr3_hand_tcp_joint` xyz = (0, 0, 0.1034)).
//! Position and velocity limits are the `<limit>` attributes of franka_description's FR3 URDF
//! (checked against it by this crate's tests when the file is present).

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

/// One row of a modified (Craig) Denavit-Hartenberg table: the transform from frame i-1 to frame
/// i is RotX(alpha) TransX(a) RotZ(q_i) TransZ(d) (docs/math.md, "Arm: kinematics").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModifiedDh {
    /// a_{i-1}: offset along the previous x axis, m.
    pub a: f64,
    /// d_i: offset along the joint's z axis, m.
    pub d: f64,
    /// alpha_{i-1}: twist about the previous x axis, rad.
    pub alpha: f64,
}

/// The FR3's modified DH table, joints 1 to 7.
pub const DH: [ModifiedDh; 7] = [
    ModifiedDh {
        a: 0.0,
        d: 0.333,
        alpha: 0.0,
    },
    ModifiedDh {
        a: 0.0,
        d: 0.0,
        alpha: -FRAC_PI_2,
    },
    ModifiedDh {
        a: 0.0,
        d: 0.316,
        alpha: FRAC_PI_2,
    },
    ModifiedDh {
        a: 0.0825,
        d: 0.0,
        alpha: FRAC_PI_2,
    },
    ModifiedDh {
        a: -0.0825,
        d: 0.384,
        alpha: -FRAC_PI_2,
    },
    ModifiedDh {
        a: 0.0,
        d: 0.0,
        alpha: FRAC_PI_2,
    },
    ModifiedDh {
        a: 0.088,
        d: 0.0,
        alpha: FRAC_PI_2,
    },
];

/// Flange offset: d = 0.107 m along joint 7's z axis (DH row "flange": a = 0, alpha = 0).
pub const FLANGE_OFFSET: f64 = 0.107;

/// The Franka Hand's TCP: this far along the flange z axis, m.
pub const HAND_TCP_OFFSET: f64 = 0.1034;

/// The Franka Hand's rotation about the flange z axis, rad.
pub const HAND_ROTATION: f64 = -FRAC_PI_4;

/// The usual FR3 home (ready) posture, rad.
pub const HOME: [f64; 7] = [
    0.0,
    -FRAC_PI_4,
    0.0,
    -3.0 * FRAC_PI_4,
    0.0,
    FRAC_PI_2,
    FRAC_PI_4,
];

/// Lower position limits, rad (URDF `<limit lower>`).
pub const POSITION_LOWER: [f64; 7] = [-2.9007, -1.8361, -2.9007, -3.077, -2.8763, 0.4398, -3.0508];

/// Upper position limits, rad (URDF `<limit upper>`).
pub const POSITION_UPPER: [f64; 7] = [2.9007, 1.8361, 2.9007, -0.1169, 2.8763, 4.6216, 3.0508];

/// Velocity limits, rad/s (URDF `<limit velocity>`; the same as the datasheet's dq_max).
pub const VELOCITY: [f64; 7] = [2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26];

/// Acceleration limits, rad/s^2: the FR3 datasheet's ddq_max, 10 rad/s^2 on every joint (Franka,
/// "Robot and interface specifications", FR3; libfranka's FR3 `kMaxJointAcceleration` is 10 less
/// its 1e-3 `kLimitEps`).
pub const ACCELERATION: [f64; 7] = [10.0; 7];

/// Jerk limits, rad/s^3: the FR3 datasheet's dddq_max, 5000 rad/s^3 on every joint (libfranka's
/// FR3 `kMaxJointJerk` is 5000 less its 1e-3 `kLimitEps`).
pub const JERK: [f64; 7] = [5000.0; 7];

/// Joint names in franka_description's FR3 URDF (without an arm-id prefix).
pub const JOINT_NAMES: [&str; 7] = [
    "joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "joint7",
];

/// The URDF link whose frame is the DH base frame.
pub const BASE_LINK: &str = "link0";

/// The URDF link whose frame is the flange (DH frame 7 moved by [`FLANGE_OFFSET`]).
pub const FLANGE_LINK: &str = "link8";
