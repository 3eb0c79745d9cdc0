//! The time of a 3-D LPV-DS fit (P- and A-step as SDPs on Clarabel's PSD cones, feature `sdp`):
//! (a) five demonstrations of 800 samples of a known stable 3-component ground truth, (b) CLFD
//! `pouring` end-effector positions (9 x 1000 samples, metres, dt = 10 ms assumed), when
//! `DSREACH_DATA_DIR` (or the cache) has the file; default settings.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use ds_learn::{fit_lpvds, LpvSettings, Trajectory};
use ds_models::{DynamicalSystem, LpvDs, LpvDsParameters};
use nalgebra::{Matrix3, Vector3};
use std::hint::black_box;

fn ground_truth_demonstrations() -> (Vec<Trajectory<3>>, Vector3<f64>) {
    let attractor = Vector3::new(0.4, -0.1, 0.3);
    let offsets = [
        Vector3::new(0.25, 0.2, 0.1),
        Vector3::new(0.15, -0.1, 0.15),
        Vector3::zeros(),
    ];
    let ds = LpvDs::new(LpvDsParameters {
        priors: vec![0.3, 0.3, 0.4],
        means: offsets.iter().map(|o| attractor + o).collect(),
        covariances: vec![
            Matrix3::from_diagonal(&Vector3::new(0.012, 0.012, 0.008)),
            Matrix3::from_diagonal(&Vector3::new(0.01, 0.008, 0.01)),
            Matrix3::from_diagonal(&Vector3::new(0.006, 0.006, 0.006)),
        ],
        matrices: vec![
            Matrix3::new(-1.0, 1.5, 0.0, -1.5, -1.0, 0.0, 0.0, 0.0, -0.8),
            Matrix3::new(-1.2, 0.0, 1.0, 0.0, -0.9, 0.0, -1.0, 0.0, -1.2),
            Matrix3::new(-1.5, 0.2, 0.0, -0.2, -1.5, 0.5, 0.0, -0.5, -1.5),
        ],
        attractor,
        lyapunov_matrix: Matrix3::identity(),
    })
    .unwrap();
    let starts = [
        (0.3, 0.25, 0.1),
        (0.28, 0.18, 0.16),
        (0.22, 0.24, 0.06),
        (0.33, 0.2, 0.14),
        (0.25, 0.3, 0.12),
    ];
    let dt = 0.01;
    let demos = starts
        .iter()
        .map(|&(a, b, c)| {
            let mut x = attractor + Vector3::new(a, b, c);
            let (mut positions, mut velocities) = (vec![], vec![]);
            for _ in 0..800 {
                let k1 = ds.velocity(&x);
                positions.push(x);
                velocities.push(k1);
                let k2 = ds.velocity(&(x + 0.5 * dt * k1));
                let k3 = ds.velocity(&(x + 0.5 * dt * k2));
                let k4 = ds.velocity(&(x + dt * k3));
                x += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            }
            positions.push(attractor);
            velocities.push(Vector3::zeros());
            Trajectory {
                positions,
                velocities,
            }
        })
        .collect();
    (demos, attractor)
}

/// CLFD pouring as in the integration test (`tests/it/lpv3.rs`, `clfd_positions`).
fn pouring() -> Option<(Vec<Trajectory<3>>, Vector3<f64>)> {
    let source = datasets::Source {
        allow_download: false,
        ..datasets::Source::from_env()
    };
    let (demos, _) = datasets::load_clfd("pouring", &source).ok()?;
    let dt = datasets::CLFD_DT;
    let trajectories: Vec<Trajectory<3>> = demos
        .iter()
        .map(|d| Trajectory::from_positions(d.positions.clone(), dt))
        .collect();
    let attractor = trajectories
        .iter()
        .map(|d| d.positions[d.positions.len() - 1])
        .sum::<Vector3<f64>>()
        / trajectories.len() as f64;
    Some((trajectories, attractor))
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("lpvds_fit_3d");
    g.sample_size(10);
    let settings = LpvSettings::default();
    let (demos, attractor) = ground_truth_demonstrations();
    g.bench_function("ground_truth_5x800", |b| {
        b.iter(|| black_box(fit_lpvds(&demos, attractor, &settings, &mut |_| {}).unwrap()))
    });
    match pouring() {
        Some((demos, attractor)) => {
            g.bench_function("clfd_pouring_9x1000", |b| {
                b.iter(|| black_box(fit_lpvds(&demos, attractor, &settings, &mut |_| {}).unwrap()))
            });
        }
        None => println!(
            "skipped clfd_pouring_9x1000: set DSREACH_DATA_DIR to a folder with clfd/pouring.npy"
        ),
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
