//! The value function through the trained JShape Neural ODE, whose certificate is a learned ICNN
//! V_L: the horizon from the terminal level l = min V_L on the eta-sphere, the rollout V against
//! an independent RK4 minimum, and the learned value network's interface.

use crate::common::reference_minimum;
use ds_models::neural::{ValueNetwork, ValueNetworkParameters};
use ds_models::{DynamicalSystem, StableNode, StableNodeParameters};
use geometry::{Ball, SafetyFunction};
use nalgebra::Vector2;
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{
    Error, Horizon, HorizonRule, LearnedValue, MinimiserKind, RolloutSettings, RolloutValue,
    ValueFunction,
};

fn fixture<T: serde::de::DeserializeOwned>(name: &str) -> T {
    let path = format!(
        "{}/../../fixtures/models/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn node() -> StableNode<2> {
    StableNode::new(fixture::<StableNodeParameters>("node_jshape.json")).unwrap()
}

fn ball() -> Ball<2> {
    Ball::new(Vector2::new(0.009, -0.0195), 0.0025).unwrap()
}

fn rk4(ds: &StableNode<2>, x: Vector2<f64>, t: f64, dt: f64) -> Vector2<f64> {
    let n = (t / dt).ceil() as usize;
    let h = t / n as f64;
    let mut y = x;
    for _ in 0..n {
        let k1 = ds.velocity(&y);
        let k2 = ds.velocity(&(y + 0.5 * h * k1));
        let k3 = ds.velocity(&(y + 0.5 * h * k2));
        let k4 = ds.velocity(&(y + h * k3));
        y += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    y
}

const ETA: f64 = 1e-3;

fn settings() -> RolloutSettings {
    RolloutSettings::default().with_horizon(
        Horizon::default()
            .with_rule(HorizonRule::LyapunovLevel)
            .with_eta(ETA),
    )
}

#[test]
fn learned_horizon_ends_in_the_eta_ball_and_is_time_consistent() {
    let ds = node();
    let bound = settings().horizon.bind(ds.certificate()).unwrap();
    let mut rng = SmallRng::seed_from_u64(3);
    for _ in 0..8 {
        let x = Vector2::new(
            rng.random_range(-0.01..0.035),
            rng.random_range(-0.03..0.03),
        );
        let t = bound.time(ds.certificate(), &x);
        assert!(t.time > 0.0);
        let end = rk4(&ds, x, t.time, 5e-3);
        assert!(
            (end - ds.attractor()).norm() <= ETA,
            "{} > eta",
            (end - ds.attractor()).norm()
        );
        // T(phi_s x) <= T(x) - s.
        let s = 0.5;
        let later = bound.time(ds.certificate(), &rk4(&ds, x, s, 1e-3));
        assert!(later.time <= t.time - s + 1e-9, "{} {}", later.time, t.time);
    }
    // The paper's rule needs c2, which a learned V_L lacks.
    let paper = Horizon::default()
        .with_rule(HorizonRule::PaperTfin)
        .with_eta(ETA);
    assert!(matches!(
        paper.bind(ds.certificate()),
        Err(Error::HorizonNeedsQuadratic)
    ));
    assert!(matches!(
        RolloutValue::new(&ds, ball(), settings().with_horizon(paper)),
        Err(Error::HorizonNeedsQuadratic)
    ));
}

#[test]
fn rollout_value_through_the_node_matches_an_independent_rk4_minimum() {
    let ds = node();
    let b = ball();
    let value = RolloutValue::new(&ds, b, settings()).unwrap();
    let cap = b.lower_bound_on_ball(ds.attractor(), ETA);
    let bound = settings().horizon.bind(ds.certificate()).unwrap();
    let starts = [
        Vector2::new(0.022, 0.026),
        Vector2::new(0.026, 0.027),
        Vector2::new(0.015, -0.016),
        Vector2::new(0.02, -0.025),
        Vector2::new(-0.005, 0.01),
    ];
    let mut unsafe_count = 0;
    for x in starts {
        let v = value.evaluate(&x).unwrap();
        let t = bound.time(ds.certificate(), &x).time;
        let reference = reference_minimum(&ds, &b, &x, t).min(cap);
        assert!(
            (v.value - reference).abs() < 1e-7,
            "{} vs {reference} at {x}",
            v.value
        );
        unsafe_count += usize::from(v.value < 0.0);
        // The gradient agrees with central differences where the minimum is interior.
        if v.minimiser.kind == MinimiserKind::Interior && !v.minimiser.tie {
            for k in 0..2 {
                let mut e = Vector2::zeros();
                e[k] = 1e-7;
                let fd = (value.evaluate(&(x + e)).unwrap().value
                    - value.evaluate(&(x - e)).unwrap().value)
                    / 2e-7;
                assert!((fd - v.gradient[k]).abs() < 1e-4 * (1.0 + v.gradient.norm()));
            }
        }
    }
    assert!(unsafe_count >= 1);
}

#[test]
fn learned_value_reports_the_network_and_no_minimiser() {
    let network =
        ValueNetwork::<2>::new(fixture::<ValueNetworkParameters>("value_jshape.json")).unwrap();
    let learned = LearnedValue::new(network.clone());
    let x = Vector2::new(0.01, -0.01);
    let v = learned.evaluate(&x).unwrap();
    assert_eq!((v.value, v.gradient), network.value_and_gradient(&x));
    assert_eq!(v.minimiser.kind, MinimiserKind::Learned);
    assert!(v.minimiser.time.is_nan());
    assert!(matches!(
        learned.evaluate(&Vector2::new(f64::NAN, 0.0)),
        Err(Error::NotFinite { .. })
    ));
}
