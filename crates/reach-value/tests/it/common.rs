//! Systems, obstacles and an independent reference integration shared by the tests.

use ds_models::{DynamicalSystem, LinearDs, SpiralDs, SpiralSettings};
use geometry::{Ball, SafetyFunction};
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};
use rand::{rngs::SmallRng, Rng};
use reach_value::{
    ClosedFormSettings, ClosedFormValue, Horizon, HorizonCap, HorizonRule, RolloutSettings,
    RolloutValue,
};

pub type V2 = Vector2<f64>;

/// The three DS of the acceptance tests, each with an obstacle some rollouts hit.
pub fn systems() -> Vec<(&'static str, Box<dyn ds_models::Flow<2>>, Ball<2>)> {
    let spiral = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.4)
            .with_angular_rate(1.5)
            .with_attractor(V2::zeros()),
    )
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
    ClosedFormSettings::default()
        .with_horizon(Horizon::default().with_rule(rule).with_eta(0.01))
        .with_cap(cap)
}

pub fn tight_rollout_settings(rule: HorizonRule, cap: HorizonCap) -> RolloutSettings {
    RolloutSettings::default()
        .with_horizon(Horizon::default().with_rule(rule).with_eta(0.01))
        .with_cap(cap)
        .with_relative_tolerance(1e-11)
        .with_absolute_tolerance(1e-13)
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

fn rk4_linear<const N: usize>(
    a: &SMatrix<f64, N, N>,
    e: &SVector<f64, N>,
    h: f64,
) -> SVector<f64, N> {
    let k1 = a * e;
    let k2 = a * (e + 0.5 * h * k1);
    let k3 = a * (e + 0.5 * h * k2);
    let k4 = a * (e + h * k3);
    e + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}

/// An independent reference V of x for e_dot = A e (attractor at the origin) and a ball,
/// computed from scratch. With `eta`: T(x) = max(0, ln(e^T P e / (c1 eta^2)) / alpha) from the
/// certificate (P, c1, alpha) and the cap h_eta = ||c|| - r - eta; without: the infinite-horizon
/// minimum over the first 200 s (no cap; exact where negative, otherwise a value >= 0 that settles
/// the sign). RK4 at 1e-3 s, every local minimum of the samples that could be the minimum
/// refined by golden-section search on a fine RK4 re-integration. The rollout stops early,
/// exactly, once it is inside a Lyapunov sublevel set whose enclosing ball around the attractor
/// keeps h above the smallest value found.
pub fn linear_reference<const N: usize>(
    a: &SMatrix<f64, N, N>,
    p: &SMatrix<f64, N, N>,
    c1: f64,
    alpha: f64,
    eta: Option<f64>,
    ball: &Ball<N>,
    x: &SVector<f64, N>,
) -> f64 {
    let h = |e: &SVector<f64, N>| (e - ball.centre()).norm() - ball.radius();
    let (cap, t_end) = match eta {
        Some(eta) => (
            ball.centre().norm() - ball.radius() - eta,
            ((x.dot(&(p * x)) / (c1 * eta * eta)).ln() / alpha).max(0.0),
        ),
        None => (f64::INFINITY, f64::INFINITY),
    };
    let dt = 1e-3;
    // Without a horizon: 200 s, far past the convergence of the systems tested (the early stop
    // usually ends it much sooner).
    let steps = if t_end.is_finite() {
        (t_end / dt).ceil() as usize
    } else {
        200_000
    };
    let dt = if t_end.is_finite() && steps > 0 {
        t_end / steps as f64
    } else {
        dt
    };
    let mut best = h(x).min(cap);
    // ||A||_F bounds ||A||_2: over a window of 2 dt the speed is at most
    // ||A|| ||e|| e^{2 ||A|| dt}, so a sample local minimum g_k cannot hide a value below
    // g_k - that speed * dt.
    let norm = a.norm();
    let growth = (2.0 * norm * dt).exp();
    // (state at k - 1, value at k - 1), (state at k, value at k).
    let mut before = (*x, f64::INFINITY);
    let mut here = (*x, h(x));
    for _ in 0..steps {
        let next = rk4_linear(a, &here.0, dt);
        let g = h(&next);
        let reach = norm * growth * here.0.norm() * dt;
        if here.1 <= before.1 && here.1 <= g && here.1 - reach < best + 1e-6 {
            best = best.min(refine(a, &before.0, 2.0 * dt, &h));
        }
        before = here;
        here = (next, g);
        best = best.min(g);
        // Exact early stop: from here on the rollout stays in {V_L <= V_L(e)}, inside the ball
        // of radius sqrt(V_L(e) / c1) around the attractor, where h >= ||c|| - r - radius.
        let radius = (here.0.dot(&(p * here.0)) / c1).sqrt();
        let rest = ball.centre().norm() - ball.radius() - radius;
        // With a horizon the stop is exact; without, once the rest is provably clear (h > 0)
        // and the minimum so far is not negative, the sign is settled (the value then only has
        // that sign's meaning).
        if rest > best || (eta.is_none() && rest > 0.0 && best >= 0.0) {
            return best;
        }
    }
    if here.1 <= before.1 && steps > 0 && t_end.is_finite() {
        best = best.min(refine(a, &before.0, dt, &h));
    }
    best
}

/// The minimum of h over [0, span] along the rollout from e0: golden-section search, each value
/// from a fresh RK4 integration with steps of at most 1e-4 s.
fn refine<const N: usize>(
    a: &SMatrix<f64, N, N>,
    e0: &SVector<f64, N>,
    span: f64,
    h: &impl Fn(&SVector<f64, N>) -> f64,
) -> f64 {
    let at = |t: f64| {
        let n = (t / 1e-4).ceil().max(1.0) as usize;
        let mut e = *e0;
        for _ in 0..n {
            e = rk4_linear(a, &e, t / n as f64);
        }
        h(&e)
    };
    let golden = 0.5 * (5f64.sqrt() - 1.0);
    let (mut lo, mut hi) = (0.0, span);
    let mut c = hi - golden * (hi - lo);
    let mut d = lo + golden * (hi - lo);
    let (mut fc, mut fd) = (at(c), at(d));
    let mut best = fc.min(fd).min(at(0.0)).min(at(span));
    for _ in 0..60 {
        if fc < fd {
            hi = d;
            d = c;
            fd = fc;
            c = hi - golden * (hi - lo);
            fc = at(c);
        } else {
            lo = c;
            c = d;
            fc = fd;
            d = lo + golden * (hi - lo);
            fd = at(d);
        }
        best = best.min(fc).min(fd);
        if hi - lo < 1e-12 {
            break;
        }
    }
    best
}
