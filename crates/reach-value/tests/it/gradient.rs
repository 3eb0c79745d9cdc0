//! grad V against central finite differences, including horizon-end minimisers.

use crate::common::*;
use rand::{rngs::SmallRng, SeedableRng};
use reach_value::{HorizonCap, HorizonRule, MinimiserKind, ValueFunction, ValueSample};

/// Central differences of V.
pub fn fd(v: &impl ValueFunction<2>, x: &V2, step: f64) -> V2 {
    let mut g = V2::zeros();
    for i in 0..2 {
        let mut e = V2::zeros();
        e[i] = step;
        g[i] = (v.evaluate(&(x + e)).unwrap().value - v.evaluate(&(x - e)).unwrap().value)
            / (2.0 * step);
    }
    g
}

/// Whether the finite-difference stencil around x stays on one smooth branch of V: the same
/// minimiser kind and nearly the same minimiser time at every stencil point, no tie, no kink.
fn smooth_branch(v: &impl ValueFunction<2>, x: &V2, s: &ValueSample<2>, step: f64) -> bool {
    if s.minimiser.tie || s.minimiser.head_on {
        return false;
    }
    for i in 0..2 {
        for sign in [-1.0, 1.0] {
            let mut e = V2::zeros();
            e[i] = sign * step * 10.0;
            let o = v.evaluate(&(x + e)).unwrap();
            if o.minimiser.kind != s.minimiser.kind
                || o.minimiser.tie
                || (o.minimiser.time - s.minimiser.time).abs() > 1e-3
            {
                return false;
            }
        }
    }
    true
}

#[test]
fn gradient_matches_finite_differences() {
    for (rule, cap) in [
        (HorizonRule::LyapunovLevel, HorizonCap::EtaBall),
        (HorizonRule::LyapunovLevel, HorizonCap::Off),
        (HorizonRule::PaperTfin, HorizonCap::Off),
    ] {
        let mut total = [0usize; 4];
        for (name, ds, ball) in systems() {
            let cf = closed_form(ds.as_ref(), ball, rule, cap);
            let ro = rollout(ds.as_ref(), ball, rule, cap);
            let mut rng = SmallRng::seed_from_u64(31);
            let mut checked = [0usize; 4];
            for _ in 0..400 {
                let x = random_state(&mut rng);
                let step = 1e-6;
                let a = cf.evaluate(&x).unwrap();
                if !smooth_branch(&cf, &x, &a, step) {
                    continue;
                }
                let g = fd(&cf, &x, step);
                assert!(
                    (a.gradient - g).norm() < 1e-6,
                    "{name} {rule:?} {cap:?} {x:?} {:?}: {:?} vs {g:?}",
                    a.minimiser,
                    a.gradient
                );
                let b = ro.evaluate(&x).unwrap();
                assert!(
                    (b.gradient - g).norm() < 1e-6,
                    "rollout {name} {rule:?} {x:?}: {:?} vs {g:?}",
                    b.gradient
                );
                checked[a.minimiser.kind as usize] += 1;
            }
            assert!(checked.iter().sum::<usize>() > 250, "{name}: {checked:?}");
            assert!(
                checked[MinimiserKind::Interior as usize] > 5,
                "{name}: {checked:?}"
            );
            for k in 0..4 {
                total[k] += checked[k];
            }
        }
        // Every kind of minimiser was among the checked points.
        assert!(
            total[MinimiserKind::Start as usize] > 5,
            "{rule:?} {cap:?}: {total:?}"
        );
        if cap == HorizonCap::Off {
            assert!(
                total[MinimiserKind::HorizonEnd as usize] > 5,
                "{rule:?}: {total:?}"
            );
        } else {
            assert!(total[MinimiserKind::Capped as usize] > 5, "{total:?}");
        }
    }
}

#[test]
fn dropping_the_horizon_end_term_is_wrong() {
    // The paper's gradient S^T grad h alone, at a horizon-end minimiser, is off by
    // (grad h . f) grad T: check the exact one is right and the difference is large (docs/math.md, "Gradient of V").
    let (_, ds, ball) = systems().swap_remove(1); // f = -x
    let v = closed_form(ds.as_ref(), ball, HorizonRule::PaperTfin, HorizonCap::Off);
    let x = V2::new(-2.0, -1.0); // heads to the origin, away from the obstacle beyond it
    let s = v.evaluate(&x).unwrap();
    assert_eq!(s.minimiser.kind, MinimiserKind::HorizonEnd);
    let g = fd(&v, &x, 1e-6);
    assert!((s.gradient - g).norm() < 1e-6);
    let paper = ds_models::Flow::sensitivity(ds.as_ref(), &x, s.minimiser.time).transpose()
        * geometry::SafetyFunction::evaluate(&ball, &ds.flow(&x, s.minimiser.time)).gradient;
    assert!((paper - g).norm() > 1e-3, "{:?} vs {g:?}", paper);
}
