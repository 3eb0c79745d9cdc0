//! One filter tick: stacked CBF-on-V + CBF-on-h (spiral, closed-form V), modulation, the exact
//! Lyapunov-slack path and the same QP through Clarabel.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use ds_models::{DynamicalSystem, SpiralDs, SpiralSettings};
use geometry::{Ball, Flower, StarShape};
use nalgebra::Vector2;
use reach_value::{ClosedFormSettings, ClosedFormValue, ValueFunction};
use safety_qp::{
    lyapunov_slack_rows, Barrier, ClarabelQp, InfeasiblePolicy, LyapunovSlackFilter,
    LyapunovSlackSettings, ModulationFilter, ModulationSettings, SafetyFilter, StackedFilter,
    StackedSettings, TailEffect,
};
use std::hint::black_box;

fn states() -> Vec<Vector2<f64>> {
    (0..16)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 16.0;
            Vector2::new(2.5 * a.cos(), 2.5 * a.sin())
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
    let ball = Ball::new(Vector2::new(0.0, -1.0), 0.3).unwrap();
    let value = ClosedFormValue::new(ds.clone(), ball, ClosedFormSettings::default()).unwrap();
    let xs = states();
    let mut g = c.benchmark_group("filter_tick");
    let stacked = StackedFilter::new(
        ds.clone(),
        &value,
        ball,
        StackedSettings::default()
            .with_value_gain(1.0)
            .with_safety_gain(1.0)
            .with_infeasible(InfeasiblePolicy::Priority),
    )
    .unwrap();
    g.bench_function("stacked_spiral_closed_form", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % xs.len();
            black_box(stacked.filter(black_box(&xs[i])).unwrap())
        })
    });
    let lyap_settings = LyapunovSlackSettings::default()
        .with_value_gain(1.0)
        .with_lyapunov_gain(0.5)
        .with_slack_weight(10.0)
        .with_infeasible(InfeasiblePolicy::Priority);
    let lyap = LyapunovSlackFilter::new(ds.clone(), &value, ball, lyap_settings).unwrap();
    g.bench_function("lyapunov_slack_exact", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % xs.len();
            black_box(lyap.filter(black_box(&xs[i])).unwrap())
        })
    });
    // The same tick with the QP through Clarabel (V evaluated the same way).
    let mut clarabel = ClarabelQp::<2>::new(3, Some(10.0)).unwrap();
    let cert = ds.certificate().clone();
    g.bench_function("lyapunov_slack_clarabel", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % xs.len();
            let x = &xs[i];
            let f = ds.velocity(x);
            let v = value.evaluate(x).unwrap();
            let barrier = Barrier {
                value: v.value,
                gradient: v.gradient,
                gain: 1.0,
            };
            let rows = lyapunov_slack_rows(
                &f,
                &barrier,
                cert.lyapunov(x),
                &cert.lyapunov_gradient(x),
                0.5,
            );
            black_box(clarabel.solve(&rows).unwrap())
        })
    });
    let circle = ModulationFilter::new(
        ds.clone(),
        vec![ball],
        ModulationSettings::default().with_tail_effect(TailEffect::Removed),
    )
    .unwrap();
    g.bench_function("modulation_circle", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % xs.len();
            black_box(circle.filter(black_box(&xs[i])).unwrap())
        })
    });
    let star = StarShape::flower(
        Vector2::new(0.0, -1.0),
        Flower {
            mean_radius: 0.3,
            amplitude: 0.09,
            lobes: 4,
            orientation: 0.0,
        },
    )
    .unwrap();
    let star = ModulationFilter::new(
        ds.clone(),
        vec![star],
        ModulationSettings::default().with_tail_effect(TailEffect::Removed),
    )
    .unwrap();
    g.bench_function("modulation_star", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % xs.len();
            black_box(star.filter(black_box(&xs[i])).unwrap())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
