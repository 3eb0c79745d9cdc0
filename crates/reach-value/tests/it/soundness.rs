//! The soundness sweep (docs/math.md, "Minimum search"): random linear and spiral DS with decay
//! rates down to 0.05 1/s and rotation up to 5 rad/s (horizons past 100 s), balls down to
//! r = 0.05, 10,000 random states in 2-D and 10,000 in 3-D. With the default settings, the
//! closed-form and rollout values agree with an independent fine-step reference (fixed-step RK4
//! at 1e-3 s, every local minimum of the samples refined) to 1e-6, and no state is reported
//! safe whose reference rollout enters the ball.

use crate::common::linear_reference;
use ds_models::{DynamicalSystem, LinearDs, SpiralDs, SpiralSettings};
use geometry::{Ball, SafetyFunction};
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{
    ClosedFormSettings, ClosedFormValue, RolloutSettings, RolloutValue, ValueFunction,
};

/// Agreement required with the reference (length unit).
const AGREEMENT: f64 = 1e-6;

/// The reference's own accuracy, below which a negative reference does not count as a collision.
const REFERENCE_ACCURACY: f64 = 1e-9;

/// A random ball clear of the eta-ball around the origin, radius 0.05 to 0.5.
fn random_ball<const N: usize>(rng: &mut SmallRng) -> Ball<N> {
    let r = 0.05 * 10f64.powf(rng.random_range(0.0..1.0));
    let direction = SVector::<f64, N>::from_fn(|_, _| rng.random_range(-1.0..1.0)).normalize();
    let distance = rng.random_range(r + 0.1..3.0);
    Ball::new(direction * distance, r).unwrap()
}

/// Decay rate log-uniform in [0.05, 2] 1/s, rotation uniform in [-5, 5] rad/s.
fn random_rates(rng: &mut SmallRng) -> (f64, f64) {
    (
        0.05 * 40f64.powf(rng.random_range(0.0..1.0)),
        rng.random_range(-5.0..5.0),
    )
}

struct Tally {
    states: usize,
    worst_closed_form: f64,
    worst_rollout: f64,
    false_safe: usize,
    unsafe_states: usize,
}

impl Tally {
    fn new() -> Self {
        Self {
            states: 0,
            worst_closed_form: 0.0,
            worst_rollout: 0.0,
            false_safe: 0,
            unsafe_states: 0,
        }
    }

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

    fn check(&self, what: &str) {
        if std::env::var("SWEEP_DEBUG").is_ok() {
            eprintln!(
                "{what}: {} states, {} unsafe, worst |V - reference|: closed form {:e}, rollout {:e}",
                self.states, self.unsafe_states, self.worst_closed_form, self.worst_rollout
            );
        }
        assert_eq!(self.states, 10_000);
        assert_eq!(self.false_safe, 0, "{what}: false-safe states");
        assert!(
            self.worst_closed_form <= AGREEMENT && self.worst_rollout <= AGREEMENT,
            "{what}: closed form off by {:e}, rollout by {:e}",
            self.worst_closed_form,
            self.worst_rollout
        );
        // Not vacuous: a good share of the states are unsafe.
        assert!(
            self.unsafe_states > 400,
            "{what}: {} unsafe states",
            self.unsafe_states
        );
    }
}

fn sweep<const N: usize, D: ds_models::Flow<N> + Clone>(
    ds: &D,
    a: &SMatrix<f64, N, N>,
    ball: &Ball<N>,
    rng: &mut SmallRng,
    states: usize,
    tally: &mut Tally,
) {
    let closed = ClosedFormValue::new(ds.clone(), *ball, ClosedFormSettings::default()).unwrap();
    let rollout = RolloutValue::new(ds.clone(), *ball, RolloutSettings::default()).unwrap();
    let certificate = DynamicalSystem::certificate(ds);
    let p = certificate.lyapunov_matrix().copied().unwrap();
    let eta = ClosedFormSettings::default().horizon.eta;
    for _ in 0..states {
        let x = SVector::<f64, N>::from_fn(|_, _| rng.random_range(-3.0..3.0));
        if ball.value(&x) < 0.0 {
            // Inside: V = h(x) < 0 trivially; the sweep is about rollouts from outside.
            continue;
        }
        let reference = linear_reference(
            a,
            &p,
            certificate.c1(),
            certificate.decay_rate(),
            Some(eta),
            ball,
            &x,
        );
        let cf = closed.evaluate(&x).unwrap();
        let ro = rollout.evaluate(&x).unwrap();
        if (cf.value - reference).abs() > 1e-6 && std::env::var("SWEEP_DEBUG").is_ok() {
            eprintln!(
                "x {:?} cf {:?} ro {} ref {reference} A {:?} ball {:?}",
                x.as_slice(),
                cf,
                ro.value,
                a.as_slice(),
                ball
            );
        }
        tally.record(cf.value, ro.value, reference);
    }
}

#[test]
fn values_agree_with_a_fine_reference_and_are_never_false_safe_in_2d() {
    let mut rng = SmallRng::seed_from_u64(2026);
    let mut tally = Tally::new();
    while tally.states < 10_000 {
        let (decay, rotation) = random_rates(&mut rng);
        let ball = random_ball::<2>(&mut rng);
        let left = (10_000 - tally.states).min(50);
        if rng.random_bool(0.5) {
            let spiral = SpiralDs::new(
                SpiralSettings::default()
                    .with_decay_rate(decay)
                    .with_angular_rate(rotation)
                    .with_attractor(Vector2::zeros()),
            )
            .unwrap();
            let a = *spiral.system_matrix();
            sweep(&spiral, &a, &ball, &mut rng, left, &mut tally);
        } else {
            // The same eigenvalues -decay +- i rotation in a skewed basis: a non-normal A.
            let basis = Matrix2::new(
                1.0,
                rng.random_range(-1.5..1.5),
                rng.random_range(-0.5..0.5),
                1.0,
            );
            let rotation_block = Matrix2::new(-decay, rotation, -rotation, -decay);
            let a = basis * rotation_block * basis.try_inverse().unwrap();
            let ds = LinearDs::new(a, Vector2::zeros()).unwrap();
            sweep(&ds, &a, &ball, &mut rng, left, &mut tally);
        }
    }
    tally.check("2-D");
}

#[test]
fn values_agree_with_a_fine_reference_and_are_never_false_safe_in_3d() {
    let mut rng = SmallRng::seed_from_u64(3026);
    let mut tally = Tally::new();
    while tally.states < 10_000 {
        let (decay, rotation) = random_rates(&mut rng);
        let ball = random_ball::<3>(&mut rng);
        let left = (10_000 - tally.states).min(50);
        // A rotation about a random axis plus decay along it, in a random skewed basis.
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
        sweep(&ds, &a, &ball, &mut rng, left, &mut tally);
    }
    tally.check("3-D");
}

/// Near a star's centre the concavity bound of h grows as the interval's ball grows, so an
/// interval the search cannot certify is bisected (which tightens that bound) rather than
/// marched with it; before, such intervals ran out of depth and V came back as a lower bound
/// (`Bound`, h = -max radius) on 5.8% of closed-form star evaluations. Now the search resolves
/// them: the closed form and the rollout agree, and `Bound` is rare.
#[test]
fn star_obstacles_are_resolved_not_given_up() {
    use geometry::{Flower, StarShape};
    use reach_value::{MinimiserKind, RolloutSettings, RolloutValue};
    // The case found by the liveness benchmark: V = 0.254 at tau = 0.316 s, reported as the
    // bound -0.322 before.
    let ds = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.6071533783783942)
            .with_angular_rate(1.5194726324494958)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap();
    let star = StarShape::flower(
        Vector2::new(0.20400402796982847, 0.7853485163672745),
        Flower {
            mean_radius: 0.30714700112844573,
            amplitude: 0.0367174246520933,
            lobes: 6,
            orientation: 0.09306943308178163,
        },
    )
    .unwrap();
    let x = Vector2::new(-0.1807, 1.6728);
    let closed = ClosedFormValue::new(&ds, star, ClosedFormSettings::default()).unwrap();
    let rollout = RolloutValue::new(&ds, star, RolloutSettings::default()).unwrap();
    let (c, r) = (closed.evaluate(&x).unwrap(), rollout.evaluate(&x).unwrap());
    assert_eq!(c.minimiser.kind, MinimiserKind::Interior);
    assert!(
        (c.value - r.value).abs() < 1e-6 && c.value > 0.25,
        "{c:?} vs {r:?}"
    );

    let mut rng = SmallRng::seed_from_u64(5);
    let (mut evaluated, mut bounds) = (0, 0);
    for _ in 0..60 {
        let ds = SpiralDs::new(
            SpiralSettings::default()
                .with_decay_rate(rng.random_range(0.2..1.0))
                .with_angular_rate(rng.random_range(-3.0..3.0))
                .with_attractor(Vector2::zeros()),
        )
        .unwrap();
        let radius = rng.random_range(0.2..0.5);
        let d = radius * 1.2 + rng.random_range(0.2..2.0);
        let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let star = StarShape::flower(
            Vector2::new(d * a.cos(), d * a.sin()),
            Flower {
                mean_radius: radius,
                amplitude: radius * rng.random_range(0.05..0.2),
                lobes: rng.random_range(3..7),
                orientation: rng.random_range(0.0..6.0),
            },
        )
        .unwrap();
        let Ok(v) = ClosedFormValue::new(&ds, star, ClosedFormSettings::default()) else {
            continue;
        };
        for _ in 0..25 {
            let x = Vector2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
            if let Ok(s) = v.evaluate(&x) {
                evaluated += 1;
                bounds += usize::from(s.minimiser.kind == MinimiserKind::Bound);
            }
        }
    }
    assert!(evaluated > 1000, "{evaluated}");
    // 8 of 1,500 were bounds while the search marched from a low end that g still fell from
    // (see the next test); none since.
    assert!(
        bounds * 500 < evaluated,
        "{bounds} of {evaluated} evaluations are bounds"
    );
}

/// Regression (the liveness benchmark's spiral family, seed 12, scene 9: the one safe run the
/// default filter corrected, 16 ticks): from this state g(tau) = h(phi_tau x) rises, falls to a
/// local minimum at tau = 0.1408 s and rises again past the grid point at 0.1416 s. That interval
/// is no bracket (g' > 0 at both ends), and the search marched into it from its lower end at
/// 0.1416 s, where g still falls towards the minimum: steps of about 1e-5 s, the depth limit
/// after 60, and V came back as the bound -0.425 (false unsafe). Now it bisects there and locates
/// the minimum.
#[test]
fn a_minimum_next_to_a_falling_low_end_is_located() {
    use ds_models::Flow;
    use geometry::{Flower, StarShape};
    use reach_value::MinimiserKind;
    let ds = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.5942734577773183)
            .with_angular_rate(1.0213683320065758)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap();
    let star = StarShape::flower(
        Vector2::new(2.616045908938141, -1.0537405009823988),
        Flower {
            mean_radius: 0.5487581106798691,
            amplitude: 0.1446490373662024,
            lobes: 5,
            orientation: 3.1289120071941627,
        },
    )
    .unwrap();
    let settings = ClosedFormSettings::default().with_horizon(
        reach_value::Horizon::default()
            .with_rule(reach_value::HorizonRule::LyapunovLevel)
            .with_eta(0.01),
    );
    let value = ClosedFormValue::new(&ds, star, settings).unwrap();
    let x = Vector2::new(2.131277078823974, -0.6346643405195562);
    let sample = value.evaluate(&x).unwrap();
    // An independent fine scan of the closed-form flow over the window.
    let steps = 400_000;
    let reference = (0..=steps)
        .map(|k| {
            let t = sample.horizon * k as f64 / steps as f64;
            star.value(&ds.flow(&x, t))
        })
        .fold(f64::INFINITY, f64::min);
    assert_eq!(sample.minimiser.kind, MinimiserKind::Interior, "{sample:?}");
    assert!(
        (sample.value - reference).abs() < 1e-7 && reference > 0.18,
        "V = {} against the reference {reference}",
        sample.value
    );
    assert!((sample.minimiser.time - 0.1408).abs() < 1e-3, "{sample:?}");
}
