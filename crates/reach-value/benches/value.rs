//! V + grad V per evaluation: closed form and rollout, spiral DS (2-D), one ball obstacle; an
//! ordinary horizon (sigma = 0.5 1/s, T about 11 s) and a long one (sigma = 0.05 1/s, T about
//! 110 s, the case of the soundness sweep that a fixed grid got wrong).
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use ds_models::{SpiralDs, SpiralSettings};
use geometry::Ball;
use nalgebra::Vector2;
use reach_value::{
    ClosedFormSettings, ClosedFormValue, RolloutSettings, RolloutValue, ValueFunction,
};
use std::hint::black_box;

fn spiral() -> SpiralDs {
    spiral_with(0.5)
}

fn spiral_with(decay_rate: f64) -> SpiralDs {
    SpiralDs::new(SpiralSettings {
        decay_rate,
        angular_rate: 2.0,
        attractor: Vector2::zeros(),
    })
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

criterion_group!(benches, bench);
criterion_main!(benches);
