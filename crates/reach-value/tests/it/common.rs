//! Systems, obstacles and an independent reference integration shared by the tests.

use ds_models::{DynamicalSystem, LinearDs, SpiralDs, SpiralSettings};
use geometry::{Ball, SafetyFunction};
use nalgebra::{Matrix2, Vector2};
use rand::{rngs::SmallRng, Rng};
use reach_value::{
    ClosedFormSettings, ClosedFormValue, Horizon, HorizonCap, HorizonRule, RolloutSettings,
    RolloutValue,
};

pub type V2 = Vector2<f64>;

/// The three DS of the acceptance tests, each with an obstacle some rollouts hit.
pub fn systems() -> Vec<(&'static str, Box<dyn ds_models::Flow<2>>, Ball<2>)> {
    let spiral = SpiralDs::new(SpiralSettings {
        decay_rate: 0.4,
        angular_rate: 1.5,
        attractor: V2::zeros(),
    })
    .unwrap();
    let minus_identity = LinearDs::new(-Matrix2::identity(), V2::zeros()).unwrap();
    let non_normal = LinearDs::new(Matrix2::new(-1.0, 3.0, 0.0, -2.0), V2::zeros()).unwrap();
    vec![
        (
            "spiral",
            Box::new(spiral),
            Ball::new(V2::new(1.2, -0.6), 0.4).unwrap(),
        ),
        (
            "f = -x",
            Box::new(minus_identity),
            Ball::new(V2::new(1.5, 0.5), 0.5).unwrap(),
        ),
        (
            "non-normal A",
            Box::new(non_normal),
            Ball::new(V2::new(1.0, 1.0), 0.4).unwrap(),
        ),
    ]
}

pub fn closed_form_settings(rule: HorizonRule, cap: HorizonCap) -> ClosedFormSettings {
    ClosedFormSettings {
        horizon: Horizon { rule, eta: 0.01 },
        cap,
        ..ClosedFormSettings::default()
    }
}

pub fn tight_rollout_settings(rule: HorizonRule, cap: HorizonCap) -> RolloutSettings {
    RolloutSettings {
        horizon: Horizon { rule, eta: 0.01 },
        cap,
        relative_tolerance: 1e-11,
        absolute_tolerance: 1e-13,
        ..RolloutSettings::default()
    }
}

pub fn closed_form(
    ds: &dyn ds_models::Flow<2>,
    ball: Ball<2>,
    rule: HorizonRule,
    cap: HorizonCap,
) -> ClosedFormValue<&dyn ds_models::Flow<2>, Ball<2>> {
    ClosedFormValue::new(ds, ball, closed_form_settings(rule, cap)).unwrap()
}

pub fn rollout(
    ds: &dyn ds_models::Flow<2>,
    ball: Ball<2>,
    rule: HorizonRule,
    cap: HorizonCap,
) -> RolloutValue<&dyn ds_models::Flow<2>, Ball<2>> {
    RolloutValue::new(ds, ball, tight_rollout_settings(rule, cap)).unwrap()
}

pub fn random_state(rng: &mut SmallRng) -> V2 {
    V2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0))
}

fn rk4(ds: &dyn DynamicalSystem<2>, x: &V2, h: f64) -> V2 {
    let k1 = ds.velocity(x);
    let k2 = ds.velocity(&(x + 0.5 * h * k1));
    let k3 = ds.velocity(&(x + 0.5 * h * k2));
    let k4 = ds.velocity(&(x + h * k3));
    x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}

/// min over [0, t_end] of h along a fixed-step RK4 integration of f (not the closed-form flow):
/// steps of about `h`, and around the best grid point a re-integration with 2000 sub-steps.
pub fn reference_minimum(
    ds: &dyn DynamicalSystem<2>,
    h: &dyn SafetyFunction<2>,
    x: &V2,
    t_end: f64,
) -> f64 {
    if t_end == 0.0 {
        return h.value(x);
    }
    let n = (t_end / 1e-3).ceil() as usize;
    let dt = t_end / n as f64;
    let mut y = *x;
    let mut states = Vec::with_capacity(n + 1);
    states.push(y);
    for _ in 0..n {
        y = rk4(ds, &y, dt);
        states.push(y);
    }
    let values: Vec<f64> = states.iter().map(|s| h.value(s)).collect();
    let mut best = values.iter().copied().fold(f64::INFINITY, f64::min);
    // Refine every grid-local minimum.
    for k in 0..=n {
        let left = if k > 0 { values[k - 1] } else { f64::INFINITY };
        let right = if k < n { values[k + 1] } else { f64::INFINITY };
        if values[k] <= left && values[k] <= right {
            let from = k.saturating_sub(1);
            let to = (k + 1).min(n);
            let sub = 2000;
            let sdt = (to - from) as f64 * dt / sub as f64;
            let mut z = states[from];
            for _ in 0..sub {
                z = rk4(ds, &z, sdt);
                best = best.min(h.value(&z));
            }
        }
    }
    best
}
