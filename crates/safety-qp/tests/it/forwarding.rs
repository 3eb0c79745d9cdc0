//! `&T`, `Box<T>` and `Arc<T>` forward every method of `DynamicalSystem`, `Flow`,
//! `SafetyFunction`, `ValueFunction` and `SafetyFilter` (overridden defaults included: a moving
//! obstacle's dV/dt through `evaluate_timed`), and trait objects behind them work as the models.

use ds_models::{DynamicalSystem, Flow, SpiralDs, SpiralSettings};
use geometry::{Ball, SafetyFunction};
use nalgebra::Vector2;
use reach_value::{ClosedFormSettings, ClosedFormValue, HorizonCap, MovingObstacle, ValueFunction};
use safety_qp::{SafetyFilter, StackedFilter, StackedSettings};
use std::sync::Arc;

fn spiral() -> SpiralDs {
    SpiralDs::new(SpiralSettings::default()).unwrap()
}

fn ball() -> Ball<2> {
    Ball::new(Vector2::new(0.0, -1.2), 0.4).unwrap()
}

/// Evaluates through the impl for `V` itself, so passing `&plain` exercises the `&T` forwarding.
fn value_through<V: ValueFunction<2>>(value: V, x: &Vector2<f64>) -> reach_value::ValueSample<2> {
    value.evaluate(x).unwrap()
}

/// Filters through the impl for `F` itself, so passing `&filter` exercises the `&T` forwarding.
fn filter_through<F: SafetyFilter<2>>(filter: F, x: &Vector2<f64>) -> safety_qp::FilterOutcome<2> {
    filter.filter(x).unwrap()
}

const STATES: [[f64; 2]; 3] = [[1.5, 0.0], [-0.7, 2.1], [0.3, -0.4]];

#[test]
fn dynamical_systems_and_flows_forward_through_ref_box_and_arc() {
    let ds = spiral();
    let boxed: Box<dyn DynamicalSystem<2>> = Box::new(spiral());
    let shared: Arc<dyn DynamicalSystem<2>> = Arc::new(spiral());
    let flow_box: Box<SpiralDs> = Box::new(spiral());
    let flow_arc: Arc<SpiralDs> = Arc::new(spiral());
    for x in STATES.map(Vector2::from) {
        for other in [&boxed as &dyn DynamicalSystem<2>, &shared, &&ds] {
            assert_eq!(other.velocity(&x), ds.velocity(&x));
            assert_eq!(other.jacobian(&x), ds.jacobian(&x));
            assert_eq!(
                other.velocity_and_jacobian(&x),
                ds.velocity_and_jacobian(&x)
            );
            assert_eq!(other.attractor(), ds.attractor());
            assert_eq!(
                other.certificate().decay_rate(),
                ds.certificate().decay_rate()
            );
        }
        for tau in [0.0, 0.3, 2.0] {
            assert_eq!(flow_box.flow(&x, tau), ds.flow(&x, tau));
            assert_eq!(
                flow_arc.flow_and_sensitivity(&x, tau),
                ds.flow_and_sensitivity(&x, tau)
            );
            assert_eq!(flow_box.window(&x, tau), ds.window(&x, tau));
        }
        assert_eq!(flow_arc.time_scale(), ds.time_scale());
    }
}

#[test]
fn value_functions_built_on_shared_models_equal_the_plain_ones() {
    let plain = ClosedFormValue::new(spiral(), ball(), ClosedFormSettings::default()).unwrap();
    // The DS shared behind an Arc, the obstacle boxed: the same V and grad V, bit for bit.
    let shared_ds = Arc::new(spiral());
    let on_shared = ClosedFormValue::new(
        Arc::clone(&shared_ds),
        Box::new(ball()) as Box<dyn SafetyFunction<2>>,
        ClosedFormSettings::default(),
    )
    .unwrap();
    let boxed: Box<dyn ValueFunction<2>> = Box::new(plain.clone());
    let arced: Arc<dyn ValueFunction<2>> = Arc::new(plain.clone());
    for x in STATES.map(Vector2::from) {
        let expected = plain.evaluate(&x).unwrap();
        assert_eq!(on_shared.evaluate(&x).unwrap(), expected);
        assert_eq!(boxed.evaluate(&x).unwrap(), expected);
        assert_eq!(arced.evaluate(&x).unwrap(), expected);
        assert_eq!(value_through(&plain, &x), expected);
        let h = ball().evaluate(&x);
        assert_eq!(Box::new(ball()).evaluate(&x), h);
        assert_eq!(Arc::new(ball()).evaluate(&x), h);
    }
    // An overridden default is forwarded too: a moving obstacle's dV/dt is not the default 0.
    let uncapped = ClosedFormSettings::default().with_cap(HorizonCap::Off);
    let moving = MovingObstacle::new(
        ClosedFormValue::new(spiral(), ball(), uncapped).unwrap(),
        Vector2::new(0.0, 0.5),
    )
    .unwrap();
    let x = Vector2::new(1.5, 0.0);
    let expected = moving.evaluate_timed(&x).unwrap();
    assert!(expected.time_derivative != 0.0, "{expected:?}");
    let boxed: Box<dyn ValueFunction<2>> = Box::new(moving.clone());
    assert_eq!(boxed.evaluate_timed(&x).unwrap(), expected);
    assert_eq!(Arc::new(moving).evaluate_timed(&x).unwrap(), expected);
}

#[test]
fn filters_forward_through_ref_box_and_arc() {
    let ds = spiral();
    let value = ClosedFormValue::new(spiral(), ball(), ClosedFormSettings::default()).unwrap();
    let filter = StackedFilter::new(&ds, &value, ball(), StackedSettings::default()).unwrap();
    let boxed: Box<dyn SafetyFilter<2> + '_> =
        Box::new(StackedFilter::new(&ds, &value, ball(), StackedSettings::default()).unwrap());
    let arced: Arc<dyn SafetyFilter<2> + '_> =
        Arc::new(StackedFilter::new(&ds, &value, ball(), StackedSettings::default()).unwrap());
    let mut corrected = 0;
    for x in STATES.map(Vector2::from) {
        let expected = filter.filter(&x).unwrap();
        corrected += usize::from(expected.command != ds.velocity(&x));
        assert_eq!(boxed.filter(&x).unwrap(), expected);
        assert_eq!(arced.filter(&x).unwrap(), expected);
        assert_eq!(filter_through(&filter, &x), expected);
    }
    // The states are not all trivial: the first one's nominal rollout hits the ball.
    assert!(corrected > 0);
}
