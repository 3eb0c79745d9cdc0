//! One tick of the default filter (`BarrierFilter`, one obstacle) on the SE(3) certificate
//! (issue 14): V + grad V of the exact closed form on a random LieFlow DS of 8 coupling layers of
//! 16 features, a 5 cm ball on the nominal end-effector path read through
//! `reach_value::ChartSafety`, and the projection, at N = 6 (the goal chart), at 16 states around
//! the nominal start.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector6;
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{ClosedFormSettings, ClosedFormValue};
use safety_qp::{BarrierFilter, BarrierSettings, FilterStatus, SafetyFilter};
use std::hint::black_box;

/// The scene of reach-value's SE(3) integration tests.
#[path = "../../reach-value/tests/it/se3_scene.rs"]
mod se3_scene;

fn bench(c: &mut Criterion) {
    let (ds, chart) = se3_scene::scene(1, 8, 16);
    let start = Vector6::from_column_slice(&se3_scene::START);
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
