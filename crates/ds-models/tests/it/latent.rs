//! The latent-space DS: psi and psi^-1 inverse, Jacobians against finite differences, the
//! certificate's inequalities, the Lipschitz bounds against sampled Jacobians, bad weights.

use ds_models::latent::{
    Bijection, BijectionParameters, CouplingParameters, LatentDs, LatentDsParameters,
    LatentDynamics,
};
use ds_models::{DynamicalSystem, Error};
use nalgebra::Vector2;
use rand::{rngs::SmallRng, Rng, SeedableRng};

/// A random bijection of 8 layers of 12 features, weights large enough to bend the plane
/// visibly (max |t'| of each layer about 1).
pub fn random_parameters(seed: u64) -> BijectionParameters {
    let mut rng = SmallRng::seed_from_u64(seed);
    let layers = (0..8)
        .map(|k| CouplingParameters {
            rotation: rng.random_range(0.0..std::f64::consts::TAU),
            updates: k % 2,
            frequencies: (0..12).map(|_| rng.random_range(-3.0..3.0)).collect(),
            phases: (0..12)
                .map(|_| rng.random_range(0.0..std::f64::consts::TAU))
                .collect(),
            weights: (0..12).map(|_| rng.random_range(-0.05..0.05)).collect(),
            slope: rng.random_range(-0.3..0.3),
        })
        .collect();
    BijectionParameters {
        attractor: vec![0.02, -0.01],
        scale: 0.1,
        layers,
        latent_scales: vec![3.0, 5.0],
    }
}

fn ds(dynamics: LatentDynamics) -> LatentDs {
    LatentDs::new(LatentDsParameters {
        bijection: random_parameters(4),
        dynamics,
    })
    .unwrap()
}

fn random_state(rng: &mut SmallRng) -> Vector2<f64> {
    Vector2::new(rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3))
}

#[test]
fn psi_and_its_inverse_agree_to_1e_10_on_10000_points() {
    let psi = Bijection::new(random_parameters(1)).unwrap();
    let mut rng = SmallRng::seed_from_u64(2);
    let (mut worst_x, mut worst_y) = (0.0f64, 0.0f64);
    for _ in 0..10_000 {
        let x = random_state(&mut rng);
        worst_x = worst_x.max((psi.inverse(&psi.forward(&x)) - x).norm());
        let y = Vector2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
        worst_y = worst_y.max((psi.forward(&psi.inverse(&y)) - y).norm());
    }
    assert!(worst_x < 1e-10 && worst_y < 1e-10, "{worst_x} {worst_y}");
    assert!(psi.forward(psi.attractor()).norm() < 1e-15);
}

#[test]
fn jacobians_match_central_differences() {
    let psi = Bijection::new(random_parameters(3)).unwrap();
    let ds = ds(LatentDynamics::UnitSpeed { core_radius: 0.0 });
    let exp = self::ds(LatentDynamics::Exponential { rate: 0.7 });
    let mut rng = SmallRng::seed_from_u64(5);
    let h = 1e-6;
    for _ in 0..500 {
        let x = random_state(&mut rng);
        let (_, j) = psi.forward_with_jacobian(&x);
        for m in [&ds, &exp] {
            let jf = m.jacobian(&x);
            for i in 0..2 {
                let mut e = Vector2::zeros();
                e[i] = h;
                let col = (psi.forward(&(x + e)) - psi.forward(&(x - e))) / (2.0 * h);
                assert!((col - j.column(i)).norm() < 1e-6 * (1.0 + j.norm()));
                let col = (m.velocity(&(x + e)) - m.velocity(&(x - e))) / (2.0 * h);
                assert!(
                    (col - jf.column(i)).norm() < 1e-5 * (1.0 + jf.norm()),
                    "{col} {jf}"
                );
            }
        }
        // det J_psi = D_0 D_1 / scale^2 (additive couplings are volume preserving).
        assert!((j.determinant() - 15.0 / 0.01).abs() < 1e-9 * 1500.0);
    }
}

#[test]
fn velocity_is_the_pulled_back_latent_flow_and_the_closed_form_flow_solves_it() {
    let cored = ds(LatentDynamics::UnitSpeed { core_radius: 0.4 });
    let mut rng = SmallRng::seed_from_u64(16);
    for _ in 0..200 {
        let x = random_state(&mut rng);
        let tau = rng.random_range(0.0..4.0);
        let d = (cored.flow(&x, tau + 1e-7) - cored.flow(&x, tau - 1e-7)) / 2e-7;
        let f = cored.velocity(&cored.flow(&x, tau));
        assert!((d - f).norm() < 1e-5 * (1.0 + f.norm()), "{d} {f}");
    }
    let states: Vec<_> = (0..500).map(|_| 0.01 * random_state(&mut rng)).collect();
    cored.certificate().check_samples(&cored, &states).unwrap();
    assert!(cored
        .jacobian(cored.attractor())
        .iter()
        .all(|v| v.is_finite()));
    let ds = ds(LatentDynamics::UnitSpeed { core_radius: 0.0 });
    let psi = ds.bijection();
    let mut rng = SmallRng::seed_from_u64(6);
    for _ in 0..200 {
        let x = random_state(&mut rng);
        let (y, j) = psi.forward_with_jacobian(&x);
        assert!((j * ds.velocity(&x) + y / y.norm()).norm() < 1e-10);
        // d/dtau of the closed-form task rollout is f there.
        let tau = rng.random_range(0.0..0.9) * y.norm();
        let d = (ds.flow(&x, tau + 1e-7) - ds.flow(&x, tau - 1e-7)) / 2e-7;
        let f = ds.velocity(&ds.flow(&x, tau));
        assert!((d - f).norm() < 1e-5 * (1.0 + f.norm()), "{d} {f}");
        // The unit-speed rollout reaches x* exactly at tau = ||psi(x)||.
        assert!((ds.flow(&x, y.norm()) - ds.attractor()).norm() < 1e-12);
    }
    assert_eq!(ds.velocity(ds.attractor()), Vector2::zeros());
    assert!(ds.jacobian(ds.attractor()).iter().all(|v| v.is_nan()));
}

#[test]
fn certificate_inequalities_hold() {
    for dynamics in [
        LatentDynamics::UnitSpeed { core_radius: 0.0 },
        LatentDynamics::Exponential { rate: 0.7 },
    ] {
        let ds = ds(dynamics);
        let c = ds.certificate();
        let mut rng = SmallRng::seed_from_u64(7);
        let states: Vec<_> = (0..2000).map(|_| random_state(&mut rng)).collect();
        c.check_samples(&ds, &states).unwrap();
        for x in &states {
            let e = x - ds.attractor();
            assert!(c.c1() * e.norm_squared() <= c.lyapunov(x) * (1.0 + 1e-12));
        }
        // The terminal level's sublevel set stays inside the eta-ball: sampled on rays.
        let eta = 0.01;
        let level = c.terminal_level(eta);
        for k in 0..360 {
            let d = Vector2::new((k as f64).to_radians().cos(), (k as f64).to_radians().sin());
            assert!(c.lyapunov(&(ds.attractor() + eta * d)) >= level);
        }
    }
}

#[test]
fn jacobian_bounds_hold_on_sampled_points() {
    let psi = Bijection::new(random_parameters(8)).unwrap();
    let mut rng = SmallRng::seed_from_u64(9);
    let global = psi.lipschitz();
    let global_inverse = psi.inverse_lipschitz();
    for _ in 0..200 {
        let c = random_state(&mut rng);
        let radius = rng.random_range(0.0..0.05);
        let bound = psi.jacobian_bound_on_ball(&c, radius);
        assert!(bound <= global * (1.0 + 1e-12), "{bound} {global}");
        for _ in 0..20 {
            let a = rng.random_range(0.0..std::f64::consts::TAU);
            let x = c + rng.random_range(0.0..=radius) * Vector2::new(a.cos(), a.sin());
            let (_, j) = psi.forward_with_jacobian(&x);
            let norm = j.singular_values().max();
            assert!(norm <= bound, "{norm} > {bound}");
            let inverse = j.try_inverse().unwrap().singular_values().max();
            assert!(inverse <= global_inverse);
        }
    }
}

#[test]
fn bad_weights_are_typed_errors() {
    let good = random_parameters(1);
    let with = |f: &dyn Fn(&mut BijectionParameters)| {
        let mut p = good.clone();
        f(&mut p);
        Bijection::new(p).map(|_| ())
    };
    assert!(matches!(
        with(&|p| p.layers[2].weights[3] = f64::NAN),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        with(&|p| p.scale = 0.0),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        with(&|p| p.latent_scales = vec![1.0]),
        Err(Error::LengthMismatch { .. })
    ));
    assert!(matches!(
        with(&|p| p.layers[0].phases.pop().map(|_| ()).unwrap_or(())),
        Err(Error::NetworkShape { .. })
    ));
    assert!(matches!(
        with(&|p| p.layers[0].updates = 2),
        Err(Error::NetworkShape { .. })
    ));
    assert!(matches!(
        with(&|p| p.attractor[1] = f64::INFINITY),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        LatentDs::new(LatentDsParameters {
            bijection: good.clone(),
            dynamics: LatentDynamics::Exponential { rate: -1.0 }
        }),
        Err(Error::NotPositive { .. })
    ));
    // A non-finite state gives NaN, never a finite velocity.
    let ds = ds(LatentDynamics::UnitSpeed { core_radius: 0.0 });
    assert!(ds
        .velocity(&Vector2::new(f64::NAN, 0.0))
        .iter()
        .all(|v| v.is_nan()));
}

#[test]
fn weights_round_trip_through_json_and_corrupt_json_is_an_error() {
    let p = LatentDsParameters {
        bijection: random_parameters(1),
        dynamics: LatentDynamics::UnitSpeed { core_radius: 0.0 },
    };
    let text = serde_json::to_string(&p).unwrap();
    let back: LatentDsParameters = serde_json::from_str(&text).unwrap();
    assert_eq!(back, p);
    assert!(serde_json::from_str::<LatentDsParameters>(&text[..text.len() / 2]).is_err());
    let wrong = text.replace("\"updates\":1", "\"updates\":\"one\"");
    assert!(serde_json::from_str::<LatentDsParameters>(&wrong).is_err());
}
