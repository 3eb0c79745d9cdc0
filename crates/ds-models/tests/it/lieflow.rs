//! The SE(3) LieFlow DS: psi and psi^-1 inverse, Jacobians against finite differences, the
//! closed-form flow against an independent RK4 integration of the field, the certificate's
//! inequalities, the Lipschitz bounds against sampled Jacobians, bad weights.

use ds_models::lieflow::{LieBijection, LieCouplingParameters, LieFlowDs, LieFlowParameters};
use ds_models::{DynamicalSystem, Error};
use nalgebra::{Matrix6, Vector6};
use rand::{rngs::SmallRng, Rng, SeedableRng};

/// A random orthogonal 6 x 6 matrix (QR of a uniform random matrix), row-major.
fn random_orthogonal(rng: &mut SmallRng) -> Vec<f64> {
    let m = Matrix6::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let q = m.qr().q();
    (0..36).map(|k| q[(k / 6, k % 6)]).collect()
}

/// A random bijection of 6 layers of 10 features, weights large enough to bend R^6 visibly
/// (slope bound of each layer about 1).
pub fn random_parameters(seed: u64) -> LieFlowParameters {
    let mut rng = SmallRng::seed_from_u64(seed);
    let f = 10;
    let layers = (0..6)
        .map(|_| LieCouplingParameters {
            mixing: random_orthogonal(&mut rng),
            frequencies: (0..3 * f).map(|_| rng.random_range(-2.0..2.0)).collect(),
            phases: (0..f)
                .map(|_| rng.random_range(0.0..std::f64::consts::TAU))
                .collect(),
            weights: (0..3 * f).map(|_| rng.random_range(-0.04..0.04)).collect(),
            linear: (0..9).map(|_| rng.random_range(-0.2..0.2)).collect(),
        })
        .collect();
    LieFlowParameters {
        attractor: vec![0.01, -0.02, 0.0, 0.05, 0.0, -0.03],
        scales: vec![0.2, 0.2, 0.2, 1.5, 1.5, 1.5],
        layers,
        rate: 0.7,
    }
}

fn random_state(rng: &mut SmallRng) -> Vector6<f64> {
    Vector6::from_fn(|k, _| {
        if k < 3 {
            rng.random_range(-0.4..0.4)
        } else {
            rng.random_range(-2.0..2.0)
        }
    })
}

#[test]
fn psi_and_its_inverse_agree_to_1e_10_on_10000_points() {
    let psi = LieBijection::new(random_parameters(1)).unwrap();
    let mut rng = SmallRng::seed_from_u64(2);
    let (mut worst_x, mut worst_y) = (0.0f64, 0.0f64);
    for _ in 0..10_000 {
        let x = random_state(&mut rng);
        worst_x = worst_x.max((psi.inverse(&psi.forward(&x)) - x).norm());
        let y = Vector6::from_fn(|_, _| rng.random_range(-5.0..5.0));
        worst_y = worst_y.max((psi.forward(&psi.inverse(&y)) - y).norm());
    }
    assert!(worst_x < 1e-10 && worst_y < 1e-10, "{worst_x} {worst_y}");
    assert!(psi.forward(psi.attractor()).norm() < 1e-15);
    // The map is not close to the identity (the test would be weak otherwise).
    let x = Vector6::new(0.3, 0.1, -0.2, 1.0, -0.5, 0.2);
    let (_, j) = psi.forward_with_jacobian(&x);
    assert!((j - Matrix6::identity()).norm() > 0.5, "{j}");
}

#[test]
fn jacobians_match_central_differences() {
    let ds = LieFlowDs::new(random_parameters(3)).unwrap();
    let psi = ds.bijection();
    let mut rng = SmallRng::seed_from_u64(4);
    for _ in 0..200 {
        let x = random_state(&mut rng);
        let (y, j) = psi.forward_with_jacobian(&x);
        assert!((y - psi.forward(&x)).norm() < 1e-14);
        let (f, jf) = ds.velocity_and_jacobian(&x);
        assert!((f - ds.velocity(&x)).norm() < 1e-14);
        assert_eq!(jf, ds.jacobian(&x));
        for c in 0..6 {
            let mut e = Vector6::zeros();
            e[c] = 1e-6;
            let col = (psi.forward(&(x + e)) - psi.forward(&(x - e))) / 2e-6;
            assert!(
                (col - j.column(c)).norm() < 1e-6 * (1.0 + col.norm()),
                "J_psi col {c}"
            );
            let col = (ds.velocity(&(x + e)) - ds.velocity(&(x - e))) / 2e-6;
            assert!(
                (col - jf.column(c)).norm() < 1e-6 * (1.0 + col.norm()),
                "J_f col {c}"
            );
        }
        // The field is J_psi^-1 of the latent decay, computed independently by a dense solve.
        let expected = j.lu().solve(&(-ds.rate() * y)).unwrap();
        assert!((f - expected).norm() < 1e-10 * (1.0 + f.norm()));
    }
}

/// One RK4 step of the field.
fn rk4(ds: &LieFlowDs, x: &Vector6<f64>, h: f64) -> Vector6<f64> {
    let k1 = ds.velocity(x);
    let k2 = ds.velocity(&(x + 0.5 * h * k1));
    let k3 = ds.velocity(&(x + 0.5 * h * k2));
    let k4 = ds.velocity(&(x + h * k3));
    x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}

#[test]
fn closed_form_flow_matches_rk4_integration_of_the_field() {
    let ds = LieFlowDs::new(random_parameters(5)).unwrap();
    let mut rng = SmallRng::seed_from_u64(6);
    for _ in 0..10 {
        let x0 = random_state(&mut rng);
        let h = 1e-3;
        let mut x = x0;
        let mut worst = 0.0f64;
        for k in 1..=4000 {
            x = rk4(&ds, &x, h);
            if k % 250 == 0 {
                worst = worst.max((x - ds.flow(&x0, k as f64 * h)).norm());
            }
        }
        assert!(worst < 1e-8, "{worst}");
    }
    // It reaches the attractor, and phi_0 is the identity.
    let x0 = random_state(&mut rng);
    assert!((ds.flow(&x0, 0.0) - x0).norm() < 1e-12);
    assert!((ds.flow(&x0, 80.0) - ds.attractor()).norm() < 1e-12);
    assert!(ds.velocity(ds.attractor()).norm() < 1e-15);
}

#[test]
fn certificate_and_lipschitz_bounds_hold() {
    let ds = LieFlowDs::new(random_parameters(7)).unwrap();
    let c = ds.certificate();
    assert_eq!(c.decay_rate(), 2.0 * ds.rate());
    let psi = ds.bijection();
    let (l, l_inv) = (psi.lipschitz(), psi.inverse_lipschitz());
    let mut rng = SmallRng::seed_from_u64(8);
    let (mut max_j, mut max_ji) = (0.0f64, 0.0f64);
    for _ in 0..2000 {
        let x = random_state(&mut rng);
        let v = c.lyapunov(&x);
        let (v2, g) = c.lyapunov_and_gradient(&x);
        assert_eq!(v, v2);
        let f = ds.velocity(&x);
        // V_L_dot = grad V_L . f = -2 alpha V_L exactly (up to rounding).
        assert!(
            (g.dot(&f) + c.decay_rate() * v).abs() < 1e-9 * (1.0 + v),
            "{} {v}",
            g.dot(&f)
        );
        // c1 ||x - x*||^2 <= V_L.
        let e = x - ds.attractor();
        assert!(c.c1() * e.norm_squared() <= v * (1.0 + 1e-12));
        let (_, j) = psi.forward_with_jacobian(&x);
        let s = j.singular_values();
        max_j = max_j.max(s.max());
        max_ji = max_ji.max(1.0 / s.min());
    }
    assert!(
        max_j <= l && max_ji <= l_inv,
        "{max_j} <= {l}, {max_ji} <= {l_inv}"
    );
    // The bounds are not vacuous: within a factor 50 of what was sampled.
    assert!(
        l < 50.0 * max_j && l_inv < 50.0 * max_ji,
        "{l} {max_j} {l_inv} {max_ji}"
    );
    // V_L along the closed-form flow decays as e^{-2 alpha t}.
    let x = random_state(&mut rng);
    for t in [0.3, 1.0, 4.0] {
        let ratio = c.lyapunov(&ds.flow(&x, t)) / c.lyapunov(&x);
        assert!((ratio - (-c.decay_rate() * t).exp()).abs() < 1e-10);
    }
}

#[test]
fn bad_weights_are_typed_errors() {
    let good = random_parameters(9);
    LieFlowDs::new(good.clone()).unwrap();
    let with = |edit: &dyn Fn(&mut LieFlowParameters)| {
        let mut p = good.clone();
        edit(&mut p);
        LieFlowDs::new(p)
    };
    assert!(matches!(
        with(&|p| {
            p.attractor.pop();
        }),
        Err(Error::LengthMismatch {
            expected: 6,
            found: 5,
            ..
        })
    ));
    assert!(matches!(
        with(&|p| p.scales.push(1.0)),
        Err(Error::LengthMismatch {
            expected: 6,
            found: 7,
            ..
        })
    ));
    assert!(matches!(
        with(&|p| p.scales[2] = 0.0),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        with(&|p| p.scales[4] = -1.0),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        with(&|p| p.rate = 0.0),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        with(&|p| p.rate = f64::NAN),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        with(&|p| p.attractor[0] = f64::INFINITY),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        with(&|p| p.layers[1].weights[3] = f64::NAN),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        with(&|p| p.layers[0].linear[8] = f64::INFINITY),
        Err(Error::NotFinite { .. })
    ));
    // Shapes: a missing phase, a short mixing, weights of the wrong count.
    type Edit = fn(&mut LieFlowParameters);
    let edits: [Edit; 6] = [
        |p| {
            p.layers[2].phases.pop();
        },
        |p| p.layers[0].mixing.truncate(35),
        |p| p.layers[3].weights.push(0.0),
        |p| p.layers[3].linear.push(0.0),
        |p| p.layers = vec![p.layers[0].clone(); 33],
        |p| {
            p.layers[0].phases = vec![0.0; 65];
            p.layers[0].frequencies = vec![0.0; 195];
            p.layers[0].weights = vec![0.0; 195];
        },
    ];
    for edit in edits {
        assert!(matches!(with(&edit), Err(Error::NetworkShape { .. })));
    }
    // A mixing that is not orthogonal (scaled by 1 + 1e-9, or a shear).
    assert!(matches!(
        with(&|p| p.layers[1].mixing.iter_mut().for_each(|q| *q *= 1.0 + 1e-9)),
        Err(Error::NetworkShape { .. })
    ));
    assert!(matches!(
        with(&|p| p.layers[1].mixing[1] += 0.1),
        Err(Error::NetworkShape { .. })
    ));
    // Weights so large that the Lipschitz bound overflows.
    assert!(matches!(
        with(&|p| p.layers.iter_mut().for_each(|l| l.linear[0] = 1e300)),
        Err(Error::NotFinite { .. })
    ));
    // An empty chain is the identity up to S: allowed.
    let ds = with(&|p| p.layers.clear()).unwrap();
    let x = Vector6::new(0.1, 0.2, 0.3, 0.4, 0.5, 0.6);
    assert!((ds.velocity(&x) + 0.7 * (x - ds.attractor())).norm() < 1e-15);
    // A non-finite state gives NaN, not a panic.
    assert!(ds
        .velocity(&Vector6::repeat(f64::NAN))
        .iter()
        .all(|v| v.is_nan()));
}

#[test]
fn weights_round_trip_through_json_and_corrupt_json_is_an_error() {
    let p = random_parameters(10);
    let text = serde_json::to_string(&p).unwrap();
    let back: LieFlowParameters = serde_json::from_str(&text).unwrap();
    assert_eq!(back, p);
    let (a, b) = (LieFlowDs::new(p).unwrap(), LieFlowDs::new(back).unwrap());
    let x = Vector6::new(0.1, -0.1, 0.05, 0.2, -0.3, 0.4);
    assert_eq!(a.velocity(&x), b.velocity(&x));
    assert!(serde_json::from_str::<LieFlowParameters>(&text[..text.len() / 2]).is_err());
    assert!(
        serde_json::from_str::<LieFlowParameters>(&text.replace("\"rate\"", "\"rat\"")).is_err()
    );
}
