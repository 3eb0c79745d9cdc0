//! The Rust side of the Python overhead benchmark (`benches/overhead.py`): V + grad V of the
//! closed-form value function on the spiral around a ball, per call and per batch of 10,000
//! states, on the same 100 x 100 grid of states as the Python script.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use ds_models::{SpiralDs, SpiralSettings};
use geometry::Ball;
use nalgebra::Vector2;
use reach_value::{ClosedFormSettings, ClosedFormValue, ValueFunction};
use std::hint::black_box;

/// The 10,000 states: a 100 x 100 grid over [-2, 2]^2 (numpy's linspace, row-major).
fn states() -> Vec<Vector2<f64>> {
    let axis: Vec<f64> = (0..100).map(|i| -2.0 + 4.0 * i as f64 / 99.0).collect();
    axis.iter()
        .flat_map(|&a| axis.iter().map(move |&b| Vector2::new(a, b)))
        .collect()
}

fn bench(c: &mut Criterion) {
    let ds = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.5)
            .with_angular_rate(2.0)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap();
    let ball = Ball::new(Vector2::new(0.0, -1.2), 0.4).unwrap();
    let value = ClosedFormValue::new(ds, ball, ClosedFormSettings::default()).unwrap();
    let xs = states();
    c.bench_function("rust_value_and_gradient_per_call", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % xs.len();
            black_box(value.evaluate(black_box(&xs[i])).ok())
        })
    });
    let mut group = c.benchmark_group("batch");
    group.sample_size(10);
    group.bench_function("rust_value_and_gradient_batch_10000", |b| {
        b.iter(|| {
            let mut out = Vec::with_capacity(xs.len() * 3);
            for x in &xs {
                match value.evaluate(x) {
                    Ok(s) => out.extend_from_slice(&[s.value, s.gradient.x, s.gradient.y]),
                    Err(_) => out.extend_from_slice(&[f64::NAN; 3]),
                }
            }
            black_box(out)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
