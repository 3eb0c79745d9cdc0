//! One tick of the default filter (`BarrierFilter`, one obstacle) on the SE(3) certificate
//! (issue 14): V + grad V of the exact closed form on a random LieFlow DS of 8 coupling layers of
//! 16 features, a 5 cm ball on the nominal end-effector path read through
//! `reach_value::ChartSafety`, and the projection, at N = 6 (the goal chart), at 16 states around
//! the nominal start. Also the same tick on the committed CLFD skills (`fixtures/models/
//! lieflow_<skill>.json`, the weights of Table II): the nominal rollout from a chart state 25 cm
//! and 0.58 rad from the goal, a 5 cm ball 10 cm along it, 32 ticks at the rollout's points
//! every 0.1 s (before, at and past the ball).
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use ds_models::Flow;
use geometry::Ball;
use nalgebra::Vector6;
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{ChartSafety, ClosedFormSettings, ClosedFormValue, ValueFunction};
use safety_qp::{BarrierFilter, BarrierSettings, FilterStatus, SafetyFilter};
use std::hint::black_box;

/// One filter tick per state of the nominal rollout past a ball on the trained skill.
fn trained(c: &mut Criterion, name: &str) {
    let (ds, goal) = se3_scene::trained_skill(name);
    let start = Vector6::new(0.2, -0.1, 0.12, 0.4, -0.3, 0.3);
    let at = |x: &Vector6<f64>| se3::chart_position(&goal, x);
    let p0 = at(&start);
    let centre = (0..=4000)
        .map(|k| at(&Flow::flow(&ds, &start, k as f64 * 0.01)))
        .find(|p| (p - p0).norm() >= 0.1)
        .unwrap();
    let chart = ChartSafety::new(goal, Ball::new(centre, 0.05).unwrap()).unwrap();
    let value = ClosedFormValue::new(&ds, chart, ClosedFormSettings::default()).unwrap();
    let states: Vec<Vector6<f64>> = (0..32)
        .map(|k| Flow::flow(&ds, &start, 0.1 * k as f64))
        .collect();
    let unsafe_count = states
        .iter()
        .filter(|x| value.evaluate(x).unwrap().value < 0.0)
        .count();
    let filter = BarrierFilter::new(vec![value], BarrierSettings::default()).unwrap();
    eprintln!("se3 {name}: {unsafe_count} of 32 states unsafe");
    bench_ticks(
        c,
        &format!("se3 trained {name}: V + grad V + BarrierFilter tick (N = 6)"),
        &filter,
        &states,
    );
}

/// Prints how many of `states` the filter corrects, then benches one tick per state in turn.
fn bench_ticks<F: SafetyFilter<6>>(
    c: &mut Criterion,
    label: &str,
    filter: &F,
    states: &[Vector6<f64>],
) {
    let corrected = states
        .iter()
        .filter(|x| filter.filter(x).unwrap().status != FilterStatus::Passthrough)
        .count();
    eprintln!("{label}: {corrected} of {} ticks corrected", states.len());
    let mut i = 0;
    c.bench_function(label, |b| {
        b.iter(|| {
            i = (i + 1) % states.len();
            black_box(filter.filter(black_box(&states[i])).unwrap())
        })
    });
}

fn trained_skills(c: &mut Criterion) {
    for name in ["pouring", "bottle2shelf", "platestandingtolying"] {
        trained(c, name);
    }
}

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
    bench_ticks(
        c,
        "se3 LieFlow 8x16: V + grad V + BarrierFilter tick (N = 6)",
        &filter,
        &states,
    );
}

criterion_group!(benches, bench, trained_skills);
criterion_main!(benches);
