//! V + grad V by rollout for the LPV-DS learned on LASA JShape (fixtures/models), 2-D.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use ds_models::{LpvDs, LpvDsParameters};
use geometry::Ball;
use nalgebra::Vector2;
use reach_value::{Horizon, HorizonRule, RolloutSettings, RolloutValue, ValueFunction};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/models/lpvds_jshape.json"
    ))
    .unwrap();
    let parameters: LpvDsParameters<2> = serde_json::from_str(&text).unwrap();
    let ds = LpvDs::new(parameters).unwrap();
    let ball = Ball::new(Vector2::new(-0.012, -0.008), 0.004).unwrap();
    let settings = RolloutSettings::default().with_horizon(
        Horizon::default()
            .with_rule(HorizonRule::LyapunovLevel)
            .with_eta(1e-3),
    );
    let v = RolloutValue::new(&ds, ball, settings).unwrap();
    // States in the model's operating region: the first halves of the J (start to bottom of the
    // U), where the rollouts are longest, on a 4 x 4 grid across the demonstrated band.
    let xs: Vec<Vector2<f64>> = (0..16)
        .map(|k| {
            Vector2::new(
                0.018 + 0.003 * (k % 4) as f64,
                0.024 - 0.012 * (k / 4) as f64,
            )
        })
        .collect();
    c.bench_function("lpvds_jshape_rollout_v_and_grad", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % xs.len();
            black_box(v.evaluate(black_box(&xs[i])).unwrap())
        })
    });
    // The same with a tolerance matched to the task's scale (1 um on a 40 mm shape).
    let loose = settings
        .with_relative_tolerance(1e-5)
        .with_absolute_tolerance(1e-8)
        .with_samples_per_step(1);
    let vl = RolloutValue::new(&ds, ball, loose).unwrap();
    let worst = xs
        .iter()
        .map(|x| (vl.evaluate(x).unwrap().value - v.evaluate(x).unwrap().value).abs())
        .fold(0.0, f64::max);
    let worst_gradient = xs
        .iter()
        .map(|x| {
            let (a, b) = (v.evaluate(x).unwrap(), vl.evaluate(x).unwrap());
            (a.gradient - b.gradient).norm() / a.gradient.norm().max(1e-12)
        })
        .fold(0.0, f64::max);
    println!("rtol 1e-5, 2 samples/step vs the default: V within {worst:.2e} m, grad V within {worst_gradient:.1e} (relative)");
    c.bench_function("lpvds_jshape_rollout_v_and_grad_rtol_1e-5", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % xs.len();
            black_box(vl.evaluate(black_box(&xs[i])).unwrap())
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
