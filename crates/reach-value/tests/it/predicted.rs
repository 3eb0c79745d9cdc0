//! Predicted obstacle motion (docs/math.md, "Moving obstacles"): V(x) = min over tau in
//! [0, T(x)] of h(phi_tau(x) - v tau) for a ball translating at v.
//!
//! - The soundness sweep, as `soundness.rs` for a static ball: random spirals and non-normal
//!   linear DS (decay down to 0.05 1/s, rotation up to 5 rad/s), balls down to r = 0.05 and
//!   velocities up to 1.5 m/s, 5,000 states in 2-D and 3,000 in 3-D: the closed-form and rollout values agree with an
//!   independent fine-step reference of the moving minimum to 1e-6, and no state is reported
//!   safe whose reference relative path enters the ball.
//! - dV/dt and grad V against finite differences (the pose moved along v; the state moved), and
//!   V non-decreasing along the nominal flow while the obstacle moves as predicted.
//! - A zero velocity is the uncapped static value, bit for bit; the cap and bad velocities are
//!   refused with typed errors.

use crate::common::*;
use crate::gradient::fd;
use ds_models::{DynamicalSystem, Flow, LinearDs, SpiralDs, SpiralSettings};
use geometry::{Ball, SafetyFunction, Translated};
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{
    ClosedFormSettings, ClosedFormValue, Error, HorizonCap, MinimiserKind, MovingObstacle,
    Predictive, RolloutSettings, RolloutValue, ValueFunction,
};

/// Agreement required with the reference (length unit).
const AGREEMENT: f64 = 1e-6;

/// The reference's own accuracy, below which a negative reference does not count as a collision.
const REFERENCE_ACCURACY: f64 = 1e-9;

fn uncapped_closed_form() -> ClosedFormSettings {
    ClosedFormSettings::default().with_cap(HorizonCap::Off)
}

fn uncapped_rollout() -> RolloutSettings {
    RolloutSettings::default().with_cap(HorizonCap::Off)
}

fn rk4<const N: usize>(a: &SMatrix<f64, N, N>, e: &SVector<f64, N>, h: f64) -> SVector<f64, N> {
    let k1 = a * e;
    let k2 = a * (e + 0.5 * h * k1);
    let k3 = a * (e + 0.5 * h * k2);
    let k4 = a * (e + h * k3);
    e + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}

/// The distance from the origin to the segment {c + v s : s in [s0, s1]}.
fn segment_distance<const N: usize>(
    c: &SVector<f64, N>,
    v: &SVector<f64, N>,
    s0: f64,
    s1: f64,
) -> f64 {
    let vv = v.norm_squared();
    let s = if vv > 0.0 {
        (-c.dot(v) / vv).clamp(s0, s1)
    } else {
        s0
    };
    (c + v * s).norm()
}

/// An independent reference of V for e_dot = A e (attractor at the origin), a ball of centre c
/// and radius r translating at v, from scratch: T(x) = max(0, ln(e^T P e / (c1 eta^2)) / alpha),
/// no cap, and the minimum over [0, T] of ||e(s) - c - v s|| - r from RK4 at 1e-3 s, every local
/// minimum of the samples that could be the minimum refined by golden-section search on a fine
/// RK4 re-integration. Stops early, exactly, once the Lyapunov sublevel set the rollout is in
/// keeps it farther from the ball's remaining path than the best value found.
#[allow(clippy::too_many_arguments)]
fn moving_reference<const N: usize>(
    a: &SMatrix<f64, N, N>,
    p: &SMatrix<f64, N, N>,
    c1: f64,
    alpha: f64,
    eta: f64,
    ball: &Ball<N>,
    v: &SVector<f64, N>,
    x: &SVector<f64, N>,
) -> f64 {
    let (c, r) = (*ball.centre(), ball.radius());
    let h = |e: &SVector<f64, N>, s: f64| (e - c - v * s).norm() - r;
    let t_end = ((x.dot(&(p * x)) / (c1 * eta * eta)).ln() / alpha).max(0.0);
    if t_end == 0.0 {
        return h(x, 0.0);
    }
    let steps = (t_end / 1e-3).ceil() as usize;
    let dt = t_end / steps as f64;
    let mut best = h(x, 0.0);
    let norm = a.norm();
    let growth = (2.0 * norm * dt).exp();
    let speed = v.norm();
    // (state, time, value) at k - 1 and k.
    let mut before = (*x, 0.0, f64::INFINITY);
    let mut here = (*x, 0.0, h(x, 0.0));
    for k in 1..=steps {
        let s = (k as f64 * dt).min(t_end);
        let next = rk4(a, &here.0, dt);
        let g = h(&next, s);
        // Over a window of 2 dt the relative path moves at most this fast.
        let reach = (norm * growth * here.0.norm() + speed) * dt;
        if here.2 <= before.2 && here.2 <= g && here.2 - reach < best + 1e-6 {
            best = best.min(refine(a, &before.0, before.1, 2.0 * dt, &h));
        }
        before = here;
        here = (next, s, g);
        best = best.min(g);
        // From here on the rollout stays within sqrt(V_L / c1) of the origin, and the ball's
        // centre runs along the segment c + v [s, T].
        let radius = (here.0.dot(&(p * here.0)) / c1).sqrt();
        if segment_distance(&c, v, s, t_end) - r - radius > best {
            return best;
        }
    }
    if here.2 <= before.2 {
        best = best.min(refine(a, &before.0, before.1, dt, &h));
    }
    best
}

/// The minimum of h(e(s0 + t), s0 + t) over t in [0, span] along the rollout from e0:
/// golden-section search, each value from a fresh RK4 integration with steps of at most 1e-4 s.
fn refine<const N: usize>(
    a: &SMatrix<f64, N, N>,
    e0: &SVector<f64, N>,
    s0: f64,
    span: f64,
    h: &impl Fn(&SVector<f64, N>, f64) -> f64,
) -> f64 {
    let at = |t: f64| {
        let n = (t / 1e-4).ceil().max(1.0) as usize;
        let mut e = *e0;
        for _ in 0..n {
            e = rk4(a, &e, t / n as f64);
        }
        h(&e, s0 + t)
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

/// A random ball clear of the eta-ball around the origin now, radius log-uniform from 0.05 to
/// `largest`.
fn random_ball<const N: usize>(rng: &mut SmallRng, largest: f64) -> Ball<N> {
    let r = 0.05 * (largest / 0.05).powf(rng.random_range(0.0..1.0));
    let direction = SVector::<f64, N>::from_fn(|_, _| rng.random_range(-1.0..1.0)).normalize();
    let distance = rng.random_range(r + 0.1..3.0);
    Ball::new(direction * distance, r).unwrap()
}

/// A velocity of random direction and speed uniform in [0, 1.5] m/s.
fn random_velocity<const N: usize>(rng: &mut SmallRng) -> SVector<f64, N> {
    let direction = SVector::<f64, N>::from_fn(|_, _| rng.random_range(-1.0..1.0)).normalize();
    direction * rng.random_range(0.0..1.5)
}

/// Decay rate log-uniform in [0.05, 2] 1/s, rotation uniform in [-5, 5] rad/s.
fn random_rates(rng: &mut SmallRng) -> (f64, f64) {
    (
        0.05 * 40f64.powf(rng.random_range(0.0..1.0)),
        rng.random_range(-5.0..5.0),
    )
}

#[derive(Default)]
struct Tally {
    states: usize,
    worst_closed_form: f64,
    worst_rollout: f64,
    false_safe: usize,
    unsafe_states: usize,
}

impl Tally {
    fn record(&mut self, closed_form: f64, rollout: f64, reference: f64) {
        self.states += 1;
        self.worst_closed_form = self.worst_closed_form.max((closed_form - reference).abs());
        self.worst_rollout = self.worst_rollout.max((rollout - reference).abs());
        if reference < -REFERENCE_ACCURACY {
            self.unsafe_states += 1;
            if closed_form >= 0.0 || rollout >= 0.0 {
                self.false_safe += 1;
            }
        }
    }

    fn check(&self, what: &str, states: usize) {
        if std::env::var("SWEEP_DEBUG").is_ok() {
            eprintln!(
                "{what}: {} states, {} unsafe, worst |V - reference|: closed form {:e}, rollout {:e}",
                self.states, self.unsafe_states, self.worst_closed_form, self.worst_rollout
            );
        }
        assert_eq!(self.states, states);
        assert_eq!(self.false_safe, 0, "{what}: false-safe states");
        assert!(
            self.worst_closed_form <= AGREEMENT && self.worst_rollout <= AGREEMENT,
            "{what}: closed form off by {:e}, rollout by {:e}",
            self.worst_closed_form,
            self.worst_rollout
        );
        // Not vacuous: a good share of the states are unsafe (as in the static sweep, > 4%).
        assert!(
            self.unsafe_states > states / 25,
            "{what}: {} unsafe states",
            self.unsafe_states
        );
    }
}

fn sweep<const N: usize, D: Flow<N> + Clone>(
    ds: &D,
    a: &SMatrix<f64, N, N>,
    ball: &Ball<N>,
    velocity: &SVector<f64, N>,
    rng: &mut SmallRng,
    states: usize,
    tally: &mut Tally,
) {
    let closed = ClosedFormValue::new(ds.clone(), *ball, uncapped_closed_form()).unwrap();
    let closed = MovingObstacle::new(closed, *velocity).unwrap();
    let rollout = RolloutValue::new(ds.clone(), *ball, uncapped_rollout()).unwrap();
    let certificate = DynamicalSystem::certificate(ds);
    let p = certificate.lyapunov_matrix().copied().unwrap();
    let eta = ClosedFormSettings::default().horizon.eta;
    for _ in 0..states {
        let x = SVector::<f64, N>::from_fn(|_, _| rng.random_range(-3.0..3.0));
        if ball.value(&x) < 0.0 {
            // Inside now: V = h(x) < 0 trivially; the sweep is about rollouts from outside.
            continue;
        }
        let reference = moving_reference(
            a,
            &p,
            certificate.c1(),
            certificate.decay_rate(),
            eta,
            ball,
            velocity,
            &x,
        );
        let cf = closed.evaluate(&x).unwrap();
        // The rollout through the trait, without the wrapper.
        let ro = rollout.evaluate_translating(&x, velocity).unwrap().sample;
        if (cf.value - reference).abs() > AGREEMENT && std::env::var("SWEEP_DEBUG").is_ok() {
            eprintln!(
                "x {:?} v {:?} cf {cf:?} ro {} ref {reference} A {:?} ball {ball:?}",
                x.as_slice(),
                velocity.as_slice(),
                ro.value,
                a.as_slice(),
            );
        }
        tally.record(cf.value, ro.value, reference);
    }
}

#[test]
fn predicted_values_agree_with_a_fine_reference_and_are_never_false_safe_in_2d() {
    const STATES: usize = 5000;
    let mut rng = SmallRng::seed_from_u64(2027);
    let mut tally = Tally::default();
    while tally.states < STATES {
        let (decay, rotation) = random_rates(&mut rng);
        let ball = random_ball::<2>(&mut rng, 0.5);
        let velocity = random_velocity::<2>(&mut rng);
        let left = (STATES - tally.states).min(30);
        if rng.random_bool(0.5) {
            let spiral = SpiralDs::new(
                SpiralSettings::default()
                    .with_decay_rate(decay)
                    .with_angular_rate(rotation)
                    .with_attractor(Vector2::zeros()),
            )
            .unwrap();
            let a = *spiral.system_matrix();
            sweep(&spiral, &a, &ball, &velocity, &mut rng, left, &mut tally);
        } else {
            let basis = Matrix2::new(
                1.0,
                rng.random_range(-1.5..1.5),
                rng.random_range(-0.5..0.5),
                1.0,
            );
            let rotation_block = Matrix2::new(-decay, rotation, -rotation, -decay);
            let a = basis * rotation_block * basis.try_inverse().unwrap();
            let ds = LinearDs::new(a, Vector2::zeros()).unwrap();
            sweep(&ds, &a, &ball, &velocity, &mut rng, left, &mut tally);
        }
    }
    tally.check("2-D", STATES);
}

#[test]
fn predicted_values_agree_with_a_fine_reference_and_are_never_false_safe_in_3d() {
    const STATES: usize = 3000;
    let mut rng = SmallRng::seed_from_u64(3027);
    let mut tally = Tally::default();
    while tally.states < STATES {
        let (decay, rotation) = random_rates(&mut rng);
        let ball = random_ball::<3>(&mut rng, 0.8);
        let velocity = random_velocity::<3>(&mut rng);
        let left = (STATES - tally.states).min(30);
        let axial = 0.05 * 40f64.powf(rng.random_range(0.0..1.0));
        let block = Matrix3::new(
            -decay, rotation, 0.0, -rotation, -decay, 0.0, 0.0, 0.0, -axial,
        );
        let basis = Matrix3::identity()
            + Matrix3::from_fn(|i, j| {
                if i == j {
                    0.0
                } else {
                    rng.random_range(-0.4..0.4)
                }
            });
        let a = basis * block * basis.try_inverse().unwrap();
        let ds = LinearDs::new(a, Vector3::zeros()).unwrap();
        sweep(&ds, &a, &ball, &velocity, &mut rng, left, &mut tally);
    }
    tally.check("3-D", STATES);
}

type Moved = Translated<Ball<2>, 2>;

/// A spiral and a ball that crosses its rollouts, at its pose now.
fn scene(rng: &mut SmallRng) -> (SpiralDs, Moved, V2) {
    let (decay, rotation) = (rng.random_range(0.2..1.0), rng.random_range(-3.0..3.0));
    let spiral = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(decay)
            .with_angular_rate(rotation)
            .with_attractor(V2::zeros()),
    )
    .unwrap();
    let ball = random_ball::<2>(rng, 0.5);
    let ball = Ball::new(*ball.centre(), ball.radius().max(0.2)).unwrap();
    (
        spiral,
        Moved::new(ball, V2::zeros()).unwrap(),
        random_velocity(rng),
    )
}

#[test]
fn time_derivative_and_gradient_match_finite_differences() {
    let mut rng = SmallRng::seed_from_u64(1204);
    let step = 1e-6;
    let mut checked = [0usize; 3];
    for _ in 0..60 {
        let (spiral, shape, v) = scene(&mut rng);
        let closed = ClosedFormValue::new(&spiral, shape, uncapped_closed_form()).unwrap();
        let rollout = RolloutValue::new(
            &spiral,
            shape,
            uncapped_rollout()
                .with_relative_tolerance(1e-11)
                .with_absolute_tolerance(1e-13),
        )
        .unwrap();
        // The pose a time dt from now: the value functions with the obstacle moved by v dt.
        let moved = |dt: f64| Moved::new(*shape.shape(), v * dt).unwrap();
        let at = |dt: f64| {
            let mut c = closed.clone();
            c.set_safety(moved(dt)).unwrap();
            let mut r = rollout.clone();
            r.set_safety(moved(dt)).unwrap();
            (c, r)
        };
        let (plus, minus) = (at(step), at(-step));
        for _ in 0..10 {
            let x = random_state(&mut rng);
            if shape.value(&x) < 0.0 {
                continue;
            }
            for (k, value, plus, minus) in [
                (
                    0,
                    &closed as &dyn Predictive<2>,
                    &plus.0 as &dyn Predictive<2>,
                    &minus.0 as &dyn Predictive<2>,
                ),
                (1, &rollout, &plus.1, &minus.1),
            ] {
                let now = value.evaluate_translating(&x, &v).unwrap();
                let s = now.sample;
                if s.minimiser.tie
                    || s.minimiser.head_on
                    || s.minimiser.kind == MinimiserKind::Bound
                {
                    continue;
                }
                let p = plus.evaluate_translating(&x, &v).unwrap().sample;
                let m = minus.evaluate_translating(&x, &v).unwrap().sample;
                // Same smooth branch on both sides.
                if p.minimiser.kind != s.minimiser.kind
                    || m.minimiser.kind != s.minimiser.kind
                    || (p.minimiser.time - m.minimiser.time).abs() > 1e-3
                {
                    continue;
                }
                let fd_time = (p.value - m.value) / (2.0 * step);
                let tolerance = if k == 0 { 1e-5 } else { 1e-4 };
                assert!(
                    (fd_time - now.time_derivative).abs() < tolerance * (1.0 + fd_time.abs()),
                    "{x:?} v {v:?}: dV/dt {} vs finite differences {fd_time} ({:?})",
                    now.time_derivative,
                    s.minimiser
                );
                checked[k] += 1;
            }
            // grad_x V of the closed form through the wrapper.
            let wrapper = MovingObstacle::new(closed.clone(), v).unwrap();
            let s = wrapper.evaluate(&x).unwrap();
            if s.minimiser.tie || s.minimiser.head_on || s.minimiser.kind == MinimiserKind::Bound {
                continue;
            }
            let g = fd(&wrapper, &x, step);
            let stable = [V2::new(10.0 * step, 0.0), V2::new(0.0, 10.0 * step)]
                .iter()
                .flat_map(|e| [x + e, x - e])
                .all(|y| {
                    let o = wrapper.evaluate(&y).unwrap().minimiser;
                    o.kind == s.minimiser.kind && !o.tie && (o.time - s.minimiser.time).abs() < 1e-3
                });
            if stable {
                assert!(
                    (g - s.gradient).norm() < 1e-5 * (1.0 + g.norm()),
                    "{x:?}: grad V {:?} vs finite differences {g:?}",
                    s.gradient
                );
                checked[2] += 1;
            }
        }
    }
    assert!(checked.iter().all(|&c| c > 200), "{checked:?}");
}

/// While the obstacle moves as predicted, V is non-decreasing along the nominal flow: the
/// window of phi_s(x), seen a time s later, lies inside the window of x (docs/math.md, "Moving
/// obstacles"). And where V has a smooth interior minimiser, grad V . f + dV/dt = 0.
#[test]
fn v_is_non_decreasing_along_the_nominal_flow_while_the_obstacle_moves() {
    let mut rng = SmallRng::seed_from_u64(1205);
    let (mut checked, mut refused, mut interior, mut increased) = (0, 0, 0, 0);
    for _ in 0..40 {
        let (spiral, shape, v) = scene(&mut rng);
        let value = MovingObstacle::new(
            ClosedFormValue::new(&spiral, shape, uncapped_closed_form()).unwrap(),
            v,
        )
        .unwrap();
        for _ in 0..10 {
            let x = random_state(&mut rng);
            let now = value.evaluate_timed(&x).unwrap();
            for s in [0.05, 0.3, 1.0, 3.0] {
                let mut later = value.clone();
                let pose = Moved::new(*shape.shape(), v * s).unwrap();
                if later.value_mut().set_safety(pose).is_err() {
                    // The obstacle has moved over the attractor: Assumption 3 is checked at
                    // the pose now, and that pose is refused.
                    refused += 1;
                    continue;
                }
                let then = later.evaluate(&spiral.flow(&x, s)).unwrap();
                assert!(
                    then.value >= now.sample.value - 1e-7,
                    "{x:?} v {v:?} s {s}: V {} then {}",
                    now.sample.value,
                    then.value
                );
                checked += 1;
                if then.value > now.sample.value + 1e-3 {
                    increased += 1;
                }
            }
            let m = now.sample.minimiser;
            if m.kind == MinimiserKind::Interior && !m.tie && !m.head_on {
                let total = now.sample.gradient.dot(&spiral.velocity(&x)) + now.time_derivative;
                assert!(total.abs() < 1e-6, "{x:?}: dV/dt along the flow {total}");
                interior += 1;
            }
        }
    }
    // Not vacuous: the check runs on many states, V does grow on some (the window shrinks past
    // its minimum), and many minimisers are interior.
    assert_eq!(checked + refused, 1600);
    assert!(checked > 1400, "{checked}");
    assert!(increased > 50 && interior > 100, "{increased} {interior}");
}

/// A zero velocity gives the uncapped static value, bit for bit, and dV/dt = 0.
#[test]
fn a_zero_velocity_is_the_uncapped_static_value() {
    let mut rng = SmallRng::seed_from_u64(1206);
    for (name, ds, ball) in systems() {
        let ds = ds.as_ref();
        let closed = ClosedFormValue::new(ds, ball, uncapped_closed_form()).unwrap();
        let rollout = RolloutValue::new(ds, ball, uncapped_rollout()).unwrap();
        let moving_closed = MovingObstacle::new(closed.clone(), V2::zeros()).unwrap();
        let moving_rollout = MovingObstacle::new(rollout.clone(), V2::zeros()).unwrap();
        for _ in 0..200 {
            let x = random_state(&mut rng);
            for (fixed, moving) in [
                (
                    &closed as &dyn ValueFunction<2>,
                    &moving_closed as &dyn ValueFunction<2>,
                ),
                (&rollout, &moving_rollout),
            ] {
                let a = fixed.evaluate_timed(&x).unwrap();
                let b = moving.evaluate_timed(&x).unwrap();
                assert_eq!(a, b, "{name}: {x:?}");
                assert_eq!(b.time_derivative, 0.0);
                assert_eq!(moving.evaluate(&x).unwrap(), a.sample);
            }
        }
    }
}

#[test]
fn the_cap_and_bad_velocities_are_refused() {
    let (_, ds, ball) = systems().remove(0);
    let ds = ds.as_ref();
    let capped = ClosedFormValue::new(ds, ball, ClosedFormSettings::default()).unwrap();
    assert_eq!(
        MovingObstacle::new(capped.clone(), V2::new(0.1, 0.0)).err(),
        Some(Error::CapNeedsStaticObstacle)
    );
    let x = V2::new(1.0, 1.0);
    assert_eq!(
        capped.evaluate_translating(&x, &V2::zeros()).err(),
        Some(Error::CapNeedsStaticObstacle)
    );
    let rollout = RolloutValue::new(ds, ball, RolloutSettings::default()).unwrap();
    assert_eq!(
        rollout.evaluate_translating(&x, &V2::zeros()).err(),
        Some(Error::CapNeedsStaticObstacle)
    );
    let closed = ClosedFormValue::new(ds, ball, uncapped_closed_form()).unwrap();
    let bad = Error::NotFinite {
        what: "obstacle velocity",
    };
    for v in [V2::new(f64::NAN, 0.0), V2::new(0.0, f64::INFINITY)] {
        assert_eq!(
            MovingObstacle::new(closed.clone(), v).err(),
            Some(bad.clone())
        );
        assert_eq!(closed.evaluate_translating(&x, &v).err(), Some(bad.clone()));
    }
    let mut moving = MovingObstacle::new(closed.clone(), V2::new(0.3, -0.2)).unwrap();
    assert_eq!(moving.set_velocity(V2::new(f64::NAN, 1.0)), Err(bad));
    assert_eq!(moving.velocity(), &V2::new(0.3, -0.2));
    assert_eq!(
        moving.evaluate(&V2::new(f64::NAN, 0.0)).err(),
        Some(Error::NotFinite { what: "state x" })
    );
    // So fast that the relative path overflows: a typed error, never a value.
    moving.set_velocity(V2::new(1e307, 0.0)).unwrap();
    assert!(matches!(
        moving.evaluate(&V2::new(2.0, 2.0)),
        Err(Error::NotFinite { .. })
    ));
    // The inputs are those of the value function, with the obstacle's pose now.
    use reach_value::ValueInputs;
    assert_eq!(moving.safety(), &ball);
}

/// Regression (the liveness benchmark's moving family, seed 12, scene 62): a box translating
/// across a fast spiral, where the search left one bracket uncertified at its depth limit and
/// located no minimiser at all. It reported an internal error (`NoMinimiser`) instead of the
/// bound it had: V must be that lower bound (`MinimiserKind::Bound`), below the fine reference.
#[test]
fn a_search_that_locates_no_minimiser_reports_its_bound() {
    let ds = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.744241217062962)
            .with_angular_rate(2.269328772447949)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap();
    let angle: f64 = 0.07145998902223923;
    let rotation = Matrix2::new(angle.cos(), -angle.sin(), angle.sin(), angle.cos());
    let cuboid = geometry::Cuboid::new(
        Vector2::new(0.015800212696271757, -1.5513279618540419),
        Vector2::new(0.31695336003316105, 0.1793547010240736),
        rotation,
    )
    .unwrap();
    let velocity = Vector2::new(-0.040183729757163306, 0.8486068149134096);
    let settings = uncapped_closed_form().with_horizon(
        reach_value::Horizon::default()
            .with_rule(reach_value::HorizonRule::LyapunovLevel)
            .with_eta(0.01),
    );
    let value = MovingObstacle::new(
        ClosedFormValue::new(&ds, cuboid, settings).unwrap(),
        velocity,
    )
    .unwrap();
    let x = Vector2::new(0.25680774637710013, 2.020179527494431);
    let sample = value.evaluate(&x).unwrap();
    let steps = 200_000;
    let reference = (0..=steps)
        .map(|k| {
            let t = sample.horizon * k as f64 / steps as f64;
            cuboid.value(&(ds.flow(&x, t) - velocity * t))
        })
        .fold(f64::INFINITY, f64::min);
    assert!(
        sample.value <= reference + AGREEMENT,
        "V = {} above the reference {reference}: false safe",
        sample.value
    );
    assert!(sample.value < 0.0 && reference < 0.0);
}
