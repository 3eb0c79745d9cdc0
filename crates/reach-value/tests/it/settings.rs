//! Every validating constructor rejects bad input with the right error; evaluation of bad states.

use crate::common::*;
use ds_models::{LinearDs, SpiralDs, SpiralSettings};
use geometry::Ball;
use nalgebra::Matrix2;
use reach_value::{
    ClosedFormSettings, ClosedFormValue, Error, Horizon, HorizonRule, RolloutSettings,
    RolloutValue, SoftminSettings, SoftminValue, ValueFunction,
};

fn ds() -> LinearDs<2> {
    LinearDs::new(-Matrix2::identity(), V2::zeros()).unwrap()
}

fn ball() -> Ball<2> {
    Ball::new(V2::new(2.0, 0.0), 0.5).unwrap()
}

#[test]
fn constructors_reject_bad_settings() {
    let bad_eta = |eta: f64| {
        ClosedFormSettings::default().with_horizon(
            Horizon::default()
                .with_rule(HorizonRule::LyapunovLevel)
                .with_eta(eta),
        )
    };
    assert!(matches!(
        ClosedFormValue::new(ds(), ball(), bad_eta(0.0)),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        ClosedFormValue::new(ds(), ball(), bad_eta(f64::NAN)),
        Err(Error::NotFinite { .. })
    ));
    let zero_grid = ClosedFormSettings::default().with_grid_intervals(0);
    assert!(matches!(
        ClosedFormValue::new(ds(), ball(), zero_grid),
        Err(Error::OutOfRange {
            what: "grid_intervals",
            value: 0,
            ..
        })
    ));
    let bad_tie = ClosedFormSettings::default().with_tie_tolerance(-1.0);
    assert!(matches!(
        ClosedFormValue::new(ds(), ball(), bad_tie),
        Err(Error::NotPositive { .. })
    ));
    let bad_rtol = RolloutSettings::default().with_relative_tolerance(0.0);
    assert!(matches!(
        RolloutValue::new(ds(), ball(), bad_rtol),
        Err(Error::NotPositive { .. })
    ));
    let bad_atol = RolloutSettings::default().with_absolute_tolerance(f64::INFINITY);
    assert!(matches!(
        RolloutValue::new(ds(), ball(), bad_atol),
        Err(Error::NotFinite { .. })
    ));
    let no_samples = RolloutSettings::default().with_samples_per_step(0);
    assert!(matches!(
        RolloutValue::new(ds(), ball(), no_samples),
        Err(Error::OutOfRange {
            what: "samples_per_step",
            value: 0,
            ..
        })
    ));
    let one_sample = SoftminSettings::default()
        .with_horizon(Horizon::default())
        .with_samples(1)
        .with_sharpness(10.0);
    assert!(matches!(
        SoftminValue::new(ds(), ball(), one_sample),
        Err(Error::OutOfRange {
            what: "samples",
            value: 1,
            ..
        })
    ));
    let flat = SoftminSettings::default()
        .with_horizon(Horizon::default())
        .with_samples(10)
        .with_sharpness(0.0);
    assert!(matches!(
        SoftminValue::new(ds(), ball(), flat),
        Err(Error::NotPositive { .. })
    ));
}

#[test]
fn obstacle_over_the_attractor_is_rejected() {
    // Assumption 3: a ball around the attractor, and one reaching into the eta-ball.
    let over = Ball::new(V2::new(0.1, 0.0), 0.5).unwrap();
    assert!(matches!(
        ClosedFormValue::new(ds(), over, ClosedFormSettings::default()),
        Err(Error::AttractorNotClear { .. })
    ));
    let grazing = Ball::new(V2::new(0.5, 0.0), 0.495).unwrap(); // gap 0.005 < eta = 0.01
    assert!(matches!(
        RolloutValue::new(ds(), grazing, RolloutSettings::default()),
        Err(Error::AttractorNotClear { .. })
    ));
    let spiral = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(1.0)
            .with_angular_rate(1.0)
            .with_attractor(V2::new(1.0, 1.0)),
    )
    .unwrap();
    assert!(matches!(
        SoftminValue::new(
            spiral,
            Ball::new(V2::new(1.0, 1.2), 0.3).unwrap(),
            SoftminSettings::default()
                .with_horizon(Horizon::default())
                .with_samples(10)
                .with_sharpness(5.0)
        ),
        Err(Error::AttractorNotClear { .. })
    ));
}

#[test]
fn bad_states_and_failed_integrations_are_typed_errors() {
    let cf = ClosedFormValue::new(ds(), ball(), ClosedFormSettings::default()).unwrap();
    assert!(matches!(
        cf.evaluate(&V2::new(f64::NAN, 0.0)),
        Err(Error::NotFinite { .. })
    ));
    let ro = RolloutValue::new(ds(), ball(), RolloutSettings::default().with_max_steps(2)).unwrap();
    assert!(matches!(
        ro.evaluate(&V2::new(f64::INFINITY, 0.0)),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        ro.evaluate(&V2::new(4.0, 0.0)),
        Err(Error::IntegrationFailed { .. })
    ));
}
