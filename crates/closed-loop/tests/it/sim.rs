use closed_loop::{
    simulate, simulate_sampled, Error, Hold, MetricSettings, Metrics, RunOutcome, RunSettings,
    SampledSettings, Trace,
};
use ds_models::{Flow, SpiralDs, SpiralSettings};
use geometry::Ball;
use nalgebra::Vector2;
use safety_qp::{FilterOutcome, FilterStatus, Nominal, SafetyFilter};

fn spiral() -> SpiralDs {
    SpiralDs::new(SpiralSettings {
        decay_rate: 0.5,
        angular_rate: 2.0,
        attractor: Vector2::zeros(),
    })
    .unwrap()
}

fn far_ball() -> Ball<2> {
    Ball::new(Vector2::new(10.0, 10.0), 1.0).unwrap()
}

pub const RUN: RunSettings = RunSettings {
    step: 0.01,
    duration: 6.0,
    goal_tolerance: 0.01,
    stop_at_goal: false,
    stall_speed: 1e-3,
};

#[test]
fn rk4_and_sampled_runs_follow_the_exact_flow() {
    let ds = spiral();
    let nominal = Nominal::new(&ds, far_ball());
    let x0 = Vector2::new(2.0, -1.0);
    let trace = simulate(&ds, &nominal, x0, &RUN).unwrap();
    assert_eq!(trace.samples.len(), 601);
    let worst = trace
        .samples
        .iter()
        .map(|s| (s.state - ds.flow(&x0, s.time)).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1e-8, "{worst}");
    let sampled = SampledSettings {
        plant_step: 0.001,
        control_period: 0.01,
        hold: Hold::Correction,
        duration: 6.0,
        goal_tolerance: 0.01,
        stop_at_goal: false,
        stall_speed: 1e-3,
    };
    let trace = simulate_sampled(&ds, &nominal, &far_ball(), x0, &sampled).unwrap();
    assert_eq!(trace.samples.len(), 6001);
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
        &SampledSettings {
            hold: Hold::Command,
            ..sampled
        },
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
        &RUN,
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
        &RunSettings {
            duration: 1.0,
            ..RUN
        },
    )
    .unwrap();
    let nominal = simulate(
        &ds,
        &Nominal::new(&ds, far_ball()),
        Vector2::new(2.0, 0.0),
        &RunSettings {
            duration: 1.0,
            ..RUN
        },
    )
    .unwrap();
    let m = Metrics::of(
        &run,
        &nominal,
        &MetricSettings {
            intervention_threshold: 1e-9,
            boundary_band: 10.0,
        },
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
        &MetricSettings {
            intervention_threshold: 1e-9,
            boundary_band: 0.0,
        },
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
    // Jerk of a smooth command is close to the analytic third derivative of the spiral,
    // |x'''| = |A^3 x| = (sigma^2 + omega^2)^{3/2} |x| with the state norm decaying.
    assert!(z.jerk_rms > 0.0 && z.jerk_rms < 4.25f64.powf(1.5) * 2.0 + 1e-6);
}

#[test]
fn settings_are_validated() {
    let ds = spiral();
    let nominal = Nominal::new(&ds, far_ball());
    let x0 = Vector2::new(1.0, 0.0);
    assert!(matches!(
        simulate(&ds, &nominal, x0, &RunSettings { step: 0.0, ..RUN }),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        simulate(
            &ds,
            &nominal,
            x0,
            &RunSettings {
                duration: f64::NAN,
                ..RUN
            }
        ),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        simulate(&ds, &nominal, Vector2::new(f64::NAN, 0.0), &RUN),
        Err(Error::NotFinite { .. })
    ));
    let sampled = SampledSettings {
        plant_step: 0.003,
        control_period: 0.01,
        hold: Hold::Command,
        duration: 1.0,
        goal_tolerance: 0.01,
        stop_at_goal: true,
        stall_speed: 0.0,
    };
    assert!(matches!(
        simulate_sampled(&ds, &nominal, &far_ball(), x0, &sampled),
        Err(Error::PeriodNotMultiple { .. })
    ));
    let _: Option<Trace<2>> = None;
}
