//! The robot loop's costs: one 100 Hz policy tick (V + grad V + the default filter + the
//! resolution of the filtered twist to joint velocities), one 1 kHz `ArmShaper` step, and one
//! whole 1 kHz loop step on the simulated arm (the policy every tenth step).
#![allow(missing_docs, clippy::unwrap_used)]

use arm::{
    fr3, fr3_hand_tcp, ArmShaper, ArmShaperSettings, JointLimits, JointVector, ResolutionSettings,
    Resolver, SerialChain, Twist,
};
use criterion::{criterion_group, criterion_main, Criterion};
use franka_bridge::backend::{SimulatedBackend, SimulatedClock};
use franka_bridge::control::{BridgeLoop, LoopSettings, Obstacles};
use franka_bridge::policy::{PolicySettings, TaskPolicy};
use franka_bridge::stream::ObstacleReceiver;
use franka_bridge::watchdog::SphereEstimate;
use nalgebra::{Isometry3, Translation3, Vector3};
use reach_value::ClosedFormSettings;
use safety_qp::BarrierSettings;
use std::hint::black_box;
use std::time::Duration;

/// The example configuration's policy (examples/sim.toml).
pub fn settings() -> PolicySettings {
    PolicySettings {
        goal: [0.40, 0.30, 0.40],
        gain: 1.0,
        max_linear_speed: 0.1,
        orientation_gain: 1.0,
        max_angular_speed: 0.3,
        safety_buffer: 0.02,
        filter: BarrierSettings::default(),
        value: ClosedFormSettings::default(),
    }
}

/// The example's sphere, in the straight path from home to the goal.
pub fn sphere() -> SphereEstimate {
    SphereEstimate {
        body: 0,
        centre: [0.477, 0.15, 0.46],
        radius: 0.05,
        inflation: 0.0,
        age: Duration::ZERO,
    }
}

fn bench(c: &mut Criterion) {
    let chain = SerialChain::fr3().with_tool(fr3_hand_tcp()).unwrap();
    let limits = JointLimits::fr3();
    let home = JointVector::from(fr3::HOME);
    let tcp0 = chain.tcp_pose(&home).unwrap();
    let mut g = c.benchmark_group("bridge");

    // Poses along the straight line from home toward the goal, up to the sphere: the filter
    // corrects on most of them.
    let start = tcp0.translation.vector;
    let goal = Vector3::from(settings().goal);
    let poses: Vec<Isometry3<f64>> = (0..16)
        .map(|k| {
            let p = start + (k as f64 / 40.0) * (goal - start);
            Isometry3::from_parts(Translation3::from(p), tcp0.rotation)
        })
        .collect();
    let mut policy = TaskPolicy::new(settings(), tcp0.rotation, &sphere()).unwrap();
    let resolver = Resolver::new(ResolutionSettings::default(), &limits).unwrap();
    let s = sphere();
    let mut k = 0;
    g.bench_function("policy_tick_100hz", |b| {
        b.iter(|| {
            k = (k + 1) % poses.len();
            // The sphere is re-set every tick, as the loop does with the streamed one.
            let tick = policy.tick(black_box(&poses[k]), Some(&s)).unwrap();
            let kinematics = chain.kinematics(&home).unwrap();
            black_box(
                resolver
                    .resolve(&kinematics.jacobian, &home, &tick.filtered)
                    .unwrap(),
            )
        })
    });

    let mut shaper =
        ArmShaper::new(chain.clone(), &limits, &ArmShaperSettings::default(), &home).unwrap();
    let target = Twist {
        linear: Vector3::new(-0.05, 0.08, -0.03),
        angular: Vector3::new(0.0, 0.05, -0.02),
    };
    let mut n = 0u64;
    g.bench_function("shaper_step_1khz", |b| {
        b.iter(|| {
            n += 1;
            // Reverse the target every 2 s of steps so the shaper keeps working.
            let sign = if (n / 2000).is_multiple_of(2) {
                1.0
            } else {
                -1.0
            };
            let t = Twist {
                linear: target.linear * sign,
                angular: target.angular * sign,
            };
            let q = shaper.joints().state().position;
            black_box(shaper.step(black_box(&t), &q).unwrap())
        })
    });

    let make_loop = || {
        let backend = SimulatedBackend::new(
            chain.clone(),
            &limits,
            &home,
            Duration::from_millis(1),
            SimulatedClock,
        )
        .unwrap();
        let policy = TaskPolicy::new(settings(), tcp0.rotation, &sphere()).unwrap();
        let shaper =
            ArmShaper::new(chain.clone(), &limits, &ArmShaperSettings::default(), &home).unwrap();
        BridgeLoop::<_, ObstacleReceiver>::new(
            backend,
            Obstacles::Fixed(sphere()),
            policy,
            shaper,
            None,
            LoopSettings::default(),
        )
        .unwrap()
    };
    let mut bridge = make_loop();
    let mut steps = 0u64;
    g.bench_function("loop_step_1khz_sim", |b| {
        b.iter(|| {
            // A fresh run every 8 s of simulated time (the arm has reached the goal by then).
            steps += 1;
            if steps.is_multiple_of(8000) {
                bridge = make_loop();
            }
            black_box(bridge.step().unwrap())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
