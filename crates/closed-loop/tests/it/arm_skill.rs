//! A pose skill on the simulated arm (`simulate_arm`): a linear DS on the SE(3) goal chart,
//! x_hat_dot = -x_hat, whose pose path is known in closed form (x_hat(t) = e^{-t} x_hat_0), run
//! through the filter at 100 Hz and the arm crate's 1 kHz shaper and plant.

use arm::{fr3, solve_pose, JointLimits, JointVector, PoseSolveSettings, SerialChain};
use closed_loop::{
    simulate_arm, ArmOutcome, ArmRunError, ArmRunSettings, ArmScene, ArmSetup, MetricSettings,
    Metrics, StaticObstacle,
};
use ds_models::LinearDs;
use geometry::Ball;
use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};
use reach_value::{ChartSafety, ClosedFormSettings, ClosedFormValue};
use safety_qp::{BarrierFilter, BarrierSettings, CbfOnH, CbfOnHSettings, FilterStatus, Nominal};
use se3::GoalChart;

/// The goal: 0.45 m in front of the base, 0.35 m up, the gripper pointing down.
fn goal() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.45, 0.0, 0.35),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
    )
}

/// The chart start: 20 cm and about 0.4 rad from the goal.
const START: [f64; 6] = [0.05, 0.18, -0.06, 0.2, -0.25, 0.2];

fn setup(chart: &GoalChart) -> ArmSetup {
    let chain = SerialChain::fr3();
    let limits = JointLimits::fr3();
    let pose = chart.pose(&Vector6::from_column_slice(&START)).unwrap();
    let start = solve_pose(
        &chain,
        &limits,
        &JointVector::from(fr3::HOME),
        &pose,
        &PoseSolveSettings::default(),
    )
    .unwrap();
    ArmSetup {
        chain,
        limits,
        start,
    }
}

fn ds() -> LinearDs<6> {
    LinearDs::new(-Matrix6::identity(), Vector6::zeros()).unwrap()
}

fn far_ball() -> Ball<3> {
    Ball::new(Vector3::new(0.0, 0.0, 5.0), 0.05).unwrap()
}

#[test]
fn the_arm_tracks_the_chart_flow_and_reaches_the_goal() {
    let chart = GoalChart::new(goal()).unwrap();
    let ds = ds();
    let setup = setup(&chart);
    let mut filter = Nominal::new(&ds, ChartSafety::new(goal(), far_ball()).unwrap());
    let settings = ArmRunSettings::default().with_duration(15.0);
    let trace = simulate_arm(
        &chart,
        &mut filter,
        &mut StaticObstacle(far_ball()),
        &setup,
        &settings,
    )
    .unwrap();
    let ArmOutcome::Reached { time } = trace.outcome else {
        panic!("{:?}", trace.outcome)
    };
    // x_hat(t) = e^{-t} x_hat_0 is within 1 cm / 0.05 rad of the goal after about ln(20) = 3 s
    // (the translation part bounds the position error); the shapers add a lag of a fraction of
    // a second.
    assert!((2.0..6.0).contains(&time), "{time}");
    assert_eq!(trace.limit_violations, 0);
    // The TCP follows the closed-form path: within 2 cm of p(e^{-t} x_hat_0) at every tick, and
    // within 3 cm of some point of it (the lag moves along the path, not off it).
    let x0 = Vector6::from_column_slice(&START);
    let path: Vec<Vector3<f64>> = (0..=2000)
        .map(|k| se3::chart_position(&goal(), &(x0 * (-(k as f64) * 0.005).exp())))
        .collect();
    let mut worst_time_aligned = 0.0f64;
    let mut worst_off_path = 0.0f64;
    for s in &trace.samples {
        let exact = se3::chart_position(&goal(), &(x0 * (-s.time).exp()));
        worst_time_aligned = worst_time_aligned.max((s.position - exact).norm());
        let off = path
            .iter()
            .map(|p| (p - s.position).norm())
            .fold(f64::INFINITY, f64::min);
        worst_off_path = worst_off_path.max(off);
    }
    assert!(worst_time_aligned < 0.025, "{worst_time_aligned}");
    assert!(worst_off_path < 0.003, "{worst_off_path}");
    // The whole pose follows the flow: the chart path e^{-t} x_hat_0 is the ray toward 0, and
    // the measured chart states (orientation included) stay on it; an angular twist in the wrong
    // frame would turn them off it even where the loop still converges.
    let direction = x0.normalize();
    let off_ray = trace
        .samples
        .iter()
        .map(|s| (s.chart - direction * s.chart.dot(&direction)).norm())
        .fold(0.0f64, f64::max);
    assert!(off_ray < 0.005, "{off_ray}");
    // The commanded twist is the chart velocity's: the nominal run has no correction.
    assert!(trace
        .samples
        .iter()
        .all(|s| s.correction == Vector6::zeros()));
    assert_eq!(trace.samples[0].time, 0.0);
    assert!((trace.samples[1].time - 0.01).abs() < 1e-12);
}

#[test]
fn the_distance_cbf_keeps_the_tcp_out_of_a_ball_the_nominal_path_enters() {
    let chart = GoalChart::new(goal()).unwrap();
    let ds = ds();
    let setup = setup(&chart);
    let x0 = Vector6::from_column_slice(&START);
    // A 4 cm ball centred 1 cm off the closed-form path, a third of the way to the goal.
    let on_path = se3::chart_position(&goal(), &(x0 * (-0.4f64).exp()));
    let centre = on_path + Vector3::new(0.0, 0.0, 0.01);
    let ball = Ball::new(centre, 0.04).unwrap();
    let settings = ArmRunSettings::default().with_duration(20.0);
    let mut nominal = Nominal::new(&ds, ChartSafety::new(goal(), ball).unwrap());
    let free = simulate_arm(
        &chart,
        &mut nominal,
        &mut StaticObstacle(ball),
        &setup,
        &settings,
    )
    .unwrap();
    let entered = free.lowest_safety.unwrap().0;
    assert!(
        entered < -0.02,
        "the nominal run should enter the ball: {entered}"
    );
    let mut cbf = CbfOnH::new(
        &ds,
        ChartSafety::new(goal(), ball).unwrap(),
        CbfOnHSettings::default().with_safety_gain(5.0),
    )
    .unwrap();
    let trace = simulate_arm(
        &chart,
        &mut cbf,
        &mut StaticObstacle(ball),
        &setup,
        &settings,
    )
    .unwrap();
    let (lowest, _, _) = trace.lowest_safety.unwrap();
    // Held at 100 Hz behind the shapers' lag, the TCP may graze the surface by millimetres,
    // never more (measured: see the assertion's message on failure).
    assert!(lowest > -0.005, "{lowest}");
    assert_eq!(trace.limit_violations, 0);
    assert!(
        matches!(trace.outcome, ArmOutcome::Reached { .. }),
        "{:?}",
        trace.outcome
    );
    // The position trace feeds the paper's metrics: the CBF intervened, before the closest
    // approach, and h matches the trace's own.
    let g = goal().translation.vector;
    let m = Metrics::of(
        &trace.position_trace(&g),
        &free.position_trace(&g),
        &MetricSettings::default(),
    );
    assert!(m.active_fraction > 0.0 && m.active_fraction < 1.0, "{m:?}");
    assert!(m.intervention_lead.unwrap() >= 0.0, "{m:?}");
    assert!(m.min_safety >= lowest - 1e-12);
}

/// A scene whose obstacle cannot be moved at its second tick.
struct Failing(Ball<3>);

impl<F> ArmScene<F> for Failing {
    type Obstacle = Ball<3>;
    fn obstacle(&self, _time: f64) -> Result<Ball<3>, ArmRunError> {
        Ok(self.0)
    }
    fn update(&mut self, time: f64, _filter: &mut F) -> Result<(), ArmRunError> {
        if time > 0.005 {
            Err(ArmRunError::Scene("lost track of the obstacle".into()))
        } else {
            Ok(())
        }
    }
}

#[test]
fn a_failure_keeps_the_trace_and_bad_settings_are_refused() {
    let chart = GoalChart::new(goal()).unwrap();
    let ds = ds();
    let setup = setup(&chart);
    let mut filter = Nominal::new(&ds, ChartSafety::new(goal(), far_ball()).unwrap());
    let trace = simulate_arm(
        &chart,
        &mut filter,
        &mut Failing(far_ball()),
        &setup,
        &ArmRunSettings::default(),
    )
    .unwrap();
    let ArmOutcome::Failed { time, error } = &trace.outcome else {
        panic!("{:?}", trace.outcome)
    };
    assert!((time - 0.01).abs() < 1e-12, "{time}");
    assert!(matches!(error, ArmRunError::Scene(_)));
    assert_eq!(trace.samples.len(), 1);

    for settings in [
        ArmRunSettings::default().with_control_period(0.0105),
        ArmRunSettings::default().with_duration(f64::NAN),
        ArmRunSettings::default().with_goal_position_tolerance(-1.0),
        ArmRunSettings::default().with_duration(1e9),
    ] {
        let err = simulate_arm(
            &chart,
            &mut filter,
            &mut StaticObstacle(far_ball()),
            &setup,
            &settings,
        )
        .unwrap_err();
        assert!(matches!(err, ArmRunError::Setting(_)), "{err:?}");
    }
    let mut outside = setup.clone();
    outside.start[3] = 0.5;
    let err = simulate_arm(
        &chart,
        &mut filter,
        &mut StaticObstacle(far_ball()),
        &outside,
        &ArmRunSettings::default(),
    )
    .unwrap_err();
    assert!(
        matches!(err, ArmRunError::Arm(arm::Error::OutsideLimits { .. })),
        "{err:?}"
    );
}

type Barrier<'a> = BarrierFilter<Vec<ClosedFormValue<&'a LinearDs<6>, ChartSafety<Ball<3>>>>, 6>;

/// A ball that jumps onto the path at `jump` s; records when it was asked to update the filter.
struct Jumping {
    far: Ball<3>,
    near: Ball<3>,
    jump: f64,
    updates: Vec<f64>,
}

impl Jumping {
    fn at(&self, time: f64) -> Ball<3> {
        if time < self.jump {
            self.far
        } else {
            self.near
        }
    }
}

impl<'a> ArmScene<Barrier<'a>> for Jumping {
    type Obstacle = Ball<3>;
    fn obstacle(&self, time: f64) -> Result<Ball<3>, ArmRunError> {
        Ok(self.at(time))
    }
    fn update(&mut self, time: f64, filter: &mut Barrier<'a>) -> Result<(), ArmRunError> {
        self.updates.push(time);
        let ball = self.at(time);
        filter.values_mut()[0]
            .set_safety(ChartSafety::new(goal(), ball).unwrap())
            .map_err(|e| ArmRunError::Scene(e.to_string()))
    }
}

#[test]
fn a_moved_obstacle_reaches_the_filter_before_its_tick() {
    let chart = GoalChart::new(goal()).unwrap();
    let ds = ds();
    let setup = setup(&chart);
    let x0 = Vector6::from_column_slice(&START);
    let near = Ball::new(se3::chart_position(&goal(), &(x0 * (-0.8f64).exp())), 0.04).unwrap();
    let value = ClosedFormValue::new(
        &ds,
        ChartSafety::new(goal(), far_ball()).unwrap(),
        ClosedFormSettings::default(),
    )
    .unwrap();
    let mut filter: Barrier<'_> =
        BarrierFilter::new(vec![value], BarrierSettings::default()).unwrap();
    let mut scene = Jumping {
        far: far_ball(),
        near,
        jump: 0.25,
        updates: Vec::new(),
    };
    let trace = simulate_arm(
        &chart,
        &mut filter,
        &mut scene,
        &setup,
        &ArmRunSettings::default().with_duration(30.0),
    )
    .unwrap();
    // One update per tick, at the tick's time, before its filter call.
    assert_eq!(scene.updates.len(), trace.samples.len());
    for (u, s) in scene.updates.iter().zip(&trace.samples) {
        assert_eq!(*u, s.time);
    }
    // Before the jump the future is safe and the filter passes f through; at the first tick after
    // it the filter already acts on the moved ball (V < 0 there: the path runs through it).
    for s in &trace.samples {
        if s.time < 0.25 {
            assert_eq!(s.status, FilterStatus::Passthrough, "{}", s.time);
        }
    }
    let first = trace.samples.iter().find(|s| s.time >= 0.25).unwrap();
    assert!(first.value.unwrap() < 0.0, "{:?}", first.value);
    assert_ne!(first.status, FilterStatus::Passthrough);
    let (lowest, _, _) = trace.lowest_safety.unwrap();
    assert!(lowest > -0.005, "{lowest}");
    assert!(
        matches!(trace.outcome, ArmOutcome::Reached { .. }),
        "{:?}",
        trace.outcome
    );
}

#[test]
fn latency_is_checked_and_delays_the_command() {
    let chart = GoalChart::new(goal()).unwrap();
    let ds = ds();
    let setup = setup(&chart);
    let mut filter = Nominal::new(&ds, ChartSafety::new(goal(), far_ball()).unwrap());
    let run = |latency: f64, filter: &mut Nominal<&LinearDs<6>, ChartSafety<Ball<3>>>| {
        simulate_arm(
            &chart,
            filter,
            &mut StaticObstacle(far_ball()),
            &setup,
            &ArmRunSettings::default()
                .with_duration(0.5)
                .with_stop_at_goal(false)
                .with_latency(latency),
        )
    };
    for bad in [-0.001, 0.0105, 0.02, f64::NAN] {
        assert!(
            matches!(run(bad, &mut filter), Err(ArmRunError::Setting(_))),
            "{bad}"
        );
    }
    let now = run(0.0, &mut filter).unwrap();
    let late = run(0.01, &mut filter).unwrap();
    // At the first ticks the arm has barely moved; with a 10 ms latency it starts 10 ms later,
    // so its TCP lags the immediate run's.
    let moved = |t: &closed_loop::ArmTrace, k: usize| {
        (t.samples[k].position - t.samples[0].position).norm()
    };
    assert!(
        moved(&late, 5) < moved(&now, 5),
        "{} {}",
        moved(&late, 5),
        moved(&now, 5)
    );
    assert!(moved(&late, 5) > 0.0);
}
