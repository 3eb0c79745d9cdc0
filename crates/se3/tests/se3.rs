//! Exp / Log round trips, the Jacobians against finite differences, and the twists of a chart
//! velocity against a differentiated pose path, at generic, small (down to 1e-12 rad) and
//! near-pi angles.
#![allow(clippy::unwrap_used)]

use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use se3::{
    exp, left_jacobian, left_jacobian_inverse, log, right_jacobian, right_jacobian_inverse,
    so3_exp, so3_left_jacobian, so3_log, BaseTwist, Error, GoalChart,
};
use std::f64::consts::PI;

fn unit(rng: &mut SmallRng) -> Vector3<f64> {
    loop {
        let v = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
        if v.norm() > 0.1 && v.norm() < 1.0 {
            return v.normalize();
        }
    }
}

/// A chart vector with rotation angle `angle` and translation up to 1 m.
fn chart_vector(rng: &mut SmallRng, angle: f64) -> Vector6<f64> {
    let phi = unit(rng) * angle;
    let rho = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
    se3::join(&rho, &phi)
}

/// The angles every test visits: generic, small, tiny and near pi.
fn angles(rng: &mut SmallRng) -> Vec<f64> {
    let mut out: Vec<f64> = (0..200).map(|_| rng.random_range(0.0..PI - 1e-3)).collect();
    out.extend([
        0.0,
        1e-12,
        1e-9,
        1e-7,
        1e-4,
        1e-3,
        0.5,
        PI - 1e-3,
        PI - 1e-6,
    ]);
    out
}

fn pose_distance(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    (a.translation.vector - b.translation.vector).norm() + a.rotation.angle_to(&b.rotation)
}

#[test]
fn log_inverts_exp_and_exp_inverts_log() {
    let mut rng = SmallRng::seed_from_u64(1);
    for angle in angles(&mut rng) {
        for _ in 0..5 {
            let xi = chart_vector(&mut rng, angle);
            let back = log(&exp(&xi));
            // Relative accuracy in the rotation part, also for tiny angles.
            let phi = se3::rotation_part(&xi);
            let err_phi = (se3::rotation_part(&back) - phi).norm();
            assert!(
                err_phi <= 1e-12 * phi.norm(),
                "angle {angle}: phi {phi:?} -> {:?}",
                se3::rotation_part(&back)
            );
            // Near pi the translation is recovered through J^-1 with cot(t/2) ~ 0: still fine.
            assert!(
                (back - xi).norm() < 1e-9,
                "angle {angle}: {xi:?} -> {back:?}"
            );
            let h = exp(&xi);
            assert!(pose_distance(&exp(&log(&h)), &h) < 1e-12);
        }
    }
}

#[test]
fn so3_log_keeps_tiny_angles_where_acos_loses_them() {
    for angle in [1e-15, 1e-12, 1e-10, 1e-8] {
        let phi = Vector3::new(1.0, -2.0, 0.5).normalize() * angle;
        let back = so3_log(&so3_exp(&phi));
        assert!((back - phi).norm() <= 1e-14 * angle, "{angle}: {back:?}");
    }
    // The two rotation vectors of a half turn: Log returns one of them, angle pi.
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI);
    assert!((so3_log(&q).norm() - PI).abs() < 1e-15);
    // Angles past pi come back as 2 pi - angle about the opposite axis.
    let phi = Vector3::new(0.0, 0.0, PI + 0.3);
    let back = so3_log(&so3_exp(&phi));
    assert!(
        (back - Vector3::new(0.0, 0.0, -(PI - 0.3))).norm() < 1e-14,
        "{back:?}"
    );
}

/// Column i of J_r is d/de Log(Exp(xi)^-1 Exp(xi + e e_i)) at e = 0; of J_l, of
/// Log(Exp(xi + e e_i) Exp(xi)^-1). Central differences with step 1e-6.
fn finite_difference(xi: &Vector6<f64>, left: bool) -> Matrix6<f64> {
    let h = exp(xi);
    let step = 1e-6;
    let mut out = Matrix6::zeros();
    for i in 0..6 {
        let mut e = Vector6::zeros();
        e[i] = step;
        let delta = |s: f64| {
            let moved = exp(&(xi + e * s));
            if left {
                log(&(moved * h.inverse()))
            } else {
                log(&(h.inverse() * moved))
            }
        };
        out.set_column(i, &((delta(1.0) - delta(-1.0)) / (2.0 * step)));
    }
    out
}

#[test]
fn jacobians_agree_with_finite_differences_and_invert() {
    let mut rng = SmallRng::seed_from_u64(2);
    for angle in angles(&mut rng) {
        if angle > PI - 1e-5 {
            // A step of 1e-6 would cross pi, where Log jumps to the other rotation vector.
            continue;
        }
        let xi = chart_vector(&mut rng, angle);
        let (jl, jr) = (left_jacobian(&xi), right_jacobian(&xi));
        let (fl, fr) = (finite_difference(&xi, true), finite_difference(&xi, false));
        assert!((jl - fl).norm() < 2e-6, "angle {angle}: J_l {jl} vs {fl}");
        assert!((jr - fr).norm() < 2e-6, "angle {angle}: J_r {jr} vs {fr}");
        let eye = Matrix6::identity();
        assert!(
            (left_jacobian_inverse(&xi) * jl - eye).norm() < 1e-10,
            "angle {angle}"
        );
        assert!(
            (right_jacobian_inverse(&xi) * jr - eye).norm() < 1e-10,
            "angle {angle}"
        );
        // The rotation blocks: J_r = J_l^T for SO(3).
        let phi = se3::rotation_part(&xi);
        assert!((so3_left_jacobian(&(-phi)) - so3_left_jacobian(&phi).transpose()).norm() < 1e-14);
    }
    // The inverse stays regular up to pi (and on to just below 2 pi).
    let near_pi = chart_vector(&mut rng, PI - 1e-9);
    assert!(
        (left_jacobian_inverse(&near_pi) * left_jacobian(&near_pi) - Matrix6::identity()).norm()
            < 1e-9
    );
}

#[test]
fn the_series_and_the_closed_forms_meet_at_the_switch() {
    // Coefficients switch from series to closed form at theta^2 = 1e-6: both sides agree.
    let mut rng = SmallRng::seed_from_u64(3);
    let (below, above) = (1e-3 * (1.0 - 1e-9), 1e-3 * (1.0 + 1e-9));
    for _ in 0..20 {
        let xi_dir = chart_vector(&mut rng, 1.0);
        let scale = |a: f64| {
            let phi = se3::rotation_part(&xi_dir) * a;
            se3::join(&se3::translation_part(&xi_dir), &phi)
        };
        let (lo, hi) = (scale(below), scale(above));
        assert!((left_jacobian(&lo) - left_jacobian(&hi)).norm() < 1e-9);
        assert!((left_jacobian_inverse(&lo) - left_jacobian_inverse(&hi)).norm() < 1e-9);
        assert!((log(&exp(&lo)) - lo).norm() < 1e-14);
    }
}

#[test]
fn chart_velocities_become_the_twists_of_the_pose_path() {
    let mut rng = SmallRng::seed_from_u64(4);
    let goal = Isometry3::from_parts(
        Translation3::new(0.45, -0.1, 0.3),
        UnitQuaternion::from_euler_angles(PI, 0.2, -0.4),
    );
    let chart = GoalChart::new(goal).unwrap();
    for angle in angles(&mut rng).into_iter().step_by(4) {
        if angle > PI - 1e-5 {
            continue;
        }
        let x = chart_vector(&mut rng, angle);
        let v = Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0));
        // The pose path H(t) = H_o Exp(x + t v), differentiated centrally at t = 0.
        let step = 1e-6;
        let (after, before) = (
            chart.pose(&(x + v * step)).unwrap(),
            chart.pose(&(x - v * step)).unwrap(),
        );
        let p_dot = (after.translation.vector - before.translation.vector) / (2.0 * step);
        let w = so3_log(&(after.rotation * before.rotation.inverse())) / (2.0 * step);
        let twist = chart.base_twist(&x, &v).unwrap();
        assert!((twist.linear - p_dot).norm() < 1e-6, "angle {angle}");
        assert!((twist.angular - w).norm() < 1e-6, "angle {angle}");
        // The body twist in the moving frame, and the spatial twist in the base frame.
        let h = chart.pose(&x).unwrap();
        let body = chart.body_twist(&x, &v).unwrap();
        let r = h.rotation;
        assert!((r * se3::translation_part(&body) - p_dot).norm() < 1e-6);
        let spatial = chart.spatial_twist(&x, &v).unwrap();
        let origin_velocity = p_dot - w.cross(&h.translation.vector);
        assert!((se3::translation_part(&spatial) - origin_velocity).norm() < 1e-6);
        assert!((se3::rotation_part(&spatial) - w).norm() < 1e-6);
        // And back.
        let back = chart.chart_velocity(&x, &twist).unwrap();
        assert!((back - v).norm() < 1e-9, "angle {angle}: {back:?} vs {v:?}");
    }
}

#[test]
fn the_goal_is_the_chart_origin_and_a_chart_step_to_zero_heads_home() {
    let goal = Isometry3::from_parts(
        Translation3::new(0.3, 0.2, 0.5),
        UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
    );
    let chart = GoalChart::new(goal).unwrap();
    assert!(chart.chart(&goal).unwrap().norm() < 1e-15);
    let mut rng = SmallRng::seed_from_u64(5);
    for _ in 0..100 {
        let angle = rng.random_range(0.0..3.0);
        let x = chart_vector(&mut rng, angle);
        let pose = chart.pose(&x).unwrap();
        let back = chart.chart(&pose).unwrap();
        assert!((back - x).norm() < 1e-9);
        // x_hat_dot = -x_hat (the latent decay) shrinks the distance to the goal.
        let small = 1e-4;
        let next = chart.pose(&(x * (1.0 - small))).unwrap();
        assert!(log(&(goal.inverse() * next)).norm() < back.norm());
    }
}

#[test]
fn non_finite_input_is_a_typed_error() {
    let bad = Isometry3::from_parts(
        Translation3::new(f64::NAN, 0.0, 0.0),
        UnitQuaternion::identity(),
    );
    assert_eq!(
        GoalChart::new(bad).unwrap_err(),
        Error::NotFinite { what: "goal pose" }
    );
    let chart = GoalChart::new(Isometry3::identity()).unwrap();
    assert!(matches!(
        chart.chart(&bad),
        Err(Error::NotFinite { what: "pose" })
    ));
    let nan = Vector6::repeat(f64::NAN);
    assert!(matches!(chart.pose(&nan), Err(Error::NotFinite { .. })));
    assert!(matches!(
        chart.base_twist(&Vector6::zeros(), &nan),
        Err(Error::NotFinite {
            what: "chart velocity"
        })
    ));
    let twist = BaseTwist {
        linear: Vector3::new(0.0, f64::INFINITY, 0.0),
        angular: Vector3::zeros(),
    };
    assert!(matches!(
        chart.chart_velocity(&Vector6::zeros(), &twist),
        Err(Error::NotFinite { what: "twist" })
    ));
    assert!(format!("{}", Error::NotFinite { what: "pose" }).contains("pose is not finite"));
}
