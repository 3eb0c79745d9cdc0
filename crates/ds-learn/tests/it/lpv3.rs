//! 3-D LPV-DS learning (the P- and A-steps as SDPs on Clarabel's PSD cones, feature `sdp`): a
//! known stable ground truth recovered from its own demonstrations, and CLFD end-effector
//! positions. Every check is independent of the learner: the certificate by the eigenvalues of
//! -(A_k^T P + P A_k), convergence by our own RK4 rollout, the velocity error against the data.

use ds_learn::{fit_lpvds, Error, LpvSettings, Trajectory};
#[cfg(feature = "sdp")]
use ds_models::{DynamicalSystem, LpvDs, LpvDsParameters};
use nalgebra::Vector3;
#[cfg(feature = "sdp")]
use nalgebra::{Matrix3, SVector};

/// Demonstrations of the ground-truth model from `starts`: `steps` samples `dt` apart (RK4),
/// velocity the model's, ending with the attractor at zero velocity (as recorded demonstrations
/// do).
#[cfg(feature = "sdp")]
fn demonstrations(
    ds: &LpvDs<3>,
    starts: &[Vector3<f64>],
    steps: usize,
    dt: f64,
) -> Vec<Trajectory<3>> {
    starts
        .iter()
        .map(|x0| {
            let (positions, velocities) = rollout(ds, *x0, steps, dt);
            let mut d = Trajectory {
                positions,
                velocities,
            };
            d.positions.push(*ds.attractor());
            d.velocities.push(Vector3::zeros());
            d
        })
        .collect()
}

/// `steps` RK4 states of x_dot = f(x) from x0, with f at each.
#[cfg(feature = "sdp")]
fn rollout<D: DynamicalSystem<3>>(
    ds: &D,
    x0: Vector3<f64>,
    steps: usize,
    dt: f64,
) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    let mut x = x0;
    let (mut positions, mut velocities) = (Vec::new(), Vec::new());
    for _ in 0..steps {
        let k1 = ds.velocity(&x);
        positions.push(x);
        velocities.push(k1);
        let k2 = ds.velocity(&(x + 0.5 * dt * k1));
        let k3 = ds.velocity(&(x + 0.5 * dt * k2));
        let k4 = ds.velocity(&(x + dt * k3));
        x += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    (positions, velocities)
}

/// The smallest eigenvalue of -(A_k^T P + P A_k) over k, and of P: both > 0 certify V_L =
/// (x - x*)^T P (x - x*) for every convex combination of the A_k.
#[cfg(feature = "sdp")]
fn certificate_margins(ds: &LpvDs<3>) -> (f64, f64) {
    let p = ds.parameters().lyapunov_matrix;
    let m = ds
        .parameters()
        .matrices
        .iter()
        .map(|a| (-(a.transpose() * p + p * a)).symmetric_eigenvalues().min())
        .fold(f64::INFINITY, f64::min);
    (m, p.symmetric_eigenvalues().min())
}

/// Mean of ||f(x_i) - v_i|| over the samples with nonzero velocity, relative to the mean ||v_i||.
#[cfg(feature = "sdp")]
fn relative_velocity_error(ds: &LpvDs<3>, demos: &[Trajectory<3>]) -> f64 {
    let (mut error, mut speed) = (0.0, 0.0);
    for d in demos {
        for (x, v) in d.positions.iter().zip(&d.velocities) {
            if v.norm() > 0.0 {
                error += (ds.velocity(x) - v).norm();
                speed += v.norm();
            }
        }
    }
    error / speed
}

/// Rolls the model out from each demonstration's start for `time` s (dt 10 ms) and returns the
/// largest final distance to the attractor relative to the start's.
#[cfg(feature = "sdp")]
fn worst_final_distance(ds: &LpvDs<3>, demos: &[Trajectory<3>], time: f64) -> f64 {
    let dt = 0.01;
    let steps = (time / dt) as usize;
    demos
        .iter()
        .map(|d| {
            let x0 = d.positions[0];
            let (xs, _) = rollout(ds, x0, steps + 1, dt);
            let end = xs[steps];
            assert!(end.iter().all(|c| c.is_finite()), "rollout left f64");
            (end - ds.attractor()).norm() / (x0 - ds.attractor()).norm()
        })
        .fold(0.0, f64::max)
}

/// The ground truth: three components along a curved path into x* = (0.4, -0.1, 0.3) m, each
/// A_k with A_k + A_k^T negative definite (P = I certifies it), rotating about different axes.
#[cfg(feature = "sdp")]
fn ground_truth() -> LpvDs<3> {
    let attractor = Vector3::new(0.4, -0.1, 0.3);
    let offsets = [
        Vector3::new(0.25, 0.2, 0.1),
        Vector3::new(0.15, -0.1, 0.15),
        Vector3::new(0.0, 0.0, 0.0),
    ];
    LpvDs::new(LpvDsParameters {
        priors: vec![0.3, 0.3, 0.4],
        means: offsets.iter().map(|o| attractor + o).collect(),
        covariances: vec![
            Matrix3::from_diagonal(&Vector3::new(0.012, 0.012, 0.008)),
            Matrix3::from_diagonal(&Vector3::new(0.01, 0.008, 0.01)),
            Matrix3::from_diagonal(&Vector3::new(0.006, 0.006, 0.006)),
        ],
        matrices: vec![
            Matrix3::new(-1.0, 1.5, 0.0, -1.5, -1.0, 0.0, 0.0, 0.0, -0.8),
            Matrix3::new(-1.2, 0.0, 1.0, 0.0, -0.9, 0.0, -1.0, 0.0, -1.2),
            Matrix3::new(-1.5, 0.2, 0.0, -0.2, -1.5, 0.5, 0.0, -0.5, -1.5),
        ],
        attractor,
        lyapunov_matrix: Matrix3::identity(),
    })
    .unwrap()
}

#[cfg(feature = "sdp")]
#[test]
fn a_stable_3d_ground_truth_is_recovered_certified_and_convergent() {
    let truth = ground_truth();
    let x_star = *truth.attractor();
    let starts: Vec<Vector3<f64>> = [
        (0.3, 0.25, 0.1),
        (0.28, 0.18, 0.16),
        (0.22, 0.24, 0.06),
        (0.33, 0.2, 0.14),
        (0.25, 0.3, 0.12),
    ]
    .iter()
    .map(|&(a, b, c)| x_star + Vector3::new(a, b, c))
    .collect();
    // 8 s at 100 Hz: every start is within 1e-3 of its distance at the end.
    let demos = demonstrations(&truth, &starts, 800, 0.01);
    assert!(worst_final_distance(&truth, &demos, 8.0) < 1e-2);
    let settings = LpvSettings::default();
    let fit = fit_lpvds(&demos, x_star, &settings, &mut |_| {}).unwrap();
    let (m, p) = certificate_margins(&fit.ds);
    let error = relative_velocity_error(&fit.ds, &demos);
    let worst = worst_final_distance(&fit.ds, &demos, 30.0);
    println!(
        "3-D ground truth: K = {}, min eig -(A^T P + P A) = {m:.3e}, min eig P = {p:.3e}, \
         alpha_L = {:.3} 1/s, velocity error {:.2}%, worst final distance {worst:.1e}",
        fit.ds.components(),
        fit.ds.certificate().decay_rate(),
        100.0 * error
    );
    assert!(m > 0.0 && p > 0.0, "certificate margins {m}, {p}");
    assert!(fit.ds.certificate().decay_rate() > 0.0);
    // The two-step fit takes P from the data, not the truth's P = I, so the truth's A_k need
    // not be feasible for it: measured 5.4% (K = 14 components by BIC).
    assert!(error < 0.08, "velocity error {error}");
    // Every demonstration's start converges (within 1% of its initial distance in 30 s).
    assert!(worst < 1e-2, "worst final distance {worst}");
    // Far from the demonstrations too: random starts on a 1 m sphere converge.
    let mut rng = ds_learn::SplitMix64::new(7);
    for _ in 0..20 {
        let d = Vector3::new(rng.uniform(), rng.uniform(), rng.uniform()).add_scalar(-0.5);
        let x0 = x_star + d.normalize();
        let (xs, _) = rollout(&fit.ds, x0, 6001, 0.01);
        let end = (xs[6000] - x_star).norm();
        assert!(end < 1e-2, "from {x0:?}: {end} m from x* after 60 s");
    }
}

#[cfg(feature = "sdp")]
use datasets::CLFD_DT;

/// A CLFD skill's end-effector positions: metres (the files' values look like centimetres,
/// `datasets::CLFD_UNIT`), samples `datasets::CLFD_DT` apart (the assumed time base), velocities by central differences (one-sided at the start;
/// the final sample at zero velocity); the attractor is the mean of the demonstrations' final
/// points.
#[cfg(feature = "sdp")]
pub(crate) fn clfd_positions(task: &str) -> Option<(Vec<Trajectory<3>>, Vector3<f64>)> {
    // Missing data skips with one line naming DSREACH_DATA_DIR, unless DSREACH_REQUIRE_DATA=1,
    // where it fails (`datasets::test_data`, the one rule for data tests).
    let (demos, _) =
        datasets::test_data::or_skip(datasets::load_clfd(task, &datasets::test_data::source()))
            .unwrap_or_else(|e| panic!("CLFD {task}: {e}"))?;
    let dt = CLFD_DT;
    let trajectories: Vec<Trajectory<3>> = demos
        .iter()
        .map(|d| Trajectory::from_positions(d.positions.clone(), dt))
        .collect();
    let attractor = trajectories
        .iter()
        .map(|d| d.positions[d.positions.len() - 1])
        .sum::<SVector<f64, 3>>()
        / trajectories.len() as f64;
    Some((trajectories, attractor))
}

/// The four CLFD skills' end-effector positions: each fit is certified (checked here on the
/// stored matrices) and evaluated with the metrics of the 2-D LPV-DS (`evaluation::evaluate`:
/// velocity error, arc-length RMSE, DTW, convergence of the reproductions from every start).
#[cfg(feature = "sdp")]
#[test]
fn clfd_positions_give_certified_convergent_3d_models() {
    for task in datasets::CLFD_TASKS {
        let Some((demos, attractor)) = clfd_positions(task) else {
            return;
        };
        let fit = fit_lpvds(&demos, attractor, &LpvSettings::default(), &mut |_| {}).unwrap();
        let (m, p) = certificate_margins(&fit.ds);
        let e = ds_learn::evaluation::evaluate(&fit.ds, &demos, CLFD_DT, 1e-3).unwrap();
        let speed = mean_speed(&demos);
        println!(
            "CLFD {task}: K = {}, min eig -(A^T P + P A) = {m:.3e}, min eig P = {p:.3e}, \
             alpha_L = {:.3} 1/s, velocity error {:.1} mm/s (mean speed {:.1} mm/s), \
             RMSE {:.1} mm, DTW {:.1} mm, worst final distance {:.1e} m",
            fit.ds.components(),
            fit.ds.certificate().decay_rate(),
            1e3 * e.velocity_error,
            1e3 * speed,
            1e3 * e.rmse,
            1e3 * e.dtw,
            e.worst_final_distance
        );
        assert!(m > 0.0 && p > 0.0, "{task}: certificate margins {m}, {p}");
        assert!(fit.ds.certificate().decay_rate() > 0.0);
        let extent = demos
            .iter()
            .flat_map(|d| d.positions.iter().map(|x| (x - attractor).norm()))
            .fold(0.0, f64::max);
        println!(
            "  extent {:.1} mm, RMSE / extent {:.3}, velocity error / mean speed {:.3}",
            1e3 * extent,
            e.rmse / extent,
            e.velocity_error / speed
        );
        // Real demonstrations are not an LPV-DS: looser bounds than the ground truth's, a
        // margin above what was measured (docs/benchmarks.md, "3-D LPV-DS learning (issue
        // 16)": RMSE / extent 0.04 to 0.14; velocity error / mean speed 0.44 to 0.53, and
        // 1.15 on bottle2shelf, whose demonstrations a position-only LPV-DS fits poorly).
        assert!(e.rmse < 0.2 * extent, "{task}: RMSE {} m", e.rmse);
        let bound = if task == "bottle2shelf" { 1.3 } else { 0.65 };
        assert!(
            e.velocity_error < bound * speed,
            "{task}: velocity error {} m/s against a mean speed {speed} m/s",
            e.velocity_error
        );
        assert!(e.converged, "{task}: {e:?}");
    }
}

/// Mean ||v_i|| over the samples with nonzero velocity (m/s).
#[cfg(feature = "sdp")]
fn mean_speed(demos: &[Trajectory<3>]) -> f64 {
    let speeds: Vec<f64> = demos
        .iter()
        .flat_map(|d| d.velocities.iter().map(|v| v.norm()))
        .filter(|&s| s > 0.0)
        .collect();
    speeds.iter().sum::<f64>() / speeds.len() as f64
}

/// Without the `sdp` feature, 3-D learning is refused with a typed error naming the dimension
/// (a 2-D second-order cone cannot state a 3x3 LMI).
#[cfg(not(feature = "sdp"))]
#[test]
fn without_the_sdp_feature_3d_learning_is_refused() {
    let demos = vec![Trajectory {
        positions: vec![Vector3::new(1.0, 0.0, 0.0); 30],
        velocities: vec![Vector3::new(-1.0, 0.0, 0.0); 30],
    }];
    assert!(matches!(
        fit_lpvds(
            &demos,
            Vector3::zeros(),
            &LpvSettings::default(),
            &mut |_| {}
        ),
        Err(Error::UnsupportedDimension { found: 3 })
    ));
}

/// 7-D and 0-D states are refused in every build.
#[test]
fn dimensions_beyond_the_supported_range_are_refused() {
    let demos = vec![Trajectory::<7> {
        positions: vec![nalgebra::SVector::repeat(1.0); 30],
        velocities: vec![nalgebra::SVector::repeat(-1.0); 30],
    }];
    let result = fit_lpvds(
        &demos,
        nalgebra::SVector::zeros(),
        &LpvSettings::default(),
        &mut |_| {},
    );
    assert!(matches!(
        result,
        Err(Error::UnsupportedDimension { found: 7 })
    ));
}

/// Bad 3-D input to the convex steps (checked before any solve, so in every build): typed errors
/// naming the culprit, in one line.
#[test]
fn bad_3d_input_to_the_convex_steps_is_a_typed_error() {
    use ds_learn::{lyapunov_from_data, matrices_from_data};
    use nalgebra::Matrix3;
    let e = vec![Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, 1.0, 0.0)];
    let v = vec![-e[0], -e[1]];
    assert!(matches!(
        lyapunov_from_data(&e, &v[..1], 0.01),
        Err(Error::SizeMismatch {
            expected: 2,
            found: 1,
            ..
        })
    ));
    assert!(matches!(
        lyapunov_from_data(&e, &v, 0.5),
        Err(Error::OutOfRange {
            what: "lyapunov_margin",
            ..
        })
    ));
    let mut bad = v.clone();
    bad[1].z = f64::INFINITY;
    assert!(matches!(
        lyapunov_from_data(&e, &bad, 0.01),
        Err(Error::NonFiniteData { index: 1, .. })
    ));
    // The A-step: N^2 = 9 unknowns per component, so 8 is no size; an indefinite P can certify
    // nothing.
    let gram = |n: usize| vec![vec![0.0; n]; n];
    assert!(matches!(
        matrices_from_data(&gram(8), &[0.0; 8], &Matrix3::identity(), 0.03),
        Err(Error::SizeMismatch { found: 8, .. })
    ));
    let indefinite = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -0.1));
    let err = matrices_from_data(&gram(9), &[0.0; 9], &indefinite, 0.03).unwrap_err();
    assert!(
        matches!(err, Error::NotDefinite { step: "A-step", .. }),
        "{err:?}"
    );
    assert!(!err.to_string().contains('\n'));
}

/// Bad 3-D demonstrations: the shared checks name the demonstration, the sample and its three
/// coordinates.
#[cfg(feature = "sdp")]
#[test]
fn bad_3d_demonstrations_are_typed_errors() {
    let line = |from: Vector3<f64>| Trajectory {
        positions: (0..40).map(|i| from * (1.0 - i as f64 / 39.0)).collect(),
        velocities: (0..40).map(|_| -from / 0.39).collect(),
    };
    let good = vec![
        line(Vector3::new(0.1, 0.2, 0.3)),
        line(Vector3::new(-0.2, 0.1, 0.1)),
    ];
    let fit =
        |d: &[Trajectory<3>]| fit_lpvds(d, Vector3::zeros(), &LpvSettings::default(), &mut |_| {});
    let mut nan = good.clone();
    nan[1].velocities[4].y = f64::NAN;
    match fit(&nan) {
        Err(Error::NonFiniteSample {
            demonstration: 1,
            sample: 4,
            quantity: "velocity",
            value,
        }) => assert_eq!(value.len(), 3),
        other => panic!("{other:?}"),
    }
    let mut short = good.clone();
    short[0].velocities.pop();
    assert!(matches!(fit(&short), Err(Error::LengthMismatch { .. })));
    // A demonstration that moves away from the attractor cannot be reproduced by a certified DS.
    let mut away = good.clone();
    away[1].positions.reverse();
    assert!(matches!(
        fit(&away),
        Err(Error::NotConvergent {
            demonstration: 1,
            ..
        })
    ));
    let message = fit(&nan).unwrap_err().to_string();
    assert!(
        message.contains("demonstration 1") && !message.contains('\n'),
        "{message}"
    );
    // Too few points: 2 demonstrations of 5 samples give 8 usable ones (the final samples are
    // dropped), fewer than the 20 a fit needs.
    let few: Vec<Trajectory<3>> = good
        .iter()
        .map(|d| Trajectory {
            positions: d.positions[35..].to_vec(),
            velocities: d.velocities[35..].to_vec(),
        })
        .collect();
    assert!(matches!(
        fit(&few),
        Err(Error::TooFewSamples {
            what: "LPV-DS",
            needed: 20,
            found: 8
        })
    ));
    // K larger than the points allow: a 3-D GMM with K = 4 needs 4 (3 + 1) + 1 = 17 points.
    let points: Vec<Vector3<f64>> = good[0].positions[..10].to_vec();
    assert!(matches!(
        ds_learn::fit_gmm(&points, 4, &ds_learn::GmmSettings::default()),
        Err(Error::TooFewSamples {
            what: "GMM",
            needed: 17,
            found: 10
        })
    ));
    // The 3-D metrics refuse a NaN sample, naming it with its three coordinates.
    let truth = ground_truth();
    match ds_learn::evaluation::evaluate(&truth, &nan, 0.01, 1e-3) {
        Err(Error::NonFiniteSample {
            demonstration: 1,
            sample: 4,
            value,
            ..
        }) => assert_eq!(value.len(), 3),
        other => panic!("{other:?}"),
    }
}
