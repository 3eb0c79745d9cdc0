//! The Neural ODE path (issue "Neural ODE"): NODE velocity and Jacobian, the learned V + grad V,
//! the exact rollout V through the NODE, and one filter tick of each kind on it. Uses the JShape
//! weights committed under fixtures/models/.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use ds_models::neural::{ValueNetwork, ValueNetworkParameters};
use ds_models::{DynamicalSystem, StableNode, StableNodeParameters};
use geometry::Ball;
use nalgebra::Vector2;
use reach_value::{
    Horizon, HorizonRule, LearnedValue, RolloutSettings, RolloutValue, ValueFunction,
};
use safety_qp::{
    InfeasiblePolicy, LastLayerFilter, LastLayerSettings, LyapunovSlackFilter,
    LyapunovSlackSettings, SafetyFilter, StackedFilter, StackedSettings,
};
use std::hint::black_box;

fn fixture<T: serde::de::DeserializeOwned>(name: &str) -> T {
    let path = format!(
        "{}/../../fixtures/models/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn stacked_settings() -> StackedSettings {
    StackedSettings::default()
        .with_value_gain(1.0)
        .with_safety_gain(1.0)
        .with_infeasible(InfeasiblePolicy::Priority)
}

/// States over the JShape map, some near the obstacle.
fn states() -> Vec<Vector2<f64>> {
    (0..16)
        .map(|k| {
            let t = k as f64 / 15.0;
            Vector2::new(-0.005 + 0.035 * t, 0.025 - 0.05 * (t * 2.0).sin().abs())
        })
        .collect()
}

/// A closure for `b.iter` that runs `f` on the states in turn.
fn cycle<'a>(xs: &'a [Vector2<f64>], f: impl Fn(&Vector2<f64>) + 'a) -> impl FnMut() + 'a {
    let mut i = 0;
    move || {
        i = (i + 1) % xs.len();
        f(black_box(&xs[i]))
    }
}

fn bench(c: &mut Criterion) {
    let ds = StableNode::<2>::new(fixture::<StableNodeParameters>("node_jshape.json")).unwrap();
    let learned = LearnedValue::new(
        ValueNetwork::new(fixture::<ValueNetworkParameters>("value_jshape.json")).unwrap(),
    );
    let ball = Ball::new(Vector2::new(0.009, -0.0195), 0.0025).unwrap();
    let xs = states();
    let mut g = c.benchmark_group("node");
    g.bench_function("velocity", |b| {
        b.iter(cycle(&xs, |x| {
            black_box(ds.velocity(x));
        }))
    });
    g.bench_function("velocity_and_jacobian", |b| {
        b.iter(cycle(&xs, |x| {
            black_box(ds.velocity_and_jacobian(x));
        }))
    });
    g.bench_function("learned_value_and_gradient", |b| {
        b.iter(cycle(&xs, |x| {
            black_box(learned.evaluate(x).unwrap());
        }))
    });
    let horizon = Horizon::default()
        .with_rule(HorizonRule::LyapunovLevel)
        .with_eta(1e-3);
    let tight =
        RolloutValue::new(&ds, ball, RolloutSettings::default().with_horizon(horizon)).unwrap();
    // The setting of reproduce-paper's exact V (targets and held-out grid).
    let figure = RolloutValue::new(
        &ds,
        ball,
        RolloutSettings::default()
            .with_horizon(horizon)
            .with_relative_tolerance(1e-6)
            .with_absolute_tolerance(1e-9)
            .with_samples_per_step(2),
    )
    .unwrap();
    g.sample_size(20);
    g.bench_function("exact_rollout_value_default", |b| {
        b.iter(cycle(&xs, |x| {
            black_box(tight.evaluate(x).unwrap());
        }))
    });
    g.bench_function("exact_rollout_value_rtol1e-6", |b| {
        b.iter(cycle(&xs, |x| {
            black_box(figure.evaluate(x).unwrap());
        }))
    });
    g.sample_size(100);
    let stacked = StackedFilter::new(&ds, &learned, ball, stacked_settings()).unwrap();
    let last_layer = LastLayerFilter::new(
        &ds,
        &learned,
        ball,
        LastLayerSettings::default()
            .with_value_gain(1.0)
            .with_infeasible(InfeasiblePolicy::Priority),
    )
    .unwrap();
    let slack = LyapunovSlackFilter::new(
        &ds,
        &learned,
        ball,
        LyapunovSlackSettings::default()
            .with_value_gain(1.0)
            .with_lyapunov_gain(ds.certificate().decay_rate())
            .with_slack_weight(10.0)
            .with_infeasible(InfeasiblePolicy::Priority),
    )
    .unwrap();
    let filters: [(&str, &dyn SafetyFilter<2>); 3] = [
        ("tick_stacked_learned_v", &stacked),
        ("tick_last_layer_learned_v", &last_layer),
        ("tick_lyapunov_slack_learned_v", &slack),
    ];
    for (name, filter) in filters {
        g.bench_function(name, |b| {
            b.iter(cycle(&xs, |x| {
                black_box(filter.filter(x).unwrap());
            }))
        });
    }
    let exact_stacked = StackedFilter::new(&ds, &figure, ball, stacked_settings()).unwrap();
    g.sample_size(20);
    g.bench_function("tick_stacked_exact_v_rtol1e-6", |b| {
        b.iter(cycle(&xs, |x| {
            black_box(exact_stacked.filter(x).unwrap());
        }))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
