//! Monte Carlo: 10,000 random starts and obstacles under the stacked filter never collide.

use closed_loop::{simulate, RunOutcome, RunSettings};
use ds_models::{SpiralDs, SpiralSettings};
use geometry::{Ball, SafetyFunction};
use nalgebra::Vector2;
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{ClosedFormSettings, ClosedFormValue, ValueFunction};
use safety_qp::{InfeasiblePolicy, StackedFilter, StackedSettings};

/// Collision tolerance: min h >= -1e-6 at every integration step.
const COLLISION_TOLERANCE: f64 = 1e-6;

struct Tally {
    runs: usize,
    unsafe_starts: usize,
    reached: usize,
    not_reached: Vec<String>,
    /// Largest attractor-to-obstacle clearance ||c|| - r among the runs that missed the goal.
    worst_clearance: f64,
    min_h: f64,
}

fn batch(seed: u64, runs: usize) -> Tally {
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut t = Tally {
        runs: 0,
        unsafe_starts: 0,
        reached: 0,
        not_reached: vec![],
        worst_clearance: 0.0,
        min_h: f64::INFINITY,
    };
    let settings = RunSettings {
        step: 0.02,
        duration: 25.0,
        goal_tolerance: 0.05,
        stop_at_goal: true,
        stall_speed: 1e-2,
    };
    while t.runs < runs {
        let ds = SpiralDs::new(SpiralSettings {
            decay_rate: rng.random_range(0.3..1.0),
            angular_rate: rng.random_range(-2.5..2.5),
            attractor: Vector2::zeros(),
        })
        .unwrap();
        let r = rng.random_range(0.15..0.6);
        let d = rng.random_range(r + 0.1..2.5);
        let a = rng.random_range(0.0..std::f64::consts::TAU);
        let ball = Ball::new(Vector2::new(d * a.cos(), d * a.sin()), r).unwrap();
        let x0 = Vector2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
        if ball.value(&x0) <= 0.02 {
            continue; // starts must be outside the obstacle
        }
        let value = ClosedFormValue::new(&ds, ball, ClosedFormSettings::default()).unwrap();
        if value.evaluate(&x0).unwrap().value < 0.0 {
            t.unsafe_starts += 1;
        }
        let gains = StackedSettings {
            value_gain: rng.random_range(0.5..3.0),
            safety_gain: rng.random_range(0.5..3.0),
            infeasible: InfeasiblePolicy::Priority,
        };
        let filter = StackedFilter::new(&ds, &value, ball, gains).unwrap();
        let trace = simulate(&ds, &filter, x0, &settings).unwrap();
        for s in &trace.samples {
            let h = ball.value(&s.state);
            t.min_h = t.min_h.min(h);
            assert!(
                h >= -COLLISION_TOLERANCE,
                "collision h = {h} at t = {} from {x0:?}, {ball:?}, {ds:?}",
                s.time
            );
        }
        match &trace.outcome {
            RunOutcome::Reached { .. } => t.reached += 1,
            RunOutcome::Failed { .. } => panic!("filter failed: {:?}", trace.outcome),
            other => {
                t.worst_clearance = t.worst_clearance.max(d - r);
                t.not_reached.push(format!(
                "{other:?} from {x0:?} around {ball:?}, {:?}, {gains:?}, infeasible ticks {}, last {:?}",
                ds.settings(),
                trace.infeasible_ticks,
                trace.samples[trace.samples.len() - 3..]
                    .iter()
                    .map(|s| (s.state, s.value, s.status))
                    .collect::<Vec<_>>()
                ))
            }
        }
        t.runs += 1;
    }
    t
}

#[test]
fn stacked_filter_never_collides_on_10000_random_runs() {
    let tallies: Vec<Tally> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..2)
            .map(|i| s.spawn(move || batch(60 + i, 5000)))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let runs: usize = tallies.iter().map(|t| t.runs).sum();
    let unsafe_starts: usize = tallies.iter().map(|t| t.unsafe_starts).sum();
    let reached: usize = tallies.iter().map(|t| t.reached).sum();
    let not_reached: Vec<&String> = tallies.iter().flat_map(|t| &t.not_reached).collect();
    let min_h = tallies
        .iter()
        .map(|t| t.min_h)
        .fold(f64::INFINITY, f64::min);
    let worst_clearance = tallies
        .iter()
        .map(|t| t.worst_clearance)
        .fold(0.0, f64::max);
    let stalled = not_reached
        .iter()
        .filter(|r| r.starts_with("Stalled"))
        .count();
    println!("{runs} runs, {unsafe_starts} from V < 0, {reached} reached, min h {min_h:.3e}");
    println!(
        "{} missed the goal ({stalled} stalled), the obstacle within {worst_clearance:.2} of the attractor",
        not_reached.len()
    );
    for r in not_reached.iter().take(5) {
        println!("  not reached: {r}");
    }
    assert_eq!(runs, 10_000);
    assert!(unsafe_starts > 1000, "{unsafe_starts}");
    // No collision (asserted per step in `batch`); every run that misses the goal says why
    // (stalled: a spurious equilibrium of the closed loop, or timed out while still moving), and
    // such runs are rare: they are runs whose obstacle sits close to the attractor, where no
    // nominal rollout from outside can pass (see docs/benchmarks.md).
    assert_eq!(reached + not_reached.len(), runs);
    assert!(not_reached
        .iter()
        .all(|r| r.starts_with("Stalled") || r.starts_with("TimedOut")));
    assert!(
        not_reached.len() <= runs / 50,
        "{} runs missed the goal",
        not_reached.len()
    );
}
