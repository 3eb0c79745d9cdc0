//! One tick of the default filter over k obstacles (`BarrierFilter`): k = 1 and 5 balls on the
//! closed-form spiral V, and k = 5 on the rollout V of the LPV-DS learned on LASA JShape.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use ds_models::{LpvDs, LpvDsParameters, SpiralDs, SpiralSettings};
use geometry::Ball;
use nalgebra::Vector2;
use reach_value::{
    ClosedFormSettings, ClosedFormValue, Horizon, HorizonRule, RolloutSettings, RolloutValue,
};
use safety_qp::{BarrierFilter, BarrierSettings, SafetyFilter};
use std::hint::black_box;

fn ring(n: usize, radius: f64, centre: Vector2<f64>) -> Vec<Vector2<f64>> {
    (0..n)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / n as f64;
            centre + Vector2::new(radius * a.cos(), radius * a.sin())
        })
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
    let balls: Vec<_> = [
        (0.0, -1.0),
        (1.2, 0.6),
        (-1.1, 0.9),
        (0.4, 1.6),
        (-1.5, -1.2),
    ]
    .iter()
    .map(|&(x, y)| Ball::new(Vector2::new(x, y), 0.3).unwrap())
    .collect();
    let values: Vec<_> = balls
        .iter()
        .map(|b| ClosedFormValue::new(&ds, *b, ClosedFormSettings::default()).unwrap())
        .collect();
    let xs = ring(16, 2.5, Vector2::zeros());
    let mut g = c.benchmark_group("barrier_tick");
    for k in [1, 5] {
        let filter = BarrierFilter::new(
            values[..k].iter().collect::<Vec<_>>(),
            BarrierSettings::default(),
        )
        .unwrap();
        g.bench_function(format!("spiral_closed_form_k{k}"), |b| {
            let mut i = 0;
            b.iter(|| {
                i = (i + 1) % xs.len();
                filter.reset();
                black_box(filter.filter(black_box(&xs[i])).unwrap())
            })
        });
    }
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
    let lpv_balls: Vec<_> = [
        (-0.012, -0.008),
        (0.01, -0.012),
        (0.02, 0.0),
        (-0.02, 0.01),
        (0.0, 0.02),
    ]
    .iter()
    .map(|&(x, y)| Ball::new(Vector2::new(x, y), 0.004).unwrap())
    .collect();
    let lpv_values: Vec<_> = lpv_balls
        .iter()
        .map(|b| RolloutValue::new(&lpv, *b, settings).unwrap())
        .collect();
    let lpv_xs: Vec<Vector2<f64>> = (0..16)
        .map(|k| {
            Vector2::new(
                0.018 + 0.003 * (k % 4) as f64,
                0.024 - 0.012 * (k / 4) as f64,
            )
        })
        .collect();
    let filter = BarrierFilter::new(
        lpv_values.iter().collect::<Vec<_>>(),
        BarrierSettings::default(),
    )
    .unwrap();
    g.bench_function("lpvds_rollout_k5", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % lpv_xs.len();
            filter.reset();
            black_box(filter.filter(black_box(&lpv_xs[i])).unwrap())
        })
    });
    let shared = BarrierFilter::new(
        reach_value::RolloutValues::new(&lpv, lpv_balls.clone(), settings).unwrap(),
        BarrierSettings::default(),
    )
    .unwrap();
    g.bench_function("lpvds_shared_rollout_k5", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % lpv_xs.len();
            shared.reset();
            black_box(shared.filter(black_box(&lpv_xs[i])).unwrap())
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
