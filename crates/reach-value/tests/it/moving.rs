//! Moving obstacles in the paper's quasi-static use: the obstacle is replaced by `set_safety`
//! (a `geometry::Translated` shape moved), after which V is that of a value function built
//! afresh at the new place; a move into the eta-ball around the attractor is refused
//! (Assumption 3) and leaves V unchanged.

use crate::common::*;
use geometry::{Ball, SafetyFunction, Translated};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{
    ClosedFormSettings, ClosedFormValue, Error, HorizonCap, HorizonRule, RolloutSettings,
    RolloutValue, ValueFunction, ValueSample,
};

type Moved = Translated<Ball<2>, 2>;

fn random_offset(rng: &mut SmallRng) -> V2 {
    V2::new(rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5))
}

/// Evaluates both value functions at `states` random states: bit-identical results, and values
/// within the search tolerance of those for the ball built at the moved place. Returns the number
/// of unsafe states.
fn compare(
    moved: &dyn ValueFunction<2>,
    fresh: &dyn ValueFunction<2>,
    built: &dyn ValueFunction<2>,
    rng: &mut SmallRng,
    states: usize,
    tolerance: f64,
) -> usize {
    let mut negative = 0;
    for _ in 0..states {
        let x = random_state(rng);
        let a = moved.evaluate(&x);
        let b = fresh.evaluate(&x);
        assert_eq!(a, b, "{x:?}");
        let a: ValueSample<2> = a.unwrap();
        let c = built.evaluate(&x).unwrap();
        assert!(
            (a.value - c.value).abs() <= tolerance,
            "{x:?}: moved {} vs built there {}",
            a.value,
            c.value
        );
        if a.value < 0.0 {
            negative += 1;
        }
    }
    negative
}

#[test]
fn closed_form_after_moves_equals_a_value_function_built_there() {
    let mut rng = SmallRng::seed_from_u64(1201);
    let settings = closed_form_settings(HorizonRule::LyapunovLevel, HorizonCap::EtaBall);
    let tolerance = settings.value_tolerance + 1e-12;
    for (name, ds, ball) in systems() {
        let ds = ds.as_ref();
        let mut value =
            ClosedFormValue::new(ds, Moved::new(ball, V2::zeros()).unwrap(), settings).unwrap();
        let (mut moves, mut negative) = (0, 0);
        // A chain of moves on the same value function: nothing of an earlier place remains.
        for _ in 0..40 {
            let d = random_offset(&mut rng);
            let shape = Moved::new(ball, d).unwrap();
            let fresh = ClosedFormValue::new(ds, shape, settings);
            let before = value.clone();
            match (value.set_safety(shape), fresh) {
                (Ok(()), Ok(fresh)) => {
                    moves += 1;
                    assert_eq!(value.cap().to_bits(), fresh.cap().to_bits(), "{name}");
                    assert_eq!(value.safety(), &shape);
                    let built = Ball::new(ball.centre() + d, ball.radius()).unwrap();
                    let built = ClosedFormValue::new(ds, built, settings).unwrap();
                    assert!((value.cap() - built.cap()).abs() < 1e-12);
                    negative += compare(&value, &fresh, &built, &mut rng, 25, tolerance);
                }
                (Err(e), Err(f)) => {
                    assert_eq!(e, f, "{name}");
                    assert!(matches!(e, Error::AttractorNotClear { .. }), "{name}: {e}");
                    assert_eq!(value.safety(), before.safety());
                }
                (a, b) => panic!("{name}: set_safety {a:?}, new {:?}", b.err()),
            }
        }
        // Not vacuous: most moves are accepted, and the obstacle matters at the new places.
        assert!(moves >= 30, "{name}: {moves} moves accepted");
        assert!(negative >= 50, "{name}: {negative} unsafe states");
    }
}

#[test]
fn rollout_after_moves_equals_a_value_function_built_there() {
    let mut rng = SmallRng::seed_from_u64(1202);
    let settings = RolloutSettings::default();
    let tolerance = settings.value_tolerance + 1e-9;
    for (name, ds, ball) in systems() {
        let ds = ds.as_ref();
        let mut value =
            RolloutValue::new(ds, Moved::new(ball, V2::zeros()).unwrap(), settings).unwrap();
        let (mut moves, mut negative) = (0, 0);
        for _ in 0..20 {
            let d = random_offset(&mut rng);
            let shape = Moved::new(ball, d).unwrap();
            let fresh = RolloutValue::new(ds, shape, settings);
            match (value.set_safety(shape), fresh) {
                (Ok(()), Ok(fresh)) => {
                    moves += 1;
                    assert_eq!(value.cap().to_bits(), fresh.cap().to_bits(), "{name}");
                    let built = Ball::new(ball.centre() + d, ball.radius()).unwrap();
                    let built = RolloutValue::new(ds, built, settings).unwrap();
                    negative += compare(&value, &fresh, &built, &mut rng, 15, tolerance);
                }
                (Err(e), Err(f)) => {
                    assert_eq!(e, f, "{name}");
                    assert!(matches!(e, Error::AttractorNotClear { .. }), "{name}: {e}");
                }
                (a, b) => panic!("{name}: set_safety {a:?}, new {:?}", b.err()),
            }
        }
        assert!(moves >= 14, "{name}: {moves} moves accepted");
        assert!(negative >= 10, "{name}: {negative} unsafe states");
    }
}

/// Offsets that put the ball's surface at `gap` from the attractor (the origin), on the side of
/// its current centre.
fn offset_to_gap(ball: &Ball<2>, gap: f64) -> V2 {
    let c = ball.centre();
    c.normalize() * (ball.radius() + gap) - c
}

#[test]
fn a_move_over_the_attractor_is_refused_and_leaves_v_unchanged() {
    let eta = ClosedFormSettings::default().horizon.eta;
    for cap in [HorizonCap::EtaBall, HorizonCap::Off] {
        for (name, ds, ball) in systems() {
            let ds = ds.as_ref();
            let start = Moved::new(ball, V2::new(0.1, -0.2)).unwrap();
            let mut closed = ClosedFormValue::new(
                ds,
                start,
                closed_form_settings(HorizonRule::LyapunovLevel, cap),
            )
            .unwrap();
            let mut rollout = RolloutValue::new(
                ds,
                start,
                tight_rollout_settings(HorizonRule::LyapunovLevel, cap),
            )
            .unwrap();
            let mut rng = SmallRng::seed_from_u64(1203);
            let states: Vec<V2> = (0..40).map(|_| random_state(&mut rng)).collect();
            let record = |v: &dyn ValueFunction<2>| -> Vec<Result<ValueSample<2>, Error>> {
                states.iter().map(|x| v.evaluate(x)).collect()
            };
            let (closed_before, rollout_before) = (record(&closed), record(&rollout));
            let (closed_cap, rollout_cap) = (closed.cap(), rollout.cap());
            // Centred on the attractor; reaching into the eta-ball by half of eta.
            for d in [-ball.centre(), offset_to_gap(&ball, 0.5 * eta)] {
                let shape = Moved::new(ball, d).unwrap();
                let expected = shape.lower_bound_on_ball(&V2::zeros(), eta);
                assert!(expected <= 0.0, "{name}: {expected}");
                for result in [closed.set_safety(shape), rollout.set_safety(shape)] {
                    match result {
                        Err(Error::AttractorNotClear { clearance }) => {
                            assert_eq!(clearance.to_bits(), expected.to_bits(), "{name}")
                        }
                        other => panic!("{name}: {other:?}"),
                    }
                }
                assert_eq!(closed.safety(), &start);
                assert_eq!(rollout.safety(), &start);
                assert_eq!(closed.cap().to_bits(), closed_cap.to_bits());
                assert_eq!(rollout.cap().to_bits(), rollout_cap.to_bits());
                assert_eq!(record(&closed), closed_before, "{name}");
                assert_eq!(record(&rollout), rollout_before, "{name}");
            }
            // Clear of the eta-ball by a margin: accepted, with the cap of the new place.
            let shape = Moved::new(ball, offset_to_gap(&ball, 2.0 * eta)).unwrap();
            closed.set_safety(shape).unwrap();
            rollout.set_safety(shape).unwrap();
            let expected = match cap {
                HorizonCap::EtaBall => shape.lower_bound_on_ball(&V2::zeros(), eta),
                HorizonCap::Off => f64::INFINITY,
            };
            assert_eq!(closed.cap(), expected);
            assert_eq!(rollout.cap(), expected);
            if cap == HorizonCap::EtaBall {
                assert!((expected - eta).abs() < 1e-12, "{name}: {expected}");
            }
            assert_ne!(record(&closed), closed_before, "{name}");
        }
    }
}
