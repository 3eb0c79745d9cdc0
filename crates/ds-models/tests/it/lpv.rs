//! The LPV-DS: Jacobian, posteriors, certificate, bad input, JSON round trip.

use ds_models::{DynamicalSystem, Error, LpvDs, LpvDsParameters};
use nalgebra::{Matrix2, Vector2};
use rand::{rngs::SmallRng, Rng, SeedableRng};

pub fn parameters() -> LpvDsParameters<2> {
    LpvDsParameters {
        priors: vec![0.4, 0.6],
        means: vec![Vector2::new(-0.05, 0.02), Vector2::new(0.03, -0.01)],
        covariances: vec![
            Matrix2::new(4e-4, 1e-4, 1e-4, 3e-4),
            Matrix2::new(2e-4, -5e-5, -5e-5, 5e-4),
        ],
        matrices: vec![
            Matrix2::new(-1.0, 2.0, -2.0, -1.0),
            Matrix2::new(-2.0, 0.5, 0.0, -1.0),
        ],
        attractor: Vector2::new(0.01, 0.0),
        lyapunov_matrix: Matrix2::identity(),
    }
}

#[test]
fn jacobian_and_posteriors_are_consistent() {
    let ds = LpvDs::new(parameters()).unwrap();
    let mut rng = SmallRng::seed_from_u64(71);
    let mut gamma = [0.0; 2];
    for _ in 0..500 {
        let x = Vector2::new(rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2));
        ds.posteriors(&x, &mut gamma).unwrap();
        assert!((gamma.iter().sum::<f64>() - 1.0).abs() < 1e-12 && gamma.iter().all(|g| *g >= 0.0));
        let e = x - ds.attractor();
        let direct =
            gamma[0] * (parameters().matrices[0] * e) + gamma[1] * (parameters().matrices[1] * e);
        assert!((ds.velocity(&x) - direct).norm() < 1e-14);
        let j = ds.jacobian(&x);
        let (v2, j2) = ds.velocity_and_jacobian(&x);
        assert!((v2 - ds.velocity(&x)).norm() < 1e-15 && (j2 - j).norm() < 1e-12);
        for i in 0..2 {
            let mut d = Vector2::zeros();
            d[i] = 1e-7;
            let col = (ds.velocity(&(x + d)) - ds.velocity(&(x - d))) / 2e-7;
            assert!(
                (col - j.column(i)).norm() < 1e-6 * (1.0 + j.norm()),
                "{x:?}"
            );
        }
    }
    // Far from the data the posteriors are still defined (log-sum-exp).
    assert!(ds
        .velocity(&Vector2::new(50.0, -80.0))
        .iter()
        .all(|v| v.is_finite()));
}

/// The LPV-DS learned on LASA JShape (fixtures/models/lpvds_jshape.json, 14 Gaussians).
fn jshape() -> LpvDs<2> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/models/lpvds_jshape.json"
    );
    LpvDs::new(serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()).unwrap()
}

/// On the 14-Gaussian JShape fixture, the one-pass f and J of `velocity_and_jacobian` agree with
/// the separate `velocity` and `jacobian` (two passes, J from g_k - sum gamma g), and J with
/// central differences: on and beyond the data, and far from it (out to 1e6 m, where one
/// component dominates and a J computed as sum w (A + A e g^T) / S - f (G / S)^T, uncentred,
/// loses A entirely).
#[test]
fn one_pass_velocity_and_jacobian_agree_on_the_jshape_fixture() {
    let ds = jshape();
    assert!(
        ds.components() >= 10,
        "the fixture has {} components",
        ds.components()
    );
    let mut rng = SmallRng::seed_from_u64(5);
    for k in 0..3000 {
        // The start box of the data, then ten times wider.
        let r = if k < 2000 { 0.03 } else { 0.3 };
        let x = Vector2::new(rng.random_range(-r..r), rng.random_range(-r..r));
        let (v, j) = (ds.velocity(&x), ds.jacobian(&x));
        let (v2, j2) = ds.velocity_and_jacobian(&x);
        assert!((v2 - v).norm() <= 1e-13 * (1.0 + v.norm()), "{x:?}");
        assert!(
            (j2 - j).norm() <= 1e-10 * (1.0 + j.norm()),
            "{x:?}: {j2} against {j}"
        );
        for i in 0..2 {
            let mut d = Vector2::zeros();
            d[i] = 1e-8;
            let col = (ds.velocity(&(x + d)) - ds.velocity(&(x - d))) / 2e-8;
            assert!(
                (col - j2.column(i)).norm() <= 1e-5 * (1.0 + j2.norm()),
                "{x:?}"
            );
        }
    }
    for radius in [1.0, 10.0, 1e3, 1e4, 1e6, 1e10] {
        for k in 0..200 {
            let a = k as f64 * std::f64::consts::TAU / 200.0;
            let x = Vector2::new(a.cos(), a.sin()) * radius;
            let j = ds.jacobian(&x);
            let (_, j2) = ds.velocity_and_jacobian(&x);
            assert!(
                (j2 - j).norm() <= 1e-10 * (1.0 + j.norm()),
                "{x:?}: {j2} against {j}"
            );
        }
    }
}

/// Far from the JShape data (|x| ~ 1e150) a component's quadratic form can overflow to inf - inf,
/// a NaN log-weight: every pass takes that component's weight as 0, so f, J, the one-pass f and
/// J and the posteriors stay finite and agree (a cold review's point; before, `jacobian` was
/// NaN at the last three points, where the NaN component is not the last one).
#[test]
fn a_nan_log_weight_far_from_the_data_counts_as_zero_weight_everywhere() {
    let ds = jshape();
    let k = ds.components();
    let mut gamma = vec![0.0; k];
    for x in [
        Vector2::new(2.312154313989697e150, 5.126082230122984e150),
        Vector2::new(1.3723857330795116e151, 8.502252490862112e150),
        Vector2::new(1.0607720342766406e151, 6.805188767393257e150),
        Vector2::new(-1.4783763561115487e151, -7.412661161586167e150),
    ] {
        let (v, j) = (ds.velocity(&x), ds.jacobian(&x));
        let (v2, j2) = ds.velocity_and_jacobian(&x);
        assert!(
            v.iter().chain(j.iter()).all(|c| c.is_finite()),
            "at {x:?}: {v} {j}"
        );
        assert!((v2 - v).norm() <= 1e-13 * v.norm(), "at {x:?}");
        assert!(
            (j2 - j).norm() <= 1e-10 * (1.0 + j.norm()),
            "at {x:?}: {j2} against {j}"
        );
        ds.posteriors(&x, &mut gamma).unwrap();
        assert!(
            gamma.iter().all(|g| g.is_finite() && *g >= 0.0),
            "at {x:?}: {gamma:?}"
        );
        assert!((gamma.iter().sum::<f64>() - 1.0).abs() < 1e-12, "at {x:?}");
    }
}

/// Two Gaussians 40.5 apart in log-weight everywhere on the line x = (t, t) (equal quadratic
/// forms there), where J has the closed form pi_1 A_1 + pi_2 A_2 + pi_1 pi_2 ((A_1 - A_2) x)
/// (g_1 - g_2)^T: the weak component's term grows like t^2 and is not negligible although its
/// weight is below e^-40 of the other's. `jacobian` keeps every component whose weight does not
/// underflow and matches the closed form (the two-pass form it replaced was off by 1e-8 relative
/// at t = 2^16, by a cold review's measurement); `velocity_and_jacobian` leaves the weak component
/// out (docs/math.md, "LPV-DS Jacobian") and is checked only where that is negligible.
#[test]
fn jacobian_keeps_a_weak_component_where_its_term_matters() {
    let a1 = Matrix2::new(-1.0, 2.0, -2.0, -1.0);
    let a2 = -Matrix2::identity();
    let p1 = (-40.5f64).exp();
    let (s1, s2) = (
        Matrix2::new(1.0, 0.0, 0.0, 4.0),
        Matrix2::new(4.0, 0.0, 0.0, 1.0),
    );
    let ds = LpvDs::new(LpvDsParameters {
        priors: vec![p1, 1.0 - p1],
        means: vec![Vector2::zeros(), Vector2::zeros()],
        covariances: vec![s1, s2],
        matrices: vec![a1, a2],
        attractor: Vector2::zeros(),
        lyapunov_matrix: Matrix2::identity(),
    })
    .unwrap();
    for t in [1.0, 4096.0, 16384.0, 65536.0, 262144.0] {
        let x = Vector2::new(t, t);
        let g1 = -(s1.try_inverse().unwrap() * x);
        let g2 = -(s2.try_inverse().unwrap() * x);
        let expected =
            p1 * a1 + (1.0 - p1) * a2 + p1 * (1.0 - p1) * ((a1 - a2) * x) * (g1 - g2).transpose();
        let j = ds.jacobian(&x);
        assert!(
            (j - expected).norm() <= 1e-11 * expected.norm(),
            "at t = {t}: {j} against {expected}"
        );
        if t == 1.0 {
            let (_, j2) = ds.velocity_and_jacobian(&x);
            assert!(
                (j2 - expected).norm() <= 1e-14 * expected.norm(),
                "at t = {t}"
            );
        }
    }
}

/// One component: J = A exactly, however far x is (also where (A e) g^T overflows), and along a
/// covariance of aspect 1e-12 the one-pass J keeps A to rounding.
#[test]
fn one_pass_jacobian_keeps_a_dominant_components_matrix() {
    let a = Matrix2::new(-1.1, 2.3, -2.3, -1.1);
    let single = |covariance: Matrix2<f64>| {
        LpvDs::new(LpvDsParameters {
            priors: vec![1.0],
            means: vec![Vector2::zeros()],
            covariances: vec![covariance],
            matrices: vec![a],
            attractor: Vector2::zeros(),
            lyapunov_matrix: Matrix2::identity(),
        })
        .unwrap()
    };
    let ds = single(Matrix2::identity());
    for x in [
        Vector2::new(1e8, 0.0),
        Vector2::new(1e154, 0.0),
        Vector2::new(-3e120, 7e119),
    ] {
        let (v, j) = ds.velocity_and_jacobian(&x);
        assert_eq!(j, a, "at {x:?}");
        assert_eq!(v, a * x, "at {x:?}");
    }
    let thin = single(Matrix2::new(1e-12, 0.0, 0.0, 1.0));
    for x in [
        Vector2::new(1.2345678e-3, 0.4321),
        Vector2::new(1.23e-2, -0.3),
    ] {
        let (_, j) = thin.velocity_and_jacobian(&x);
        assert!((j - a).norm() <= 1e-15 * a.norm(), "at {x:?}: {j}");
    }
}

#[test]
fn certificate_holds_at_the_certified_rate() {
    let ds = LpvDs::new(parameters()).unwrap();
    let c = ds.certificate();
    // alpha_L = min_k lambda_min(M_k) / lambda_max(P) with P = I: min(2, 3 - sqrt(1 + 0.25)) / 1.
    let expected = (3.0 - 1.25f64.sqrt()).min(2.0);
    assert!(
        (c.decay_rate() - expected).abs() < 1e-12,
        "{}",
        c.decay_rate()
    );
    let mut rng = SmallRng::seed_from_u64(72);
    let states: Vec<_> = (0..2000)
        .map(|_| Vector2::new(rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3)))
        .collect();
    c.check_samples(&ds, &states).unwrap();
}

#[test]
fn bad_parameters_are_rejected() {
    let mut p = parameters();
    p.matrices[1] = Matrix2::new(0.5, 0.0, 0.0, -1.0);
    assert!(matches!(
        LpvDs::new(p),
        Err(Error::CertificateViolated { .. })
    ));
    let mut p = parameters();
    p.priors.pop();
    assert!(matches!(LpvDs::new(p), Err(Error::ComponentCount { .. })));
    let mut p = parameters();
    p.priors = vec![0.5, 0.6];
    assert!(matches!(
        LpvDs::new(p),
        Err(Error::PriorsNotNormalised { .. })
    ));
    let mut p = parameters();
    p.covariances[0] = Matrix2::new(1e-4, 0.0, 0.0, -1e-4);
    assert!(matches!(
        LpvDs::new(p),
        Err(Error::NotPositiveDefinite { .. })
    ));
    let mut p = parameters();
    p.means[1].x = f64::NAN;
    assert!(matches!(LpvDs::new(p), Err(Error::NotFinite { .. })));
    let mut p = parameters();
    p.lyapunov_matrix = Matrix2::new(1.0, 0.0, 0.0, -1.0);
    assert!(matches!(
        LpvDs::new(p),
        Err(Error::NotPositiveDefinite { .. })
    ));
}

#[cfg(feature = "serde")]
#[test]
fn parameters_round_trip_through_json() {
    let p = parameters();
    let text = serde_json::to_string(&p).unwrap();
    assert!(
        text.contains("\"lyapunov_matrix\":[[1.0,0.0],[0.0,1.0]]"),
        "{text}"
    );
    let back: LpvDsParameters<2> = serde_json::from_str(&text).unwrap();
    assert_eq!(back, p);
    let wrong = text.replace("\"attractor\":[0.01,0.0]", "\"attractor\":[0.01]");
    assert!(serde_json::from_str::<LpvDsParameters<2>>(&wrong).is_err());
}
