//! A new DS in a few lines: only `velocity`, `attractor` and `certificate`, the Jacobian by the
//! default finite difference, the certificate from `quadratic_from_samples` on a grid.

use ds_models::{
    sample_grid, DynamicalSystem, Error, LinearDs, StabilityCertificate, MAX_SAMPLE_STATES,
    SAMPLED_RATE_FRACTION,
};
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

/// x_dot = -x - x^3 (per coordinate) plus a rotation: stable, nonlinear.
fn field(x: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(
        -x.x - x.x.powi(3) + 0.5 * x.y,
        -x.y - x.y.powi(3) - 0.5 * x.x,
    )
}

struct Cubic {
    attractor: Vector2<f64>,
    certificate: StabilityCertificate<2>,
}

impl DynamicalSystem<2> for Cubic {
    fn velocity(&self, x: &Vector2<f64>) -> Vector2<f64> {
        field(x)
    }
    fn attractor(&self) -> &Vector2<f64> {
        &self.attractor
    }
    fn certificate(&self) -> &StabilityCertificate<2> {
        &self.certificate
    }
}

fn cubic() -> Cubic {
    let states = sample_grid(&Vector2::zeros(), 3.0, 41).unwrap();
    let certificate = StabilityCertificate::quadratic_from_samples(
        Vector2::zeros(),
        Matrix2::identity(),
        field,
        &states,
    )
    .unwrap();
    Cubic {
        attractor: Vector2::zeros(),
        certificate,
    }
}

#[test]
fn the_default_jacobian_matches_the_analytic_one() {
    let ds = cubic();
    for x in sample_grid(&Vector2::zeros(), 2.0, 9).unwrap() {
        let analytic = Matrix2::new(-1.0 - 3.0 * x.x * x.x, 0.5, -0.5, -1.0 - 3.0 * x.y * x.y);
        let j = ds.jacobian(&x);
        assert!(
            (j - analytic).amax() < 1e-8 * analytic.amax(),
            "{j} vs {analytic}"
        );
    }
    // NaN in, NaN out: never a finite Jacobian at a non-finite state.
    assert!(ds.jacobian(&Vector2::new(f64::NAN, 0.0))[(0, 0)].is_nan());
}

#[test]
fn the_sampled_certificate_has_the_tight_rate_and_holds_on_its_samples() {
    let ds = cubic();
    let states = sample_grid(&Vector2::zeros(), 3.0, 41).unwrap();
    // V_L = ||x||^2: V_L_dot = -2 (x^2 + y^2 + x^4 + y^4) (the rotation cancels), so the rate is
    // 2 + 2 (x^4 + y^4) / (x^2 + y^2) >= 2, with 2 + min over the grid (its states nearest 0);
    // the certificate keeps SAMPLED_RATE_FRACTION of it.
    let sampled = states
        .iter()
        .filter(|x| x.norm() > 0.0)
        .map(|x| 2.0 + 2.0 * (x.x.powi(4) + x.y.powi(4)) / x.norm_squared())
        .fold(f64::INFINITY, f64::min);
    let rate = ds.certificate().decay_rate();
    let expected = SAMPLED_RATE_FRACTION * sampled;
    assert!(
        (rate - expected).abs() < 1e-12 * expected,
        "{rate} vs {expected}"
    );
    ds.certificate().check_samples(&ds, &states).unwrap();
    // The sampled rate itself is the tight one: beyond it the decrease fails at a sample.
    let at_sampled =
        StabilityCertificate::new(Vector2::zeros(), Matrix2::identity(), sampled).unwrap();
    at_sampled.check_samples(&ds, &states).unwrap();
    let too_fast =
        StabilityCertificate::new(Vector2::zeros(), Matrix2::identity(), 1.01 * sampled).unwrap();
    assert!(too_fast.check_samples(&ds, &states).is_err());
}

#[test]
fn a_sampled_certificate_refuses_what_does_not_decrease() {
    let states = sample_grid(&Vector2::zeros(), 1.0, 5).unwrap();
    // A rotation alone: V_L = ||x||^2 is constant along it (rate 0).
    let rotation = |x: &Vector2<f64>| Vector2::new(x.y, -x.x);
    assert!(matches!(
        StabilityCertificate::quadratic_from_samples(
            Vector2::zeros(),
            Matrix2::identity(),
            rotation,
            &states
        ),
        Err(Error::CertificateViolated { .. })
    ));
    let unstable = |x: &Vector2<f64>| 0.1 * x;
    assert!(matches!(
        StabilityCertificate::quadratic_from_samples(
            Vector2::zeros(),
            Matrix2::identity(),
            unstable,
            &states
        ),
        Err(Error::CertificateViolated { worst }) if (worst - 0.2).abs() < 1e-12
    ));
    let nan = |_: &Vector2<f64>| Vector2::new(f64::NAN, 0.0);
    assert!(matches!(
        StabilityCertificate::quadratic_from_samples(
            Vector2::zeros(),
            Matrix2::identity(),
            nan,
            &states
        ),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        StabilityCertificate::quadratic_from_samples(
            Vector2::zeros(),
            Matrix2::identity(),
            field,
            &[Vector2::zeros()]
        ),
        Err(Error::NoSamples)
    ));
    assert!(matches!(
        StabilityCertificate::quadratic_from_samples(
            Vector2::zeros(),
            -Matrix2::identity(),
            field,
            &states
        ),
        Err(Error::NotPositiveDefinite { .. })
    ));
}

#[test]
fn a_linear_ds_gets_its_lyapunov_rate_from_samples() {
    // x_dot = A x with A = -I: rate 2 for P = I exactly, at every state.
    let a = -SMatrix::<f64, 3, 3>::identity();
    let ds = LinearDs::new(a, SVector::zeros()).unwrap();
    let states = sample_grid(&SVector::<f64, 3>::zeros(), 1.0, 5).unwrap();
    assert_eq!(states.len(), 125);
    let c = StabilityCertificate::quadratic_from_samples(
        SVector::zeros(),
        SMatrix::identity(),
        |x| ds.velocity(x),
        &states,
    )
    .unwrap();
    assert!((c.decay_rate() - SAMPLED_RATE_FRACTION * 2.0).abs() < 1e-12);
}

#[test]
fn sample_grids_cover_the_box_and_refuse_bad_sizes() {
    let g = sample_grid(&Vector2::new(1.0, -1.0), 0.5, 3).unwrap();
    assert_eq!(g.len(), 9);
    assert!(g.contains(&Vector2::new(0.5, -1.5)) && g.contains(&Vector2::new(1.5, -0.5)));
    assert!(g.contains(&Vector2::new(1.0, -1.0)));
    assert!(matches!(
        sample_grid(&SVector::<f64, 6>::zeros(), 1.0, 11),
        Err(Error::TooManySamples { limit, .. }) if limit == MAX_SAMPLE_STATES
    ));
    assert!(sample_grid(&Vector2::zeros(), 1.0, 1).is_err());
    assert!(sample_grid(&Vector2::zeros(), 0.0, 3).is_err());
    assert!(sample_grid(&Vector2::new(f64::NAN, 0.0), 1.0, 3).is_err());
}

/// A hand-written non-quadratic V_L = ||x||^2 + x^4 + y^4 (>= ||x||^2, so c1 = 1).
#[derive(Debug)]
struct Quartic;

impl ds_models::LyapunovFunction<2> for Quartic {
    fn value_and_gradient(&self, x: &Vector2<f64>) -> (f64, Vector2<f64>) {
        let v = x.norm_squared() + x.x.powi(4) + x.y.powi(4);
        let g = Vector2::new(2.0 * x.x + 4.0 * x.x.powi(3), 2.0 * x.y + 4.0 * x.y.powi(3));
        (v, g)
    }
    fn sphere_minimum(&self, radius: f64) -> f64 {
        // x^4 + y^4 >= (x^2 + y^2)^2 / 2 on the sphere.
        radius * radius + radius.powi(4) / 2.0
    }
}

#[test]
fn a_learned_certificate_from_samples_keeps_half_the_sampled_rate() {
    let states = sample_grid(&Vector2::zeros(), 2.0, 21).unwrap();
    let certificate = StabilityCertificate::learned_from_samples(
        Vector2::zeros(),
        std::sync::Arc::new(Quartic),
        1.0,
        field,
        &states,
    )
    .unwrap();
    // The smallest -V_L_dot / V_L over the grid, computed here by hand from V_L and f.
    let sampled = states
        .iter()
        .filter(|x| x.norm() > 0.0)
        .map(|x| {
            let v = x.norm_squared() + x.x.powi(4) + x.y.powi(4);
            let (gx, gy) = (2.0 * x.x + 4.0 * x.x.powi(3), 2.0 * x.y + 4.0 * x.y.powi(3));
            let f = field(x);
            -(gx * f.x + gy * f.y) / v
        })
        .fold(f64::INFINITY, f64::min);
    assert!(sampled > 0.0);
    let rate = certificate.decay_rate();
    assert!((rate - SAMPLED_RATE_FRACTION * sampled).abs() < 1e-12 * sampled);
    assert!(certificate.lyapunov_matrix().is_none());
    let ds = Cubic {
        attractor: Vector2::zeros(),
        certificate,
    };
    ds.certificate().check_samples(&ds, &states).unwrap();
    // An outward field is refused, and so is a bad c1.
    assert!(matches!(
        StabilityCertificate::learned_from_samples(
            Vector2::zeros(),
            std::sync::Arc::new(Quartic),
            1.0,
            |x: &Vector2<f64>| 0.1 * x,
            &states
        ),
        Err(Error::CertificateViolated { .. })
    ));
    assert!(StabilityCertificate::learned_from_samples(
        Vector2::zeros(),
        std::sync::Arc::new(Quartic),
        0.0,
        field,
        &states
    )
    .is_err());
}
