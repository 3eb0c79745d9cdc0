//! V + grad V per evaluation: closed form and rollout, spiral DS (2-D), one ball obstacle; an
//! ordinary horizon (sigma = 0.5 1/s, T about 11 s) and a long one (sigma = 0.05 1/s, T about
//! 110 s, the case of the soundness sweep that a fixed grid got wrong). And k = 5 balls on the
//! LPV-DS learned on LASA JShape (the scene of safety-qp's `lpvds_rollout_k5` tick): one shared
//! rollout (`RolloutValues::evaluate_into`) against five separate `RolloutValue`s.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use ds_models::{LpvDs, LpvDsParameters, SpiralDs, SpiralSettings};
use geometry::Ball;
use nalgebra::Vector2;
use reach_value::{
    ClosedFormSettings, ClosedFormValue, Horizon, HorizonRule, RolloutSettings, RolloutValue,
    RolloutValues, ValueFunction,
};
use std::hint::black_box;

fn spiral() -> SpiralDs {
    spiral_with(0.5)
}

fn spiral_with(decay_rate: f64) -> SpiralDs {
    SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(decay_rate)
            .with_angular_rate(2.0)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap()
}

/// Starts on both sides of {V = 0}.
fn states() -> Vec<Vector2<f64>> {
    (0..16)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 16.0;
            Vector2::new(2.5 * a.cos(), 2.5 * a.sin())
        })
        .collect()
}

/// The closed-form and rollout values of one spiral and ball, each evaluated at the states in
/// turn, as a criterion group.
fn group(c: &mut Criterion, name: &str, ds: &SpiralDs, ball: Ball<2>, xs: &[Vector2<f64>]) {
    let closed = ClosedFormValue::new(ds, ball, ClosedFormSettings::default()).unwrap();
    let rollout = RolloutValue::new(ds, ball, RolloutSettings::default()).unwrap();
    let values: [(&str, &dyn ValueFunction<2>); 2] = [
        ("closed_form_v_and_grad", &closed),
        ("rollout_v_and_grad", &rollout),
    ];
    let mut group = c.benchmark_group(name);
    for (id, value) in values {
        group.bench_function(id, |b| {
            let mut i = 0;
            b.iter(|| {
                i = (i + 1) % xs.len();
                black_box(value.evaluate(black_box(&xs[i])).unwrap())
            })
        });
    }
    group.finish();
}

fn bench(c: &mut Criterion) {
    let xs = states();
    let ball = Ball::new(Vector2::new(0.0, -1.0), 0.3).unwrap();
    let closed = ClosedFormValue::new(spiral(), ball, ClosedFormSettings::default()).unwrap();
    let unsafe_count = xs
        .iter()
        .filter(|x| closed.evaluate(x).unwrap().value < 0.0)
        .count();
    assert!(unsafe_count > 0 && unsafe_count < xs.len());
    group(c, "value_spiral", &spiral(), ball, &xs);

    // sigma = 0.05 1/s, omega = 2 rad/s, eta = 0.01: T(x) about 110 s; a 15 cm ball.
    let ball = Ball::new(Vector2::new(0.0, -1.0), 0.15).unwrap();
    let slow = spiral_with(0.05);
    let closed = ClosedFormValue::new(&slow, ball, ClosedFormSettings::default()).unwrap();
    assert!(closed.evaluate(&xs[0]).unwrap().horizon > 100.0);
    group(c, "value_spiral_100s_horizon", &slow, ball, &xs);
}

/// The scene of safety-qp's `lpvds_rollout_k5` bench: five 4 mm balls around the attractor of the
/// LPV-DS fixture, eta = 1 mm, 16 states; the shared rollout and five separate ones.
fn lpvds_k5(c: &mut Criterion) {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/models/lpvds_jshape.json"
    ))
    .unwrap();
    let lpv = LpvDs::new(serde_json::from_str::<LpvDsParameters<2>>(&text).unwrap()).unwrap();
    let settings = RolloutSettings::default().with_horizon(
        Horizon::default()
            .with_rule(HorizonRule::LyapunovLevel)
            .with_eta(1e-3),
    );
    let balls: Vec<_> = [
        (-0.012, -0.008),
        (0.01, -0.012),
        (0.02, 0.0),
        (-0.02, 0.01),
        (0.0, 0.02),
    ]
    .iter()
    .map(|&(x, y)| Ball::new(Vector2::new(x, y), 0.004).unwrap())
    .collect();
    let separate: Vec<_> = balls
        .iter()
        .map(|b| RolloutValue::new(&lpv, *b, settings).unwrap())
        .collect();
    let shared = RolloutValues::new(&lpv, balls.clone(), settings).unwrap();
    let xs: Vec<Vector2<f64>> = (0..16)
        .map(|k| {
            Vector2::new(
                0.018 + 0.003 * (k % 4) as f64,
                0.024 - 0.012 * (k / 4) as f64,
            )
        })
        .collect();
    // The shared evaluation is the separate ones, bit for bit (tests/it/shared.rs).
    let first = shared.evaluate(&xs[0]).unwrap();
    for (sample, value) in first.iter().zip(&separate) {
        assert_eq!(*sample, value.evaluate(&xs[0]).unwrap());
    }
    let mut group = c.benchmark_group("value_lpvds_k5");
    group.bench_function("shared_rollout", |b| {
        let mut i = 0;
        let mut samples = [first[0]; 5];
        b.iter(|| {
            i = (i + 1) % xs.len();
            shared
                .evaluate_into(black_box(&xs[i]), &mut samples)
                .unwrap();
            black_box(&samples);
        })
    });
    group.bench_function("separate_rollouts", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % xs.len();
            for value in &separate {
                black_box(value.evaluate(black_box(&xs[i])).unwrap());
            }
        })
    });
    group.finish();
}

criterion_group!(benches, bench, lpvds_k5);
criterion_main!(benches);
