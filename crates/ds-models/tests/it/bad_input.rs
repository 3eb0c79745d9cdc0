//! Bad input and extreme states in ds-models: each reproduced case kept, the flow window bounds
//! the minimum search relies on checked against the flow, and the certified terminal level of a
//! learned V_L checked against a dense search (docs/math.md, "Minimum search", "Terminal level of
//! a learned V_L", "Non-finite values").

use crate::lpv::parameters;
use ds_models::neural::Dual;
use ds_models::{
    matrix_exponential, DynamicalSystem, Error, Flow, LinearDs, LpvDs, SpiralDs, SpiralSettings,
    StabilityCertificate, StableNode, StableNodeParameters,
};
use nalgebra::{Matrix2, Matrix3, SMatrix, Vector2, Vector3};
use proptest::prelude::*;
use rand::{rngs::SmallRng, Rng, SeedableRng};

fn fixture<T: serde::de::DeserializeOwned>(name: &str) -> T {
    let path = format!(
        "{}/../../fixtures/models/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn every_reproduced_case_now_holds() {
    // Dual::variable(k >= N) panicked on the tangent index.
    assert!(Dual::<2>::variable(1.0, 2).is_none());
    assert_eq!(Dual::<2>::variable(1.5, 1).unwrap().tangent, [0.0, 1.0]);
    let v = Dual::<3>::variables(&[1.0, 2.0, 3.0]);
    assert!(v.iter().enumerate().all(|(k, d)| d.value == k as f64 + 1.0
        && d.tangent
            .iter()
            .enumerate()
            .all(|(j, t)| *t == f64::from(u8::from(j == k)))));

    // matrix_exponential of an infinite norm ran u32::MAX squarings (LinearDs::flow(x, inf)
    // took 16 s); a non-finite matrix is NaN at once.
    for m in [
        Matrix2::from_element(f64::INFINITY),
        Matrix2::new(f64::NAN, 0.0, 0.0, 1.0),
    ] {
        assert!(matrix_exponential(&m).iter().all(|v| v.is_nan()));
    }
    let ds = LinearDs::new(-Matrix2::identity(), Vector2::zeros()).unwrap();
    assert!(ds
        .flow(&Vector2::new(1.0, 0.0), f64::INFINITY)
        .iter()
        .all(|v| v.is_nan()));
    // The largest finite argument needs about 1030 squarings and stays finite or infinite.
    let big = matrix_exponential(&Matrix2::new(-1e300, 0.0, 0.0, -1e300));
    assert!(big.iter().all(|v| !v.is_nan()));

    // Negative priors were reported as "must be positive, found 1" (the sum).
    let mut p = parameters();
    p.priors = vec![1.5, -0.5];
    assert_eq!(
        LpvDs::new(p).unwrap_err(),
        Error::NotPositive {
            what: "GMM prior",
            value: -0.5
        }
    );
    let mut p = parameters();
    p.priors = vec![0.3, 0.3];
    assert!(matches!(
        LpvDs::new(p),
        Err(Error::PriorsNotNormalised { sum }) if (sum - 0.6).abs() < 1e-15
    ));
    let mut p = parameters();
    p.priors = vec![f64::NAN, 1.0];
    assert!(matches!(
        LpvDs::new(p),
        Err(Error::NotFinite { what: "GMM prior" })
    ));

    // LpvDs::posteriors accepted an output slice of the wrong length.
    let lpv = LpvDs::new(parameters()).unwrap();
    let x = Vector2::new(0.01, 0.02);
    for len in [0, 1, 3] {
        let mut out = vec![0.0; len];
        assert_eq!(
            lpv.posteriors(&x, &mut out),
            Err(Error::LengthMismatch {
                what: "posterior output slice",
                expected: 2,
                found: len
            })
        );
    }
    // LPV-DS velocity at 1e155 was NaN (every Gaussian underflowed): now the dominant component.
    let far = Vector2::new(1e155, -3e154);
    let f = lpv.velocity(&far);
    let j = lpv.jacobian(&far);
    let (f2, j2) = lpv.velocity_and_jacobian(&far);
    assert!(f.iter().all(|v| v.is_finite()) && j.iter().all(|v| v.is_finite()));
    assert_eq!((f, j), (f2, j2));
    let mut gamma = [0.0; 2];
    lpv.posteriors(&far, &mut gamma).unwrap();
    assert_eq!(gamma.iter().sum::<f64>(), 1.0);
    let dominant = gamma.iter().position(|g| *g == 1.0).unwrap();
    assert_eq!(
        f,
        parameters().matrices[dominant] * (far - parameters().attractor)
    );
    // NaN in, NaN out.
    assert!(lpv
        .velocity(&Vector2::new(f64::NAN, 0.0))
        .iter()
        .all(|v| v.is_nan()));

    // A non-normal A whose Lyapunov solution overflows was called "unstable, real part -1".
    let sheared = Matrix2::new(-1.0, 1e200, 0.0, -1.0);
    match LinearDs::new(sheared, Vector2::zeros()) {
        Err(Error::IllConditionedLyapunov { max_real_part, .. }) => {
            assert!(max_real_part < 0.0)
        }
        other => panic!("{other:?}"),
    }
    // An unstable A is still called unstable.
    assert!(matches!(
        LinearDs::new(Matrix2::new(0.5, 0.0, 0.0, -1.0), Vector2::zeros()),
        Err(Error::UnstableSystem { .. })
    ));
}

/// Over [0, w] the flow from y stays within the window's bounds (sampled finely).
fn window_holds<const N: usize>(ds: &dyn Flow<N>, y: &nalgebra::SVector<f64, N>, w: f64) {
    let b = ds.window(y, w);
    for k in 0..=200 {
        let s = w * k as f64 / 200.0;
        let z = ds.flow(y, s);
        let f = ds.velocity(&z);
        let acc = ds.jacobian(&z) * f;
        assert!(
            (z - y).norm() <= b.radius * (1.0 + 1e-12) + 1e-15,
            "radius at s = {s}"
        );
        assert!(
            f.norm() <= b.speed * (1.0 + 1e-12) + 1e-15,
            "speed at s = {s}"
        );
        assert!(
            acc.norm() <= b.acceleration * (1.0 + 1e-12) + 1e-15,
            "acceleration at s = {s}"
        );
    }
}

#[test]
fn flow_windows_bound_the_flow() {
    let mut rng = SmallRng::seed_from_u64(8);
    let spiral = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.05)
            .with_angular_rate(5.0)
            .with_attractor(Vector2::new(0.3, -0.2)),
    )
    .unwrap();
    let skewed = LinearDs::new(
        Matrix2::new(5.5, 3.8, -9.5, -6.3), // eigenvalues about -0.4 +- 0.8 i, ||A|| about 14
        Vector2::zeros(),
    )
    .unwrap();
    let three = LinearDs::new(
        Matrix3::new(-0.4, 2.0, 0.5, -2.0, -0.4, 0.0, 0.3, 0.0, -1.0),
        Vector3::zeros(),
    )
    .unwrap();
    for _ in 0..50 {
        let y = Vector2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
        let w = 10f64.powf(rng.random_range(-3.0..0.5));
        window_holds(&spiral, &y, w);
        window_holds(&skewed, &y, w);
        let y3 = Vector3::new(
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
        );
        window_holds(&three, &y3, w);
    }
    // The time scale is positive and finite.
    assert!(spiral.time_scale() > 0.0 && skewed.time_scale() > 0.0 && three.time_scale() > 0.0);
    // The non-normal bound uses ||A^2 e||, far below ||A||^2 ||e||.
    let y = Vector2::new(1.0, -1.5);
    let norm = skewed.system_matrix().norm();
    assert!(skewed.window(&y, 0.05).acceleration < 0.2 * norm * norm * y.norm());
}

#[test]
fn the_learned_terminal_level_is_a_lower_bound_of_the_sphere_minimum() {
    let node = StableNode::new(fixture::<StableNodeParameters>("node_jshape.json")).unwrap();
    let c = node.certificate();
    for eta in [1e-4, 1e-3, 5e-3] {
        let level = c.terminal_level(eta);
        // A dense search (36,000 points of the circle) from above.
        let dense = (0..36_000)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / 36_000.0;
                c.lyapunov(&(node.attractor() + eta * Vector2::new(t.cos(), t.sin())))
            })
            .fold(f64::INFINITY, f64::min);
        assert!(
            level <= dense,
            "eta {eta}: level {level} above the minimum {dense}"
        );
        assert!(level >= c.c1() * eta * eta * (1.0 - 1e-9));
        // Not needlessly loose: within 2% of the dense minimum.
        assert!(level >= 0.98 * dense, "eta {eta}: {level} vs {dense}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn velocities_are_finite_or_nan_never_a_panic(
        a in prop_oneof![-3.0..3.0f64, Just(1e300), Just(-1e155), Just(f64::NAN), Just(f64::INFINITY)],
        b in prop_oneof![-3.0..3.0f64, Just(1e-300), Just(1e200), Just(f64::NEG_INFINITY)],
    ) {
        let x = Vector2::new(a, b);
        let finite_in = a.is_finite() && b.is_finite();
        let lpv = LpvDs::new(parameters()).unwrap();
        let node = StableNode::new(fixture::<StableNodeParameters>("node_jshape.json")).unwrap();
        let spiral = SpiralDs::new(SpiralSettings::default().with_decay_rate(0.5).with_angular_rate(2.0).with_attractor(Vector2::zeros()))
        .unwrap();
        let systems: [&dyn DynamicalSystem<2>; 3] = [&lpv, &node, &spiral];
        for ds in systems {
            let (f, j): (Vector2<f64>, SMatrix<f64, 2, 2>) = ds.velocity_and_jacobian(&x);
            if !finite_in {
                prop_assert!(f.iter().any(|v| !v.is_finite()), "{:?}", f);
            }
            let _ = j;
        }
        // The LPV-DS answers a finite velocity at every finite state.
        if finite_in {
            prop_assert!(lpv.velocity(&x).iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn certificates_reject_what_is_not_finite(p in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), -1.0..0.0f64]) {
        let r = StabilityCertificate::new(Vector2::zeros(), Matrix2::identity() * p, 1.0);
        prop_assert!(r.is_err());
        let r = StabilityCertificate::new(Vector2::zeros(), Matrix2::identity(), p);
        prop_assert!(r.is_err());
    }
}
