//! The integrators against exact flows, the lowest h over RK4 stages, the metrics against hand
//! computations.

use closed_loop::{
    simulate, simulate_sampled, Error, Hold, MetricSettings, Metrics, RunOutcome, RunSettings,
    SampledSettings,
};
use ds_models::{DynamicalSystem, Flow, LinearDs, SpiralDs, SpiralSettings};
use geometry::{Ball, SafetyFunction};
use nalgebra::{Matrix2, Vector2};
use safety_qp::{FilterOutcome, FilterStatus, Nominal, SafetyFilter};

fn spiral() -> SpiralDs {
    SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.5)
            .with_angular_rate(2.0)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap()
}

fn far_ball() -> Ball<2> {
    Ball::new(Vector2::new(10.0, 10.0), 1.0).unwrap()
}

pub fn run_base() -> RunSettings {
    RunSettings::default()
        .with_step(0.01)
        .with_duration(6.0)
        .with_goal_tolerance(0.01)
        .with_stop_at_goal(false)
        .with_stall_speed(1e-3)
}

#[test]
fn rk4_and_sampled_runs_follow_the_exact_flow() {
    let ds = spiral();
    let nominal = Nominal::new(&ds, far_ball());
    let x0 = Vector2::new(2.0, -1.0);
    let trace = simulate(&ds, &nominal, x0, &run_base()).unwrap();
    assert_eq!(trace.samples.len(), 601);
    let worst = trace
        .samples
        .iter()
        .map(|s| (s.state - ds.flow(&x0, s.time)).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1e-8, "{worst}");
    let sampled = SampledSettings::default()
        .with_plant_step(0.001)
        .with_control_period(0.01)
        .with_hold(Hold::Correction)
        .with_duration(6.0)
        .with_goal_tolerance(0.01)
        .with_stop_at_goal(false)
        .with_stall_speed(1e-3);
    let trace = simulate_sampled(&ds, &nominal, &far_ball(), x0, &sampled).unwrap();
    assert_eq!(trace.samples.len(), 6001);
    // A sampled run's lowest h is the lowest over its plant steps (the samples).
    let lowest = trace.lowest_safety.unwrap();
    let first_min = trace
        .samples
        .iter()
        .min_by(|a, b| a.safety.total_cmp(&b.safety))
        .unwrap();
    assert_eq!(
        (lowest.value, lowest.time, lowest.state),
        (first_min.safety, first_min.time, first_min.state)
    );
    let worst = trace
        .samples
        .iter()
        .map(|s| (s.state - ds.flow(&x0, s.time)).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1e-10, "{worst}");
    // Holding the command instead is a first-order (Euler at the control rate) approximation.
    let held = simulate_sampled(
        &ds,
        &nominal,
        &far_ball(),
        x0,
        &sampled.with_hold(Hold::Command),
    )
    .unwrap();
    let worst = held
        .samples
        .iter()
        .map(|s| (s.state - ds.flow(&x0, s.time)).norm())
        .fold(0.0, f64::max);
    assert!(worst > 1e-4 && worst < 0.05, "{worst}");
}

/// A filter that adds a constant correction and fails after a given time.
struct Scripted {
    ds: SpiralDs,
    fail_beyond: f64,
}

impl SafetyFilter<2> for Scripted {
    fn filter(&self, x: &Vector2<f64>) -> Result<FilterOutcome<2>, safety_qp::Error> {
        if x.norm() < self.fail_beyond {
            return Err(safety_qp::Error::NoObstacle);
        }
        let nominal = ds_models::DynamicalSystem::velocity(&self.ds, x);
        let correction = Vector2::new(0.1, 0.0);
        Ok(FilterOutcome {
            command: nominal + correction,
            nominal,
            correction,
            slack: 0.0,
            status: FilterStatus::Corrected,
            value: None,
            safety: x.norm() - 0.5,
        })
    }
}

#[test]
fn a_failing_filter_ends_the_run_and_keeps_the_trace() {
    let ds = spiral();
    let trace = simulate(
        &ds,
        &Scripted {
            ds: ds.clone(),
            fail_beyond: 1.0,
        },
        Vector2::new(2.0, 0.0),
        &run_base(),
    )
    .unwrap();
    let RunOutcome::Failed { time, .. } = trace.outcome else {
        panic!("{:?}", trace.outcome)
    };
    assert!(time > 1.0 && trace.samples.len() > 100);
    assert!(trace.samples.iter().all(|s| s.state.norm() >= 0.99));
}

#[test]
fn metrics_match_hand_computation() {
    let ds = spiral();
    let run = simulate(
        &ds,
        &Scripted {
            ds: ds.clone(),
            fail_beyond: 0.0,
        },
        Vector2::new(2.0, 0.0),
        &run_base().with_duration(1.0),
    )
    .unwrap();
    let nominal = simulate(
        &ds,
        &Nominal::new(&ds, far_ball()),
        Vector2::new(2.0, 0.0),
        &run_base().with_duration(1.0),
    )
    .unwrap();
    let m = Metrics::of(
        &run,
        &nominal,
        &MetricSettings::default()
            .with_intervention_threshold(1e-9)
            .with_boundary_band(10.0),
    );
    // A constant correction of 0.1 on 101 samples of 0.01 s.
    assert_eq!(m.intervention_rate, 1.0);
    assert!((m.total_effort - 0.1 * 1.01).abs() < 1e-12);
    assert!((m.peak_correction - 0.1).abs() < 1e-15);
    assert!((m.active_fraction - 1.0).abs() < 1e-12);
    assert_eq!(
        m.intervention_lead,
        Some(
            run.samples
                .iter()
                .min_by(|a, b| a.safety.total_cmp(&b.safety))
                .unwrap()
                .time
        )
    );
    // Path deviation against a direct sum.
    let direct: f64 = run
        .samples
        .iter()
        .zip(&nominal.samples)
        .map(|(a, b)| (a.state - b.state).norm() * 0.01)
        .sum();
    assert!((m.path_deviation - direct).abs() < 1e-12 && m.path_deviation > 0.0);
    // Boundary distance with a band covering everything is the arc length.
    let arc: f64 = run
        .samples
        .windows(2)
        .map(|w| (w[1].state - w[0].state).norm())
        .sum();
    assert!((m.boundary_distance - arc).abs() < 1e-12);
    // The nominal run against itself deviates by nothing and never intervenes.
    let z = Metrics::of(
        &nominal,
        &nominal,
        &MetricSettings::default()
            .with_intervention_threshold(1e-9)
            .with_boundary_band(0.0),
    );
    assert_eq!(
        (
            z.intervention_rate,
            z.total_effort,
            z.path_deviation,
            z.intervention_lead
        ),
        (0.0, 0.0, 0.0, None)
    );
    // The jerk of the nominal command c = f(x) = A x is the analytic third derivative
    // x''' = A^3 x = f(f(f(x))) (a linear DS with the attractor at 0): the second difference
    // over dt^2 is within dt^2 / 12 |A|^2 (relative 4e-5 here) of it, sample by sample.
    let n = nominal.samples.len();
    let analytic = (nominal.samples[1..n - 1]
        .iter()
        .map(|s| {
            ds.velocity(&ds.velocity(&ds.velocity(&s.state)))
                .norm_squared()
        })
        .sum::<f64>()
        / (n - 2) as f64)
        .sqrt();
    assert!(
        (z.jerk_rms - analytic).abs() < 1e-4 * analytic,
        "jerk {} against {analytic}",
        z.jerk_rms
    );
}

#[test]
fn settings_are_validated() {
    let ds = spiral();
    let nominal = Nominal::new(&ds, far_ball());
    let x0 = Vector2::new(1.0, 0.0);
    assert_eq!(
        simulate(&ds, &nominal, x0, &run_base().with_step(0.0)),
        Err(Error::NotPositive {
            what: "step",
            value: 0.0
        })
    );
    assert_eq!(
        simulate(&ds, &nominal, x0, &run_base().with_duration(f64::NAN)),
        Err(Error::NotFinite { what: "duration" })
    );
    assert_eq!(
        simulate(&ds, &nominal, Vector2::new(f64::NAN, 0.0), &run_base()),
        Err(Error::NotFinite {
            what: "initial state"
        })
    );
    let sampled = SampledSettings::default()
        .with_plant_step(0.003)
        .with_control_period(0.01)
        .with_hold(Hold::Command)
        .with_duration(1.0)
        .with_goal_tolerance(0.01)
        .with_stop_at_goal(true)
        .with_stall_speed(0.0);
    assert_eq!(
        simulate_sampled(&ds, &nominal, &far_ball(), x0, &sampled),
        Err(Error::PeriodNotMultiple {
            period: 0.01,
            step: 0.003
        })
    );
    // A zero stall speed is allowed (stalled: no decrease of the distance at all).
    assert_eq!(sampled.with_plant_step(0.001).validate(), Ok(()));
}

/// The RK4 stage states of the step from x under x_dot = f(x), written out independently.
fn stage_states(ds: &LinearDs<2>, x: Vector2<f64>, h: f64) -> [Vector2<f64>; 4] {
    let k1 = ds.velocity(&x);
    let y2 = x + 0.5 * h * k1;
    let y3 = x + 0.5 * h * ds.velocity(&y2);
    let y4 = x + h * ds.velocity(&y3);
    [x, y2, y3, y4]
}

#[test]
fn lowest_safety_sees_a_collision_inside_an_rk4_step() {
    // x(t) = 2 e^{-t} on the axis at a step of 0.25 s: the second stage of the first step is
    // x0 + 0.125 f(x0) = (1.75, 0), the centre of a thin ball that no step start enters.
    let ds = LinearDs::new(-Matrix2::identity(), Vector2::zeros()).unwrap();
    let ball = Ball::new(Vector2::new(1.75, 0.0), 0.05).unwrap();
    let settings = RunSettings::default()
        .with_step(0.25)
        .with_duration(2.0)
        .with_goal_tolerance(0.01)
        .with_stop_at_goal(false)
        .with_stall_speed(1e-3);
    let x0 = Vector2::new(2.0, 0.0);
    let trace = simulate(&ds, &Nominal::new(&ds, ball), x0, &settings).unwrap();
    let min_sample = trace
        .samples
        .iter()
        .map(|s| s.safety)
        .fold(f64::INFINITY, f64::min);
    assert!(min_sample > 0.1, "{min_sample}");
    let lowest = trace.lowest_safety.unwrap();
    assert_eq!(lowest.value, -0.05);
    assert_eq!(lowest.time, 0.125);
    assert_eq!(lowest.state, Vector2::new(1.75, 0.0));
    // Against the stage states recomputed from every step start (the last is not integrated).
    let n = trace.samples.len();
    let independent = trace.samples[..n - 1]
        .iter()
        .flat_map(|s| stage_states(&ds, s.state, settings.step))
        .chain([trace.samples[n - 1].state])
        .map(|y| ball.value(&y))
        .fold(f64::INFINITY, f64::min);
    assert_eq!(independent, lowest.value);
}
