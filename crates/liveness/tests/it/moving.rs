//! `closed_loop::simulate_moving`, the loop the benchmark runs on: the obstacles are moved to
//! every RK4 stage's time before the filter sees the state.

use closed_loop::{simulate, simulate_moving, RunSettings};
use ds_models::LinearDs;
use geometry::{Ball, SafetyFunction};
use nalgebra::{Matrix2, Vector2};
use safety_qp::{CbfOnH, CbfOnHSettings, Nominal};

fn settings(duration: f64) -> RunSettings {
    RunSettings::default()
        .with_step(0.01)
        .with_duration(duration)
        .with_goal_tolerance(0.05)
        .with_stop_at_goal(true)
        .with_stall_speed(1e-3)
}

fn decay() -> LinearDs<2> {
    LinearDs::new(-Matrix2::identity(), Vector2::zeros()).unwrap()
}

#[test]
fn without_motion_it_is_simulate() {
    let ds = decay();
    let ball = Ball::new(Vector2::new(1.0, 0.1), 0.3).unwrap();
    let filter = CbfOnH::new(&ds, ball, CbfOnHSettings::default().with_safety_gain(1.0)).unwrap();
    let x0 = Vector2::new(2.5, 0.0);
    let plain = simulate(&ds, &filter, x0, &settings(8.0)).unwrap();
    let mut f = &filter;
    let moved = simulate_moving(&ds, &mut f, x0, &settings(8.0), |_, _| {
        Ok::<(), closed_loop::Error>(())
    })
    .unwrap();
    assert_eq!(plain, moved);
    assert!(plain.lowest_safety.unwrap().value >= 0.0);
}

#[test]
fn the_update_comes_before_every_evaluation_at_its_stage_time() {
    let ds = decay();
    let mut filter = Nominal::new(&ds, Ball::new(Vector2::new(5.0, 5.0), 0.5).unwrap());
    let mut times = Vec::new();
    let run = settings(0.03).with_stop_at_goal(false);
    simulate_moving(&ds, &mut filter, Vector2::new(1.0, 0.0), &run, |_, t| {
        times.push(t);
        Ok::<(), closed_loop::Error>(())
    })
    .unwrap();
    let h = 0.01;
    let mut expected = Vec::new();
    for k in 0..3 {
        let t = k as f64 * h;
        expected.extend([t, t + h / 2.0, t + h / 2.0, t + h]);
    }
    expected.push(3.0 * h);
    assert_eq!(times.len(), expected.len());
    for (a, b) in times.iter().zip(&expected) {
        assert!((a - b).abs() < 1e-15, "{times:?}");
    }
}

/// A ball crossing the path of x' = -x from (2, 0): the run's lowest h is measured against the
/// ball where it is at each stage, and agrees with h along the exact flow against the moving
/// ball (the RK4 stage states are within O(step^2) of it); with the ball held at its start the
/// lowest h is another.
#[test]
fn the_filter_sees_each_obstacle_where_it_is() {
    let ds = decay();
    let radius = 0.2;
    let centre = |t: f64| Vector2::new(0.8, -1.0 + 0.8 * t);
    let x0 = Vector2::new(2.0, 0.0);
    let run = settings(6.0);
    let mut filter = Nominal::new(&ds, Ball::new(centre(0.0), radius).unwrap());
    let trace = simulate_moving(&ds, &mut filter, x0, &run, |f, t| {
        *f = Nominal::new(
            &ds,
            Ball::new(centre(t), radius).map_err(liveness::Error::from)?,
        );
        Ok::<(), liveness::Error>(())
    })
    .unwrap();
    let lowest = trace.lowest_safety.unwrap();
    // Independent: min over a fine grid of ||x0 e^{-t} - c(t)|| - r.
    let exact = (0..=60_000)
        .map(|k| k as f64 * 1e-4)
        .map(|t| (x0 * (-t).exp() - centre(t)).norm() - radius)
        .fold(f64::INFINITY, f64::min);
    assert!(exact < 0.0, "the ball crosses the nominal path");
    assert!((lowest.value - exact).abs() < 2e-3, "{lowest:?} vs {exact}");
    let c = centre(lowest.time);
    let ball = Ball::new(c, radius).unwrap();
    assert!((ball.value(&lowest.state) - lowest.value).abs() < 1e-12);
    let still = simulate(
        &ds,
        &Nominal::new(&ds, Ball::new(centre(0.0), radius).unwrap()),
        x0,
        &run,
    )
    .unwrap();
    assert!(still.lowest_safety.unwrap().value > exact + 0.1);
}

#[derive(Debug, PartialEq)]
enum Stop {
    Settings(closed_loop::Error),
    Refused { time: f64 },
}

impl From<closed_loop::Error> for Stop {
    fn from(e: closed_loop::Error) -> Self {
        Stop::Settings(e)
    }
}

#[test]
fn an_update_error_stops_the_run_and_is_returned() {
    let ds = decay();
    let mut filter = Nominal::new(&ds, Ball::new(Vector2::new(5.0, 5.0), 0.5).unwrap());
    let mut calls_after = 0;
    let result = simulate_moving(
        &ds,
        &mut filter,
        Vector2::new(2.0, 0.0),
        &settings(5.0),
        |_, t| {
            if t >= 0.5 {
                calls_after += 1;
                return Err(Stop::Refused { time: t });
            }
            Ok(())
        },
    );
    assert_eq!(result.unwrap_err(), Stop::Refused { time: 0.5 });
    assert_eq!(calls_after, 1, "nothing runs after the refusal");
    // Settings are checked first and come back through From.
    let bad = settings(5.0).with_step(f64::NAN);
    let result = simulate_moving(&ds, &mut filter, Vector2::new(2.0, 0.0), &bad, |_, _| {
        Ok::<(), Stop>(())
    });
    assert_eq!(
        result.unwrap_err(),
        Stop::Settings(closed_loop::Error::NotFinite { what: "step" })
    );
}
