//! Training-step cost of the hand-written tape (issue "Neural ODE", ARCHITECTURE.md "Training
//! stack"): 20 full-batch Adam steps of (a) a 2-64-64-1 tanh MLP on 10k samples (the issue's
//! framework comparison), (b) the stable Neural ODE (2-32-32-2 + ICNN 2-32-32-1, grad V_L in the
//! loss) on 700 samples, the size of the JShape run. Divide by 20 for one step (each call also
//! makes one final forward pass).
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use ds_learn::{fit_stable_node, fit_value_network, NodeSettings, Trajectory, ValueNetSettings};
use nalgebra::{Matrix2, Vector2};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("training_20_steps");
    g.sample_size(10);
    let states: Vec<Vector2<f64>> = (0..10_000)
        .map(|k| {
            let t = k as f64 * 0.618_033_988_75;
            Vector2::new((t * 7.0).sin(), (t * 3.0).cos())
        })
        .collect();
    let targets: Vec<f64> = states.iter().map(|x| x.norm() - 0.5).collect();
    g.bench_function("mlp_2x64x64x1_10k_samples", |b| {
        b.iter(|| {
            let settings = ValueNetSettings::default()
                .with_hidden(64)
                .with_iterations(20);
            black_box(fit_value_network(&states, &targets, &settings, &mut |_| {}).unwrap())
        })
    });
    // Seven spiral demonstrations of 1000 samples, every 10th kept: 700 samples.
    let a = Matrix2::new(-1.0, 2.0, -2.0, -1.0);
    let demos: Vec<Trajectory> = (0..7)
        .map(|k| {
            let angle = k as f64;
            let mut x = 0.04 * Vector2::new(angle.cos(), angle.sin());
            let (mut positions, mut velocities) = (vec![], vec![]);
            for _ in 0..1001 {
                positions.push(x);
                velocities.push(a * x);
                x += 0.005 * (a * x);
            }
            Trajectory {
                positions,
                velocities,
            }
        })
        .collect();
    g.bench_function("stable_node_700_samples", |b| {
        b.iter(|| {
            let settings = NodeSettings::default().with_iterations(20);
            black_box(fit_stable_node(&demos, Vector2::zeros(), &settings, &mut |_| {}).unwrap())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
