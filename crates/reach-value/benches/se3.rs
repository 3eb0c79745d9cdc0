//! V + grad V per control tick of the SE(3) certificate (issue 14): a random LieFlow DS of 8
//! coupling layers of 16 features on the goal chart, a 5 cm ball on the nominal end-effector
//! path read through `ChartSafety`, the exact closed form (`ClosedFormValue`, default settings)
//! and the paper's softmin (`SoftminValue`, default 200 samples), at 16 states around the
//! nominal start (both signs of V). Also the LieFlow velocity, flow and window alone.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use ds_models::lieflow::{LieCouplingParameters, LieFlowDs, LieFlowParameters};
use ds_models::{DynamicalSystem, Flow};
use geometry::Ball;
use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector6};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{
    ChartSafety, ClosedFormSettings, ClosedFormValue, SoftminSettings, SoftminValue, ValueFunction,
};
use std::hint::black_box;

/// The weights of the integration tests' `lieflow_parameters`: random orthogonal mixing, small
/// weights, attractor at the goal.
fn parameters(seed: u64, layers: usize, features: usize) -> LieFlowParameters {
    let mut rng = SmallRng::seed_from_u64(seed);
    let layers = (0..layers)
        .map(|_| {
            let q = Matrix6::from_fn(|_, _| rng.random_range(-1.0..1.0))
                .qr()
                .q();
            LieCouplingParameters {
                mixing: (0..36).map(|k| q[(k / 6, k % 6)]).collect(),
                frequencies: (0..3 * features)
                    .map(|_| rng.random_range(-2.0..2.0))
                    .collect(),
                phases: (0..features)
                    .map(|_| rng.random_range(0.0..std::f64::consts::TAU))
                    .collect(),
                weights: (0..3 * features)
                    .map(|_| rng.random_range(-0.01..0.01))
                    .collect(),
                linear: (0..9).map(|_| rng.random_range(-0.05..0.05)).collect(),
            }
        })
        .collect();
    LieFlowParameters {
        attractor: vec![0.0; 6],
        scales: vec![0.2, 0.2, 0.2, 1.5, 1.5, 1.5],
        layers,
        rate: 1.0,
    }
}

fn bench(c: &mut Criterion) {
    let ds = LieFlowDs::new(parameters(1, 8, 16)).unwrap();
    let goal = Isometry3::from_parts(
        Translation3::new(0.5, 0.0, 0.3),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
    );
    let start = Vector6::new(0.3, 0.2, -0.1, 0.8, -0.5, 0.3);
    let p0 = se3::chart_position(&goal, &start);
    let centre = (0..=2000)
        .map(|k| se3::chart_position(&goal, &Flow::flow(&ds, &start, k as f64 * 0.005)))
        .find(|p| (p - p0).norm() >= 0.15)
        .unwrap();
    let chart = ChartSafety::new(goal, Ball::new(centre, 0.05).unwrap()).unwrap();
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
