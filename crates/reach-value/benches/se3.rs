//! V + grad V per control tick of the SE(3) certificate (issue 14): a random LieFlow DS of 8
//! coupling layers of 16 features on the goal chart, a 5 cm ball on the nominal end-effector
//! path read through `ChartSafety`, the exact closed form (`ClosedFormValue`, default settings)
//! and the paper's softmin (`SoftminValue`, default 200 samples), at 16 states around the
//! nominal start (both signs of V). Also the LieFlow velocity, flow and window alone.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use ds_models::{DynamicalSystem, Flow};
use nalgebra::Vector6;
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{
    ClosedFormSettings, ClosedFormValue, SoftminSettings, SoftminValue, ValueFunction,
};
use std::hint::black_box;

/// The scene of reach-value's SE(3) integration tests.
#[path = "../tests/it/se3_scene.rs"]
mod se3_scene;

fn bench(c: &mut Criterion) {
    let (ds, chart) = se3_scene::scene(1, 8, 16);
    let start = Vector6::from_column_slice(&se3_scene::START);
    let exact = ClosedFormValue::new(&ds, &chart, ClosedFormSettings::default()).unwrap();
    let soft = SoftminValue::new(&ds, &chart, SoftminSettings::default()).unwrap();
    let mut rng = SmallRng::seed_from_u64(2);
    let states: Vec<Vector6<f64>> = (0..16)
        .map(|_| {
            start
                + Vector6::from_fn(|k, _| {
                    if k < 3 {
                        rng.random_range(-0.1..0.1)
                    } else {
                        rng.random_range(-0.3..0.3)
                    }
                })
        })
        .collect();
    let unsafe_count = states
        .iter()
        .filter(|x| exact.evaluate(x).unwrap().value < 0.0)
        .count();
    eprintln!("se3 bench: {unsafe_count} of 16 states unsafe");
    let mut i = 0;
    c.bench_function(
        "se3 LieFlow 8x16: exact V + grad V (ClosedFormValue)",
        |b| {
            b.iter(|| {
                i = (i + 1) % states.len();
                black_box(exact.evaluate(black_box(&states[i])).unwrap())
            })
        },
    );
    c.bench_function("se3 LieFlow 8x16: softmin V + grad V (200 samples)", |b| {
        b.iter(|| {
            i = (i + 1) % states.len();
            black_box(soft.evaluate(black_box(&states[i])).unwrap())
        })
    });
    c.bench_function("se3 LieFlow 8x16: velocity f", |b| {
        b.iter(|| black_box(ds.velocity(black_box(&start))))
    });
    c.bench_function("se3 LieFlow 8x16: flow", |b| {
        b.iter(|| black_box(Flow::flow(&ds, black_box(&start), 0.7)))
    });
    c.bench_function("se3 LieFlow 8x16: window", |b| {
        b.iter(|| black_box(ds.window(black_box(&start), 0.1)))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
