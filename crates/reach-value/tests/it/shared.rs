//! Several obstacles on one shared rollout (`RolloutValues`, docs/math.md, "One rollout for k
//! obstacles"):
//!
//! - every obstacle's sample (value, gradient, minimiser time, kind, tie and head-on flags,
//!   horizon) is bit for bit that of its own `RolloutValue` with the same settings, on random
//!   spirals and non-normal linear DS and on the LPV-DS fixture, with 1 to 5 balls, star shapes
//!   and boxes, with and without the h_eta cap; so is the per-obstacle view (`obstacle(i)`);
//! - the shared evaluation fails exactly when one of the separate evaluations fails;
//! - bad input is a typed error: a wrong output length, no or too many obstacles, a NaN or
//!   infinite state, an obstacle over the attractor (at construction and when moved), an index
//!   past the last obstacle; a refused move keeps the old obstacle;
//! - a soundness sweep as `soundness.rs`: no state is reported safe for an obstacle whose
//!   independent reference rollout enters it.

use crate::common::{linear_reference, random_state, V2};
use ds_models::{DynamicalSystem, LinearDs, LpvDs, LpvDsParameters, SpiralDs, SpiralSettings};
use geometry::{Ball, Cuboid, Flower, SafetyFunction, SafetyValue, StarShape};
use nalgebra::{Matrix2, Rotation2, SVector};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{
    Error, Horizon, HorizonCap, HorizonRule, MinimiserKind, RolloutSettings, RolloutValue,
    RolloutValues, ValueFunction, ValueInputs, ValueSample, MAX_OBSTACLES,
};

type Shape = Box<dyn SafetyFunction<2>>;

fn lpvds() -> LpvDs<2> {
    let path = format!(
        "{}/../../fixtures/models/lpvds_jshape.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(path).unwrap();
    LpvDs::new(serde_json::from_str::<LpvDsParameters<2>>(&text).unwrap()).unwrap()
}

/// The settings of safety-qp's `lpvds_rollout_k5` bench (eta = 1 mm).
fn lpvds_settings() -> RolloutSettings {
    RolloutSettings::default().with_horizon(
        Horizon::default()
            .with_rule(HorizonRule::LyapunovLevel)
            .with_eta(1e-3),
    )
}

/// The five balls of the bench, around the LPV-DS attractor at the origin.
fn lpvds_balls() -> Vec<Ball<2>> {
    [
        (-0.012, -0.008),
        (0.01, -0.012),
        (0.02, 0.0),
        (-0.02, 0.01),
        (0.0, 0.02),
    ]
    .iter()
    .map(|&(x, y)| Ball::new(V2::new(x, y), 0.004).unwrap())
    .collect()
}

/// Bit-for-bit equality of two samples.
fn assert_same(shared: &ValueSample<2>, alone: &ValueSample<2>, what: &str) {
    let bits = |s: &ValueSample<2>| {
        (
            s.value.to_bits(),
            s.gradient.map(f64::to_bits),
            s.minimiser.time.to_bits(),
            s.horizon.to_bits(),
        )
    };
    assert_eq!(bits(shared), bits(alone), "{what}: {shared:?} vs {alone:?}");
    assert_eq!(shared.minimiser, alone.minimiser, "{what}");
}

/// A random ball, star shape or box of size `scale` centred within `spread` of `centre`.
fn random_shape(rng: &mut SmallRng, centre: V2, spread: f64, scale: f64) -> (Shape, &'static str) {
    let at = centre
        + V2::new(
            rng.random_range(-spread..spread),
            rng.random_range(-spread..spread),
        );
    let size = scale * rng.random_range(0.3..1.0);
    match rng.random_range(0..3) {
        0 => (Box::new(Ball::new(at, size).unwrap()), "ball"),
        1 => (
            Box::new(
                StarShape::flower(
                    at,
                    Flower {
                        mean_radius: size,
                        amplitude: size * rng.random_range(0.05..0.3),
                        lobes: rng.random_range(3..7),
                        orientation: rng.random_range(0.0..6.0),
                    },
                )
                .unwrap(),
            ),
            "star",
        ),
        _ => {
            let rotation = Rotation2::new(rng.random_range(0.0..3.0)).into_inner();
            let half = V2::new(size, size * rng.random_range(0.3..1.0));
            (Box::new(Cuboid::new(at, half, rotation).unwrap()), "box")
        }
    }
}

/// A scene of 1 to 5 shapes, each clear of the attractor's eta-ball for its own `RolloutValue`;
/// on the way, every scene with a shape over the attractor is refused by `RolloutValues::new`
/// with `ObstacleNotClear` naming the first such shape and its clearance. Returns the scene and
/// the number of refused scenes.
fn random_scene<D: DynamicalSystem<2> + Copy>(
    rng: &mut SmallRng,
    ds: D,
    settings: RolloutSettings,
    centre: V2,
    spread: f64,
    scale: f64,
) -> (RolloutValues<D, Shape>, Vec<&'static str>, usize) {
    let mut refused = 0;
    loop {
        let k = rng.random_range(1..=5);
        let (shapes, names): (Vec<Shape>, Vec<_>) = (0..k)
            .map(|_| random_shape(rng, centre, spread, scale))
            .unzip();
        let first_refusal = shapes.iter().enumerate().find_map(|(i, s)| {
            match RolloutValue::new(ds, s.as_ref(), settings) {
                Err(Error::AttractorNotClear { clearance }) => Some((i, clearance)),
                Err(e) => panic!("{e}"),
                Ok(_) => None,
            }
        });
        match (RolloutValues::new(ds, shapes, settings), first_refusal) {
            (Ok(values), None) => return (values, names, refused),
            (
                Err(Error::ObstacleNotClear {
                    obstacle,
                    clearance,
                }),
                Some((i, c)),
            ) => {
                assert_eq!((obstacle, clearance.to_bits()), (i, c.to_bits()));
                refused += 1;
            }
            (Ok(_), Some(r)) => panic!("accepted a scene whose obstacle {r:?} is not clear"),
            (Err(e), r) => panic!("refused with {e}, first unclear obstacle {r:?}"),
        }
    }
}

/// Compares the shared evaluation with one `RolloutValue` per obstacle (and with the view of each
/// obstacle) at x: equal bit for bit, or both failing. Returns the number of unsafe obstacles.
fn compare_at<D: DynamicalSystem<2> + Copy>(
    values: &RolloutValues<D, Shape>,
    names: &[&str],
    x: &V2,
) -> usize {
    let k = values.len();
    let mut out = vec![shared_placeholder(); k];
    let shared = values.evaluate_into(x, &mut out);
    let alone: Vec<_> = values
        .safeties()
        .iter()
        .map(|s| {
            RolloutValue::new(*values.ds(), s.as_ref(), *values.settings())
                .unwrap()
                .evaluate(x)
        })
        .collect();
    match shared {
        Ok(()) => {
            let by_value = values.evaluate(x).unwrap();
            assert_eq!(by_value.len(), k);
            let mut negative = 0;
            for i in 0..k {
                let what = format!("x {x:?}, obstacle {i} ({}) of {k}", names[i]);
                let alone = alone[i].as_ref().unwrap();
                assert_same(&out[i], alone, &what);
                assert_same(&by_value[i], alone, &what);
                let view = values.obstacle(i).unwrap();
                assert_same(&view.evaluate(x).unwrap(), alone, &what);
                assert_eq!(view.cap().to_bits(), values.cap(i).unwrap().to_bits());
                negative += usize::from(out[i].value < 0.0);
            }
            negative
        }
        Err(e) => {
            assert!(
                alone.iter().any(|a| a.as_ref().err() == Some(&e)),
                "x {x:?}: shared failed with {e}, separately {alone:?}"
            );
            0
        }
    }
}

/// An output buffer entry before evaluation (its content is overwritten).
fn shared_placeholder() -> ValueSample<2> {
    ValueSample {
        value: f64::NAN,
        gradient: V2::repeat(f64::NAN),
        minimiser: reach_value::Minimiser {
            time: f64::NAN,
            kind: MinimiserKind::Bound,
            tie: false,
            head_on: false,
        },
        horizon: f64::NAN,
    }
}

#[test]
fn shared_rollout_equals_separate_rollouts_on_random_spirals_and_linear_ds() {
    let mut rng = SmallRng::seed_from_u64(1212);
    let (mut negative, mut evaluated, mut refused) = (0, 0, 0);
    let mut kinds = std::collections::BTreeSet::new();
    for scene in 0..40 {
        let decay = 0.2 * 5f64.powf(rng.random_range(0.0..1.0));
        let rotation = rng.random_range(-3.0..3.0);
        let spiral = SpiralDs::new(
            SpiralSettings::default()
                .with_decay_rate(decay)
                .with_angular_rate(rotation)
                .with_attractor(V2::zeros()),
        )
        .unwrap();
        let skew = Matrix2::new(1.0, rng.random_range(-1.0..1.0), 0.0, 1.0);
        let a =
            skew * Matrix2::new(-decay, rotation, -rotation, -decay) * skew.try_inverse().unwrap();
        let linear = LinearDs::new(a, V2::zeros()).unwrap();
        let cap = if scene % 4 == 3 {
            HorizonCap::Off
        } else {
            HorizonCap::EtaBall
        };
        let settings = RolloutSettings::default()
            .with_cap(cap)
            .with_samples_per_step(1 + scene % 3);
        let systems: [&dyn DynamicalSystem<2>; 2] = [&spiral, &linear];
        for ds in systems {
            let (values, names, r) = random_scene(&mut rng, ds, settings, V2::zeros(), 2.0, 0.6);
            refused += r;
            for _ in 0..6 {
                let x = random_state(&mut rng);
                negative += compare_at(&values, &names, &x);
                evaluated += values.len();
                for i in 0..values.len() {
                    if let Ok(s) = values.obstacle(i).unwrap().evaluate(&x) {
                        kinds.insert(format!("{:?}", s.minimiser.kind));
                    }
                }
            }
        }
    }
    // Not vacuous: many unsafe obstacles, every kind of minimiser, and scenes refused.
    assert!(
        evaluated > 700 && negative > 80,
        "{negative} of {evaluated}"
    );
    for kind in ["Start", "Interior", "Capped"] {
        assert!(kinds.contains(kind), "{kinds:?}");
    }
    assert!(refused > 0);
}

#[test]
fn shared_rollout_equals_separate_rollouts_on_the_lpvds_fixture() {
    let lpv = lpvds();
    let settings = lpvds_settings();
    let attractor = *lpv.attractor();
    // The bench scene, at the bench's states and at random ones.
    let balls = lpvds_balls();
    let values = RolloutValues::new(&lpv, balls.clone(), settings).unwrap();
    let mut rng = SmallRng::seed_from_u64(55);
    let mut negative = 0;
    let mut states: Vec<V2> = (0..16)
        .map(|k| {
            V2::new(
                0.018 + 0.003 * (k % 4) as f64,
                0.024 - 0.012 * (k / 4) as f64,
            )
        })
        .collect();
    states.extend((0..30).map(|_| {
        attractor + V2::new(rng.random_range(-0.04..0.04), rng.random_range(-0.04..0.04))
    }));
    let mut out = [shared_placeholder(); 5];
    for x in &states {
        values.evaluate_into(x, &mut out).unwrap();
        for (i, ball) in balls.iter().enumerate() {
            let alone = RolloutValue::new(&lpv, *ball, settings)
                .unwrap()
                .evaluate(x)
                .unwrap();
            assert_same(&out[i], &alone, &format!("x {x:?}, ball {i}"));
            negative += usize::from(alone.value < 0.0);
        }
    }
    assert!(negative > 5, "{negative}");
    // Random scenes of balls, stars and boxes of a few millimetres around the attractor.
    let mut unsafe_obstacles = 0;
    for _ in 0..24 {
        let (values, names, _) = random_scene(&mut rng, &lpv, settings, attractor, 0.03, 0.006);
        for _ in 0..5 {
            let x =
                attractor + V2::new(rng.random_range(-0.04..0.04), rng.random_range(-0.04..0.04));
            unsafe_obstacles += compare_at(&values, &names, &x);
        }
    }
    assert!(unsafe_obstacles > 10, "{unsafe_obstacles}");
}

/// h = NaN on the half-plane {x_0 > limit} (a shape that cannot be evaluated there), else the
/// ball's distance.
struct NanBeyond {
    ball: Ball<2>,
    limit: f64,
}

impl SafetyFunction<2> for NanBeyond {
    fn evaluate(&self, x: &V2) -> SafetyValue<2> {
        if x[0] > self.limit {
            SafetyValue {
                value: f64::NAN,
                gradient: V2::repeat(f64::NAN),
            }
        } else {
            self.ball.evaluate(x)
        }
    }
}

#[test]
fn bad_input_gives_typed_errors() {
    let spiral = SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.5)
            .with_angular_rate(2.0)
            .with_attractor(V2::zeros()),
    )
    .unwrap();
    let ball = |x: f64, y: f64| Ball::new(V2::new(x, y), 0.3).unwrap();
    let settings = RolloutSettings::default();
    let balls = vec![ball(0.0, -1.0), ball(1.2, 0.6), ball(-1.1, 0.9)];
    let mut values = RolloutValues::new(&spiral, balls.clone(), settings).unwrap();
    assert_eq!(values.len(), 3);
    assert!(!values.is_empty());
    let x = V2::new(1.5, 0.0);

    // The output buffer must hold one sample per obstacle.
    for found in [0, 2, 4] {
        let mut out = vec![shared_placeholder(); found];
        assert_eq!(
            values.evaluate_into(&x, &mut out),
            Err(Error::DimensionMismatch {
                what: "output samples (one per obstacle)",
                expected: 3,
                found,
            })
        );
    }

    // No obstacle, or more than MAX_OBSTACLES.
    for k in [0, MAX_OBSTACLES + 1, 100] {
        let many = vec![ball(0.0, -1.0); k];
        assert_eq!(
            RolloutValues::new(&spiral, many, settings).map(|_| ()),
            Err(Error::OutOfRange {
                what: "obstacles",
                value: k,
                min: 1,
                max: MAX_OBSTACLES,
            })
        );
    }
    let full = RolloutValues::new(&spiral, vec![ball(0.0, -1.0); MAX_OBSTACLES], settings).unwrap();
    assert_eq!(full.evaluate(&x).unwrap().len(), MAX_OBSTACLES);

    // Settings are checked as for one RolloutValue.
    for bad in [
        settings.with_samples_per_step(0),
        settings.with_relative_tolerance(f64::NAN),
        settings.with_max_steps(usize::MAX),
    ] {
        let alone = RolloutValue::new(&spiral, ball(0.0, -1.0), bad).map(|_| ());
        assert!(alone.is_err());
        assert_eq!(
            RolloutValues::new(&spiral, balls.clone(), bad).map(|_| ()),
            alone
        );
    }

    // A NaN or infinite state.
    let mut out = [shared_placeholder(); 3];
    for bad in [
        V2::new(f64::NAN, 0.0),
        V2::new(0.0, f64::INFINITY),
        V2::new(f64::NEG_INFINITY, 1.0),
    ] {
        assert!(matches!(
            values.evaluate_into(&bad, &mut out),
            Err(Error::NotFinite { .. })
        ));
        assert!(matches!(
            values.evaluate(&bad),
            Err(Error::NotFinite { .. })
        ));
    }
    // A state so far that V_L overflows: the error of the separate evaluation.
    let far = V2::new(1e200, 0.0);
    let alone = RolloutValue::new(&spiral, balls[0], settings)
        .unwrap()
        .evaluate(&far);
    assert!(matches!(alone, Err(Error::NotFinite { .. })), "{alone:?}");
    assert_eq!(values.evaluate_into(&far, &mut out).err(), alone.err());

    // An obstacle over the attractor, at construction: named by its index.
    let over = Ball::new(V2::new(0.1, 0.0), 0.3).unwrap();
    let refused = RolloutValues::new(&spiral, vec![balls[0], balls[1], over, over], settings);
    let Err(Error::ObstacleNotClear {
        obstacle: 2,
        clearance,
    }) = refused
    else {
        panic!("{refused:?}");
    };
    assert!(clearance <= 0.0);

    // ... and when moved there: refused, the old obstacle kept.
    let before = values.evaluate(&x).unwrap();
    assert!(matches!(
        values.set_safety(1, over),
        Err(Error::ObstacleNotClear { obstacle: 1, .. })
    ));
    assert_eq!(values.safety(1), Some(&balls[1]));
    let after = values.evaluate(&x).unwrap();
    for i in 0..3 {
        assert_same(&after[i], &before[i], "after a refused move");
    }
    // An index past the last.
    assert_eq!(
        values.set_safety(3, ball(1.0, 1.0)),
        Err(Error::NoObstacle {
            index: 3,
            obstacles: 3
        })
    );
    assert!(values.safety(3).is_none() && values.obstacle(3).is_none() && values.cap(3).is_none());

    // A safety function that answers NaN on part of the plane: the shared evaluation fails
    // exactly where a separate one does, with its error.
    let nan_shape = NanBeyond {
        ball: ball(-1.1, 0.9),
        limit: 1.0,
    };
    let shapes: Vec<Box<dyn SafetyFunction<2>>> = vec![
        Box::new(ball(0.0, -1.0)),
        Box::new(nan_shape),
        Box::new(ball(1.2, 0.6)),
    ];
    let values = RolloutValues::new(&spiral, shapes, settings).unwrap();
    let mut rng = SmallRng::seed_from_u64(9);
    let (mut failed, mut passed) = (0, 0);
    for _ in 0..200 {
        let x = random_state(&mut rng);
        let mut out = [shared_placeholder(); 3];
        let shared = values.evaluate_into(&x, &mut out);
        let separate: Vec<_> = (0..3)
            .map(|i| values.obstacle(i).unwrap().evaluate(&x))
            .collect();
        match shared {
            Ok(()) => {
                passed += 1;
                for i in 0..3 {
                    assert_same(&out[i], separate[i].as_ref().unwrap(), "NaN scene");
                }
            }
            Err(e) => {
                failed += 1;
                assert!(matches!(e, Error::NotFinite { .. }), "{e}");
                assert_eq!(separate[1].as_ref().err(), Some(&e));
            }
        }
    }
    assert!(
        failed > 20 && passed > 20,
        "{failed} failed, {passed} passed"
    );
}

#[test]
fn moved_obstacles_equal_value_functions_built_there() {
    let lpv = lpvds();
    let settings = lpvds_settings();
    let balls = lpvds_balls();
    let mut values = RolloutValues::new(&lpv, balls.clone(), settings).unwrap();
    let mut rng = SmallRng::seed_from_u64(77);
    let mut current = balls;
    let (mut moves, mut refusals) = (0, 0);
    for step in 0..20 {
        let i = rng.random_range(0..current.len());
        // Every fifth move is onto the attractor (at the origin), which must be refused.
        let centre = if step % 5 == 4 {
            V2::new(0.002, 0.0)
        } else {
            V2::new(rng.random_range(-0.03..0.03), rng.random_range(-0.03..0.03))
        };
        let moved = Ball::new(centre, 0.004).unwrap();
        match values.set_safety(i, moved) {
            Ok(()) => {
                moves += 1;
                current[i] = moved;
            }
            Err(Error::ObstacleNotClear {
                obstacle,
                clearance,
            }) => {
                refusals += 1;
                assert_eq!(obstacle, i);
                assert_eq!(
                    RolloutValue::new(&lpv, moved, settings).err(),
                    Some(Error::AttractorNotClear { clearance })
                );
                assert_eq!(values.safety(i), Some(&current[i]));
            }
            Err(e) => panic!("{e}"),
        }
        let fresh = RolloutValues::new(&lpv, current.clone(), settings).unwrap();
        for k in 0..current.len() {
            assert_eq!(
                values.cap(k).unwrap().to_bits(),
                fresh.cap(k).unwrap().to_bits()
            );
            assert_eq!(values.obstacle(k).unwrap().safety(), &current[k]);
        }
        let x = V2::new(rng.random_range(-0.04..0.04), rng.random_range(-0.04..0.04));
        let (a, b) = (values.evaluate(&x).unwrap(), fresh.evaluate(&x).unwrap());
        for k in 0..current.len() {
            assert_same(&a[k], &b[k], "moved vs built");
        }
    }
    assert!(
        moves > 10 && refusals >= 4,
        "{moves} moves, {refusals} refused"
    );
}

/// As `soundness.rs`, on scenes of several balls: random spirals and non-normal linear DS (decay
/// down to 0.05 1/s, rotation up to 5 rad/s), 1 to 5 balls of radius 0.05 to 0.5, 1,500 states:
/// each V_i agrees with an independent fine-step reference of its ball to 1e-6, and no V_i >= 0
/// where the reference rollout enters ball i.
#[test]
fn no_false_safe_obstacle_in_a_soundness_sweep() {
    let mut rng = SmallRng::seed_from_u64(4242);
    let settings = RolloutSettings::default();
    let eta = settings.horizon.eta;
    let (mut states, mut unsafe_obstacles, mut false_safe) = (0, 0, 0);
    let mut worst: f64 = 0.0;
    while states < 1500 {
        let decay = 0.05 * 40f64.powf(rng.random_range(0.0..1.0));
        let rotation = rng.random_range(-5.0..5.0);
        let skew = Matrix2::new(
            1.0,
            rng.random_range(-1.5..1.5),
            rng.random_range(-0.5..0.5),
            1.0,
        );
        let a = if rng.random_bool(0.5) {
            Matrix2::new(-decay, rotation, -rotation, -decay)
        } else {
            skew * Matrix2::new(-decay, rotation, -rotation, -decay) * skew.try_inverse().unwrap()
        };
        let ds = LinearDs::new(a, V2::zeros()).unwrap();
        let k = rng.random_range(1..=5);
        let balls: Vec<Ball<2>> = (0..k)
            .map(|_| {
                let r = 0.05 * 10f64.powf(rng.random_range(0.0..1.0));
                let direction =
                    SVector::<f64, 2>::from_fn(|_, _| rng.random_range(-1.0..1.0)).normalize();
                Ball::new(direction * rng.random_range(r + 0.1..3.0), r).unwrap()
            })
            .collect();
        let values = RolloutValues::new(&ds, balls.clone(), settings).unwrap();
        let certificate = ds.certificate();
        let p = *certificate.lyapunov_matrix().unwrap();
        let mut out = vec![shared_placeholder(); k];
        for _ in 0..25 {
            let x = random_state(&mut rng);
            if balls.iter().any(|b| b.value(&x) < 0.0) {
                continue;
            }
            states += 1;
            values.evaluate_into(&x, &mut out).unwrap();
            for (ball, sample) in balls.iter().zip(&out) {
                let reference = linear_reference(
                    &a,
                    &p,
                    certificate.c1(),
                    certificate.decay_rate(),
                    Some(eta),
                    ball,
                    &x,
                );
                worst = worst.max((sample.value - reference).abs());
                if reference < -1e-9 {
                    unsafe_obstacles += 1;
                    false_safe += usize::from(sample.value >= 0.0);
                }
            }
        }
    }
    assert_eq!(false_safe, 0);
    assert!(worst <= 1e-6, "worst |V - reference| {worst:e}");
    assert!(unsafe_obstacles > 150, "{unsafe_obstacles}");
}
