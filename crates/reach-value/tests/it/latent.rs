//! The latent-space value: the closed form against a sampled segment, the gradient against
//! finite differences, the latent disc against pushed interior points, soundness against
//! independently integrated task-space rollouts, bad input.

use ds_models::latent::{
    BijectionParameters, CouplingParameters, LatentDsParameters, LatentDynamics,
};
use ds_models::{DynamicalSystem, LatentDs};
use geometry::{Ball, SafetyFunction};
use nalgebra::Vector2;
use rand::{rngs::SmallRng, Rng, SeedableRng};
use reach_value::{
    minimum_enclosing_circle, Error, LatentCircle, LatentObstacleSettings, LatentValue,
    MinimiserKind, ValueFunction, ValueInputs,
};

/// A bending bijection on the scale of a LASA shape (0.1 m), latent lengths in seconds.
fn ds(seed: u64, dynamics: LatentDynamics) -> LatentDs {
    let mut rng = SmallRng::seed_from_u64(seed);
    let layers = (0..8)
        .map(|k| CouplingParameters {
            rotation: rng.random_range(0.0..std::f64::consts::TAU),
            updates: k % 2,
            frequencies: (0..12).map(|_| rng.random_range(-3.0..3.0)).collect(),
            phases: (0..12)
                .map(|_| rng.random_range(0.0..std::f64::consts::TAU))
                .collect(),
            weights: (0..12).map(|_| rng.random_range(-0.04..0.04)).collect(),
            slope: rng.random_range(-0.3..0.3),
        })
        .collect();
    LatentDs::new(LatentDsParameters {
        bijection: BijectionParameters {
            attractor: vec![0.0, 0.0],
            scale: 0.1,
            layers,
            latent_scales: vec![40.0, 25.0],
        },
        dynamics,
    })
    .unwrap()
}

fn obstacle() -> Ball<2> {
    Ball::new(Vector2::new(0.05, 0.03), 0.015).unwrap()
}

fn value(seed: u64) -> LatentValue {
    LatentValue::new(
        ds(seed, LatentDynamics::UnitSpeed { core_radius: 0.0 }),
        obstacle(),
        &LatentObstacleSettings::default(),
    )
    .unwrap()
}

#[test]
fn closed_form_equals_the_minimum_over_a_sampled_segment() {
    let circle = LatentCircle::new(Vector2::new(1.0, 2.0), 0.5).unwrap();
    let mut rng = SmallRng::seed_from_u64(1);
    for _ in 0..2000 {
        let y = Vector2::new(rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0));
        let (v, _, t, _) = circle.value(&y);
        let brute = (0..=20_000)
            .map(|k| ((k as f64 / 20_000.0) * y - circle.centre).norm() - circle.radius)
            .fold(f64::INFINITY, f64::min);
        assert!(
            v <= brute + 1e-12 && brute - v < 1e-6 * y.norm().max(1.0),
            "{v} {brute}"
        );
        assert!((0.0..=1.0).contains(&t));
    }
}

#[test]
fn gradient_matches_finite_differences_including_segment_ends() {
    let v = value(3);
    let mut rng = SmallRng::seed_from_u64(4);
    let mut kinds = [0usize; 3];
    for _ in 0..3000 {
        let x = Vector2::new(rng.random_range(-0.15..0.15), rng.random_range(-0.15..0.15));
        let s = v.evaluate(&x).unwrap();
        if s.minimiser.head_on {
            continue;
        }
        let h = 1e-7;
        let mut fd = Vector2::zeros();
        for i in 0..2 {
            let mut e = Vector2::zeros();
            e[i] = h;
            fd[i] = (v.evaluate(&(x + e)).unwrap().value - v.evaluate(&(x - e)).unwrap().value)
                / (2.0 * h);
        }
        assert!(
            (fd - s.gradient).norm() < 1e-5 * (1.0 + s.gradient.norm()),
            "{x} {fd} {} {:?}",
            s.gradient,
            s.minimiser.kind
        );
        match s.minimiser.kind {
            MinimiserKind::Start => kinds[0] += 1,
            MinimiserKind::Interior => kinds[1] += 1,
            MinimiserKind::HorizonEnd => kinds[2] += 1,
            k => panic!("unexpected minimiser {k:?}"),
        }
    }
    // All three cases of the closest point were exercised.
    assert!(kinds.iter().all(|&k| k > 50), "{kinds:?}");
}

#[test]
fn minimum_enclosing_circle_is_minimal_and_encloses() {
    let mut rng = SmallRng::seed_from_u64(5);
    for _ in 0..50 {
        let pts: Vec<_> = (0..25)
            .map(|_| Vector2::new(rng.random_range(-1.0..1.0), rng.random_range(-3.0..3.0)))
            .collect();
        let (c, r) = minimum_enclosing_circle(&pts);
        assert!(pts.iter().all(|p| (p - c).norm() <= r));
        // Brute force: the smallest circle through 2 or 3 points enclosing all.
        let mut best = f64::INFINITY;
        let encloses =
            |c: Vector2<f64>, r: f64| pts.iter().all(|p| (p - c).norm() <= r * (1.0 + 1e-9));
        for i in 0..pts.len() {
            for j in i + 1..pts.len() {
                let c2 = 0.5 * (pts[i] + pts[j]);
                let r2 = (pts[i] - c2).norm();
                if encloses(c2, r2) {
                    best = best.min(r2);
                }
                for k in j + 1..pts.len() {
                    let (a, b, d) = (pts[i], pts[j], pts[k]);
                    let (ab, ad) = (b - a, d - a);
                    let den = 2.0 * (ab.x * ad.y - ab.y * ad.x);
                    if den.abs() < 1e-12 {
                        continue;
                    }
                    let u = Vector2::new(
                        ad.y * ab.norm_squared() - ab.y * ad.norm_squared(),
                        ab.x * ad.norm_squared() - ad.x * ab.norm_squared(),
                    ) / den;
                    if encloses(a + u, u.norm()) {
                        best = best.min(u.norm());
                    }
                }
            }
        }
        assert!((r - best).abs() < 1e-9, "{r} {best}");
    }
}

#[test]
fn latent_disc_contains_the_image_of_the_whole_obstacle() {
    for seed in [3, 6, 9] {
        let v = value(seed);
        let psi = v.ds().bijection();
        let circle = v.certificate().circle;
        let mut rng = SmallRng::seed_from_u64(seed);
        let ball = obstacle();
        let mut worst = f64::NEG_INFINITY;
        for k in 0..100_000 {
            // Interior points, and boundary points between the samples (the worst case).
            let a = rng.random_range(0.0..std::f64::consts::TAU);
            let rad = if k % 2 == 0 {
                ball.radius()
            } else {
                ball.radius() * rng.random_range(0.0f64..1.0).sqrt()
            };
            let p = ball.centre() + rad * Vector2::new(a.cos(), a.sin());
            worst = worst.max((psi.forward(&p) - circle.centre).norm() - circle.radius);
        }
        assert!(
            worst <= 0.0,
            "a pushed obstacle point lies {worst} outside the disc"
        );
        assert!(circle.inflation > 0.0 && circle.inflation < 0.1 * circle.sample_radius);
    }
}

/// Integrates x_dot = f(x) with RK4 (200 steps over the exact arrival time ||psi(x0)||, plus 10%)
/// and returns the lowest h at any step or stage.
fn rollout_min_h(ds: &LatentDs, ball: &Ball<2>, x0: Vector2<f64>) -> (f64, Vector2<f64>) {
    let t_end = 1.1 * ds.bijection().forward(&x0).norm();
    let steps = 200;
    let dt = t_end / steps as f64;
    let mut x = x0;
    let mut lowest = ball.value(&x);
    for _ in 0..steps {
        let k1 = ds.velocity(&x);
        let k2 = ds.velocity(&(x + 0.5 * dt * k1));
        let k3 = ds.velocity(&(x + 0.5 * dt * k2));
        let k4 = ds.velocity(&(x + dt * k3));
        for stage in [x + 0.5 * dt * k1, x + 0.5 * dt * k2, x + dt * k3] {
            lowest = lowest.min(ball.value(&stage));
        }
        x += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        lowest = lowest.min(ball.value(&x));
    }
    (lowest, x)
}

#[test]
fn nonnegative_value_implies_the_integrated_rollout_never_enters_the_obstacle() {
    let mut rng = SmallRng::seed_from_u64(8);
    let ball = obstacle();
    let (mut safe, mut called_unsafe, mut certified, mut total) = (0usize, 0usize, 0usize, 0usize);
    for seed in [3u64, 6] {
        let v = value(seed);
        let ds = v.ds();
        while total < 5000 * (seed as usize / 3) {
            let x = Vector2::new(rng.random_range(-0.15..0.15), rng.random_range(-0.15..0.15));
            if ball.value(&x) < 0.0 {
                continue;
            }
            total += 1;
            let s = v.evaluate(&x).unwrap();
            let (lowest, end) = rollout_min_h(ds, &ball, x);
            assert!(
                (end - ds.attractor()).norm() < 1e-3,
                "the rollout did not converge"
            );
            if s.value >= 0.0 {
                certified += 1;
                assert!(
                    lowest >= -1e-9,
                    "false safe: V({x}) = {} but min h = {lowest}",
                    s.value
                );
            }
            if lowest > 0.0 {
                safe += 1;
                if s.value < 0.0 {
                    called_unsafe += 1;
                }
            }
        }
    }
    assert_eq!(total, 10_000);
    let share = called_unsafe as f64 / safe as f64;
    eprintln!(
        "latent soundness: {total} states, {safe} safe by rollout, {certified} certified (V >= 0), \
         {called_unsafe} safe but V < 0: conservativeness {:.1}%",
        100.0 * share
    );
    assert!(
        certified > 1000,
        "the certificate must not call everything unsafe"
    );
}

#[test]
fn exponential_latent_has_the_same_path_and_the_same_value() {
    let unit = value(3);
    let exp = LatentValue::new(
        ds(3, LatentDynamics::Exponential { rate: 0.5 }),
        obstacle(),
        &LatentObstacleSettings::default(),
    )
    .unwrap();
    let x = Vector2::new(0.1, 0.07);
    let (a, b) = (unit.evaluate(&x).unwrap(), exp.evaluate(&x).unwrap());
    assert_eq!((a.value, a.gradient), (b.value, b.gradient));
    assert!(b.horizon.is_infinite());
}

#[test]
fn bad_input_is_a_typed_error() {
    let v = value(3);
    assert!(matches!(
        v.evaluate(&Vector2::new(f64::NAN, 0.0)),
        Err(Error::NotFinite { .. })
    ));
    let ds = ds(3, LatentDynamics::UnitSpeed { core_radius: 0.0 });
    assert!(matches!(
        LatentValue::new(
            ds.clone(),
            obstacle(),
            &LatentObstacleSettings::default().with_boundary_samples(2)
        ),
        Err(Error::OutOfRange { .. })
    ));
    let around_attractor = Ball::new(Vector2::new(0.01, 0.0), 0.02).unwrap();
    assert!(matches!(
        LatentValue::new(ds, around_attractor, &LatentObstacleSettings::default()),
        Err(Error::AttractorNotClear { .. })
    ));
    assert!(matches!(
        LatentCircle::new(Vector2::zeros(), -1.0),
        Err(Error::NotPositive { .. })
    ));
}
