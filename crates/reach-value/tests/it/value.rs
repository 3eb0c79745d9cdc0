//! V itself: closed form = rollout = an independent integration; the head-on case; softmin.

use crate::common::*;
use ds_models::LinearDs;
use geometry::{Ball, SafetyFunction};
use nalgebra::Matrix2;
use rand::{rngs::SmallRng, SeedableRng};
use reach_value::{
    softmin, ClosedFormValue, HorizonCap, HorizonRule, MinimiserKind, RolloutValue,
    SoftminSettings, SoftminValue, ValueFunction,
};

#[test]
fn closed_form_equals_rollout_and_independent_integration() {
    for (name, ds, ball) in systems() {
        let cf = closed_form(
            ds.as_ref(),
            ball,
            HorizonRule::LyapunovLevel,
            HorizonCap::EtaBall,
        );
        let ro = rollout(
            ds.as_ref(),
            ball,
            HorizonRule::LyapunovLevel,
            HorizonCap::EtaBall,
        );
        let mut rng = SmallRng::seed_from_u64(21);
        let (mut worst_ro, mut worst_ref) = (0.0f64, 0.0f64);
        let mut negative = 0;
        for _ in 0..1000 {
            let x = random_state(&mut rng);
            let a = cf.evaluate(&x).unwrap();
            let b = ro.evaluate(&x).unwrap();
            worst_ro = worst_ro.max((a.value - b.value).abs());
            let reference = reference_minimum(ds.as_ref(), &ball, &x, a.horizon).min(cf.cap());
            worst_ref = worst_ref.max((a.value - reference).abs());
            if a.value < 0.0 {
                negative += 1;
            }
        }
        assert!(
            worst_ro < 1e-8,
            "{name}: closed form vs rollout {worst_ro:e}"
        );
        assert!(
            worst_ref < 1e-8,
            "{name}: closed form vs RK4 reference {worst_ref:e}"
        );
        // The obstacle matters: a good share of the states are unsafe, but not all.
        assert!(
            (50..950).contains(&negative),
            "{name}: {negative} unsafe states"
        );
    }
}

#[test]
fn head_on_rollout_through_the_centre() {
    // f = -x from (4, 0) passes through the centre (2, 0) of the ball at tau = ln 2.
    let ds = LinearDs::new(-Matrix2::identity(), V2::zeros()).unwrap();
    let ball = Ball::new(V2::new(2.0, 0.0), 0.5).unwrap();
    let x = V2::new(4.0, 0.0);
    let cf = closed_form(&ds, ball, HorizonRule::LyapunovLevel, HorizonCap::EtaBall);
    let ro = rollout(&ds, ball, HorizonRule::LyapunovLevel, HorizonCap::EtaBall);
    for s in [cf.evaluate(&x).unwrap(), ro.evaluate(&x).unwrap()] {
        assert!((s.value + 0.5).abs() < 1e-9, "{}", s.value);
        assert!(s.minimiser.head_on);
        assert_eq!(s.minimiser.kind, MinimiserKind::Interior);
        assert!((s.minimiser.time - 2f64.ln()).abs() < 1e-6);
        // f(centre) = (-2, 0) rotated +90 degrees is (0, -1); S = e^{-tau} I = I / 2.
        assert!(
            (s.gradient - V2::new(0.0, -0.5)).norm() < 1e-6,
            "{:?}",
            s.gradient
        );
    }
    // The chosen side is a true one-sided derivative: from below the line V grows at 0.5 / unit.
    let d = 1e-6;
    let below = cf.evaluate(&V2::new(4.0, -d)).unwrap().value;
    assert!(((below - cf.evaluate(&x).unwrap().value) / d - 0.5).abs() < 1e-4);
    // Just off the line the minimum is smooth and the gradient points away from the line.
    let off = cf.evaluate(&V2::new(4.0, 1e-3)).unwrap();
    assert!(!off.minimiser.head_on && off.gradient.y > 0.49);
}

#[test]
fn sharp_minimum_between_grid_points_is_found() {
    // A tiny obstacle almost on the path: h along the rollout is V-shaped and much narrower than
    // the grid spacing; a grid-only minimum would miss it by far more than 1e-9.
    let ds = LinearDs::new(-Matrix2::identity(), V2::zeros()).unwrap();
    let x = V2::new(40.0, 0.0);
    let ball = Ball::new(V2::new(13.0, 1e-4), 0.01).unwrap();
    let cf = closed_form(&ds, ball, HorizonRule::LyapunovLevel, HorizonCap::EtaBall);
    let s = cf.evaluate(&x).unwrap();
    assert!((s.value - (1e-4 - 0.01)).abs() < 1e-9, "{}", s.value);
}

#[test]
fn softmin_is_a_lower_bound_of_the_continuous_minimum_with_exact_gradient() {
    let mut w = [0.0; 4];
    let s = softmin(&[1.0, 0.5, 2.0, 0.5], 10.0, &mut w).unwrap();
    assert!(s.value <= 0.5 && s.value >= 0.5 - 4f64.ln() / 10.0);
    assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-15 && w[1] == w[3]);
    assert!(softmin(&[], 1.0, &mut []).is_none());
    assert!(softmin(&[1.0], 0.0, &mut [0.0]).is_none());
    assert!(softmin(&[1.0], f64::INFINITY, &mut [0.0]).is_none());
    assert!(softmin(&[1.0, f64::NAN], 1.0, &mut [0.0; 2]).is_none());
    assert!(softmin(&[f64::INFINITY; 2], 1.0, &mut [0.0; 2]).is_none());

    for (name, ds, ball) in systems() {
        let settings = SoftminSettings::default()
            .with_horizon(closed_form_settings(HorizonRule::LyapunovLevel, HorizonCap::Off).horizon)
            .with_samples(200)
            .with_sharpness(40.0);
        let v = SoftminValue::new(ds.as_ref(), ball, settings).unwrap();
        let mut rng = SmallRng::seed_from_u64(22);
        for _ in 0..200 {
            let x = random_state(&mut rng);
            let s = v.evaluate(&x).unwrap();
            let b = v.bracket(&x).unwrap();
            // Against the sampled minimum computed here from the flow, and the continuous one
            // from an independent fine integration.
            let t = s.horizon;
            let sampled = (0..200)
                .map(|k| ball.value(&ds.flow(&x, t * k as f64 / 199.0)))
                .fold(f64::INFINITY, f64::min);
            let continuous = reference_minimum(ds.as_ref(), &ball, &x, t);
            assert!((b.sampled - sampled).abs() < 1e-12, "{name}");
            assert!(
                b.softmin <= sampled + 1e-12 && b.softmin >= sampled - v.error_bound() - 1e-12,
                "{name}"
            );
            assert!(
                b.lower_bound <= continuous + 1e-9,
                "{name}: bound above the minimum"
            );
            assert!(
                s.value <= b.lower_bound + 1e-12 && s.value == b.softmin - b.gap,
                "{name}: V is not below the certified bound"
            );
            // The gap is the path's travel between samples at most: speed bound times spacing.
            assert!(
                b.gap <= 3.0 * (x.norm() * 4.0) * t / 199.0,
                "{name}: gap {}",
                b.gap
            );
            // The gradient is that of the softmin term.
            let step = 1e-6;
            let fd = nalgebra::Vector2::from_fn(|i, _| {
                let mut e = V2::zeros();
                e[i] = step;
                (v.bracket(&(x + e)).unwrap().softmin - v.bracket(&(x - e)).unwrap().softmin)
                    / (2.0 * step)
            });
            assert!(
                (s.gradient - fd).norm() < 1e-5 * (1.0 + fd.norm()),
                "{name} at {x:?}"
            );
        }
    }
}

#[test]
fn a_small_obstacle_between_softmin_samples_is_not_read_as_safe() {
    // f = -x from (4, 0) passes through a 5 cm ball at (2, 0) in 0.05 s of a 6 s horizon: with
    // 20 samples (0.3 s apart) the samples all miss it, and the paper's softmin reads safe.
    let ds = LinearDs::new(-Matrix2::identity(), V2::zeros()).unwrap();
    let ball = Ball::new(V2::new(2.3, 0.0), 0.05).unwrap();
    let v = SoftminValue::new(
        &ds,
        ball,
        SoftminSettings::default()
            .with_horizon(closed_form_settings(HorizonRule::LyapunovLevel, HorizonCap::Off).horizon)
            .with_samples(20)
            .with_sharpness(100.0),
    )
    .unwrap();
    let x = V2::new(4.0, 0.0);
    let b = v.bracket(&x).unwrap();
    assert!(b.softmin > 0.0, "the samples miss the ball: {b:?}");
    assert!(v.evaluate(&x).unwrap().value < 0.0 && b.lower_bound < 0.0);
}

#[test]
fn value_functions_compose_with_references_and_boxes() {
    let ds = LinearDs::new(-Matrix2::identity(), V2::zeros()).unwrap();
    let shapes: Vec<Box<dyn SafetyFunction<2>>> = vec![
        Box::new(Ball::new(V2::new(2.0, 0.3), 0.4).unwrap()),
        Box::new(Ball::new(V2::new(0.0, 2.0), 0.4).unwrap()),
    ];
    let union = geometry::Union::new(shapes).unwrap();
    let cf = ClosedFormValue::new(
        &ds,
        &union,
        closed_form_settings(HorizonRule::LyapunovLevel, HorizonCap::EtaBall),
    )
    .unwrap();
    let ro = RolloutValue::new(
        &ds,
        &union,
        tight_rollout_settings(HorizonRule::LyapunovLevel, HorizonCap::EtaBall),
    )
    .unwrap();
    for x in [V2::new(4.0, 0.6), V2::new(0.1, 4.0), V2::new(-3.0, -3.0)] {
        let (a, b) = (cf.evaluate(&x).unwrap(), ro.evaluate(&x).unwrap());
        assert!((a.value - b.value).abs() < 1e-8);
    }
    assert!(cf.evaluate(&V2::new(4.0, 0.6)).unwrap().value < 0.0);
    assert!(cf.evaluate(&V2::new(-3.0, -3.0)).unwrap().value > 0.0);
}
