//! The arm's control-path costs: FK + Jacobian, DLS resolution, one twist-shaper step, one
//! joint-shaper step (free motion and braking at a limit) and one full 1 kHz `ArmShaper` step.
#![allow(missing_docs, clippy::unwrap_used)]

use arm::{
    fr3, ArmShaper, ArmShaperSettings, JointLimits, JointShaper, JointVector, ResolutionSettings,
    Resolver, SerialChain, Twist, TwistShaper, TwistShaperSettings,
};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use std::hint::black_box;

fn configurations() -> Vec<JointVector> {
    // 16 configurations spread deterministically over the joint ranges.
    (0..16)
        .map(|k| {
            JointVector::from_fn(|i, _| {
                let u = ((k * 7 + i * 3) % 16) as f64 / 16.0 + 1.0 / 32.0;
                fr3::POSITION_LOWER[i] + u * (fr3::POSITION_UPPER[i] - fr3::POSITION_LOWER[i])
            })
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let chain = SerialChain::fr3();
    let limits = JointLimits::fr3();
    let qs = configurations();
    let mut g = c.benchmark_group("arm");

    let mut k = 0;
    g.bench_function("fk_and_jacobian", |b| {
        b.iter(|| {
            k = (k + 1) % qs.len();
            black_box(chain.kinematics(black_box(&qs[k])).unwrap())
        })
    });

    let resolver = Resolver::new(ResolutionSettings::default(), &limits).unwrap();
    let jacobians: Vec<_> = qs
        .iter()
        .map(|q| chain.kinematics(q).unwrap().jacobian)
        .collect();
    let twist = Twist {
        linear: Vector3::new(0.1, -0.05, 0.02),
        angular: Vector3::new(0.0, 0.2, -0.1),
    };
    g.bench_function("dls_resolution", |b| {
        b.iter(|| {
            k = (k + 1) % qs.len();
            black_box(
                resolver
                    .resolve(&jacobians[k], &qs[k], black_box(&twist))
                    .unwrap(),
            )
        })
    });

    let mut shaper = TwistShaper::new(TwistShaperSettings::default()).unwrap();
    let mut n = 0u64;
    g.bench_function("twist_shaper_step", |b| {
        b.iter(|| {
            // A new 100 Hz target every 10 steps, alternating direction.
            n += 1;
            let s = if (n / 10).is_multiple_of(2) {
                1.0
            } else {
                -1.0
            };
            let target = Twist {
                linear: twist.linear * s,
                angular: twist.angular * s,
            };
            black_box(shaper.step(black_box(&target)).unwrap())
        })
    });

    let home = JointVector::from(fr3::HOME);
    let mut joints = JointShaper::new(&limits, &home, 1e-3).unwrap();
    g.bench_function("joint_shaper_step_free", |b| {
        b.iter(|| {
            // Slow sinusoid-like sweep far from the limits: one viability run per joint.
            n += 1;
            let s = if (n / 500).is_multiple_of(2) {
                0.3
            } else {
                -0.3
            };
            black_box(joints.step(black_box(&JointVector::repeat(s))).unwrap())
        })
    });

    let mut near = home;
    near[3] = limits.upper[3] - 0.05;
    let mut at_limit = JointShaper::new(&limits, &near, 1e-3).unwrap();
    let mut push = JointVector::zeros();
    g.bench_function("joint_shaper_step_braking", |b| {
        b.iter(|| {
            // Joint 4 pushed against its upper limit, then back: the bisection path.
            n += 1;
            push[3] = if (n / 400).is_multiple_of(2) {
                2.6
            } else {
                -0.5
            };
            black_box(at_limit.step(black_box(&push)).unwrap())
        })
    });

    let mut full =
        ArmShaper::new(chain.clone(), &limits, &ArmShaperSettings::default(), &home).unwrap();
    g.bench_function("arm_shaper_step", |b| {
        b.iter(|| {
            n += 1;
            let s = if (n / 1000).is_multiple_of(2) {
                1.0
            } else {
                -1.0
            };
            let target = Twist {
                linear: twist.linear * s,
                angular: twist.angular * s,
            };
            let q = full.joints().state().position;
            black_box(full.step(black_box(&target), &q).unwrap())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
