//! Proposition 1 by Monte Carlo, and V non-decreasing along the nominal flow.

use crate::common::*;
use ds_models::Flow;
use geometry::Ball;
use proptest::prelude::*;
use rand::{rngs::SmallRng, SeedableRng};
use reach_value::{HorizonCap, HorizonRule, ValueFunction};

/// The infinite-horizon minimum of h along the rollout, from an independent RK4 integration.
fn long_minimum(ds: &dyn Flow<2>, h: &Ball<2>, x: &V2) -> f64 {
    let a = ds.jacobian(&V2::zeros());
    let c = ds.certificate();
    let p = *c.lyapunov_matrix().unwrap();
    linear_reference(&a, &p, c.c1(), c.decay_rate(), None, h, x)
}

#[test]
fn proposition_1_safe_set_is_exactly_the_nominally_safe_states() {
    for (name, ds, ball) in systems() {
        let v = closed_form(
            ds.as_ref(),
            ball,
            HorizonRule::LyapunovLevel,
            HorizonCap::EtaBall,
        );
        let mut rng = SmallRng::seed_from_u64(41);
        let (mut safe, mut unsafe_) = (0, 0);
        for _ in 0..5000 {
            let x = random_state(&mut rng);
            let value = v.evaluate(&x).unwrap().value;
            if value.abs() < 1e-6 {
                continue; // within the accuracy of the reference
            }
            let m = long_minimum(ds.as_ref(), &ball, &x);
            if value >= 0.0 {
                assert!(
                    m >= 0.0,
                    "{name}: V = {value} but the rollout reaches h = {m} from {x:?}"
                );
                safe += 1;
            } else {
                assert!(
                    m < 0.0,
                    "{name}: V = {value} but the rollout stays at h >= {m} from {x:?}"
                );
                // And V is that minimum (no cap below zero), to the reference's accuracy.
                assert!((m - value).abs() < 1e-6, "{name}: {m} vs {value}");
                unsafe_ += 1;
            }
        }
        assert!(
            safe > 500 && unsafe_ > 100,
            "{name}: {safe} safe, {unsafe_} unsafe"
        );
    }
}

fn non_decreasing(rule: HorizonRule, cap: HorizonCap, x: V2, s: f64) -> (f64, f64, f64) {
    let systems = systems();
    let mut worst_drop: f64 = 0.0;
    let mut worst_rate: f64 = 0.0;
    let mut worst_horizon: f64 = 0.0;
    for (_, ds, ball) in &systems {
        let v = closed_form(ds.as_ref(), *ball, rule, cap);
        let a = v.evaluate(&x).unwrap();
        let b = v.evaluate(&ds.flow(&x, s)).unwrap();
        worst_drop = worst_drop.max(a.value - b.value);
        if !a.minimiser.tie && !a.minimiser.head_on {
            worst_rate = worst_rate.max(-a.gradient.dot(&ds.velocity(&x)));
        }
        worst_horizon = worst_horizon.max(b.horizon - (a.horizon - s).max(0.0));
    }
    (worst_drop, worst_rate, worst_horizon)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn value_is_non_decreasing_along_the_nominal_flow(
        x0 in -3.0..3.0f64, x1 in -3.0..3.0f64, s in 0.0..4.0f64
    ) {
        let (drop, rate, horizon) =
            non_decreasing(HorizonRule::LyapunovLevel, HorizonCap::EtaBall, V2::new(x0, x1), s);
        prop_assert!(drop <= 1e-9, "V dropped by {drop}");
        prop_assert!(rate <= 1e-7, "grad V . f = -{rate}");
        // Time consistency: T(phi_s x) <= T(x) - s.
        prop_assert!(horizon <= 1e-9, "horizon grew by {horizon}");
    }
}

#[test]
fn the_papers_horizon_is_not_time_consistent_for_a_non_normal_a() {
    // docs/math.md, "Horizon": with P != I, Eq. (tfin) lets V change along a nominally safe trajectory. Search
    // a fixed sample for the largest drop of V along the flow without cap.
    // The effect is of the size of eta, so take a large one.
    let (_, ds, ball) = systems().swap_remove(2);
    let with_eta = |rule, cap| {
        let mut settings = closed_form_settings(rule, cap);
        settings.horizon.eta = 0.3;
        reach_value::ClosedFormValue::new(ds.as_ref(), ball, settings).unwrap()
    };
    let paper = with_eta(HorizonRule::PaperTfin, HorizonCap::Off);
    let ours = with_eta(HorizonRule::LyapunovLevel, HorizonCap::EtaBall);
    let mut rng = SmallRng::seed_from_u64(43);
    let (mut paper_drop, mut our_drop) = (0.0f64, 0.0f64);
    for _ in 0..2000 {
        let x = random_state(&mut rng);
        for s in [0.1, 0.5, 1.0] {
            let y = ds.flow(&x, s);
            paper_drop = paper_drop
                .max(paper.evaluate(&x).unwrap().value - paper.evaluate(&y).unwrap().value);
            our_drop =
                our_drop.max(ours.evaluate(&x).unwrap().value - ours.evaluate(&y).unwrap().value);
        }
    }
    assert!(paper_drop > 1e-3, "paper horizon drop {paper_drop}");
    assert!(our_drop < 1e-9, "our drop {our_drop}");
}

#[test]
fn horizon_puts_the_rollout_in_the_eta_ball() {
    for (name, ds, ball) in systems() {
        for rule in [HorizonRule::LyapunovLevel, HorizonRule::PaperTfin] {
            let v = closed_form(ds.as_ref(), ball, rule, HorizonCap::Off);
            let mut rng = SmallRng::seed_from_u64(44);
            for _ in 0..500 {
                let x = random_state(&mut rng);
                let t = v.evaluate(&x).unwrap().horizon;
                for extra in [0.0, 0.3, 2.0, 10.0] {
                    let d = (ds.flow(&x, t + extra) - ds.attractor()).norm();
                    assert!(
                        d <= 0.01 * (1.0 + 1e-9),
                        "{name} {rule:?}: {d} at t = T + {extra}"
                    );
                }
            }
        }
    }
}
