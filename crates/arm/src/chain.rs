//! The serial chain: forward kinematics and the geometric Jacobian of a 7-joint revolute arm
//! (docs/math.md, "Arm: kinematics"), built from the FR3's DH table or from a URDF.

use crate::error::{check_finite, Error};
use crate::fr3;
use nalgebra::{Isometry3, SMatrix, SVector, Translation3, Unit, UnitQuaternion, Vector3};

/// Number of joints of the arm (the FR3's seven).
pub const JOINTS: usize = 7;

/// A vector over the joints (positions rad, velocities rad/s, ...).
pub type JointVector = SVector<f64, JOINTS>;

/// The geometric Jacobian: rows 0..3 map joint velocities to the TCP point's linear velocity (m/s),
/// rows 3..6 to the end effector's angular velocity (rad/s), both in the base frame.
pub type Jacobian = SMatrix<f64, 6, JOINTS>;

/// One revolute joint: the fixed transform from the previous joint's (rotated) frame to this
/// joint's frame at q = 0, and the rotation axis in this joint's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointFrame {
    /// Transform from the parent frame to the joint frame at zero angle.
    pub origin: Isometry3<f64>,
    /// Unit rotation axis, in the joint frame.
    pub axis: Unit<Vector3<f64>>,
}

/// Flange and TCP poses and the TCP's geometric Jacobian at one joint configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// Flange pose in the base frame.
    pub flange: Isometry3<f64>,
    /// TCP pose in the base frame (flange * tool).
    pub tcp: Isometry3<f64>,
    /// Geometric Jacobian of the TCP point (linear rows first), base frame.
    pub jacobian: Jacobian,
}

/// A 7-joint revolute serial chain with a fixed flange and tool (TCP) transform, and the
/// position and velocity limits of its joints.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialChain {
    names: [String; JOINTS],
    joints: [JointFrame; JOINTS],
    flange: Isometry3<f64>,
    tool: Isometry3<f64>,
    lower: JointVector,
    upper: JointVector,
    velocity: JointVector,
}

impl SerialChain {
    /// The FR3 from its built-in modified DH table ([`fr3::DH`]), with the Franka Hand's TCP as
    /// tool and the URDF's position and velocity limits. Needs no file.
    pub fn fr3() -> Self {
        let z = Vector3::z_axis();
        let joints = fr3::DH.map(|row| JointFrame {
            origin: dh_origin(row.a, row.d, row.alpha),
            axis: z,
        });
        Self {
            names: fr3::JOINT_NAMES.map(str::to_owned),
            joints,
            flange: Isometry3::translation(0.0, 0.0, fr3::FLANGE_OFFSET),
            tool: fr3_hand_tcp(),
            lower: JointVector::from(fr3::POSITION_LOWER),
            upper: JointVector::from(fr3::POSITION_UPPER),
            velocity: JointVector::from(fr3::VELOCITY),
        }
    }

    /// The chain from `base_link` to `flange_link` of a URDF (the text; the caller reads the
    /// file). Fixed joints on the way are folded into the next joint's origin (or, after the last
    /// revolute joint, into the flange transform); each joint's transform is the URDF's own
    /// `<origin xyz rpy>` (R = Rz(yaw) Ry(pitch) Rx(roll)) and `<axis>`. Position and velocity
    /// limits come from `<limit>` (effort is ignored). The tool is the identity: a URDF without
    /// the hand ends at the flange; set the TCP with [`SerialChain::with_tool`].
    ///
    /// Errors: the text does not parse ([`Error::Urdf`]), a link is missing, no chain connects
    /// them, the chain has another number than [`JOINTS`] of revolute joints, a joint is
    /// prismatic, continuous or of another type, a revolute joint has no `<limit>` or a bad one,
    /// or an origin or axis is not finite.
    pub fn from_urdf(urdf: &str, base_link: &str, flange_link: &str) -> Result<Self, Error> {
        let robot = urdf_rs::read_from_string(urdf).map_err(|e| Error::Urdf {
            message: e.to_string(),
        })?;
        for name in [base_link, flange_link] {
            if !robot.links.iter().any(|l| l.name == name) {
                return Err(Error::MissingLink { name: name.into() });
            }
        }
        let no_chain = || Error::NoChain {
            base: base_link.into(),
            flange: flange_link.into(),
        };
        // Walk up from the flange; a valid tree reaches the base within as many steps as it has
        // joints (more means a loop in malformed input).
        let mut path = Vec::new();
        let mut link = flange_link;
        while link != base_link {
            if path.len() > robot.joints.len() {
                return Err(no_chain());
            }
            let joint = robot
                .joints
                .iter()
                .find(|j| j.child.link == link)
                .ok_or_else(no_chain)?;
            path.push(joint);
            link = &joint.parent.link;
        }
        path.reverse();

        let mut names = Vec::with_capacity(JOINTS);
        let mut joints = Vec::with_capacity(JOINTS);
        let mut lower = Vec::with_capacity(JOINTS);
        let mut upper = Vec::with_capacity(JOINTS);
        let mut velocity = Vec::with_capacity(JOINTS);
        let mut pending = Isometry3::identity();
        for joint in path {
            let origin = urdf_origin(joint)?;
            match joint.joint_type {
                urdf_rs::JointType::Fixed => pending *= origin,
                urdf_rs::JointType::Revolute => {
                    let axis = Vector3::from(joint.axis.xyz.0);
                    if !axis.iter().all(|v| v.is_finite()) || axis.norm() < 1e-12 {
                        return Err(Error::InvalidAxis {
                            joint: joint.name.clone(),
                        });
                    }
                    let limit = &joint.limit;
                    // urdf-rs fills a missing <limit> with zeros (URDF < 1.2).
                    if limit.lower == 0.0 && limit.upper == 0.0 && limit.velocity == 0.0 {
                        return Err(Error::MissingLimit {
                            joint: joint.name.clone(),
                        });
                    }
                    let bad = |what, value| Error::InvalidLimit {
                        joint: joint.name.clone(),
                        what,
                        value,
                    };
                    if !limit.lower.is_finite() {
                        return Err(bad("lower", limit.lower));
                    }
                    if !limit.upper.is_finite() || limit.upper <= limit.lower {
                        return Err(bad("upper", limit.upper));
                    }
                    if !limit.velocity.is_finite() || limit.velocity <= 0.0 {
                        return Err(bad("velocity", limit.velocity));
                    }
                    names.push(joint.name.clone());
                    joints.push(JointFrame {
                        origin: pending * origin,
                        axis: Unit::new_normalize(axis),
                    });
                    lower.push(limit.lower);
                    upper.push(limit.upper);
                    velocity.push(limit.velocity);
                    pending = Isometry3::identity();
                }
                ref other => {
                    return Err(Error::UnsupportedJoint {
                        joint: joint.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    })
                }
            }
        }
        let found = joints.len();
        let wrong = || Error::WrongJointCount {
            expected: JOINTS,
            found,
        };
        Ok(Self {
            names: names.try_into().map_err(|_| wrong())?,
            joints: joints.try_into().map_err(|_| wrong())?,
            flange: pending,
            tool: Isometry3::identity(),
            lower: JointVector::from_iterator(lower),
            upper: JointVector::from_iterator(upper),
            velocity: JointVector::from_iterator(velocity),
        })
    }

    /// The same chain with `tool` as the flange-to-TCP transform (e.g. [`fr3_hand_tcp`]).
    pub fn with_tool(mut self, tool: Isometry3<f64>) -> Result<Self, Error> {
        check_finite(
            "tool transform",
            tool.translation
                .vector
                .iter()
                .chain(tool.rotation.coords.iter()),
        )?;
        self.tool = tool;
        Ok(self)
    }

    /// Joint names (the URDF's, or [`fr3::JOINT_NAMES`]).
    pub fn joint_names(&self) -> &[String; JOINTS] {
        &self.names
    }

    /// The joints' fixed transforms and axes, base to flange.
    pub fn joint_frames(&self) -> &[JointFrame; JOINTS] {
        &self.joints
    }

    /// Fixed transform from joint 7's frame to the flange.
    pub fn flange_offset(&self) -> &Isometry3<f64> {
        &self.flange
    }

    /// Fixed transform from the flange to the TCP.
    pub fn tool(&self) -> &Isometry3<f64> {
        &self.tool
    }

    /// Lower position limits, rad.
    pub fn position_lower(&self) -> &JointVector {
        &self.lower
    }

    /// Upper position limits, rad.
    pub fn position_upper(&self) -> &JointVector {
        &self.upper
    }

    /// Velocity limits, rad/s.
    pub fn velocity_limits(&self) -> &JointVector {
        &self.velocity
    }

    /// Flange and TCP poses and the TCP's geometric Jacobian at `q` (docs/math.md, "Arm:
    /// kinematics"): T = prod_i origin_i Rot(axis_i, q_i) * flange * tool; column i of the
    /// Jacobian is [z_i x (p_tcp - p_i); z_i] with z_i and p_i joint i's axis and origin in the
    /// base frame. Allocation-free. A non-finite `q` is [`Error::NotFinite`].
    pub fn kinematics(&self, q: &JointVector) -> Result<Kinematics, Error> {
        check_finite("joint positions", q.iter())?;
        let mut t = Isometry3::identity();
        let mut axes = [Vector3::zeros(); JOINTS];
        let mut points = [Vector3::zeros(); JOINTS];
        for (i, joint) in self.joints.iter().enumerate() {
            t *= joint.origin;
            axes[i] = t.rotation * joint.axis.into_inner();
            points[i] = t.translation.vector;
            t *= rotation_about(&joint.axis, q[i]);
        }
        let flange = t * self.flange;
        let tcp = flange * self.tool;
        let p = tcp.translation.vector;
        let mut jacobian = Jacobian::zeros();
        for i in 0..JOINTS {
            let linear = axes[i].cross(&(p - points[i]));
            jacobian.fixed_view_mut::<3, 1>(0, i).copy_from(&linear);
            jacobian.fixed_view_mut::<3, 1>(3, i).copy_from(&axes[i]);
        }
        Ok(Kinematics {
            flange,
            tcp,
            jacobian,
        })
    }

    /// Flange pose in the base frame at `q` (the first part of [`SerialChain::kinematics`]).
    pub fn flange_pose(&self, q: &JointVector) -> Result<Isometry3<f64>, Error> {
        check_finite("joint positions", q.iter())?;
        let mut t = Isometry3::identity();
        for (joint, &angle) in self.joints.iter().zip(q.iter()) {
            t *= joint.origin;
            t *= rotation_about(&joint.axis, angle);
        }
        Ok(t * self.flange)
    }

    /// TCP pose in the base frame at `q`.
    pub fn tcp_pose(&self, q: &JointVector) -> Result<Isometry3<f64>, Error> {
        Ok(self.flange_pose(q)? * self.tool)
    }
}

/// The Franka Hand's flange-to-TCP transform: RotZ(-pi/4) with 0.1034 m along z.
pub fn fr3_hand_tcp() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, fr3::HAND_TCP_OFFSET),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), fr3::HAND_ROTATION),
    )
}

/// Modified DH row as a joint origin: RotX(alpha) TransX(a) TransZ(d) (RotZ(q) TransZ(d) commute,
/// so d belongs to the fixed part).
fn dh_origin(a: f64, d: f64, alpha: f64) -> Isometry3<f64> {
    let rot_x = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha);
    Isometry3::from_parts(Translation3::from(rot_x * Vector3::new(a, 0.0, d)), rot_x)
}

fn rotation_about(axis: &Unit<Vector3<f64>>, angle: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(axis, angle),
    )
}

/// A URDF `<origin>` as an isometry: translation xyz, rotation Rz(yaw) Ry(pitch) Rx(roll).
fn urdf_origin(joint: &urdf_rs::Joint) -> Result<Isometry3<f64>, Error> {
    let [x, y, z] = joint.origin.xyz.0;
    let [roll, pitch, yaw] = joint.origin.rpy.0;
    check_finite("URDF joint origin", [x, y, z, roll, pitch, yaw].iter())?;
    Ok(Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    ))
}
