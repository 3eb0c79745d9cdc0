//! The filter over k obstacles (`BarrierFilter`, docs/math.md "One filter over k obstacles"):
//! exactly no correction where every V_i >= 0; per-obstacle values and the union's agree; every
//! row holds and the tick equals Clarabel's QP over the same rows (exact and Clarabel paths);
//! moved obstacles equal freshly built ones; bad settings are typed errors.

use ds_models::{DynamicalSystem, SpiralDs, SpiralSettings};
use geometry::{Ball, SafetyFunction, Translated, Union};
use nalgebra::{Vector2, Vector3};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{
    ClosedFormSettings, ClosedFormValue, RolloutSettings, RolloutValue, ValueFunction,
};
use safety_qp::{
    BarrierFilter, BarrierSettings, ClarabelQp, Constraint, Error, FilterStatus, Recovery,
    SafetyFilter, MAX_OBSTACLES,
};

fn spiral(rng: &mut SmallRng) -> SpiralDs {
    SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(rng.random_range(0.2..1.0))
            .with_angular_rate(rng.random_range(-3.0..3.0))
            .with_attractor(Vector2::zeros()),
    )
    .unwrap()
}

/// k balls clear of the attractor (surface at least 0.15 from it).
fn balls(rng: &mut SmallRng, k: usize) -> Vec<Ball<2>> {
    (0..k)
        .map(|_| {
            let r = rng.random_range(0.15..0.5);
            let d = r + rng.random_range(0.15..2.0);
            let a = rng.random_range(0.0..std::f64::consts::TAU);
            Ball::new(Vector2::new(d * a.cos(), d * a.sin()), r).unwrap()
        })
        .collect()
}

fn state(rng: &mut SmallRng) -> Vector2<f64> {
    Vector2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0))
}

/// The V-row recovery (`Recovery::Imminent`), whose every tick is the QP over the documented
/// rows; the default escape's recovery ticks are checked in `escape.rs`.
pub(crate) fn v_rows() -> BarrierSettings {
    BarrierSettings::default().with_recovery(Recovery::Imminent { within: 1.0 })
}

#[test]
fn a_state_whose_future_is_safe_for_every_obstacle_passes_through_unchanged() {
    let mut rng = SmallRng::seed_from_u64(120);
    let (mut safe, mut unsafe_) = (0, 0);
    for _ in 0..40 {
        let ds = spiral(&mut rng);
        let obstacles = balls(&mut rng, 3);
        let values: Vec<_> = obstacles
            .iter()
            .map(|b| ClosedFormValue::new(&ds, *b, ClosedFormSettings::default()).unwrap())
            .collect();
        let filter = BarrierFilter::new(
            values.iter().collect::<Vec<_>>(),
            BarrierSettings::default(),
        )
        .unwrap();
        for _ in 0..50 {
            let x = state(&mut rng);
            if obstacles.iter().any(|b| b.value(&x) <= 0.0) {
                continue;
            }
            filter.reset();
            let tick = filter.filter(&x).unwrap();
            let samples: Vec<_> = values.iter().map(|v| v.evaluate(&x).unwrap()).collect();
            let v = samples
                .iter()
                .map(|s| s.value)
                .fold(f64::INFINITY, f64::min);
            let h = obstacles
                .iter()
                .map(|b| b.value(&x))
                .fold(f64::INFINITY, f64::min);
            assert_eq!(tick.value, Some(v));
            assert_eq!(tick.safety, h);
            if v >= 0.0 {
                safe += 1;
                assert_eq!(tick.status, FilterStatus::Passthrough, "x = {x:?}, V = {v}");
                assert_eq!(tick.command, ds.velocity(&x));
                assert_eq!(tick.correction, Vector2::zeros());
            } else if samples
                .iter()
                .any(|s| s.value < 0.0 && s.minimiser.time <= 1.0)
            {
                // An imminent threat (tau* within the default look-ahead) is always acted on.
                unsafe_ += 1;
                assert_ne!(tick.status, FilterStatus::Passthrough, "x = {x:?}, V = {v}");
            }
        }
    }
    assert!(safe > 500 && unsafe_ > 50, "{safe} safe, {unsafe_} unsafe");
}

#[test]
fn per_obstacle_values_agree_with_the_value_of_the_union() {
    let mut rng = SmallRng::seed_from_u64(121);
    let mut checked = 0;
    for _ in 0..20 {
        let ds = spiral(&mut rng);
        let obstacles = balls(&mut rng, 4);
        let union = Union::new(obstacles.clone()).unwrap();
        let whole = ClosedFormValue::new(&ds, &union, ClosedFormSettings::default()).unwrap();
        let whole_rollout = RolloutValue::new(&ds, &union, RolloutSettings::default()).unwrap();
        let parts: Vec<_> = obstacles
            .iter()
            .map(|b| ClosedFormValue::new(&ds, *b, ClosedFormSettings::default()).unwrap())
            .collect();
        for _ in 0..25 {
            let x = state(&mut rng);
            let min_parts = parts
                .iter()
                .map(|v| v.evaluate(&x).unwrap().value)
                .fold(f64::INFINITY, f64::min);
            let v = whole.evaluate(&x).unwrap().value;
            let r = whole_rollout.evaluate(&x).unwrap().value;
            // min over tau of min over i = min over i of min over tau; each search resolves its
            // minimum to value_tolerance (1e-7), the rollout follows the flow to its tolerances.
            // The union's cap is the smallest clearance, each part's its own: compare below it.
            let cap = parts.iter().map(|p| p.cap()).fold(f64::INFINITY, f64::min);
            if min_parts < cap {
                assert!(
                    (v - min_parts).abs() < 1e-6,
                    "x = {x:?}: {v} vs {min_parts}"
                );
                assert!(
                    (r - min_parts).abs() < 1e-5,
                    "x = {x:?}: {r} vs {min_parts}"
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 300, "{checked}");
}

/// The documented CBF row on h of ball `b` at x for the nominal f, on h - `margin`.
fn h_row(b: &Ball<2>, x: &Vector2<f64>, f: &Vector2<f64>, gain: f64, margin: f64) -> Constraint<2> {
    let h = b.evaluate(x);
    Constraint {
        normal: h.gradient,
        slack: 0.0,
        bound: -(h.gradient.dot(f) + gain * (h.value - margin)),
    }
}

/// The rows a fresh filter (nothing in recovery yet) builds at x, by the documented rule.
fn documented_rows<V: ValueFunction<2>>(
    values: &[V],
    obstacles: &[Ball<2>],
    settings: &BarrierSettings,
    f: &Vector2<f64>,
    x: &Vector2<f64>,
) -> Vec<Constraint<2>> {
    let mut h_rows = vec![];
    let mut v_rows = vec![];
    let m = settings.safety_margin;
    for (v, b) in values.iter().zip(obstacles) {
        let sample = v.evaluate(x).unwrap();
        let recovering = sample.value < 0.0;
        if recovering {
            h_rows.push(h_row(b, x, f, settings.safety_gain, m));
        }
        let target = if recovering {
            sample.value - m
        } else {
            sample.value
        };
        if let Recovery::Imminent { within } = settings.recovery {
            if target < 0.0 && sample.minimiser.time > within {
                continue;
            }
        }
        v_rows.push(Constraint {
            normal: sample.gradient,
            slack: 0.0,
            bound: -(sample.gradient.dot(f) + settings.value_gain * target),
        });
    }
    h_rows.extend(v_rows);
    h_rows
}

/// Counts of [`compare_with_clarabel`].
#[derive(Default)]
struct Compared {
    corrected: usize,
    many_violated: usize,
    unresolved: usize,
    infeasible: usize,
}

/// Ticks of a fresh filter at the states against Clarabel's QP over the documented rows.
fn compare_with_clarabel<D: ds_models::Flow<2>>(
    ds: &D,
    obstacles: &[Ball<2>],
    settings: BarrierSettings,
    states: &[Vector2<f64>],
    counts: &mut Compared,
) {
    let values: Vec<_> = obstacles
        .iter()
        .map(|b| ClosedFormValue::new(ds, *b, ClosedFormSettings::default()).unwrap())
        .collect();
    let filter = BarrierFilter::new(values.iter().collect::<Vec<_>>(), settings).unwrap();
    for x in states {
        if obstacles.iter().any(|b| b.value(x) <= 0.0) {
            continue;
        }
        filter.reset();
        let f = ds.velocity(x);
        let rows = documented_rows(&values, obstacles, &settings, &f, x);
        let mut reference = ClarabelQp::<2>::new(rows.len(), None).unwrap();
        let Ok(reference) = reference.solve(&rows) else {
            // Clarabel did not converge (nearly parallel rows): no reference.
            counts.unresolved += 1;
            continue;
        };
        let tick = filter.filter(x).unwrap();
        let Some(qp) = reference else {
            assert!(matches!(tick.status, FilterStatus::Infeasible { .. }));
            // The fallback keeps the h row of every obstacle (those in recovery on h - margin)
            // whenever the h rows alone can hold.
            let h_rows: Vec<_> = values
                .iter()
                .zip(obstacles)
                .map(|(v, b)| {
                    let m = if v.evaluate(x).unwrap().value < 0.0 {
                        settings.safety_margin
                    } else {
                        0.0
                    };
                    h_row(b, x, &f, settings.safety_gain, m)
                })
                .collect();
            let mut only_h = ClarabelQp::<2>::new(h_rows.len(), None).unwrap();
            if let Ok(Some(_)) = only_h.solve(&h_rows) {
                for r in &h_rows {
                    assert!(
                        r.violation(&tick.correction, 0.0) <= 1e-8 * (1.0 + r.bound.abs()),
                        "x = {x:?}: the fallback dropped an h row"
                    );
                }
                counts.infeasible += 1;
            }
            continue;
        };
        if qp.correction.norm() > 10.0 * f.norm() {
            // Beyond the filter's correction limit: treated as infeasible (the fallback).
            assert!(matches!(tick.status, FilterStatus::Infeasible { .. }));
            continue;
        }
        assert!(
            !matches!(tick.status, FilterStatus::Infeasible { .. }),
            "x = {x:?}: Clarabel solves {rows:?}"
        );
        let scale = 1.0 + qp.correction.norm();
        assert!(
            (tick.correction - qp.correction).norm() < 1e-5 * scale,
            "x = {x:?}: {:?} vs Clarabel {:?}",
            tick.correction,
            qp.correction
        );
        for r in &rows {
            assert!(r.violation(&tick.correction, 0.0) <= 1e-8 * (1.0 + r.bound.abs()));
        }
        if tick.status == FilterStatus::Corrected {
            counts.corrected += 1;
        }
        let violated = rows
            .iter()
            .filter(|r| r.violation(&Vector2::zeros(), 0.0) > 0.0)
            .count();
        if violated > 4 {
            counts.many_violated += 1;
        }
    }
}

#[test]
fn each_tick_is_the_qp_over_its_rows_on_the_exact_and_the_clarabel_path() {
    let mut rng = SmallRng::seed_from_u64(122);
    let mut counts = Compared::default();
    for recovery in [v_rows().recovery, Recovery::Plain] {
        let settings = BarrierSettings::default().with_recovery(recovery);
        for _ in 0..30 {
            let ds = spiral(&mut rng);
            let obstacles = balls(&mut rng, 6);
            let states: Vec<_> = (0..20).map(|_| state(&mut rng)).collect();
            compare_with_clarabel(&ds, &obstacles, settings, &states, &mut counts);
        }
        // Six balls on both sides of a straight rollout: gaps the rows cannot all pass (the
        // fallback's path).
        let obstacles: Vec<_> = [
            (2.0, 0.25),
            (2.0, -0.25),
            (1.5, 0.3),
            (1.5, -0.3),
            (1.0, 0.2),
            (1.0, -0.2),
        ]
        .iter()
        .map(|&(cx, cy)| Ball::new(Vector2::new(cx, cy), 0.2).unwrap())
        .collect();
        let states: Vec<_> = (0..200)
            .map(|_| Vector2::new(rng.random_range(2.35..3.0), rng.random_range(-0.4..0.4)))
            .collect();
        let line =
            ds_models::LinearDs::new(-nalgebra::Matrix2::identity(), Vector2::zeros()).unwrap();
        compare_with_clarabel(&line, &obstacles, settings, &states, &mut counts);
        // Five balls on one side of a straight rollout: many rows violated at once, and
        // compatible (Clarabel's path).
        let ds =
            ds_models::LinearDs::new(-nalgebra::Matrix2::identity(), Vector2::zeros()).unwrap();
        let obstacles: Vec<_> = [
            (2.0, 0.2),
            (1.6, 0.2),
            (1.2, 0.18),
            (0.8, 0.15),
            (2.4, 0.25),
        ]
        .iter()
        .map(|&(cx, cy)| Ball::new(Vector2::new(cx, cy), 0.18).unwrap())
        .collect();
        let states: Vec<_> = (0..200)
            .map(|_| Vector2::new(rng.random_range(2.7..3.2), rng.random_range(0.0..0.3)))
            .collect();
        compare_with_clarabel(&ds, &obstacles, settings, &states, &mut counts);
    }
    assert!(
        counts.corrected > 300
            && counts.many_violated > 50
            && counts.infeasible > 50
            && counts.unresolved < 10,
        "{} corrected, {} with > 4 violated rows, {} unresolved, {} infeasible",
        counts.corrected,
        counts.many_violated,
        counts.unresolved,
        counts.infeasible
    );
}

#[test]
fn a_moved_obstacle_gives_the_tick_of_a_filter_built_there() {
    let mut rng = SmallRng::seed_from_u64(123);
    let ds = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.5)
            .with_angular_rate(2.0)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap();
    let ball = Ball::new(Vector2::new(1.0, 0.5), 0.3).unwrap();
    let other = Ball::new(Vector2::new(-1.2, -0.4), 0.25).unwrap();
    let moving = Translated::new(ball, Vector2::zeros()).unwrap();
    let build = |first| {
        BarrierFilter::new(
            vec![
                ClosedFormValue::new(&ds, first, ClosedFormSettings::default()).unwrap(),
                ClosedFormValue::new(
                    &ds,
                    Translated::new(other, Vector2::zeros()).unwrap(),
                    ClosedFormSettings::default(),
                )
                .unwrap(),
            ],
            v_rows(),
        )
        .unwrap()
    };
    let mut filter = build(moving);
    let mut compared = 0;
    for _ in 0..40 {
        let offset = Vector2::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5));
        let mut moved = moving;
        moved.set_offset(offset).unwrap();
        filter.values_mut()[0].set_safety(moved).unwrap();
        let fresh = build(moved);
        for _ in 0..10 {
            let x = state(&mut rng);
            if moved.value(&x) <= 0.0 || other.value(&x) <= 0.0 {
                continue;
            }
            // Both from a clean memory (which obstacles are in recovery, or have been).
            filter.reset();
            fresh.reset();
            assert_eq!(filter.filter(&x).unwrap(), fresh.filter(&x).unwrap());
            compared += 1;
        }
    }
    assert!(compared > 200, "{compared}");
    // A move over the attractor is refused and leaves the obstacle where it was.
    let before = *filter.values()[0].safety().offset();
    let mut over = moving;
    over.set_offset(Vector2::new(-1.0, -0.5)).unwrap();
    assert!(filter.values_mut()[0].set_safety(over).is_err());
    assert_eq!(*filter.values()[0].safety().offset(), before);
}

#[test]
fn bad_settings_and_mismatched_models_are_typed_errors() {
    let ds = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.5)
            .with_angular_rate(2.0)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap();
    let other = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.5)
            .with_angular_rate(-2.0)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap();
    let ball = Ball::new(Vector2::new(1.0, 0.5), 0.3).unwrap();
    let v = ClosedFormValue::new(&ds, ball, ClosedFormSettings::default()).unwrap();
    let w = ClosedFormValue::new(&other, ball, ClosedFormSettings::default()).unwrap();
    let d = BarrierSettings::default();
    let err = |values: Vec<&ClosedFormValue<&SpiralDs, Ball<2>>>, s: BarrierSettings| {
        BarrierFilter::new(values, s).err()
    };
    assert!(matches!(
        err(vec![], d),
        Some(Error::RowCount { found: 0, .. })
    ));
    assert!(matches!(
        err(vec![&v; MAX_OBSTACLES + 1], d),
        Some(Error::RowCount { found, .. }) if found == MAX_OBSTACLES + 1
    ));
    assert!(matches!(
        err(vec![&v, &w], d),
        Some(Error::MismatchedDs { obstacle: 1 })
    ));
    for (s, what) in [
        (d.with_safety_margin(-0.1), "margin"),
        (d.with_safety_margin(f64::NAN), "margin"),
        (d.with_safety_gain(0.0), "alpha_h"),
        (d.with_value_gain(f64::INFINITY), "alpha_V"),
        (
            d.with_recovery(Recovery::Imminent { within: 0.0 }),
            "look-ahead",
        ),
        (
            d.with_lyapunov(Some(safety_qp::LyapunovSlack::new(1.0, -1.0))),
            "slack weight",
        ),
    ] {
        let e = err(vec![&v], s).expect(what);
        assert!(e.to_string().contains(what), "{e} should name {what}");
    }
    // A gain so large that alpha V overflows makes a row infinite, which would compare as
    // satisfied: an error, never a Passthrough (found by review: V = -1.7 passed through).
    let head_on = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.5)
            .with_angular_rate(2.0)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap();
    let big = ClosedFormValue::new(
        &head_on,
        Ball::new(Vector2::new(0.0, -3.0), 2.0).unwrap(),
        ClosedFormSettings::default(),
    )
    .unwrap();
    let x = Vector2::new(4.0, 0.0);
    assert!(big.evaluate(&x).unwrap().value < 0.0);
    let huge = BarrierFilter::new(vec![&big], v_rows().with_value_gain(f64::MAX)).unwrap();
    assert!(matches!(huge.filter(&x), Err(Error::NotFinite { .. })));
    // A non-finite state is an error, never a tick.
    let filter = BarrierFilter::new(vec![&v], d).unwrap();
    assert!(matches!(
        filter.filter(&Vector2::new(f64::NAN, 0.0)),
        Err(Error::NotFinite { .. })
    ));
}

#[test]
fn in_three_dimensions_every_row_holds_after_the_tick() {
    let a = nalgebra::Matrix3::new(-1.0, 2.0, 0.0, -2.0, -1.0, 0.0, 0.0, 0.0, -0.5);
    let ds = ds_models::LinearDs::new(a, Vector3::zeros()).unwrap();
    let obstacles = [
        Ball::new(Vector3::new(1.0, -0.5, 0.4), 0.4).unwrap(),
        Ball::new(Vector3::new(-0.8, 0.9, -0.3), 0.3).unwrap(),
        Ball::new(Vector3::new(0.2, 1.4, 0.8), 0.35).unwrap(),
    ];
    let values: Vec<_> = obstacles
        .iter()
        .map(|b| ClosedFormValue::new(&ds, *b, ClosedFormSettings::default()).unwrap())
        .collect();
    let filter = BarrierFilter::new(values.iter().collect::<Vec<_>>(), v_rows()).unwrap();
    let mut rng = SmallRng::seed_from_u64(124);
    let mut corrected = 0;
    for _ in 0..400 {
        let x = Vector3::new(
            rng.random_range(-2.5..2.5),
            rng.random_range(-2.5..2.5),
            rng.random_range(-2.5..2.5),
        );
        if obstacles.iter().any(|b| b.value(&x) <= 0.0) {
            continue;
        }
        filter.reset();
        let tick = filter.filter(&x).unwrap();
        if matches!(tick.status, FilterStatus::Infeasible { .. }) {
            continue;
        }
        for (v, b) in values.iter().zip(&obstacles) {
            let s = v.evaluate(&x).unwrap();
            let h = b.evaluate(&x);
            let m = BarrierSettings::default().safety_margin;
            if s.value < 0.0 {
                // In recovery: the h row on h - margin always holds.
                let row = h.gradient.dot(&tick.command) + 3.0 * (h.value - m);
                assert!(row >= -1e-9, "x = {x:?}: h row {row}");
            } else {
                let row = s.gradient.dot(&tick.command) + s.value;
                assert!(row >= -1e-9, "x = {x:?}: V row {row}");
            }
        }
        if tick.status == FilterStatus::Corrected {
            corrected += 1;
        }
    }
    assert!(corrected > 20, "{corrected}");
}

#[test]
fn a_moving_obstacle_adds_its_rates_to_the_rows() {
    use reach_value::{HorizonCap, MovingObstacle, ValueInputs};
    let ds = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.5)
            .with_angular_rate(2.0)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap();
    let uncapped = ClosedFormSettings::default().with_cap(HorizonCap::Off);
    let ball = Translated::new(
        Ball::new(Vector2::new(1.0, 0.5), 0.3).unwrap(),
        Vector2::zeros(),
    )
    .unwrap();
    let value = ClosedFormValue::new(&ds, ball, uncapped).unwrap();
    let still = MovingObstacle::new(value.clone(), Vector2::zeros()).unwrap();
    let velocity = Vector2::new(-0.4, 0.3);
    let moving = MovingObstacle::new(value.clone(), velocity).unwrap();
    assert_eq!(moving.obstacle_velocity(), velocity);
    let settings = v_rows();
    let static_filter = BarrierFilter::new(vec![&value], settings).unwrap();
    let still_filter = BarrierFilter::new(vec![&still], settings).unwrap();
    let moving_filter = BarrierFilter::new(vec![&moving], settings).unwrap();
    let mut rng = SmallRng::seed_from_u64(125);
    let (mut passed, mut corrected) = (0, 0);
    for _ in 0..400 {
        let x = state(&mut rng);
        if ball.value(&x) <= 0.0 {
            continue;
        }
        static_filter.reset();
        still_filter.reset();
        moving_filter.reset();
        // A zero velocity is the static obstacle, tick for tick.
        assert_eq!(
            still_filter.filter(&x).unwrap(),
            static_filter.filter(&x).unwrap()
        );
        let tick = moving_filter.filter(&x).unwrap();
        let timed = moving.evaluate_timed(&x).unwrap();
        let (v, rate) = (timed.sample, timed.time_derivative);
        if v.value >= 0.0 {
            // Safe under the predicted motion: untouched.
            assert_eq!(tick.status, FilterStatus::Passthrough, "x = {x:?}");
            passed += 1;
            continue;
        }
        if matches!(tick.status, FilterStatus::Infeasible { .. }) {
            continue;
        }
        // In recovery: the h row with dh/dt = -grad h . v holds, and the V row with dV/dt when
        // its minimiser is imminent.
        let m = settings.safety_margin;
        let h = ball.evaluate(&x);
        let h_row = h.gradient.dot(&tick.command) - h.gradient.dot(&velocity)
            + settings.safety_gain * (h.value - m);
        assert!(h_row >= -1e-9, "x = {x:?}: h row {h_row}");
        if v.minimiser.time <= 1.0 {
            let v_row = v.gradient.dot(&tick.command) + rate + settings.value_gain * (v.value - m);
            assert!(v_row >= -1e-9, "x = {x:?}: V row {v_row}");
        }
        corrected += 1;
    }
    assert!(
        passed > 100 && corrected > 30,
        "{passed} passed, {corrected} corrected"
    );
}

#[test]
fn one_shared_rollout_gives_the_ticks_of_separate_rollouts() {
    use reach_value::RolloutValues;
    let mut rng = SmallRng::seed_from_u64(126);
    let mut compared = 0;
    for _ in 0..8 {
        let ds = spiral(&mut rng);
        let obstacles = balls(&mut rng, 4);
        let separate: Vec<_> = obstacles
            .iter()
            .map(|b| RolloutValue::new(&ds, *b, RolloutSettings::default()).unwrap())
            .collect();
        let shared =
            RolloutValues::new(&ds, obstacles.clone(), RolloutSettings::default()).unwrap();
        let a = BarrierFilter::new(separate, BarrierSettings::default()).unwrap();
        let b = BarrierFilter::new(shared, BarrierSettings::default()).unwrap();
        for _ in 0..20 {
            let x = state(&mut rng);
            if obstacles.iter().any(|o| o.value(&x) <= 0.0) {
                continue;
            }
            assert_eq!(a.filter(&x).unwrap(), b.filter(&x).unwrap(), "x = {x:?}");
            compared += 1;
        }
    }
    assert!(compared > 100, "{compared}");
}
