//! One tick of the default filter (`BarrierFilter`, one obstacle) on the SE(3) certificate
//! (issue 14): V + grad V of the exact closed form on a random LieFlow DS of 8 coupling layers of
//! 16 features, a 5 cm ball on the nominal end-effector path read through
//! `reach_value::ChartSafety`, and the projection, at N = 6 (the goal chart), at 16 states around
//! the nominal start.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use ds_models::lieflow::{LieCouplingParameters, LieFlowDs, LieFlowParameters};
use ds_models::Flow;
use geometry::Ball;
use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector6};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{ChartSafety, ClosedFormSettings, ClosedFormValue};
use safety_qp::{BarrierFilter, BarrierSettings, FilterStatus, SafetyFilter};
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
    let value = ClosedFormValue::new(ds, chart, ClosedFormSettings::default()).unwrap();
    let filter = BarrierFilter::new(vec![value], BarrierSettings::default()).unwrap();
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
    let corrected = states
        .iter()
        .filter(|x| filter.filter(x).unwrap().status != FilterStatus::Passthrough)
        .count();
    eprintln!("se3 filter bench: {corrected} of 16 ticks corrected");
    let mut i = 0;
    c.bench_function(
        "se3 LieFlow 8x16: V + grad V + BarrierFilter tick (N = 6)",
        |b| {
            b.iter(|| {
                i = (i + 1) % states.len();
                black_box(filter.filter(black_box(&states[i])).unwrap())
            })
        },
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
