//! V + grad V per control tick for the latent-space DS learned on LASA JShape
//! (`fixtures/models/latent_jshape.json`, 10 coupling layers of 16 features): psi(x) with its
//! Jacobian, the closed-form latent value and J_psi^T grad V, at 16 states on the J (both signs
//! of V). Also psi alone and the latent closed form alone.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use ds_models::{LatentDs, LatentDsParameters};
use geometry::Ball;
use nalgebra::Vector2;
use reach_value::{LatentObstacleSettings, LatentValue, ValueFunction};
use std::hint::black_box;

fn model() -> LatentDs {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/models/latent_jshape.json"
    ))
    .unwrap();
    let parameters: LatentDsParameters = serde_json::from_str(&text).unwrap();
    LatentDs::new(parameters).unwrap()
}

fn bench(c: &mut Criterion) {
    let ds = model();
    // The obstacle of Fig. main (c)-(e).
    let ball = Ball::new(Vector2::new(0.009, -0.0195), 0.0025).unwrap();
    let value = LatentValue::new(ds.clone(), ball, &LatentObstacleSettings::default()).unwrap();
    let states: Vec<Vector2<f64>> = (0..16)
        .map(|k| {
            let t = k as f64 / 15.0;
            Vector2::new(0.03 * (1.0 - t) - 0.005 * t, 0.025 - 0.045 * t)
        })
        .collect();
    let mut i = 0;
    c.bench_function("latent V + grad V (psi, J_psi, closed form)", |b| {
        b.iter(|| {
            i = (i + 1) % states.len();
            black_box(value.evaluate(black_box(&states[i])).unwrap())
        })
    });
    let psi = ds.bijection();
    c.bench_function("latent psi + J_psi", |b| {
        b.iter(|| {
            i = (i + 1) % states.len();
            black_box(psi.forward_with_jacobian(black_box(&states[i])))
        })
    });
    let circle = value.certificate().circle;
    let y = psi.forward(&states[3]);
    c.bench_function("latent closed form V(y) + grad", |b| {
        b.iter(|| black_box(circle.value(black_box(&y))))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
