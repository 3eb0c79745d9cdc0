//! The end-effector position on the goal chart: p against Exp, its Jacobian against central
//! differences (generic, tiny, near the series threshold on both sides, near pi), the series
//! against the closed forms, and the Lipschitz and second-derivative bounds on random pairs.
#![allow(clippy::unwrap_used)]

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use se3::{
    chart_position, chart_position_and_jacobian, exp, position_coefficients, position_lipschitz,
    position_second_derivative_bound, translation_reach, GoalChart, SERIES_THRESHOLD_SQUARED,
};
use std::f64::consts::PI;

fn goal(rng: &mut SmallRng) -> Isometry3<f64> {
    let axis = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
    Isometry3::from_parts(
        Translation3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ),
        UnitQuaternion::from_scaled_axis(axis * 2.0),
    )
}

fn chart_vector(rng: &mut SmallRng, angle: f64, rho_scale: f64) -> Vector6<f64> {
    let axis = loop {
        let v = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
        if v.norm() > 0.1 && v.norm() < 1.0 {
            break v.normalize();
        }
    };
    let rho = Vector3::from_fn(|_, _| rng.random_range(-rho_scale..rho_scale));
    se3::join(&rho, &(axis * angle))
}

fn angles(rng: &mut SmallRng) -> Vec<f64> {
    let t = SERIES_THRESHOLD_SQUARED.sqrt();
    let mut out: Vec<f64> = (0..100).map(|_| rng.random_range(0.0..PI)).collect();
    out.extend([
        0.0,
        1e-12,
        1e-8,
        5e-7,
        1e-4,
        0.3,
        t * (1.0 - 1e-12),
        t,
        t * (1.0 + 1e-12),
        t - 1e-3,
        t + 1e-3,
        PI - 1e-6,
        PI,
        PI + 1e-3,
        5.0,
    ]);
    out
}

#[test]
fn position_is_the_translation_of_goal_times_exp() {
    let mut rng = SmallRng::seed_from_u64(11);
    for angle in angles(&mut rng) {
        let g = goal(&mut rng);
        let x = chart_vector(&mut rng, angle, 1.0);
        let expected = (g * exp(&x)).translation.vector;
        let p = chart_position(&g, &x);
        assert!(
            (p - expected).norm() < 1e-13,
            "angle {angle}: {p} vs {expected}"
        );
        let (q, _) = chart_position_and_jacobian(&g, &x);
        assert_eq!(q, p);
        let chart = GoalChart::new(g).unwrap();
        assert!((chart.position(&x).unwrap() - p).norm() == 0.0);
    }
    let chart = GoalChart::new(Isometry3::identity()).unwrap();
    assert!(chart.position(&Vector6::repeat(f64::NAN)).is_err());
}

#[test]
fn jacobian_agrees_with_central_differences() {
    let mut rng = SmallRng::seed_from_u64(12);
    let h = 1e-6;
    for angle in angles(&mut rng) {
        for _ in 0..3 {
            let g = goal(&mut rng);
            let x = chart_vector(&mut rng, angle, 1.0);
            let (_, j) = chart_position_and_jacobian(&g, &x);
            for c in 0..6 {
                let mut e = Vector6::zeros();
                e[c] = h;
                let fd = (chart_position(&g, &(x + e)) - chart_position(&g, &(x - e))) / (2.0 * h);
                let err = (fd - j.column(c)).norm();
                assert!(err < 1e-8, "angle {angle}, column {c}: error {err:e}");
            }
        }
    }
}

/// At tiny angles the rotation columns of the Jacobian keep full precision: compared with the
/// exact first-order expansion -rho^ / 2 + (phi . rho I + phi rho^T - 2 rho phi^T) / 6 + ... at
/// phi = 0 (where d(J_l rho)/dphi = -rho^ / 2), and the difference quotient over a step far
/// larger than phi.
#[test]
fn tiny_angles_keep_full_precision() {
    let mut rng = SmallRng::seed_from_u64(13);
    for angle in [0.0, 1e-14, 1e-10, 1e-7] {
        let g = Isometry3::identity();
        let x = chart_vector(&mut rng, angle, 1.0);
        let rho = se3::translation_part(&x);
        let (_, j) = chart_position_and_jacobian(&g, &x);
        let at_zero = -0.5 * se3::hat(&rho);
        let d_phi = j.fixed_view::<3, 3>(0, 3).into_owned();
        // The next term is O(|phi| |rho|).
        assert!((d_phi - at_zero).norm() <= 2.0 * angle * rho.norm() + 1e-15);
    }
    // The coefficients at 0 are the series' constants exactly.
    let [a, b, da, db] = position_coefficients(0.0);
    assert_eq!([a, b, da, db], [0.5, 1.0 / 6.0, -1.0 / 12.0, -1.0 / 60.0]);
    // Next terms, as the series state: a'/t = -1/12 + t^2/180 - ..., b'/t = -1/60 + t^2/1260.
    let t2 = 1e-4;
    let [_, _, da, db] = position_coefficients(t2);
    assert!((da - (-1.0 / 12.0 + t2 / 180.0 - t2 * t2 / 6720.0)).abs() < 1e-17);
    assert!((db - (-1.0 / 60.0 + t2 / 1260.0 - t2 * t2 / 60480.0)).abs() < 1e-17);
}

/// On both sides of the threshold the series and the closed forms agree to rounding (the closed
/// forms evaluated directly there, where their cancellation is mild).
#[test]
fn series_and_closed_forms_agree_at_the_threshold() {
    let closed = |t: f64| {
        let (s, c) = t.sin_cos();
        [
            (1.0 - c) / (t * t),
            (t - s) / (t * t * t),
            (t * s - 2.0 * (1.0 - c)) / t.powi(4),
            (t * (1.0 - c) - 3.0 * (t - s)) / t.powi(5),
        ]
    };
    let t = SERIES_THRESHOLD_SQUARED.sqrt();
    for tt in [t * (1.0 - 1e-9), t, t * (1.0 + 1e-9), 1.5, 1.0, 0.7, 2.5] {
        let got = position_coefficients(tt * tt);
        let want = closed(tt);
        for k in 0..4 {
            let rel = (got[k] - want[k]).abs() / want[k].abs();
            assert!(
                rel < 1e-13,
                "t {tt}, coefficient {k}: {} vs {}",
                got[k],
                want[k]
            );
        }
    }
    // Continuity across the threshold.
    let below = position_coefficients(SERIES_THRESHOLD_SQUARED * (1.0 - 1e-15));
    let above = position_coefficients(SERIES_THRESHOLD_SQUARED);
    for k in 0..4 {
        assert!((below[k] - above[k]).abs() <= 1e-14 * above[k].abs());
    }
}

/// ||p(z) - p(y)|| <= L ||z - y|| with L = position_lipschitz(||rho_c|| + r) for pairs in a ball,
/// and the second-order remainder ||p(z) - p(y) - Dp(y)(z - y)|| <= M / 2 ||z - y||^2; and the
/// Jacobian's norm at the sampled points is below the pointwise bound.
#[test]
fn lipschitz_and_second_derivative_bounds_hold() {
    let mut rng = SmallRng::seed_from_u64(14);
    let mut tightest: f64 = 0.0;
    for _ in 0..20_000 {
        let g = goal(&mut rng);
        let angle = rng.random_range(0.0..4.0);
        let scale = rng.random_range(0.0..3.0);
        let centre = chart_vector(&mut rng, angle, scale);
        let radius = rng.random_range(0.0..1.0);
        let inside = |rng: &mut SmallRng| loop {
            let v = Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0));
            if v.norm() <= 1.0 {
                return centre + v * radius;
            }
        };
        let (y, z) = (inside(&mut rng), inside(&mut rng));
        let reach = translation_reach(&centre, radius);
        let l = position_lipschitz(reach);
        let m = position_second_derivative_bound(reach);
        let d = (z - y).norm();
        let (py, jy) = chart_position_and_jacobian(&g, &y);
        let pz = chart_position(&g, &z);
        assert!((pz - py).norm() <= l * d + 1e-14, "Lipschitz");
        let remainder = (pz - py - jy * (z - y)).norm();
        assert!(remainder <= 0.5 * m * d * d + 1e-13, "second order");
        let jn = jy.norm(); // Frobenius >= spectral; check the spectral one
        let spectral = jy.svd(false, false).singular_values[0];
        assert!(spectral <= position_lipschitz(se3::translation_part(&y).norm()));
        assert!(spectral <= jn + 1e-12);
        tightest = tightest.max(spectral / position_lipschitz(se3::translation_part(&y).norm()));
    }
    // The bound is not vacuous: some Jacobians come close to it.
    assert!(tightest > 0.9, "{tightest}");
}
