//! The paper's claims on fixed cases (Table I grazing case, head-on stall) with asserted numbers.

use closed_loop::{simulate, MetricSettings, Metrics, RunOutcome, RunSettings, Trace};
use ds_models::{Flow, LinearDs, SpiralDs, SpiralSettings};
use geometry::{Ball, SafetyFunction};
use nalgebra::{Matrix2, Vector2};
use reach_value::{ClosedFormSettings, ClosedFormValue};
use safety_qp::{
    CbfOnH, CbfOnHSettings, CbfOnV, CbfOnVSettings, InfeasiblePolicy, ModulationFilter,
    ModulationSettings, Nominal, StackedFilter, StackedSettings, TailEffect,
};

/// The lowest h over every RK4 stage of a run.
fn lowest(trace: &Trace<2>) -> f64 {
    trace.lowest_safety.unwrap().value
}

fn metric_settings() -> MetricSettings {
    MetricSettings::default()
        .with_intervention_threshold(1e-9)
        .with_boundary_band(0.1)
}

/// The grazing setting: spiral from x0, a ball touching the nominal arc from outside with a
/// clearance of 3% of its radius at the point reached at t = 1 s.
fn grazing() -> (SpiralDs, Vector2<f64>, Ball<2>) {
    let ds = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.5)
            .with_angular_rate(2.0)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap();
    let x0 = Vector2::new(2.5, 0.0);
    let p = ds.flow(&x0, 1.0);
    let v = ds_models::DynamicalSystem::velocity(&ds, &p);
    // The unit normal to the path at p pointing away from the attractor.
    let mut n = Vector2::new(-v.y, v.x).normalize();
    if n.dot(&p) < 0.0 {
        n = -n;
    }
    let r = 0.3;
    let ball = Ball::new(p + n * (r * 1.03), r).unwrap();
    (ds, x0, ball)
}

#[test]
fn grazing_spiral_cbf_on_v_never_intervenes_the_baselines_do() {
    let (ds, x0, ball) = grazing();
    let settings = RunSettings::default()
        .with_step(0.01)
        .with_duration(12.0)
        .with_goal_tolerance(0.02)
        .with_stop_at_goal(false)
        .with_stall_speed(1e-3);
    let nominal = simulate(&ds, &Nominal::new(&ds, ball), x0, &settings).unwrap();
    let clearance = nominal
        .samples
        .iter()
        .map(|s| s.safety)
        .fold(f64::INFINITY, f64::min);
    assert!(
        clearance > 0.0 && clearance < 0.03 * 0.3 + 1e-4,
        "nominal clearance {clearance}"
    );
    // Inside the steps too, the nominal arc stays out of the ball.
    assert!(lowest(&nominal) > 0.0 && lowest(&nominal) <= clearance);

    let value = ClosedFormValue::new(&ds, ball, ClosedFormSettings::default()).unwrap();
    let on_v = CbfOnV::new(
        &ds,
        &value,
        ball,
        CbfOnVSettings::default()
            .with_value_gain(1.0)
            .with_infeasible(InfeasiblePolicy::Priority),
    )
    .unwrap();
    let run = simulate(&ds, &on_v, x0, &settings).unwrap();
    let m = Metrics::of(&run, &nominal, &metric_settings());
    assert_eq!(m.intervention_rate, 0.0);
    assert_eq!(m.total_effort, 0.0);
    // Bit for bit the nominal trajectory.
    assert!(run
        .samples
        .iter()
        .zip(&nominal.samples)
        .all(|(a, b)| a.state == b.state));
    assert_eq!(run.lowest_safety, nominal.lowest_safety);

    let on_h = CbfOnH::new(&ds, ball, CbfOnHSettings::default().with_safety_gain(1.0)).unwrap();
    let run_h = simulate(&ds, &on_h, x0, &settings).unwrap();
    let m_h = Metrics::of(&run_h, &nominal, &metric_settings());
    assert!(
        m_h.intervention_rate > 0.0 && m_h.path_deviation > 0.0,
        "{m_h:?}"
    );
    assert!(m_h.min_safety >= 0.0);
    assert!(lowest(&run_h) >= 0.0, "{}", lowest(&run_h));

    for tail in [TailEffect::Removed, TailEffect::Present] {
        let modulation = ModulationFilter::new(
            &ds,
            vec![ball],
            ModulationSettings::default().with_tail_effect(tail),
        )
        .unwrap();
        let run_m = simulate(&ds, &modulation, x0, &settings).unwrap();
        let m_m = Metrics::of(&run_m, &nominal, &metric_settings());
        assert!(
            m_m.intervention_rate > 0.0 && m_m.path_deviation > 0.0,
            "{tail:?}: {m_m:?}"
        );
        assert!(lowest(&run_m) >= 0.0, "{tail:?}: {}", lowest(&run_m));
    }
}

#[test]
fn head_on_baselines_stall_the_stacked_filter_reaches_the_goal() {
    let ds = LinearDs::new(-Matrix2::identity(), Vector2::zeros()).unwrap();
    let ball = Ball::new(Vector2::new(2.0, 0.0), 0.5).unwrap();
    let x0 = Vector2::new(4.0, 0.0);
    let settings = RunSettings::default()
        .with_step(0.01)
        .with_duration(20.0)
        .with_goal_tolerance(0.05)
        .with_stop_at_goal(true)
        .with_stall_speed(1e-3);
    let stall = Vector2::new(2.5, 0.0);

    let on_h = CbfOnH::new(&ds, ball, CbfOnHSettings::default().with_safety_gain(1.0)).unwrap();
    let trace = simulate(&ds, &on_h, x0, &settings).unwrap();
    assert!(
        (trace.final_state().unwrap() - stall).norm() < 1e-3,
        "{:?}",
        trace.final_state()
    );
    assert!(
        matches!(trace.outcome, RunOutcome::Stalled { .. }),
        "{:?}",
        trace.outcome
    );

    let modulation = ModulationFilter::new(
        &ds,
        vec![ball],
        ModulationSettings::default().with_tail_effect(TailEffect::Removed),
    )
    .unwrap();
    let trace = simulate(&ds, &modulation, x0, &settings).unwrap();
    assert!(
        (trace.final_state().unwrap() - stall).norm() < 1e-2,
        "{:?}",
        trace.final_state()
    );
    assert!(
        matches!(trace.outcome, RunOutcome::Stalled { .. }),
        "{:?}",
        trace.outcome
    );

    // Off the line by 1e-2 both baselines escape (docs/math.md, "Ties and head-on").
    let off = Vector2::new(4.0, 1e-2);
    for escaped in [
        simulate(&ds, &on_h, off, &settings).unwrap(),
        simulate(&ds, &modulation, off, &settings).unwrap(),
    ] {
        assert!(
            matches!(escaped.outcome, RunOutcome::Reached { .. }),
            "{:?}",
            escaped.outcome
        );
        assert!(lowest(&escaped) > 0.0, "{}", lowest(&escaped));
    }

    let value = ClosedFormValue::new(&ds, ball, ClosedFormSettings::default()).unwrap();
    let stacked = StackedFilter::new(
        &ds,
        &value,
        ball,
        StackedSettings::default()
            .with_value_gain(1.0)
            .with_safety_gain(1.0)
            .with_infeasible(InfeasiblePolicy::Priority),
    )
    .unwrap();
    let trace = simulate(&ds, &stacked, x0, &settings).unwrap();
    let RunOutcome::Reached { time } = trace.outcome else {
        panic!("{:?}", trace.outcome)
    };
    let min_h = trace
        .samples
        .iter()
        .map(|s| ball.value(&s.state))
        .fold(f64::INFINITY, f64::min);
    assert!(min_h > 0.0, "min h {min_h}");
    assert!(lowest(&trace) > 0.0 && lowest(&trace) <= min_h);
    // The detour around the ball costs about a second over the nominal ln(4 / 0.05) = 4.38 s
    // (5.35 s measured).
    assert!(time < 6.0, "goal at {time} s");
    println!("stacked head-on: goal at {time:.2} s, min h {min_h:.3}");
}
