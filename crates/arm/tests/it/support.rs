//! Shared test helpers: the FR3 URDF from the data folder, random configurations, an independent
//! reference forward kinematics.

use arm::{fr3, JointVector, JOINTS};
use nalgebra::{Matrix3, Matrix4, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

/// The FR3 URDF's text from `$DSREACH_DATA_DIR/robots/fr3.urdf`,
/// or `None` with a one-line message when it is missing, unless
/// `DSREACH_REQUIRE_DATA=1`, where a missing file fails the test (`datasets::test_data`).
pub fn fr3_urdf() -> Option<String> {
    let path =
        datasets::test_data::or_skip(datasets::test_data::file("robots/fr3.urdf")).unwrap()?;
    Some(std::fs::read_to_string(&path).unwrap())
}

pub fn rng(seed: u64) -> SmallRng {
    SmallRng::seed_from_u64(seed)
}

/// A configuration uniform within the FR3's position limits.
pub fn random_q(rng: &mut SmallRng) -> JointVector {
    JointVector::from_fn(|i, _| rng.random_range(fr3::POSITION_LOWER[i]..fr3::POSITION_UPPER[i]))
}

/// Rotation Rz(yaw) Ry(pitch) Rx(roll), written out (the URDF convention).
pub fn rpy_matrix(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr);
    let ry = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
    let rz = Matrix3::new(cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0);
    rz * ry * rx
}

/// Rotation by `angle` about unit `axis` (Rodrigues).
pub fn axis_angle_matrix(axis: Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let k = axis.cross_matrix();
    Matrix3::identity() + k * angle.sin() + k * k * (1.0 - angle.cos())
}

pub fn homogeneous(rotation: Matrix3<f64>, translation: Vector3<f64>) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&rotation);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&translation);
    m
}

/// Reference forward kinematics straight from the parsed URDF tree, with 4x4 matrices: walk from
/// `tip` up to `base`, then multiply origin * Rot(axis, q) down again. Independent of the crate's
/// chain (no isometries, no folding of fixed joints).
pub fn urdf_reference_fk(
    robot: &urdf_rs::Robot,
    base: &str,
    tip: &str,
    q: &JointVector,
) -> Matrix4<f64> {
    let mut path = Vec::new();
    let mut link = tip.to_owned();
    while link != base {
        let joint = robot.joints.iter().find(|j| j.child.link == link).unwrap();
        path.push(joint);
        link = joint.parent.link.clone();
    }
    path.reverse();
    let mut t = Matrix4::identity();
    let mut k = 0;
    for joint in path {
        let [x, y, z] = joint.origin.xyz.0;
        let [r, p, yaw] = joint.origin.rpy.0;
        t *= homogeneous(rpy_matrix(r, p, yaw), Vector3::new(x, y, z));
        if matches!(joint.joint_type, urdf_rs::JointType::Revolute) {
            let axis = Vector3::from(joint.axis.xyz.0).normalize();
            t *= homogeneous(axis_angle_matrix(axis, q[k]), Vector3::zeros());
            k += 1;
        }
    }
    assert_eq!(k, JOINTS);
    t
}

/// Textbook modified-DH forward kinematics (Craig): prod_i RotX(alpha) TransX(a) RotZ(q) TransZ(d),
/// then the flange TransZ(0.107), as one explicit 4x4 matrix per row.
pub fn dh_reference_fk(q: &JointVector) -> Matrix4<f64> {
    let row = |a: f64, d: f64, alpha: f64, theta: f64| {
        let (sa, ca) = alpha.sin_cos();
        let (st, ct) = theta.sin_cos();
        Matrix4::new(
            ct,
            -st,
            0.0,
            a, //
            st * ca,
            ct * ca,
            -sa,
            -d * sa, //
            st * sa,
            ct * sa,
            ca,
            d * ca, //
            0.0,
            0.0,
            0.0,
            1.0,
        )
    };
    let mut t = Matrix4::<f64>::identity();
    for (i, r) in fr3::DH.iter().enumerate() {
        t *= row(r.a, r.d, r.alpha, q[i]);
    }
    t * row(0.0, fr3::FLANGE_OFFSET, 0.0, 0.0)
}

/// A synthetic 7-joint URDF written from the DH table as xyz/rpy origins (RotX(alpha) TransX(a)
/// TransZ(d) = origin xyz (a, -d sin alpha, d cos alpha), rpy (alpha, 0, 0)), with a fixed base
/// joint, a fixed flange joint, and the FR3's limits; `edit` may change any joint's text.
pub fn synthetic_urdf(edit: impl Fn(usize, String) -> String) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<robot name=\"synthetic\">\n<link name=\"world\"/>\n",
    );
    for i in 0..=8 {
        s += &format!("<link name=\"l{i}\"/>\n");
    }
    s += "<joint name=\"base\" type=\"fixed\"><parent link=\"world\"/><child link=\"l0\"/><origin xyz=\"0 0 0\" rpy=\"0 0 0\"/></joint>\n";
    for (i, r) in fr3::DH.iter().enumerate() {
        let (sa, ca) = r.alpha.sin_cos();
        let joint = format!(
            "<joint name=\"j{n}\" type=\"revolute\"><parent link=\"l{i}\"/><child link=\"l{n}\"/>\
             <origin xyz=\"{x:e} {y:e} {z:e}\" rpy=\"{al:e} 0 0\"/><axis xyz=\"0 0 1\"/>\
             <limit effort=\"87\" lower=\"{lo}\" upper=\"{hi}\" velocity=\"{v}\"/></joint>\n",
            n = i + 1,
            x = r.a,
            y = -r.d * sa,
            z = r.d * ca,
            al = r.alpha,
            lo = fr3::POSITION_LOWER[i],
            hi = fr3::POSITION_UPPER[i],
            v = fr3::VELOCITY[i],
        );
        s += &edit(i, joint);
    }
    s += &format!(
        "<joint name=\"flange\" type=\"fixed\"><parent link=\"l7\"/><child link=\"l8\"/><origin xyz=\"0 0 {}\" rpy=\"0 0 0\"/></joint>\n</robot>\n",
        fr3::FLANGE_OFFSET
    );
    s
}
