//! Integration tests of ds-learn: GMM recovery and determinism, the LPV-DS on real LASA data
//! (certificate, convergence from every demonstration start, determinism), V by rollout on the
//! learned model against an independent integration, the certification of a Python lpvds model,
//! (`lpv3`) 3-D learning on a known ground truth and on CLFD positions, and (`bad_input`) bad
//! input.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use datasets::{load_lasa, test_data};
use ds_learn::evaluation::{evaluate, reproduce};
use ds_learn::{
    common_lyapunov, fit_gmm, fit_lpvds, select_gmm, Error, GmmSettings, LpvSettings, SplitMix64,
    Trajectory,
};
use ds_models::{DynamicalSystem, LpvDs, LpvDsParameters};
use geometry::{Ball, SafetyFunction};
use nalgebra::{Matrix2, Vector2};
use reach_value::{Horizon, HorizonRule, RolloutSettings, RolloutValue, ValueFunction};

mod bad_input;
mod latent;
mod lieflow;
mod lpv3;
mod node;

/// JShape from the data folder or the cache, or `None` (skipped with one line naming
/// DSREACH_DATA_DIR, unless DSREACH_REQUIRE_DATA=1, which fails: `datasets::test_data`).
fn jshape() -> Option<(Vec<Trajectory>, f64)> {
    let s = test_data::or_skip(load_lasa("JShape", &test_data::source())).unwrap()?;
    let demos = s
        .demonstrations
        .iter()
        .map(|d| Trajectory {
            positions: d.positions.clone(),
            velocities: d.velocities.clone(),
        })
        .collect();
    Some((demos, s.dt))
}

#[test]
fn gmm_recovers_well_separated_clusters_and_bic_picks_their_number() {
    let mut rng = SplitMix64::new(3);
    let centres = [
        Vector2::new(0.0, 0.0),
        Vector2::new(5.0, 1.0),
        Vector2::new(-3.0, 4.0),
    ];
    let mut data = Vec::new();
    for (k, c) in centres.iter().enumerate() {
        for _ in 0..300 + 100 * k {
            // Box-Muller normal samples with standard deviation 0.3.
            let (u1, u2) = (rng.uniform().max(1e-12), rng.uniform());
            let r = (-2.0 * u1.ln()).sqrt() * 0.3;
            data.push(
                c + Vector2::new(
                    r * (std::f64::consts::TAU * u2).cos(),
                    r * (std::f64::consts::TAU * u2).sin(),
                ),
            );
        }
    }
    let settings = GmmSettings::default().with_max_components(6);
    let (g, scores) = select_gmm(&data, &settings).unwrap();
    assert_eq!(g.weights.len(), 3, "{scores:?}");
    for c in &centres {
        let nearest = g
            .means
            .iter()
            .map(|m| (m - c).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(nearest < 0.05, "{c:?}: {nearest}");
    }
    let mut weights = g.weights.clone();
    weights.sort_by(f64::total_cmp);
    assert!(
        (weights[0] - 300.0 / 1200.0).abs() < 0.01 && (weights[2] - 500.0 / 1200.0).abs() < 0.01
    );
    for s in &g.covariances {
        assert!((s[(0, 0)] - 0.09).abs() < 0.02 && (s[(1, 1)] - 0.09).abs() < 0.02);
    }
    // Deterministic for a seed.
    assert_eq!(
        fit_gmm(&data, 3, &settings).unwrap(),
        fit_gmm(&data, 3, &settings).unwrap()
    );
    assert!(matches!(
        fit_gmm(&data[..5], 3, &settings),
        Err(Error::TooFewSamples { .. })
    ));
    assert!(matches!(
        fit_gmm(&[Vector2::new(f64::NAN, 0.0); 50], 2, &settings),
        Err(Error::NonFiniteData { index: 0, .. })
    ));
}

#[test]
fn lpvds_on_jshape_is_certified_converges_and_is_deterministic() {
    let Some((demos, dt)) = jshape() else {
        return;
    };
    let settings = LpvSettings::default();
    let fit = fit_lpvds(&demos, Vector2::zeros(), &settings, &mut |_| {}).unwrap();
    let ds = &fit.ds;
    // The certificate holds on the data and well beyond it.
    let c = ds.certificate();
    assert!(c.decay_rate() > 0.0);
    let mut rng = SplitMix64::new(9);
    let states: Vec<_> = (0..2000)
        .map(|_| Vector2::new(rng.uniform() * 0.2 - 0.1, rng.uniform() * 0.2 - 0.1))
        .collect();
    c.check_samples(ds, &states).unwrap();
    let p = c
        .lyapunov_matrix()
        .expect("LPV-DS certificates are quadratic");
    for a in &ds.parameters().matrices {
        let m = -(a.transpose() * p + p * a);
        assert!(m.symmetric_eigenvalues().min() > 0.0);
    }
    // Reproduction quality and convergence from every demonstration start.
    let e = evaluate(ds, &demos, dt, 1e-3).unwrap();
    assert!(
        e.converged,
        "worst final distance {}",
        e.worst_final_distance
    );
    assert!(
        e.rmse < 2.5e-3 && e.dtw < 2e-3,
        "RMSE {} DTW {}",
        e.rmse,
        e.dtw
    );
    // The same seed gives the same model.
    let again = fit_lpvds(&demos, Vector2::zeros(), &settings, &mut |_| {}).unwrap();
    assert_eq!(again.ds.parameters(), ds.parameters());
    assert!(matches!(
        fit_lpvds(&demos[..0], Vector2::zeros(), &settings, &mut |_| {}),
        Err(Error::TooFewSamples { .. })
    ));
}

/// min over [0, t] of h along a fixed-step RK4 integration (steps of 1e-3 s, then the best
/// bracket re-integrated with 1000 sub-steps), independent of the adaptive integrator.
fn reference_minimum(ds: &LpvDs<2>, h: &Ball<2>, x: &Vector2<f64>, t: f64) -> f64 {
    let n = (t / 1e-3).ceil() as usize;
    let dt = t / n as f64;
    let path = reproduce(ds, *x, dt, n).unwrap();
    let values: Vec<f64> = path.iter().map(|p| h.value(p)).collect();
    let k = (0..=n)
        .min_by(|&a, &b| values[a].total_cmp(&values[b]))
        .unwrap();
    let from = k.saturating_sub(1);
    let sub = reproduce(ds, path[from], 2.0 * dt / 1000.0, 1000).unwrap();
    sub.iter().map(|p| h.value(p)).fold(values[k], f64::min)
}

#[test]
fn rollout_value_on_the_learned_lpvds_matches_an_independent_integration() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/models/lpvds_jshape.json"
    ))
    .unwrap();
    let parameters: LpvDsParameters<2> = serde_json::from_str(&text).unwrap();
    let ds = LpvDs::new(parameters).unwrap();
    // An obstacle on the J's path (metres), eta = 1 mm, the horizon from the learned certificate.
    let ball = Ball::new(Vector2::new(-0.012, -0.008), 0.004).unwrap();
    let settings = RolloutSettings::default()
        .with_horizon(
            Horizon::default()
                .with_rule(HorizonRule::LyapunovLevel)
                .with_eta(1e-3),
        )
        .with_relative_tolerance(1e-10)
        .with_absolute_tolerance(1e-13);
    let v = RolloutValue::new(&ds, ball, settings).unwrap();
    let Some((demos, _)) = jshape() else {
        return;
    };
    let mut unsafe_starts = 0;
    let mut worst: f64 = 0.0;
    let mut rng = SplitMix64::new(5);
    let starts: Vec<Vector2<f64>> = demos
        .iter()
        .map(|d| d.positions[0])
        .chain(
            (0..25).map(|_| Vector2::new(rng.uniform() * 0.06 - 0.04, rng.uniform() * 0.06 - 0.02)),
        )
        .collect();
    for x in &starts {
        let s = v.evaluate(x).unwrap();
        // Reference over the same horizon, capped as the value function is.
        let reference = reference_minimum(&ds, &ball, x, s.horizon).min(v.cap());
        worst = worst.max((s.value - reference).abs());
        if s.value < 0.0 {
            unsafe_starts += 1;
        }
        // Past the horizon the rollout is inside the eta-ball.
        let end = reproduce(&ds, *x, s.horizon / 4000.0, 4000).unwrap();
        assert!((end[4000] - ds.attractor()).norm() <= 1e-3 * (1.0 + 1e-6));
    }
    assert!(worst < 1e-8, "rollout V vs RK4 reference: {worst:e}");
    assert!(
        unsafe_starts > 0 && unsafe_starts < starts.len(),
        "{unsafe_starts}"
    );

    // The control-loop setting of the benchmark (rtol 1e-5, 1 dense sample per step, full error
    // control) against the tight one on the same states.
    let fast = RolloutValue::new(
        &ds,
        ball,
        settings
            .with_relative_tolerance(1e-5)
            .with_absolute_tolerance(1e-8)
            .with_samples_per_step(1),
    )
    .unwrap();
    let (mut dv, mut dg): (f64, f64) = (0.0, 0.0);
    for x in &starts {
        let (a, b) = (v.evaluate(x).unwrap(), fast.evaluate(x).unwrap());
        dv = dv.max((a.value - b.value).abs());
        if a.minimiser.kind == b.minimiser.kind && !a.minimiser.tie && a.gradient.norm() > 1e-2 {
            dg = dg.max((a.gradient - b.gradient).norm() / a.gradient.norm());
        }
    }
    println!("control-loop setting: V within {dv:.1e} m, grad V within {dg:.1e} (relative)");
    assert!(
        dv < 2e-7 && dg < 1e-2,
        "V off by {dv:e} m, grad V by {dg:e}"
    );
}

#[test]
fn a_python_lpvds_model_read_by_datasets_is_certified_or_refused() {
    // The reader is `datasets::parse_lpvds_json` (its layout tests are there); here: the P of a
    // model without one is a common Lyapunov matrix, or the model is refused.
    let json = r#"{"K": 2, "M": 2, "Prior": [0.3, 0.7],
        "Mu": [[-0.05, 0.02], [0.03, -0.01]],
        "Sigma": [[[4e-4, 1e-4], [1e-4, 3e-4]], [[2e-4, 0.0], [0.0, 5e-4]]],
        "A": [[[-1.0, 2.0], [-2.0, -1.0]], [[-2.0, 0.5], [0.0, -1.0]]],
        "attractor": [0.0, 0.0]}"#;
    let certified = |json: &str| -> Result<LpvDs<2>, Error> {
        let m = datasets::parse_lpvds_json::<2>(json, "model.json").unwrap();
        let lyapunov_matrix = match m.lyapunov_matrix {
            Some(p) => p,
            None => common_lyapunov(&m.matrices)?,
        };
        Ok(LpvDs::new(LpvDsParameters {
            priors: m.priors,
            means: m.means,
            covariances: m.covariances,
            matrices: m.matrices,
            attractor: m.attractor,
            lyapunov_matrix,
        })
        .unwrap())
    };
    let ds = certified(json).unwrap();
    assert_eq!(ds.parameters().means[0], Vector2::new(-0.05, 0.02));
    assert!(ds.certificate().decay_rate() > 0.0);
    // With P given, it is used as is.
    let with_p = json.replace(
        "\"attractor\"",
        "\"P\": [[1.0, 0.0], [0.0, 1.0]], \"attractor\"",
    );
    assert_eq!(
        certified(&with_p).unwrap().parameters().lyapunov_matrix,
        Matrix2::identity()
    );
    // Matrices with no common quadratic Lyapunov function are refused.
    let switching = json
        .replace("[[-1.0, 2.0], [-2.0, -1.0]]", "[[-0.1, 10.0], [0.0, -0.1]]")
        .replace("[[-2.0, 0.5], [0.0, -1.0]]", "[[-0.1, 0.0], [10.0, -0.1]]");
    assert!(matches!(
        certified(&switching),
        Err(Error::NoCommonLyapunov { .. })
    ));
}
