//! The default recovery, `Recovery::Escape` (docs/math.md, "Escape from V < 0"): from starts with
//! V < 0 where the V-row recoveries stall (a box, whose V is flat on its medial segment; a concave
//! corner of two touching balls; a ball head-on in 3-D) the closed loop reaches x* and no RK4
//! stage enters an obstacle; every escape tick satisfies the h row of every obstacle; outside
//! recovery the filter is the plain QP (no correction where V >= 0).

use crate::barrier::v_rows;
use ds_models::{DynamicalSystem, Flow, LinearDs, SpiralDs, SpiralSettings};
use geometry::{Ball, Cuboid, SafetyFunction};
use nalgebra::{Matrix2, Matrix3, SVector, Vector2, Vector3};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{ClosedFormSettings, ClosedFormValue, ValueFunction};
use safety_qp::{
    BarrierFilter, BarrierSettings, Error, Escape, FilterStatus, Recovery, SafetyFilter,
};

/// How a closed-loop run ended.
#[derive(Debug)]
struct Run<const N: usize> {
    reached: bool,
    end: SVector<f64, N>,
    /// The least h over every obstacle and every RK4 stage state.
    lowest: f64,
}

/// RK4 (10 ms) with the filter at every stage, up to 40 s or within 1 cm of x*.
fn run<const N: usize, S: SafetyFunction<N>>(
    filter: &impl SafetyFilter<N>,
    obstacles: &[S],
    attractor: SVector<f64, N>,
    x0: SVector<f64, N>,
) -> Run<N> {
    let dt = 0.01;
    let mut x = x0;
    let mut lowest = f64::INFINITY;
    let mut velocity = |x: &SVector<f64, N>| {
        for o in obstacles {
            lowest = lowest.min(o.value(x));
        }
        filter.filter(x).unwrap().command
    };
    for _ in 0..4000 {
        if (x - attractor).norm() < 0.01 {
            return Run {
                reached: true,
                end: x,
                lowest,
            };
        }
        let k1 = velocity(&x);
        let k2 = velocity(&(x + k1 * (dt / 2.0)));
        let k3 = velocity(&(x + k2 * (dt / 2.0)));
        let k4 = velocity(&(x + k3 * dt));
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
    }
    Run {
        reached: false,
        end: x,
        lowest,
    }
}

fn values<'a, const N: usize, D: Flow<N>, S: SafetyFunction<N> + Copy>(
    ds: &'a D,
    obstacles: &[S],
) -> Vec<ClosedFormValue<&'a D, S>> {
    obstacles
        .iter()
        .map(|o| ClosedFormValue::new(ds, *o, ClosedFormSettings::default()).unwrap())
        .collect()
}

#[test]
fn the_escape_leaves_a_box_whose_value_is_flat_and_a_concave_corner() {
    let ds = LinearDs::new(-Matrix2::identity(), Vector2::zeros()).unwrap();
    // A box across the straight path to x*: every rollout through it meets its medial segment,
    // so V = -half width on a fan of states.
    let boxed = [Cuboid::axis_aligned(Vector2::new(1.5, 0.0), Vector2::new(0.2, 0.8)).unwrap()];
    // Two overlapping balls whose union has a concave corner facing the start.
    let corner = [
        Ball::new(Vector2::new(1.5, 0.55), 0.6).unwrap(),
        Ball::new(Vector2::new(1.5, -0.55), 0.6).unwrap(),
    ];
    let x0 = Vector2::new(3.0, 0.03);
    let check = |name: &str, filter: &dyn SafetyFilter<2>, v0: f64, run: Run<2>| {
        assert!(v0 < 0.0, "{name}: the start must be unsafe, V = {v0}");
        assert!(run.lowest > 0.0, "{name}: h = {} at some stage", run.lowest);
        assert!(run.reached, "{name}: stopped at {:?}", run.end);
        // Recovered: the filter passes the nominal flow through at the end.
        filter.filter(&run.end).unwrap();
    };
    let box_values = values(&ds, &boxed);
    let v0 = box_values[0].evaluate(&x0).unwrap().value;
    let filter = BarrierFilter::new(
        box_values.iter().collect::<Vec<_>>(),
        BarrierSettings::default(),
    )
    .unwrap();
    check(
        "box",
        &filter,
        v0,
        run(&filter, &boxed, Vector2::zeros(), x0),
    );
    let corner_values = values(&ds, &corner);
    let v0 = corner_values
        .iter()
        .map(|v| v.evaluate(&x0).unwrap().value)
        .fold(f64::INFINITY, f64::min);
    let filter = BarrierFilter::new(
        corner_values.iter().collect::<Vec<_>>(),
        BarrierSettings::default(),
    )
    .unwrap();
    check(
        "corner",
        &filter,
        v0,
        run(&filter, &corner, Vector2::zeros(), x0),
    );
    // The V-row recovery stays safe but cannot leave the corner (the test's scene is one where
    // the escape matters).
    let stuck = BarrierFilter::new(corner_values.iter().collect::<Vec<_>>(), v_rows()).unwrap();
    let r = run(&stuck, &corner, Vector2::zeros(), x0);
    assert!(r.lowest > 0.0 && !r.reached, "{r:?}");
}

#[test]
fn in_three_dimensions_the_escape_goes_round_a_ball_head_on() {
    let ds = LinearDs::new(-Matrix3::identity(), Vector3::zeros()).unwrap();
    let ball = [Ball::new(Vector3::new(1.5, 0.0, 0.0), 0.5).unwrap()];
    let v = values(&ds, &ball);
    // Exactly head-on: the flow from x0 runs through the ball's centre.
    let x0 = Vector3::new(3.0, 0.0, 0.0);
    assert!(v[0].evaluate(&x0).unwrap().value < 0.0);
    let filter =
        BarrierFilter::new(v.iter().collect::<Vec<_>>(), BarrierSettings::default()).unwrap();
    let r = run(&filter, &ball, Vector3::zeros(), x0);
    assert!(r.lowest > 0.0 && r.reached, "{r:?}");
}

#[test]
fn every_escape_tick_keeps_every_h_row_and_safe_states_pass_through() {
    let mut rng = SmallRng::seed_from_u64(130);
    let settings = BarrierSettings::default();
    let (mut escapes, mut passed, mut headed) = (0, 0, 0);
    for _ in 0..30 {
        let ds = SpiralDs::new(
            SpiralSettings::default()
                .with_decay_rate(rng.random_range(0.2..1.0))
                .with_angular_rate(rng.random_range(-3.0..3.0))
                .with_attractor(Vector2::zeros()),
        )
        .unwrap();
        let balls: Vec<Ball<2>> = (0..3)
            .map(|_| {
                let r = rng.random_range(0.15..0.5);
                let d = r + rng.random_range(0.15..2.0);
                let a = rng.random_range(0.0..std::f64::consts::TAU);
                Ball::new(Vector2::new(d * a.cos(), d * a.sin()), r).unwrap()
            })
            .collect();
        let v = values(&ds, &balls);
        let filter = BarrierFilter::new(v.iter().collect::<Vec<_>>(), settings).unwrap();
        for _ in 0..40 {
            let x = Vector2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
            if balls.iter().any(|b| b.value(&x) <= 0.0) {
                continue;
            }
            filter.reset();
            let tick = filter.filter(&x).unwrap();
            let value = tick.value.unwrap();
            if value >= 0.0 {
                passed += 1;
                assert_eq!(tick.status, FilterStatus::Passthrough);
                assert_eq!(tick.command, ds.velocity(&x));
                continue;
            }
            escapes += 1;
            // grad h_i . v + alpha_h (h_i - m) >= 0 for every obstacle (static: no rate).
            for b in &balls {
                let h = b.evaluate(&x);
                let row = h.gradient.dot(&tick.command)
                    + settings.safety_gain * (h.value - settings.safety_margin);
                assert!(row >= -1e-9, "x = {x:?}: row {row}");
            }
            let Recovery::Escape(e) = settings.recovery else {
                panic!("the default recovery is the escape")
            };
            // From a clean memory the escape heads for x* at the capped nominal speed; where
            // that velocity already keeps every h row, it is the command.
            let f = ds.velocity(&x);
            let heading = -x.normalize() * f.norm().min(e.max_speed);
            let free = balls.iter().all(|b| {
                let h = b.evaluate(&x);
                h.gradient.dot(&heading) + settings.safety_gain * (h.value - settings.safety_margin)
                    >= 0.0
            });
            if free {
                headed += 1;
                assert!((tick.command - heading).norm() <= 1e-12 * (1.0 + heading.norm()));
            }
        }
    }
    assert!(headed > 20, "{headed} ticks headed straight for x*");
    assert!(
        escapes > 50 && passed > 300,
        "{escapes} escapes, {passed} passed"
    );
}

#[test]
fn bad_escape_settings_are_typed_errors() {
    let ds = LinearDs::new(-Matrix2::identity(), Vector2::zeros()).unwrap();
    let ball = [Ball::new(Vector2::new(1.5, 0.0), 0.5).unwrap()];
    let v = values(&ds, &ball);
    let with = |escape: Escape| {
        BarrierFilter::new(
            vec![&v[0]],
            BarrierSettings::default().with_recovery(Recovery::Escape(escape)),
        )
        .err()
    };
    let d = Escape::default();
    for (escape, what) in [
        (
            d.with_clearance(0.005),
            "escape clearance minus safety margin",
        ),
        (d.with_clearance(f64::NAN), "escape clearance"),
        (d.with_max_speed(0.0), "escape speed"),
        (d.with_max_speed(f64::INFINITY), "escape speed"),
    ] {
        let e = with(escape).expect(what);
        assert!(e.to_string().contains(what), "{e} should name {what}");
    }
    // A gain so large that alpha_h h overflows the escape's rows: an error, never a tick.
    let huge = BarrierFilter::new(
        vec![&v[0]],
        BarrierSettings::default().with_safety_gain(f64::MAX),
    )
    .unwrap();
    let x = Vector2::new(4.0, 0.0);
    assert!(v[0].evaluate(&x).unwrap().value < 0.0 && ball[0].value(&x) > 1.5);
    assert!(matches!(huge.filter(&x), Err(Error::NotFinite { .. })));
}
