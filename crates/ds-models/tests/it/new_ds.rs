//! A new DS in a few lines: only `velocity`, `attractor` and `certificate`, the Jacobian by the
//! default finite difference, the certificate from `quadratic_from_samples` on a grid.

use ds_models::{
    sample_grid, DynamicalSystem, Error, LinearDs, StabilityCertificate, MAX_SAMPLE_STATES,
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
    // 2 + 2 (x^4 + y^4) / (x^2 + y^2) >= 2, with 2 + min over the grid (its states nearest 0).
    let expected = states
        .iter()
        .filter(|x| x.norm() > 0.0)
        .map(|x| 2.0 + 2.0 * (x.x.powi(4) + x.y.powi(4)) / x.norm_squared())
        .fold(f64::INFINITY, f64::min);
    let rate = ds.certificate().decay_rate();
    assert!(
        (rate - expected).abs() < 1e-12 * expected,
        "{rate} vs {expected}"
    );
    ds.certificate().check_samples(&ds, &states).unwrap();
    // A rate beyond it does not hold.
    let too_fast =
        StabilityCertificate::new(Vector2::zeros(), Matrix2::identity(), 1.01 * rate).unwrap();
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
    assert!((c.decay_rate() - 2.0).abs() < 1e-12);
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
