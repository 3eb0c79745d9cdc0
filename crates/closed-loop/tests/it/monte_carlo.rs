//! Monte Carlo: 10,000 random starts and obstacles under the stacked filter never collide, at any
//! RK4 stage, and the runs end as expected for their class of start.

use closed_loop::{simulate, RunOutcome, RunSettings};
use ds_models::{SpiralDs, SpiralSettings};
use geometry::{Ball, SafetyFunction};
use nalgebra::Vector2;
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{ClosedFormSettings, ClosedFormValue, ValueFunction};
use safety_qp::{InfeasiblePolicy, StackedFilter, StackedSettings};

/// Collision tolerance: h >= -1e-6 at every RK4 stage of every step.
const COLLISION_TOLERANCE: f64 = 1e-6;

/// How the runs from one class of start ended.
#[derive(Clone, Copy, Debug, Default)]
struct Outcomes {
    reached: usize,
    stalled: usize,
    timed_out: usize,
    /// Largest attractor-to-obstacle clearance ||c|| - r among the runs that missed the goal.
    worst_clearance: f64,
}

impl Outcomes {
    fn runs(&self) -> usize {
        self.reached + self.stalled + self.timed_out
    }

    fn add(&mut self, other: &Outcomes) {
        self.reached += other.reached;
        self.stalled += other.stalled;
        self.timed_out += other.timed_out;
        self.worst_clearance = self.worst_clearance.max(other.worst_clearance);
    }
}

struct Tally {
    /// Starts with V(x0) >= 0.
    safe: Outcomes,
    /// Starts with V(x0) < 0 (outside the obstacle).
    unsafe_: Outcomes,
    not_reached: Vec<String>,
    /// The lowest h over every RK4 stage of every run.
    min_h: f64,
}

fn batch(seed: u64, runs: usize) -> Tally {
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut t = Tally {
        safe: Outcomes::default(),
        unsafe_: Outcomes::default(),
        not_reached: vec![],
        min_h: f64::INFINITY,
    };
    let settings = RunSettings::default()
        .with_step(0.02)
        .with_duration(25.0)
        .with_goal_tolerance(0.05)
        .with_stop_at_goal(true)
        .with_stall_speed(1e-2);
    while t.safe.runs() + t.unsafe_.runs() < runs {
        let ds = SpiralDs::new(
            SpiralSettings::default()
                .with_decay_rate(rng.random_range(0.3..1.0))
                .with_angular_rate(rng.random_range(-2.5..2.5))
                .with_attractor(Vector2::zeros()),
        )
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
        let from_safe = value.evaluate(&x0).unwrap().value >= 0.0;
        let gains = StackedSettings::default()
            .with_value_gain(rng.random_range(0.5..3.0))
            .with_safety_gain(rng.random_range(0.5..3.0))
            .with_infeasible(InfeasiblePolicy::Priority);
        let filter = StackedFilter::new(&ds, &value, ball, gains).unwrap();
        let trace = simulate(&ds, &filter, x0, &settings).unwrap();
        // The lowest h over every RK4 stage, which includes every step start.
        let lowest = trace.lowest_safety.unwrap();
        let min_sample = trace
            .samples
            .iter()
            .map(|s| ball.value(&s.state))
            .fold(f64::INFINITY, f64::min);
        assert!(lowest.value <= min_sample, "{lowest:?} above {min_sample}");
        assert!(
            lowest.value >= -COLLISION_TOLERANCE,
            "collision h = {} at t = {} (RK4 stage state {:?}) from {x0:?}, {ball:?}, {ds:?}",
            lowest.value,
            lowest.time,
            lowest.state
        );
        t.min_h = t.min_h.min(lowest.value);
        let class = if from_safe {
            &mut t.safe
        } else {
            &mut t.unsafe_
        };
        match &trace.outcome {
            RunOutcome::Reached { .. } => class.reached += 1,
            RunOutcome::Stalled { .. } | RunOutcome::TimedOut { .. } => {
                if matches!(trace.outcome, RunOutcome::Stalled { .. }) {
                    class.stalled += 1;
                } else {
                    class.timed_out += 1;
                }
                class.worst_clearance = class.worst_clearance.max(d - r);
                t.not_reached.push(format!(
                "{:?} from {x0:?} (V >= 0: {from_safe}) around {ball:?}, {:?}, {gains:?}, infeasible ticks {}, last {:?}",
                trace.outcome,
                ds.settings(),
                trace.infeasible_ticks,
                trace.samples[trace.samples.len() - 3..]
                    .iter()
                    .map(|s| (s.state, s.value, s.status))
                    .collect::<Vec<_>>()
                ))
            }
            other => panic!("the run from {x0:?} ended with {other:?}"),
        }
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
    let (mut safe, mut unsafe_) = (Outcomes::default(), Outcomes::default());
    for t in &tallies {
        safe.add(&t.safe);
        unsafe_.add(&t.unsafe_);
    }
    let runs = safe.runs() + unsafe_.runs();
    let min_h = tallies
        .iter()
        .map(|t| t.min_h)
        .fold(f64::INFINITY, f64::min);
    println!("{runs} runs, min h over every RK4 stage {min_h:.3e}");
    println!("from V >= 0: {safe:?}");
    println!("from V < 0: {unsafe_:?}");
    for r in tallies.iter().flat_map(|t| &t.not_reached).take(5) {
        println!("  not reached: {r}");
    }
    assert_eq!(runs, 10_000);
    assert!(unsafe_.runs() > 1000, "{unsafe_:?}");
    // No collision at any RK4 stage (asserted per run in `batch`, and here with the margin
    // measured: 1.6e-4).
    assert!(min_h > 0.0, "{min_h}");
    // From V >= 0 the nominal future is safe and the filter keeps it so: every run reaches the
    // goal.
    assert_eq!(
        (safe.stalled, safe.timed_out),
        (0, 0),
        "from V >= 0: {safe:?}"
    );
    // From V < 0 a run reaches the goal or stalls (a spurious equilibrium of the closed loop:
    // it chatters in place on the obstacle boundary), never times out while still moving.
    // Stalls are rare (139 of 2,034 measured, 1.4% of all runs; bound 2%) and happen only with
    // the obstacle close to the attractor (within 0.76 measured, bound 0.8), where the spiral's
    // successive turns all cross it (docs/benchmarks.md).
    assert_eq!(unsafe_.timed_out, 0, "from V < 0: {unsafe_:?}");
    assert!(unsafe_.stalled <= runs / 50, "from V < 0: {unsafe_:?}");
    assert!(unsafe_.worst_clearance <= 0.8, "from V < 0: {unsafe_:?}");
}
