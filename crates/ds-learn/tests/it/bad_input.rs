//! Bad input to the learners, the convex steps and the evaluation: each case is the
//! exact typed error naming the culprit with its number, in a one-line message; property tests
//! throw finite, huge, tiny, NaN and infinite values at every public entry point and require a
//! typed error or a finite, documented result.

use ds_learn::evaluation::{
    dtw, evaluate, reproduce, resample_by_arc_length, rmse, MAX_DTW_CELLS, MAX_REPRODUCTION_STEPS,
};
use ds_learn::{
    common_lyapunov, fit_gmm, fit_lpvds, fit_stable_node, fit_value_network, lyapunov_from_data,
    matrices_from_data, select_gmm, ClusterFeatures, Error, GmmSettings, LpvSettings, NodeSettings,
    Trajectory, ValueNetSettings, MAX_COMPONENTS, MAX_TRAINING_ITERATIONS,
};
use ds_models::{DynamicalSystem, LinearDs};
use nalgebra::{Matrix2, Vector2};
use proptest::prelude::*;

/// Demonstrations of x_dot = A x with A = [[sign, 2], [-2, sign]]: a spiral into the origin for
/// sign = -1, out of it for sign = +1. `n` samples, 5 ms apart, from three starts.
fn spiral(sign: f64, n: usize) -> Vec<Trajectory> {
    let a = Matrix2::new(sign, 2.0, -2.0, sign);
    (0..3)
        .map(|k| {
            let mut x = 0.05 * Vector2::new((k as f64).cos(), (k as f64).sin());
            let (mut positions, mut velocities) = (vec![], vec![]);
            for _ in 0..n {
                positions.push(x);
                velocities.push(a * x);
                x += 0.005 * (a * x);
            }
            Trajectory {
                positions,
                velocities,
            }
        })
        .collect()
}

/// Converging demonstrations that end at the origin with zero velocity, as LASA's do.
fn inward() -> Vec<Trajectory> {
    let mut demos = spiral(-1.0, 1200);
    for d in &mut demos {
        d.positions.push(Vector2::zeros());
        d.velocities.push(Vector2::zeros());
    }
    demos
}

/// A fast setting of the learner for the tests.
fn quick() -> LpvSettings {
    LpvSettings::default()
        .with_gmm(GmmSettings::default().with_max_components(3))
        .with_features(ClusterFeatures::Position)
}

fn stable() -> LinearDs<2> {
    LinearDs::new(-Matrix2::identity(), Vector2::zeros()).unwrap()
}

/// A one-line message that names `culprit`.
fn assert_message(name: &str, err: &Error, culprit: &str) {
    let text = err.to_string();
    assert!(
        !text.contains('\n') && text.contains(culprit),
        "{name}: {text:?} does not name {culprit:?}"
    );
}

fn with_velocity(index: (usize, usize), value: f64) -> Vec<Trajectory> {
    let mut demos = inward();
    demos[index.0].velocities[index.1].x = value;
    demos
}

#[test]
fn the_learner_refuses_bad_demonstrations_and_settings_naming_the_culprit() {
    let outward = spiral(1.0, 300);
    let far = Vector2::new(1.0, 1.0);
    let mut short = inward();
    short[2].velocities.truncate(10);
    let direction =
        |weight| quick().with_features(ClusterFeatures::PositionAndDirection { weight });
    let best = |weights| quick().with_features(ClusterFeatures::BestDirectionWeight(weights));
    let nan = f64::NAN;
    type Case = (&'static str, Result<ds_learn::LpvFit, Error>, &'static str);
    let fit = |demos: &[Trajectory], attractor, settings: &LpvSettings| {
        fit_lpvds(demos, attractor, settings, &mut |_| {})
    };
    let cases: Vec<Case> = vec![
        (
            "NaN velocity",
            fit(&with_velocity((1, 7), nan), Vector2::zeros(), &quick()),
            "demonstration 1, sample 7: the velocity [NaN,",
        ),
        (
            "infinite velocity on the final sample",
            fit(
                &with_velocity((0, 1200), f64::INFINITY),
                Vector2::zeros(),
                &quick(),
            ),
            "demonstration 0, sample 1200: the velocity [inf,",
        ),
        (
            "moving away from the attractor",
            fit(&outward, Vector2::zeros(), &quick()),
            "demonstration 0 ends",
        ),
        (
            "attractor in the wrong place",
            fit(&inward(), far, &quick()),
            "does not converge there",
        ),
        (
            "NaN attractor",
            fit(&inward(), Vector2::new(nan, 0.0), &quick()),
            "attractor is not finite",
        ),
        (
            "velocities shorter than positions",
            fit(&short, Vector2::zeros(), &quick()),
            "demonstration 2 has 1201 positions but 10 velocities",
        ),
        (
            "NaN direction weight",
            fit(&inward(), Vector2::zeros(), &direction(nan)),
            "direction weight = NaN",
        ),
        (
            "negative direction weight",
            fit(&inward(), Vector2::zeros(), &direction(-1.5)),
            "direction weight = -1.5",
        ),
        (
            "a NaN among the candidate weights",
            fit(&inward(), Vector2::zeros(), &best(&[0.5, f64::NAN])),
            "direction weight = NaN",
        ),
        (
            "no candidate weight",
            fit(&inward(), Vector2::zeros(), &best(&[])),
            "direction weights = 0 is out of range: it must be 1 to 8",
        ),
        (
            "nine candidate weights",
            fit(&inward(), Vector2::zeros(), &best(&[1.0; 9])),
            "direction weights = 9",
        ),
        (
            "infinite stability margin",
            fit(
                &inward(),
                Vector2::zeros(),
                &quick().with_stability_margin(f64::INFINITY),
            ),
            "stability_margin = inf",
        ),
        (
            "Lyapunov margin 0.7",
            fit(
                &inward(),
                Vector2::zeros(),
                &quick().with_lyapunov_margin(0.7),
            ),
            "lyapunov_margin = 0.7",
        ),
        (
            "convergence tolerance 1",
            fit(
                &inward(),
                Vector2::zeros(),
                &quick().with_convergence_tolerance(1.0),
            ),
            "convergence_tolerance = 1",
        ),
        (
            "stride 0",
            fit(&inward(), Vector2::zeros(), &quick().with_cluster_stride(0)),
            "cluster_stride = 0 is out of range: it must be at least 1",
        ),
        (
            "max_components 1000",
            fit(
                &inward(),
                Vector2::zeros(),
                &quick().with_gmm(GmmSettings::default().with_max_components(1000)),
            ),
            "max_components = 1000 is out of range: it must be 1 to 100",
        ),
    ];
    for (name, result, culprit) in cases {
        match result {
            Ok(_) => panic!("{name}: a model was certified"),
            Err(e) => assert_message(name, &e, culprit),
        }
    }
    // The exact variants of the defects of issue 11.
    assert!(matches!(
        fit(&with_velocity((1, 7), nan), Vector2::zeros(), &quick()),
        Err(Error::NonFiniteSample {
            demonstration: 1,
            sample: 7,
            quantity: "velocity",
            ..
        })
    ));
    match fit(&outward, Vector2::zeros(), &quick()) {
        Err(Error::NotConvergent {
            demonstration: 0,
            end_distance,
            largest_distance,
            tolerance,
        }) => {
            // The outward spiral ends at its largest distance.
            assert_eq!(end_distance, largest_distance);
            assert_eq!(tolerance, 0.05);
        }
        other => panic!("outward spiral: {other:?}"),
    }
    assert!(matches!(
        fit(&inward(), Vector2::zeros(), &direction(nan)),
        Err(Error::OutOfRange { what: "direction weight", value, .. }) if value.is_nan()
    ));
    // The same data, converging, are certified (so the refusals above are about the defects).
    let ok = fit(&inward(), Vector2::zeros(), &quick()).unwrap();
    assert!(ok.ds.certificate().decay_rate() > 0.0);
}

#[test]
fn the_gmm_names_the_real_number() {
    let data = vec![Vector2::new(0.1, 0.2); 40];
    let settings = GmmSettings::default();
    let huge = fit_gmm(&data, usize::MAX / 2, &settings).unwrap_err();
    assert_eq!(
        huge,
        Error::CountOutOfRange {
            what: "number of components",
            value: usize::MAX / 2,
            min: 1,
            max: MAX_COMPONENTS,
        }
    );
    assert_message("huge K", &huge, &format!("{}", usize::MAX / 2));
    let few = fit_gmm(&data[..5], 3, &settings).unwrap_err();
    assert_eq!(
        few,
        Error::TooFewSamples {
            what: "GMM",
            needed: 10,
            found: 5
        }
    );
    let mut with_nan = data.clone();
    with_nan[4].y = f64::NAN;
    assert!(matches!(
        fit_gmm(&with_nan, 2, &settings),
        Err(Error::NonFiniteData { index: 4, .. })
    ));
    let spread: Vec<Vector2<f64>> = (0..40)
        .map(|i| Vector2::new(1e200 * (i as f64 - 20.0), 0.0))
        .collect();
    assert!(matches!(
        fit_gmm(&spread, 2, &settings),
        Err(Error::NotFinite { .. })
    ));
    for (bad, culprit) in [
        (
            settings.with_max_iterations(usize::MAX),
            "max_iterations = 18446744073709551615",
        ),
        (settings.with_tolerance(f64::NAN), "tolerance = NaN"),
        (settings.with_regularisation(-1.0), "regularisation = -1"),
        (settings.with_max_components(0), "max_components = 0"),
    ] {
        assert_message(culprit, &select_gmm(&data, &bad).unwrap_err(), culprit);
        assert_message(culprit, &fit_gmm(&data, 1, &bad).unwrap_err(), culprit);
    }
}

#[test]
fn the_evaluation_refuses_what_it_cannot_measure() {
    let ds = stable();
    let good = spiral(-1.0, 50);
    let empty = vec![Trajectory {
        positions: vec![],
        velocities: vec![],
    }];
    let short = vec![Trajectory {
        positions: vec![Vector2::new(1.0, 0.0); 5],
        velocities: vec![Vector2::zeros(); 2],
    }];
    let mut nan_position = good.clone();
    nan_position[2].positions[9].y = f64::NAN;
    let cases: Vec<(&str, Result<_, Error>, Error)> = vec![
        (
            "no demonstration",
            evaluate(&ds, &[], 0.01, 1e-3),
            Error::TooFewSamples {
                what: "evaluation (demonstrations)",
                needed: 1,
                found: 0,
            },
        ),
        (
            "empty trajectory",
            evaluate(&ds, &empty, 0.01, 1e-3),
            Error::DemonstrationTooShort {
                demonstration: 0,
                samples: 0,
                needed: 2,
            },
        ),
        (
            "velocities shorter than positions",
            evaluate(&ds, &short, 0.01, 1e-3),
            Error::LengthMismatch {
                demonstration: 0,
                positions: 5,
                velocities: 2,
            },
        ),
        (
            "NaN position",
            evaluate(&ds, &nan_position, 0.01, 1e-3),
            Error::NonFiniteSample {
                demonstration: 2,
                sample: 9,
                quantity: "position",
                value: vec![nan_position[2].positions[9].x, f64::NAN],
            },
        ),
        (
            "dt infinite",
            evaluate(&ds, &good, f64::INFINITY, 1e-3),
            Error::OutOfRange {
                what: "dt",
                value: f64::INFINITY,
                expected: "finite and > 0",
            },
        ),
        (
            "dt zero",
            evaluate(&ds, &good, 0.0, 1e-3),
            Error::OutOfRange {
                what: "dt",
                value: 0.0,
                expected: "finite and > 0",
            },
        ),
        (
            "negative tolerance",
            evaluate(&ds, &good, 0.01, -1e-3),
            Error::OutOfRange {
                what: "tolerance",
                value: -1e-3,
                expected: "finite and >= 0",
            },
        ),
    ];
    for (name, result, expected) in cases {
        let err = result.unwrap_err();
        // NaN != NaN: compare the messages, which carry every field.
        assert_eq!(err.to_string(), expected.to_string(), "{name}");
        assert!(!err.to_string().contains('\n'));
    }
    // dt = NaN was reported as `converged: true`.
    assert!(matches!(
        evaluate(&ds, &good, f64::NAN, 1e-3),
        Err(Error::OutOfRange { what: "dt", value, .. }) if value.is_nan()
    ));
    // A reproduction that overflows (RK4 far past its stability limit) is an error, not a NaN
    // metric.
    assert!(matches!(
        evaluate(&ds, &good, 1e300, 1e-3),
        Err(Error::ModelNotFinite {
            demonstration: 0,
            during: "the reproduction",
            ..
        })
    ));
    // The same demonstrations evaluate to finite metrics, and converge.
    let e = evaluate(&ds, &good, 0.05, 1e-3).unwrap();
    assert!(e.converged && e.rmse.is_finite() && e.dtw.is_finite());
}

#[test]
fn the_metrics_check_sizes_limits_and_overflow() {
    let ds = stable();
    let x = Vector2::new(1.0, 0.5);
    assert!(matches!(
        reproduce(&ds, x, 0.01, MAX_REPRODUCTION_STEPS + 1),
        Err(Error::CountOutOfRange { value, .. }) if value == MAX_REPRODUCTION_STEPS + 1
    ));
    assert!(matches!(
        reproduce(&ds, x, 1e300, 3),
        Err(Error::ReproductionNotFinite { step: 1, .. })
    ));
    assert!(matches!(
        reproduce(&ds, Vector2::new(f64::NAN, 0.0), 0.01, 3),
        Err(Error::NotFinite { .. })
    ));
    let path = vec![x, 2.0 * x, 3.0 * x];
    for m in [0, 1, usize::MAX] {
        assert!(matches!(
            resample_by_arc_length(&path, m),
            Err(Error::CountOutOfRange { value, .. }) if value == m
        ));
    }
    assert!(matches!(
        resample_by_arc_length::<2>(&[], 10),
        Err(Error::TooFewSamples { .. })
    ));
    let huge = [Vector2::new(-f64::MAX, 0.0), Vector2::new(f64::MAX, 0.0)];
    assert!(matches!(
        resample_by_arc_length(&huge, 10),
        Err(Error::Overflow { .. })
    ));
    assert!(matches!(
        rmse(&path, &path[..2]),
        Err(Error::SizeMismatch {
            expected: 3,
            found: 2,
            ..
        })
    ));
    assert!(matches!(rmse(&huge, &[x, x]), Err(Error::Overflow { .. })));
    assert!(matches!(dtw(&path, &[]), Err(Error::TooFewSamples { .. })));
    let long = vec![x; 10_000];
    assert!(matches!(
        dtw(&long, &long),
        Err(Error::CountOutOfRange { value: 100_000_000, max, .. }) if max == MAX_DTW_CELLS
    ));
    let mut nan = path.clone();
    nan[1].x = f64::NAN;
    assert!(matches!(
        dtw(&path, &nan),
        Err(Error::NonFiniteData { index: 1, .. })
    ));
}

#[test]
fn the_convex_steps_check_their_input() {
    let e = vec![Vector2::new(1.0, 0.0), Vector2::new(0.0, 1.0)];
    let v = vec![Vector2::new(-1.0, 0.0), Vector2::new(0.0, -1.0)];
    assert!(matches!(
        lyapunov_from_data(&e, &v[..1], 0.01),
        Err(Error::SizeMismatch {
            expected: 2,
            found: 1,
            ..
        })
    ));
    assert!(matches!(
        lyapunov_from_data::<2>(&[], &[], 0.01),
        Err(Error::TooFewSamples { .. })
    ));
    assert!(matches!(
        lyapunov_from_data(&e, &v, f64::NAN),
        Err(Error::OutOfRange {
            what: "lyapunov_margin",
            ..
        })
    ));
    let mut nan = v.clone();
    nan[1].y = f64::INFINITY;
    assert!(matches!(
        lyapunov_from_data(&e, &nan, 0.01),
        Err(Error::NonFiniteData { index: 1, .. })
    ));
    let p = lyapunov_from_data(&e, &v, 0.01).unwrap();
    let gram: Vec<Vec<f64>> = (0..4)
        .map(|i| (0..4).map(|j| f64::from(u8::from(i == j))).collect())
        .collect();
    let cross = vec![-1.0, 0.0, 0.0, -1.0];
    assert!(matches!(
        matrices_from_data(&gram, &cross[..3], &p, 0.03),
        Err(Error::SizeMismatch { found: 3, .. })
    ));
    assert!(matches!(
        matrices_from_data(&gram[..3], &cross, &p, 0.03),
        Err(Error::SizeMismatch {
            expected: 4,
            found: 3,
            ..
        })
    ));
    let ragged: Vec<Vec<f64>> = gram.iter().map(|r| r[..2].to_vec()).collect();
    assert!(matches!(
        matrices_from_data(&ragged, &cross, &p, 0.03),
        Err(Error::SizeMismatch {
            expected: 4,
            found: 2,
            ..
        })
    ));
    let mut overflowing = gram.clone();
    overflowing[0][0] = f64::INFINITY;
    assert!(matches!(
        matrices_from_data(&overflowing, &cross, &p, 0.03),
        Err(Error::Overflow { step: "A-step" })
    ));
    assert!(matches!(
        matrices_from_data(&gram, &cross, &p, f64::NAN),
        Err(Error::OutOfRange { .. })
    ));
    let a = matrices_from_data(&gram, &cross, &p, 0.03).unwrap();
    assert_eq!(a.len(), 1);
    assert!(matches!(
        common_lyapunov(&[Matrix2::identity(), Matrix2::repeat(f64::NAN)]),
        Err(Error::NonFiniteData { index: 1, .. })
    ));
}

#[test]
fn the_neural_trainers_check_their_limits() {
    let demos = inward();
    let settings = NodeSettings::default()
        .with_hidden(2)
        .with_iterations(MAX_TRAINING_ITERATIONS + 1);
    assert!(matches!(
        fit_stable_node(&demos, Vector2::zeros(), &settings, &mut |_| {}),
        Err(Error::CountOutOfRange { what: "iterations", value, .. }) if value == MAX_TRAINING_ITERATIONS + 1
    ));
    let settings = NodeSettings::default().with_hidden(2).with_iterations(1);
    let err =
        fit_stable_node(&demos, Vector2::new(0.0, f64::NAN), &settings, &mut |_| {}).unwrap_err();
    assert_eq!(err, Error::NotFinite { what: "attractor" });
    let states = vec![Vector2::new(0.1, 0.2); 20];
    let mut targets = vec![0.5; 20];
    targets[13] = f64::NEG_INFINITY;
    let settings = ValueNetSettings::default()
        .with_hidden(2)
        .with_iterations(1);
    assert!(matches!(
        fit_value_network(&states, &targets, &settings, &mut |_| {}),
        Err(Error::NonFiniteData {
            what: "value-network target",
            index: 13
        })
    ));
    let forever = settings.with_iterations(usize::MAX);
    assert!(matches!(
        fit_value_network(&states, &[0.5; 20], &forever, &mut |_| {}),
        Err(Error::CountOutOfRange {
            what: "iterations",
            ..
        })
    ));
}

/// Training on targets near f64::MAX: the loss stays finite in the normalised units, but the
/// exported V_theta can overflow in state units. The trainer refuses the network by the bound of
/// its weights: at the training states themselves (found by the proptest below on CI: target
/// 1e300, rate 1.3e12), and where it is finite at every training state but overflows between
/// them (a cold review's case: targets 1e305 |x| / max |x|, rate 1, 30 steps, where grad V is
/// -inf next to the data).
#[test]
fn a_value_network_that_overflows_in_state_units_is_refused() {
    let states: Vec<Vector2<f64>> = spiral(-1.0, 60)[0].positions.clone();
    let targets: Vec<f64> = states.iter().map(|x| x.norm() * 1e300).collect();
    let settings = ValueNetSettings::default()
        .with_hidden(2)
        .with_iterations(2)
        .with_learning_rate(1_328_135_853_615.008_3)
        .with_seed(1);
    let err = fit_value_network(&states, &targets, &settings, &mut |_| {}).unwrap_err();
    assert!(
        matches!(
            err,
            Error::TrainedUnbounded {
                what: "value network",
                ..
            }
        ),
        "{err}"
    );
    let largest = states.iter().map(|x| x.norm()).fold(0.0, f64::max);
    let near_max: Vec<f64> = states.iter().map(|x| 1e305 * x.norm() / largest).collect();
    let settings = ValueNetSettings::default()
        .with_hidden(8)
        .with_iterations(30)
        .with_learning_rate(1.0)
        .with_seed(0);
    let err = fit_value_network(&states, &near_max, &settings, &mut |_| {}).unwrap_err();
    assert!(
        matches!(
            err,
            Error::TrainedUnbounded {
                quantity: "||grad V||",
                ..
            }
        ),
        "{err}"
    );
    // Targets of the same size as the first case with a sane step: a network finite on a grid
    // around the data, as the bound promises.
    let settings = ValueNetSettings::default()
        .with_hidden(2)
        .with_iterations(2)
        .with_learning_rate(1e-2)
        .with_seed(1);
    let fit = fit_value_network(&states, &targets, &settings, &mut |_| {}).unwrap();
    for i in -40..=40 {
        for j in -40..=40 {
            let x = Vector2::new(i as f64, j as f64) * (0.05 * largest);
            let (v, g) = fit.network.value_and_gradient(&x);
            assert!(v.is_finite() && g.iter().all(|c| c.is_finite()), "at {x:?}");
        }
    }
}

/// Finite, huge, tiny, NaN and infinite numbers.
fn any_number() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -10.0..10.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e300),
        1 => Just(-1e300),
        1 => Just(1e-300),
        1 => Just(5e-324),
        1 => Just(0.0),
        1 => any::<f64>(),
    ]
}

fn points(len: std::ops::Range<usize>) -> impl Strategy<Value = Vec<Vector2<f64>>> {
    proptest::collection::vec(
        (any_number(), any_number()).prop_map(|(a, b)| Vector2::new(a, b)),
        len,
    )
}

/// A scale applied to valid data: ordinary, huge, tiny, or non-finite.
fn any_scale() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => Just(1.0),
        1 => Just(1e150),
        1 => Just(1e300),
        1 => Just(1e-150),
        1 => Just(1e-300),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(0.0),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// The evaluation on arbitrary demonstrations: finite metrics with `converged` meaning
    /// "ends within tolerance", or a typed error.
    #[test]
    fn evaluate_gives_finite_metrics_or_an_error(
        positions in points(0..6),
        velocities in points(0..6),
        dt in any_number(),
        tolerance in any_number(),
    ) {
        let demos = [Trajectory { positions, velocities }];
        if let Ok(e) = evaluate(&stable(), &demos, dt, tolerance) {
            prop_assert!(e.velocity_error.is_finite() && e.rmse.is_finite() && e.dtw.is_finite());
            prop_assert!(e.worst_final_distance.is_finite());
            prop_assert_eq!(e.converged, e.worst_final_distance <= tolerance);
        }
    }

    /// The metrics on arbitrary point lists: finite, or a typed error.
    #[test]
    fn metrics_are_finite_or_an_error(a in points(0..8), b in points(0..8), m in 0usize..50) {
        if let Ok(r) = resample_by_arc_length(&a, m) {
            prop_assert_eq!(r.len(), m);
            prop_assert!(r.iter().all(|p| p.iter().all(|c| c.is_finite())));
        }
        if let Ok(v) = rmse(&a, &b) {
            prop_assert!(v.is_finite() && v >= 0.0);
        }
        if let Ok(v) = dtw(&a, &b) {
            prop_assert!(v.is_finite() && v >= 0.0);
        }
        if let Ok(path) = reproduce(&stable(), a.first().copied().unwrap_or_default(), m as f64 * 0.1, 20) {
            prop_assert!(path.iter().all(|p| p.iter().all(|c| c.is_finite())));
        }
    }

    /// GMM fits of arbitrary data and settings: a mixture with finite parameters and weights
    /// summing to 1, or a typed error.
    #[test]
    fn gmm_fits_are_finite_or_an_error(
        data in points(0..40),
        k in 0usize..4,
        iterations in 0usize..15,
        tolerance in any_number(),
        regularisation in any_number(),
    ) {
        let settings = GmmSettings::default().with_max_components(k).with_max_iterations(iterations).with_tolerance(tolerance).with_regularisation(regularisation).with_seed(1);
        if let Ok(g) = fit_gmm(&data, k, &settings) {
            prop_assert!(g.bic.is_finite() && g.log_likelihood.is_finite());
            prop_assert!((g.weights.iter().sum::<f64>() - 1.0).abs() < 1e-9);
            prop_assert!(g.covariances.iter().all(|c| c.iter().all(|v| v.is_finite())));
        }
        if let Ok((g, scores)) = select_gmm(&data, &settings) {
            prop_assert!(g.bic.is_finite() && !scores.is_empty());
        }
    }

    /// The convex steps on arbitrary data: a finite answer or a typed error.
    #[test]
    fn convex_steps_are_finite_or_an_error(
        e in points(0..6),
        v in points(0..6),
        margin in any_number(),
        entries in proptest::collection::vec(any_number(), 4),
    ) {
        if let Ok(p) = lyapunov_from_data(&e, &v, margin) {
            prop_assert!(p.iter().all(|x| x.is_finite()));
        }
        let a = Matrix2::from_column_slice(&entries);
        if let Ok(p) = common_lyapunov(&[a]) {
            prop_assert!(p.iter().all(|x| x.is_finite()));
        }
        let gram: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| if i == j { entries[i].abs() } else { 0.0 }).collect()).collect();
        if let Ok(m) = matrices_from_data(&gram, &entries, &(Matrix2::identity() * 0.5), margin) {
            prop_assert!(m.iter().all(|a| a.iter().all(|x| x.is_finite())));
        }
    }
}

proptest! {
    // Each case may be a full fit (Clarabel, GMM; about 0.1 s): fewer cases.
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// The learner on scaled, shifted or corrupted demonstrations: a certified model whose
    /// velocity is finite on the data, or a typed error.
    #[test]
    fn lpvds_fits_are_certified_or_an_error(
        scale in any_scale(),
        shift in any_number(),
        corrupt in proptest::option::weighted(0.25, (0usize..3, 0usize..1201, any_number())),
        margin in prop_oneof![3 => 0.01..1.0f64, 1 => any_number()],
        weight in prop_oneof![3 => 0.1..3.0f64, 1 => any_number()],
    ) {
        let mut demos: Vec<Trajectory> = inward()
            .into_iter()
            .map(|d| Trajectory {
                positions: d.positions.iter().map(|p| p * scale).collect(),
                velocities: d.velocities.iter().map(|v| v * scale).collect(),
            })
            .collect();
        if let Some((k, i, value)) = corrupt {
            demos[k].velocities[i].y = value;
        }
        let attractor = Vector2::new(shift * 1e-3, 0.0);
        let settings = quick().with_stability_margin(margin).with_features(ClusterFeatures::PositionAndDirection { weight });
        let result = fit_lpvds(&demos, attractor, &settings, &mut |_| {});
        if let Ok(fit) = result {
            prop_assert!(fit.ds.certificate().decay_rate() > 0.0);
            for d in &demos {
                for x in d.positions.iter().step_by(97) {
                    prop_assert!(fit.ds.velocity(x).iter().all(|c| c.is_finite()));
                }
            }
        }
    }

    /// The Neural ODE and value-network trainers on scaled data: a model, finite where it was
    /// trained, or a typed error.
    #[test]
    fn neural_fits_are_finite_or_an_error(scale in any_scale(), target in any_number(), rate in any_number()) {
        let demos: Vec<Trajectory> = spiral(-1.0, 60)
            .into_iter()
            .map(|d| Trajectory {
                positions: d.positions.iter().map(|p| p * scale).collect(),
                velocities: d.velocities.iter().map(|v| v * scale).collect(),
            })
            .collect();
        let settings = NodeSettings::default().with_hidden(2).with_iterations(2).with_stride(5).with_learning_rate(rate.abs());
        if let Ok(fit) = fit_stable_node(&demos, Vector2::zeros(), &settings, &mut |_| {}) {
            prop_assert!(fit.loss.is_finite());
            prop_assert!(fit.ds.velocity(&demos[0].positions[3]).iter().all(|c| c.is_finite()));
        }
        let states: Vec<Vector2<f64>> = demos[0].positions.clone();
        let targets: Vec<f64> = states.iter().map(|x| x.norm() * target).collect();
        let settings = ValueNetSettings::default().with_hidden(2).with_iterations(2).with_learning_rate(rate.abs()).with_seed(1);
        if let Ok(fit) = fit_value_network(&states, &targets, &settings, &mut |_| {}) {
            prop_assert!(fit.loss.is_finite());
            let (v, g) = fit.network.value_and_gradient(&states[0]);
            prop_assert!(v.is_finite() && g.iter().all(|c| c.is_finite()));
        }
    }
}
