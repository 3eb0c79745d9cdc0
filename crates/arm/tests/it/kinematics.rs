//! Forward kinematics and the Jacobian: against the FR3 URDF (independent 4x4 walk of the parsed
//! tree), against a textbook modified-DH product, and against finite differences of FK.

use crate::support::*;
use arm::{fr3, fr3_hand_tcp, JointVector, SerialChain, JOINTS};
use nalgebra::{Isometry3, Matrix3, Matrix4, Vector3};

const CONFIGURATIONS: usize = 1000;

fn split(m: &Matrix4<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    (
        m.fixed_view::<3, 3>(0, 0).into_owned(),
        m.fixed_view::<3, 1>(0, 3).into_owned(),
    )
}

/// Largest position and rotation-matrix entry difference between an isometry and a 4x4 matrix.
fn difference(pose: &Isometry3<f64>, reference: &Matrix4<f64>) -> (f64, f64) {
    let (r, p) = split(reference);
    let position = (pose.translation.vector - p).norm();
    let rotation = (pose.rotation.to_rotation_matrix().into_inner() - r)
        .abs()
        .max();
    (position, rotation)
}

#[test]
fn builtin_fr3_matches_the_textbook_dh_product() {
    let chain = SerialChain::fr3();
    let mut rng = rng(1);
    for _ in 0..CONFIGURATIONS {
        let q = random_q(&mut rng);
        let k = chain.kinematics(&q).unwrap();
        let reference = dh_reference_fk(&q);
        let (dp, dr) = difference(&k.flange, &reference);
        assert!(
            dp < 1e-12 && dr < 1e-12,
            "flange off by {dp} m, {dr} at {q:?}"
        );
        let tcp = reference * fr3_hand_tcp().to_homogeneous();
        let (dp, dr) = difference(&k.tcp, &tcp);
        assert!(dp < 1e-12 && dr < 1e-12, "TCP off by {dp} m, {dr}");
    }
}

#[test]
fn builtin_fr3_home_and_stretched_poses() {
    let chain = SerialChain::fr3();
    // The usual home posture: Franka's O_T_EE with the hand is (0.3069, 0, 0.4869), pointing
    // down (z axis to -z of the base).
    let home = chain.tcp_pose(&JointVector::from(fr3::HOME)).unwrap();
    let p = home.translation.vector;
    assert!(
        (p - Vector3::new(0.30689, 0.0, 0.48688)).norm() < 1e-5,
        "{p}"
    );
    let z = home.rotation * Vector3::z();
    assert!((z + Vector3::z()).norm() < 1e-12, "{z}");
    // With joint 2 upright and joint 4 at -pi/2, the offsets add up in closed form.
    let q = JointVector::from([
        0.0,
        0.0,
        0.0,
        -std::f64::consts::FRAC_PI_2,
        0.0,
        std::f64::consts::FRAC_PI_2,
        std::f64::consts::FRAC_PI_4,
    ]);
    let p = chain.tcp_pose(&q).unwrap().translation.vector;
    let expected = Vector3::new(
        0.0825 + 0.384 + 0.088,
        0.0,
        0.333 + 0.316 + 0.0825 - fr3::FLANGE_OFFSET - fr3::HAND_TCP_OFFSET,
    );
    assert!((p - expected).norm() < 1e-12, "{p} vs {expected}");
}

#[test]
fn fr3_urdf_agrees_with_the_builtin_chain_and_the_reference() {
    let Some(text) = fr3_urdf() else { return };
    let robot = urdf_rs::read_from_string(&text).unwrap();
    let loaded = SerialChain::from_urdf(&text, fr3::BASE_LINK, fr3::FLANGE_LINK).unwrap();
    let builtin = SerialChain::fr3();
    // The URDF has no hand: its chain ends at the flange (link8), tool = identity. Flange frames
    // are compared; the TCP of the loaded chain with the hand's transform is compared too.
    assert_eq!(*loaded.tool(), Isometry3::identity());
    let loaded_hand = loaded.clone().with_tool(fr3_hand_tcp()).unwrap();
    let mut rng = rng(2);
    let (mut worst_p, mut worst_r) = (0.0_f64, 0.0_f64);
    for _ in 0..CONFIGURATIONS {
        let q = random_q(&mut rng);
        let reference = urdf_reference_fk(&robot, "base", fr3::FLANGE_LINK, &q);
        let b = builtin.kinematics(&q).unwrap();
        let l = loaded_hand.kinematics(&q).unwrap();
        for pose in [&b.flange, &l.flange] {
            let (dp, dr) = difference(pose, &reference);
            worst_p = worst_p.max(dp);
            worst_r = worst_r.max(dr);
        }
        assert!((b.tcp.translation.vector - l.tcp.translation.vector).norm() < 1e-9);
        assert!((b.jacobian - l.jacobian).abs().max() < 1e-9);
    }
    assert!(worst_p < 1e-9, "flange position off by {worst_p} m");
    assert!(worst_r < 1e-9, "flange rotation off by {worst_r}");
}

#[test]
fn builtin_constants_equal_the_urdf() {
    let Some(text) = fr3_urdf() else { return };
    let loaded = SerialChain::from_urdf(&text, fr3::BASE_LINK, fr3::FLANGE_LINK).unwrap();
    let builtin = SerialChain::fr3();
    assert_eq!(loaded.joint_names(), builtin.joint_names());
    for (i, (l, b)) in loaded
        .joint_frames()
        .iter()
        .zip(builtin.joint_frames())
        .enumerate()
    {
        let dt = (l.origin.translation.vector - b.origin.translation.vector).norm();
        let dr = l.origin.rotation.angle_to(&b.origin.rotation);
        assert!(
            dt < 1e-12 && dr < 1e-12,
            "joint {}: origin differs by {dt} m, {dr} rad",
            i + 1
        );
        assert!((l.axis.into_inner() - b.axis.into_inner()).norm() < 1e-15);
    }
    let df = loaded.flange_offset().translation.vector - builtin.flange_offset().translation.vector;
    assert!(df.norm() < 1e-15 && loaded.flange_offset().rotation.angle() < 1e-15);
    // Limits: exactly the URDF's numbers.
    assert_eq!(loaded.position_lower(), builtin.position_lower());
    assert_eq!(loaded.position_upper(), builtin.position_upper());
    assert_eq!(loaded.velocity_limits(), builtin.velocity_limits());
}

#[test]
fn synthetic_urdf_chain_matches_the_builtin_chain() {
    // Always runs (no data file): a URDF written from the DH table parses into the same chain.
    let text = synthetic_urdf(|_, j| j);
    let loaded = SerialChain::from_urdf(&text, "world", "l8").unwrap();
    let builtin = SerialChain::fr3();
    let mut rng = rng(3);
    for _ in 0..200 {
        let q = random_q(&mut rng);
        let (l, b) = (
            loaded.flange_pose(&q).unwrap(),
            builtin.flange_pose(&q).unwrap(),
        );
        assert!((l.translation.vector - b.translation.vector).norm() < 1e-12);
        assert!(l.rotation.angle_to(&b.rotation) < 1e-12);
    }
    assert_eq!(loaded.velocity_limits(), builtin.velocity_limits());
}

/// Central differences of FK: linear velocity of the TCP point and angular velocity from
/// R(q + h e_i) R(q - h e_i)^T.
fn finite_difference_jacobian(chain: &SerialChain, q: &JointVector) -> arm::Jacobian {
    let h = 1e-6;
    let mut j = arm::Jacobian::zeros();
    for i in 0..JOINTS {
        let mut plus = *q;
        let mut minus = *q;
        plus[i] += h;
        minus[i] -= h;
        let (tp, tm) = (
            chain.tcp_pose(&plus).unwrap(),
            chain.tcp_pose(&minus).unwrap(),
        );
        let linear = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
        let angular = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&linear);
        j.fixed_view_mut::<3, 1>(3, i).copy_from(&angular);
    }
    j
}

#[test]
fn jacobian_matches_finite_differences() {
    let mut chains = vec![("built-in", SerialChain::fr3())];
    if let Some(text) = fr3_urdf() {
        let loaded = SerialChain::from_urdf(&text, fr3::BASE_LINK, fr3::FLANGE_LINK).unwrap();
        chains.push(("URDF, flange", loaded.clone()));
        chains.push(("URDF, hand", loaded.with_tool(fr3_hand_tcp()).unwrap()));
    }
    for (name, chain) in &chains {
        let mut rng = rng(4);
        let mut worst = 0.0_f64;
        for _ in 0..CONFIGURATIONS {
            let q = random_q(&mut rng);
            let analytic = chain.kinematics(&q).unwrap().jacobian;
            let numeric = finite_difference_jacobian(chain, &q);
            worst = worst.max((analytic - numeric).abs().max());
        }
        assert!(worst < 1e-6, "{name}: Jacobian off by {worst}");
    }
}

#[test]
fn poses_agree_between_kinematics_and_pose_calls() {
    let chain = SerialChain::fr3();
    let mut rng = rng(5);
    for _ in 0..100 {
        let q = random_q(&mut rng);
        let k = chain.kinematics(&q).unwrap();
        assert_eq!(k.flange, chain.flange_pose(&q).unwrap());
        assert_eq!(k.tcp, chain.tcp_pose(&q).unwrap());
    }
}
