//! The filters: barrier inequalities hold (or the status says why), passthrough on nominally
//! safe states, zero allocations per tick, and bad input.

use crate::alloc::allocations;
use ds_models::{DynamicalSystem, SpiralDs, SpiralSettings};
use geometry::{Ball, SafetyFunction};
use nalgebra::Vector2;
use proptest::prelude::*;
use reach_value::{ClosedFormSettings, ClosedFormValue, ValueFunction};
use safety_qp::{
    CbfOnH, CbfOnHSettings, CbfOnV, CbfOnVSettings, Error, FilterStatus, InfeasiblePolicy,
    LyapunovSlackFilter, LyapunovSlackSettings, SafetyFilter, StackedFilter, StackedSettings,
};

fn spiral() -> SpiralDs {
    SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.5)
            .with_angular_rate(2.0)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap()
}

fn ball() -> Ball<2> {
    Ball::new(Vector2::new(0.0, -1.0), 0.3).unwrap()
}

type Value = ClosedFormValue<SpiralDs, Ball<2>>;

fn value() -> Value {
    ClosedFormValue::new(spiral(), ball(), ClosedFormSettings::default()).unwrap()
}

fn stacked_settings() -> StackedSettings {
    StackedSettings::default()
        .with_value_gain(1.0)
        .with_safety_gain(2.0)
        .with_infeasible(InfeasiblePolicy::Priority)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 500, ..ProptestConfig::default() })]

    #[test]
    fn commands_satisfy_their_barriers(x0 in -3.0..3.0f64, x1 in -3.0..3.0f64) {
        let (ds, v, h) = (spiral(), value(), ball());
        let x = Vector2::new(x0, x1);
        let vs = v.evaluate(&x).unwrap();
        let hs = h.evaluate(&x);
        let tol = 1e-9;
        let v_rate = |cmd: &Vector2<f64>, gain: f64| vs.gradient.dot(cmd) + gain * vs.value;
        let h_rate = |cmd: &Vector2<f64>, gain: f64| hs.gradient.dot(cmd) + gain * hs.value;

        let stacked = StackedFilter::new(&ds, &v, h, stacked_settings()).unwrap().filter(&x).unwrap();
        match stacked.status {
            FilterStatus::Passthrough | FilterStatus::Corrected => {
                prop_assert!(v_rate(&stacked.command, 1.0) >= -tol);
                prop_assert!(h_rate(&stacked.command, 2.0) >= -tol);
            }
            // The fallback keeps CBF-on-h.
            FilterStatus::Infeasible { .. } => prop_assert!(h_rate(&stacked.command, 2.0) >= -tol),
        }
        if stacked.status == FilterStatus::Passthrough {
            prop_assert_eq!(stacked.command, ds.velocity(&x));
        }

        let on_v = CbfOnV::new(&ds, &v, h, CbfOnVSettings::default().with_value_gain(1.0).with_infeasible(InfeasiblePolicy::Priority)).unwrap();
        let out = on_v.filter(&x).unwrap();
        let infeasible = matches!(out.status, FilterStatus::Infeasible { .. });
        prop_assert!(v_rate(&out.command, 1.0) >= -tol || infeasible, "CBF-on-V violated");
        // A state whose nominal rollout is safe is passed through unchanged by CBF-on-V.
        if vs.value >= 0.0 {
            prop_assert_eq!(out.status, FilterStatus::Passthrough);
            prop_assert_eq!(out.command, ds.velocity(&x));
        }

        let on_h = CbfOnH::new(&ds, h, CbfOnHSettings::default().with_safety_gain(2.0)).unwrap().filter(&x).unwrap();
        prop_assert!(h_rate(&on_h.command, 2.0) >= -tol);

        let lyap = LyapunovSlackFilter::new(&ds, &v, h, LyapunovSlackSettings::default().with_value_gain(1.0).with_lyapunov_gain(0.5).with_slack_weight(10.0).with_infeasible(InfeasiblePolicy::Priority)).unwrap().filter(&x).unwrap();
        let infeasible = matches!(lyap.status, FilterStatus::Infeasible { .. });
        prop_assert!(v_rate(&lyap.command, 1.0) >= -tol || infeasible, "Lyapunov-slack CBF violated");
        let cert = ds.certificate();
        let lyap_rate = cert.lyapunov_gradient(&x).dot(&lyap.command) + 0.5 * cert.lyapunov(&x);
        prop_assert!(lyap_rate <= lyap.slack + tol && lyap.slack >= -tol);
    }
}

#[test]
fn a_filter_tick_does_not_allocate() {
    let (ds, v, h) = (spiral(), value(), ball());
    let stacked = StackedFilter::new(&ds, &v, h, stacked_settings()).unwrap();
    let lyap = LyapunovSlackFilter::new(
        &ds,
        &v,
        h,
        LyapunovSlackSettings::default()
            .with_value_gain(1.0)
            .with_lyapunov_gain(0.5)
            .with_slack_weight(10.0)
            .with_infeasible(InfeasiblePolicy::Priority),
    )
    .unwrap();
    for x in [
        Vector2::new(2.0, 0.0),
        Vector2::new(0.5, -1.5),
        Vector2::new(-2.0, 2.0),
    ] {
        let (_, n) = allocations(|| stacked.filter(&x).unwrap());
        assert_eq!(n, 0);
        let (_, n) = allocations(|| lyap.filter(&x).unwrap());
        assert_eq!(n, 0);
    }
}

#[test]
fn head_on_stall_point_is_infeasible_for_v_alone_but_the_stack_escapes() {
    // On the boundary, head-on: CBF-on-h cancels f exactly; the stacked filter moves tangentially.
    let ds = ds_models::LinearDs::new(-nalgebra::Matrix2::identity(), Vector2::zeros()).unwrap();
    let h = Ball::new(Vector2::new(2.0, 0.0), 0.5).unwrap();
    let v = ClosedFormValue::new(&ds, h, ClosedFormSettings::default()).unwrap();
    let x = Vector2::new(2.5, 0.0);
    let on_h = CbfOnH::new(&ds, h, CbfOnHSettings::default().with_safety_gain(1.0))
        .unwrap()
        .filter(&x)
        .unwrap();
    assert!(on_h.command.norm() < 1e-12);
    let stacked = StackedFilter::new(
        &ds,
        &v,
        h,
        StackedSettings::default()
            .with_value_gain(1.0)
            .with_safety_gain(1.0)
            .with_infeasible(InfeasiblePolicy::Priority),
    )
    .unwrap()
    .filter(&x)
    .unwrap();
    assert_eq!(stacked.status, FilterStatus::Corrected);
    assert!(
        stacked.command.x.abs() < 1e-9 && stacked.command.y.abs() > 0.1,
        "{:?}",
        stacked.command
    );
}

#[test]
fn constructors_and_ticks_reject_bad_input() {
    let (ds, v, h) = (spiral(), value(), ball());
    let bad = |value_gain: f64, safety_gain: f64| {
        StackedSettings::default()
            .with_value_gain(value_gain)
            .with_safety_gain(safety_gain)
            .with_infeasible(InfeasiblePolicy::Stop)
    };
    assert!(matches!(
        StackedFilter::new(&ds, &v, h, bad(0.0, 1.0)),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        StackedFilter::new(&ds, &v, h, bad(1.0, f64::NAN)),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        CbfOnV::new(
            &ds,
            &v,
            h,
            CbfOnVSettings::default()
                .with_value_gain(-1.0)
                .with_infeasible(InfeasiblePolicy::Stop)
        ),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        CbfOnH::new(&ds, h, CbfOnHSettings::default().with_safety_gain(0.0)),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        LyapunovSlackFilter::new(
            &ds,
            &v,
            h,
            LyapunovSlackSettings::default()
                .with_value_gain(1.0)
                .with_lyapunov_gain(1.0)
                .with_slack_weight(0.0)
                .with_infeasible(InfeasiblePolicy::Stop)
        ),
        Err(Error::NotPositive { .. })
    ));
    let f = StackedFilter::new(&ds, &v, h, bad(1.0, 1.0)).unwrap();
    assert!(matches!(
        f.filter(&Vector2::new(f64::NAN, 0.0)),
        Err(Error::NotFinite { .. })
    ));
}
