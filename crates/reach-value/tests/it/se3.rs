//! The SE(3) certificate (the paper's Sec. "SE(3) Reachability"): the LieFlow DS on the goal
//! chart with a 5 cm ball on the nominal end-effector path, read through `ChartSafety`. grad V
//! against central differences; soundness on 10,000 random chart states against an independent
//! RK4 integration of x_hat_dot = f(x_hat) (not the closed-form flow); the softmin below the exact
//! V, and the exact V below the minimum over dense samples.

use super::se3_scene::{goal, scene, trained_skill, START};
use ds_models::lieflow::LieFlowDs;
use ds_models::{DynamicalSystem, Flow};
use geometry::{Ball, SafetyFunction};
use nalgebra::Vector6;
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{
    ChartSafety, ClosedFormSettings, ClosedFormValue, HorizonCap, MinimiserKind, SoftminSettings,
    SoftminValue, ValueFunction,
};

fn random_state(rng: &mut SmallRng) -> Vector6<f64> {
    let start = Vector6::from_column_slice(&START);
    if rng.random_bool(0.5) {
        // Near the nominal start: many rollouts graze or cross the ball.
        start
            + Vector6::from_fn(|k, _| {
                if k < 3 {
                    rng.random_range(-0.15..0.15)
                } else {
                    rng.random_range(-0.5..0.5)
                }
            })
    } else {
        Vector6::from_fn(|k, _| {
            if k < 3 {
                rng.random_range(-0.5..0.5)
            } else {
                rng.random_range(-1.5..1.5)
            }
        })
    }
}

fn rk4_step(ds: &LieFlowDs, x: &Vector6<f64>, dt: f64) -> Vector6<f64> {
    let k1 = ds.velocity(x);
    let k2 = ds.velocity(&(x + 0.5 * dt * k1));
    let k3 = ds.velocity(&(x + 0.5 * dt * k2));
    let k4 = ds.velocity(&(x + dt * k3));
    x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}

/// The minimum of h(p) along an independent RK4 integration of x_hat_dot = f(x_hat) over
/// [0, t_end]: steps of at most 0.05 s and of half of h over the end-effector speed (so the
/// position moves less than half its clearance per step), and every local minimum of the
/// samples, and the first and last steps, re-integrated with 200 substeps.
fn rk4_minimum(ds: &LieFlowDs, h: &ChartSafety<Ball<3>>, x0: &Vector6<f64>, t_end: f64) -> f64 {
    let mut x = *x0;
    let mut t = 0.0;
    let mut min = h.value(&x);
    // (state, h, step) of the two previous samples.
    let mut before: Option<(Vector6<f64>, f64, f64)> = None;
    let mut last = (x, min, 0.0);
    let refine = |start: &Vector6<f64>, span: f64| {
        let mut y = *start;
        let mut m = h.value(&y);
        for _ in 0..200 {
            y = rk4_step(ds, &y, span / 200.0);
            m = m.min(h.value(&y));
        }
        m
    };
    while t < t_end {
        let f = ds.velocity(&x);
        let (_, dp) = se3::chart_position_and_jacobian(h.goal(), &x);
        let speed = (dp * f).norm();
        let clearance = h.value(&x).max(0.0);
        let dt = (0.5 * clearance / (speed + 1e-12))
            .clamp(2e-4, 0.05)
            .min(t_end - t);
        x = rk4_step(ds, &x, dt);
        t += dt;
        let hx = h.value(&x);
        min = min.min(hx);
        if before.is_none() || t >= t_end {
            // The first and the last step have no sample on one side: re-integrate them.
            min = min.min(refine(&last.0, dt));
        }
        if let Some((xb, hb, _)) = before {
            // A local minimum of the samples at `last`: re-integrate from the sample before it
            // to this one.
            if last.1 <= hb && last.1 <= hx {
                min = min.min(refine(&xb, last.2 + dt));
            }
        }
        before = Some(last);
        last = (x, hx, dt);
    }
    min
}

#[test]
fn gradient_matches_central_differences() {
    let (ds, h) = scene(1, 6, 10);
    let v = ClosedFormValue::new(&ds, &h, ClosedFormSettings::default()).unwrap();
    let mut rng = SmallRng::seed_from_u64(2);
    let mut checked = [0usize; 2];
    for _ in 0..400 {
        let x = random_state(&mut rng);
        let s = v.evaluate(&x).unwrap();
        let index = match s.minimiser.kind {
            MinimiserKind::Interior if !s.minimiser.tie && !s.minimiser.head_on => 0,
            MinimiserKind::Start => 1,
            _ => continue,
        };
        let step = 1e-6;
        let mut smooth = true;
        let mut fd = Vector6::zeros();
        for c in 0..6 {
            let mut e = Vector6::zeros();
            e[c] = step;
            let plus = v.evaluate(&(x + e)).unwrap().value;
            let minus = v.evaluate(&(x - e)).unwrap().value;
            // A kink or a switch of minimiser inside the stencil: skip the state.
            if ((plus - s.value) - (s.value - minus)).abs() > 1e-8 {
                smooth = false;
            }
            fd[c] = (plus - minus) / (2.0 * step);
        }
        if !smooth {
            continue;
        }
        let err = (fd - s.gradient).norm() / (1.0 + s.gradient.norm());
        assert!(
            err < 1e-5,
            "{:?} at {x:?}: {fd:?} vs {:?}",
            s.minimiser,
            s.gradient
        );
        checked[index] += 1;
    }
    eprintln!("se3 gradient: {checked:?} (interior, start) states checked");
    assert!(checked[0] >= 100 && checked[1] >= 1, "{checked:?}");
}

/// V >= 0 implies the RK4 rollout keeps the end-effector outside the ball, over the horizon and
/// 2 s beyond; the exact V agrees with the RK4 minimum where it is not capped; and the share of
/// reference-safe states that V calls unsafe is reported.
#[test]
fn soundness_on_10000_random_chart_states() {
    let (ds, h) = scene(3, 6, 10);
    let v = ClosedFormValue::new(&ds, &h, ClosedFormSettings::default()).unwrap();
    let mut rng = SmallRng::seed_from_u64(4);
    let (mut safe_ref, mut unsafe_ref, mut false_unsafe, mut bound) = (0, 0, 0, 0);
    let mut worst_gap: f64 = 0.0;
    for _ in 0..10_000 {
        let x = random_state(&mut rng);
        let s = v.evaluate(&x).unwrap();
        let reference = rk4_minimum(&ds, &h, &x, s.horizon + 2.0);
        if s.minimiser.kind == MinimiserKind::Bound {
            bound += 1;
        }
        if reference < -1e-7 {
            unsafe_ref += 1;
            assert!(
                s.value < 0.0,
                "false safe: V = {} at {x:?}, RK4 minimum {reference}",
                s.value
            );
        } else {
            safe_ref += 1;
            if s.value < 0.0 {
                false_unsafe += 1;
            }
        }
        if s.minimiser.kind != MinimiserKind::Capped
            && s.minimiser.kind != MinimiserKind::Bound
            && s.value < v.cap() - 1e-3
        {
            // V is attained on the rollout; the reference samples it finely.
            worst_gap = worst_gap.max((s.value - reference).abs());
        }
    }
    eprintln!(
        "se3 soundness: {safe_ref} reference-safe, {unsafe_ref} reference-unsafe, {false_unsafe} \
         safe states called unsafe ({:.3}%), {bound} bounds, worst V - RK4 minimum {worst_gap:e}",
        100.0 * false_unsafe as f64 / safe_ref.max(1) as f64
    );
    assert!(
        unsafe_ref >= 500 && safe_ref >= 500,
        "{safe_ref} {unsafe_ref}"
    );
    assert!(
        worst_gap < 1e-6,
        "V differs from the RK4 minimum by {worst_gap}"
    );
}

/// The softmin's V (softmin minus its sampling gap) is at most the exact uncapped V, and the
/// exact V at most the minimum of h over 4,000 samples of the window.
#[test]
fn softmin_below_exact_and_exact_below_dense_samples() {
    let (ds, h) = scene(5, 6, 10);
    let settings = ClosedFormSettings::default().with_cap(HorizonCap::Off);
    let exact = ClosedFormValue::new(&ds, &h, settings).unwrap();
    let soft = SoftminValue::new(&ds, &h, SoftminSettings::default()).unwrap();
    let mut rng = SmallRng::seed_from_u64(6);
    let mut worst_soft: f64 = f64::NEG_INFINITY;
    let mut bounds = 0;
    for _ in 0..300 {
        let x = random_state(&mut rng);
        let e = exact.evaluate(&x).unwrap();
        let s = soft.evaluate(&x).unwrap();
        // A bound (the search gave up part of the window) lies below the rollout minimum too.
        if e.minimiser.kind != MinimiserKind::Bound {
            assert!(
                s.value <= e.value + 1e-9,
                "softmin {} > exact {}",
                s.value,
                e.value
            );
            worst_soft = worst_soft.max(s.value - e.value);
        }
        let n = 4000;
        let dense = (0..=n)
            .map(|k| h.value(&Flow::flow(&ds, &x, e.horizon * k as f64 / n as f64)))
            .fold(f64::INFINITY, f64::min);
        assert!(e.value <= dense + 1e-9, "exact {} > dense {dense}", e.value);
        assert!((e.horizon - s.horizon).abs() < 1e-12);
        let bracket = soft.bracket(&x).unwrap();
        assert!(
            bracket.lower_bound <= dense + 1e-9,
            "{bracket:?} dense {dense}"
        );
        if e.minimiser.kind == MinimiserKind::Bound {
            bounds += 1;
        }
    }
    eprintln!("se3 softmin: {bounds} of 300 exact values are bounds");
    assert!(worst_soft <= 1e-9);
}

/// Assumption 3 through the chart: an obstacle at the goal position is refused.
#[test]
fn an_obstacle_at_the_goal_is_refused() {
    let (ds, h) = scene(7, 4, 8);
    let at_goal = h.with_shape(Ball::new(goal().translation.vector, 0.05).unwrap());
    assert!(matches!(
        ClosedFormValue::new(&ds, &at_goal, ClosedFormSettings::default()),
        Err(reach_value::Error::AttractorNotClear { .. })
    ));
    let mut v = ClosedFormValue::new(&ds, h, ClosedFormSettings::default()).unwrap();
    assert!(v.set_safety(at_goal).is_err());
}

/// On the trained weights the certificate is sound and, with the slope penalty's moderate bounds,
/// usable: with a 5 cm ball on the nominal path, V >= 0 implies the RK4 rollout misses the ball
/// on 150 states near the start, and the exact search certifies its minimum (no `Bound`) on most
/// of them (measured at the commit that added this test, 300 states: 47 bounds, 17 of 68
/// reference-safe states called unsafe; without the penalty every value was a bound near -1e10).
#[test]
fn trained_pouring_weights_give_a_sound_and_usable_value() {
    let (ds, g) = trained_skill("pouring");
    // A start 25 cm and 0.6 rad from the goal; the ball on its path, 10 cm along it.
    let x0 = Vector6::new(0.2, -0.1, 0.12, 0.4, -0.3, 0.3);
    let p0 = se3::chart_position(&g, &x0);
    let centre = (0..=4000)
        .map(|k| se3::chart_position(&g, &Flow::flow(&ds, &x0, k as f64 * 0.01)))
        .find(|p| (p - p0).norm() >= 0.1)
        .unwrap();
    assert!((centre - g.translation.vector).norm() > 0.08);
    let h = ChartSafety::new(g, Ball::new(centre, 0.05).unwrap()).unwrap();
    let v = ClosedFormValue::new(&ds, &h, ClosedFormSettings::default()).unwrap();
    let mut rng = SmallRng::seed_from_u64(8);
    let (mut safe_ref, mut unsafe_ref, mut false_unsafe, mut bound) = (0, 0, 0, 0);
    for _ in 0..150 {
        let x = x0
            + Vector6::from_fn(|k, _| {
                if k < 3 {
                    rng.random_range(-0.08..0.08)
                } else {
                    rng.random_range(-0.3..0.3)
                }
            });
        let s = v.evaluate(&x).unwrap();
        let reference = rk4_minimum(&ds, &h, &x, s.horizon + 2.0);
        if s.minimiser.kind == MinimiserKind::Bound {
            bound += 1;
        }
        if reference < -1e-7 {
            unsafe_ref += 1;
            assert!(
                s.value < 0.0,
                "false safe: V = {} at {x:?}, RK4 minimum {reference}",
                s.value
            );
        } else {
            safe_ref += 1;
            if s.value < 0.0 {
                false_unsafe += 1;
            }
        }
    }
    eprintln!(
        "trained pouring: {safe_ref} reference-safe, {unsafe_ref} reference-unsafe, \
         {false_unsafe} safe states called unsafe, {bound} bounds (L_inv {:.1})",
        ds.bijection().inverse_lipschitz()
    );
    assert!(
        unsafe_ref >= 20 && safe_ref >= 20,
        "{safe_ref} {unsafe_ref}"
    );
    // Measured: 17 of the 150 values are bounds (22 with the global second-derivative bounds
    // K_k, before the local curvature bound), 6 of 32 safe states called unsafe.
    // Measured 0 and 0 since marches no longer count toward the search depth (docs/math.md,
    // "Minimum search"); a little room for platform rounding.
    assert!(bound <= 3, "{bound} of 150 values are bounds");
    assert!(
        false_unsafe <= 3,
        "{false_unsafe} of {safe_ref} safe states called unsafe"
    );
    assert!(
        false_unsafe * 5 <= safe_ref,
        "{false_unsafe} of {safe_ref} safe states called unsafe"
    );
}

/// The LieFlow DS through the `Flow` trait's default rollout methods only (each probe a full
/// flow from the interval's start, the velocity and window from the state, the sensitivity from
/// psi(x) again): the path the closed form and the softmin took before the LieFlow's rollout API
/// (psi(x) once per evaluation, one inverse pass per probe, the window from the probe's slopes,
/// J_psi(x) once per softmin evaluation).
struct Plain<'a>(&'a LieFlowDs);

impl DynamicalSystem<6> for Plain<'_> {
    fn velocity(&self, x: &Vector6<f64>) -> Vector6<f64> {
        self.0.velocity(x)
    }
    fn jacobian(&self, x: &Vector6<f64>) -> nalgebra::Matrix6<f64> {
        self.0.jacobian(x)
    }
    fn attractor(&self) -> &Vector6<f64> {
        self.0.attractor()
    }
    fn certificate(&self) -> &ds_models::StabilityCertificate<6> {
        self.0.certificate()
    }
}

impl Flow<6> for Plain<'_> {
    fn flow(&self, x: &Vector6<f64>, tau: f64) -> Vector6<f64> {
        Flow::flow(self.0, x, tau)
    }
    fn sensitivity(&self, x: &Vector6<f64>, tau: f64) -> nalgebra::Matrix6<f64> {
        self.0.sensitivity(x, tau)
    }
    fn window(&self, y: &Vector6<f64>, width: f64) -> ds_models::FlowWindow {
        self.0.window(y, width)
    }
    fn time_scale(&self) -> f64 {
        self.0.time_scale()
    }
    fn sample_flow(
        &self,
        x: &Vector6<f64>,
        step: f64,
        count: usize,
        visit: &mut dyn FnMut(usize, &Vector6<f64>) -> std::ops::ControlFlow<()>,
    ) {
        self.0.sample_flow(x, step, count, visit)
    }
}

/// The shared per-evaluation work (the rollout API) changes V and grad V only by rounding: on
/// 1,000 random chart states the exact V, its gradient and the minimiser's kind agree with the
/// trait's default path, and so do the softmin's term and gradient.
#[test]
fn rollout_api_gives_the_values_of_the_default_path() {
    let (ds, h) = scene(7, 6, 10);
    let fast = ClosedFormValue::new(&ds, &h, ClosedFormSettings::default()).unwrap();
    let plain = ClosedFormValue::new(Plain(&ds), &h, ClosedFormSettings::default()).unwrap();
    let soft = SoftminValue::new(&ds, &h, SoftminSettings::default()).unwrap();
    let soft_plain = SoftminValue::new(Plain(&ds), &h, SoftminSettings::default()).unwrap();
    let mut rng = SmallRng::seed_from_u64(8);
    let (mut worst_v, mut worst_g, mut worst_soft) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..1_000 {
        let x = random_state(&mut rng);
        let (a, b) = (fast.evaluate(&x).unwrap(), plain.evaluate(&x).unwrap());
        assert_eq!(a.minimiser.kind, b.minimiser.kind, "at {x:?}");
        assert_eq!(a.horizon, b.horizon);
        worst_v = worst_v.max((a.value - b.value).abs());
        worst_g = worst_g.max((a.gradient - b.gradient).norm() / (1.0 + b.gradient.norm()));
        if k % 10 == 0 {
            // The softmin term and its gradient to rounding; V = softmin - gap, whose gap comes
            // from the window radius, which the LieFlow rounds up from single-precision slopes
            // (a relative 6e-8 at most), so V may only be lower, and by little.
            let (a, b) = (soft.evaluate(&x).unwrap(), soft_plain.evaluate(&x).unwrap());
            let (ba, bb) = (soft.bracket(&x).unwrap(), soft_plain.bracket(&x).unwrap());
            worst_soft = worst_soft
                .max((ba.softmin - bb.softmin).abs())
                .max((ba.sampled - bb.sampled).abs())
                .max((a.gradient - b.gradient).norm() / (1.0 + b.gradient.norm()));
            assert!(
                ba.gap >= bb.gap * (1.0 - 1e-12) - 1e-15,
                "{} < {}",
                ba.gap,
                bb.gap
            );
            assert!((ba.gap - bb.gap).abs() <= 1e-6 * bb.gap + 1e-15);
            assert!(a.value <= b.value + 1e-15 && b.value - a.value <= 1e-6 * bb.gap + 1e-15);
        }
    }
    eprintln!(
        "rollout API vs default path: V {worst_v:e}, grad V {worst_g:e}, softmin {worst_soft:e}"
    );
    assert!(worst_v < 1e-12, "V differs by {worst_v:e}");
    assert!(worst_g < 1e-12, "grad V differs by {worst_g:e}");
    assert!(worst_soft < 1e-12, "softmin differs by {worst_soft:e}");
}
