//! V + grad V per evaluation: closed form and rollout, spiral DS (2-D), one ball obstacle.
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
    SpiralDs::new(SpiralSettings {
        decay_rate: 0.5,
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

fn bench(c: &mut Criterion) {
    let ball = Ball::new(Vector2::new(0.0, -1.0), 0.3).unwrap();
    let closed = ClosedFormValue::new(spiral(), ball, ClosedFormSettings::default()).unwrap();
    let rollout = RolloutValue::new(spiral(), ball, RolloutSettings::default()).unwrap();
    let xs = states();
    let unsafe_count = xs
        .iter()
        .filter(|x| closed.evaluate(x).unwrap().value < 0.0)
        .count();
    assert!(unsafe_count > 0 && unsafe_count < xs.len());
    let mut group = c.benchmark_group("value_spiral");
    group.bench_function("closed_form_v_and_grad", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % xs.len();
            black_box(closed.evaluate(black_box(&xs[i])).unwrap())
        })
    });
    group.bench_function("rollout_v_and_grad", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % xs.len();
            black_box(rollout.evaluate(black_box(&xs[i])).unwrap())
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
