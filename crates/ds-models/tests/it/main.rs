//! Integration tests of ds-models: flows against independent computations, certificates against
//! their defining inequalities, and rejection of bad input.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod bad_input;
mod latent;
mod lieflow;
mod lieflow_flow;
mod lpv;
mod neural;
mod new_ds;

use ds_models::{
    matrix_exponential, DynamicalSystem, Error, Flow, LinearDs, SpiralDs, SpiralSettings,
    StabilityCertificate,
};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use proptest::prelude::*;
use rand::{rngs::SmallRng, Rng, SeedableRng};

fn non_normal() -> LinearDs<2> {
    LinearDs::new(Matrix2::new(-1.0, 3.0, 0.0, -2.0), Vector2::new(0.5, -1.0)).unwrap()
}

fn spiral() -> SpiralDs {
    SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.3)
            .with_angular_rate(1.7)
            .with_attractor(Vector2::new(1.0, 2.0)),
    )
    .unwrap()
}

#[test]
fn matrix_exponential_matches_nalgebra() {
    let mut rng = SmallRng::seed_from_u64(11);
    for _ in 0..200 {
        let scale = rng.random_range(0.01..20.0);
        let m = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0)) * scale;
        let ours = matrix_exponential(&m);
        let theirs = m.exp();
        assert!(
            (ours - theirs).norm() <= 1e-12 * theirs.norm().max(1.0),
            "scale {scale}"
        );
    }
}

#[test]
fn lyapunov_equation_and_tight_rate() {
    let a = Matrix2::new(-1.0, 3.0, 0.0, -2.0);
    let ds = non_normal();
    let c = ds.certificate();
    let p = c.lyapunov_matrix().expect("quadratic");
    assert!((a.transpose() * p + p * a + Matrix2::identity()).norm() < 1e-12);
    assert!(c.c1() > 0.0 && Some(c.c1()) <= c.c2());
    // The rate is the tightest for this P: a 1% larger one is rejected.
    let tighter = StabilityCertificate::new(*c.attractor(), *p, c.decay_rate() * 1.01).unwrap();
    assert!(matches!(
        LinearDs::with_certificate(a, *ds.attractor(), tighter),
        Err(Error::CertificateViolated { .. })
    ));
    assert!(LinearDs::with_certificate(a, *ds.attractor(), c.clone()).is_ok());
}

#[test]
fn spiral_matches_linear_ds_with_same_matrix() {
    let s = spiral();
    let l = LinearDs::new(*s.system_matrix(), *s.attractor()).unwrap();
    assert_eq!(s.certificate().decay_rate(), 0.6);
    let mut rng = SmallRng::seed_from_u64(12);
    for _ in 0..500 {
        let x = Vector2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
        let tau = rng.random_range(0.0..10.0);
        assert!((s.flow(&x, tau) - l.flow(&x, tau)).norm() < 1e-12);
        assert!((s.sensitivity(&x, tau) - l.sensitivity(&x, tau)).norm() < 1e-12);
        assert!((s.velocity(&x) - l.velocity(&x)).norm() < 1e-14);
    }
    // omega > 0 turns clockwise: from +x the state moves towards -y.
    let v = s.velocity(&(s.attractor() + Vector2::new(1.0, 0.0)));
    assert!(v.y < 0.0);
}

#[test]
fn sampled_flow_equals_pointwise_flow() {
    for ds in [&non_normal() as &dyn Flow<2>, &spiral() as &dyn Flow<2>] {
        let x = Vector2::new(2.0, -1.5);
        let mut worst: f64 = 0.0;
        let mut visited = 0;
        ds.sample_flow(&x, 0.05, 200, &mut |k, y| {
            worst = worst.max((y - ds.flow(&x, k as f64 * 0.05)).norm());
            visited += 1;
            if k == 149 {
                std::ops::ControlFlow::Break(())
            } else {
                std::ops::ControlFlow::Continue(())
            }
        });
        assert!(worst < 1e-12, "{worst}");
        assert_eq!(visited, 150, "the visit stops where it breaks");
    }
}

proptest! {
    #[test]
    fn flow_solves_the_ode_and_sensitivity_is_its_jacobian(
        x0 in -3.0..3.0f64, x1 in -3.0..3.0f64, tau in 0.0..5.0f64
    ) {
        let x = Vector2::new(x0, x1);
        for ds in [&non_normal() as &dyn Flow<2>, &spiral() as &dyn Flow<2>] {
            let h = 1e-6;
            let dphi = (ds.flow(&x, tau + h) - ds.flow(&x, tau - h.min(tau))) / (h + h.min(tau));
            prop_assert!((dphi - ds.velocity(&ds.flow(&x, tau))).norm() < 1e-5 * (1.0 + dphi.norm()));
            let s = ds.sensitivity(&x, tau);
            for i in 0..2 {
                let mut e = Vector2::zeros();
                e[i] = 1e-6;
                let col = (ds.flow(&(x + e), tau) - ds.flow(&(x - e), tau)) / 2e-6;
                prop_assert!((col - s.column(i)).norm() < 1e-6);
            }
        }
    }

    #[test]
    fn lyapunov_function_decays_at_the_certified_rate(
        x0 in -3.0..3.0f64, x1 in -3.0..3.0f64, tau in 0.0..5.0f64
    ) {
        let x = Vector2::new(x0, x1);
        for ds in [&non_normal() as &dyn Flow<2>, &spiral() as &dyn Flow<2>] {
            let c = ds.certificate();
            let bound = (-c.decay_rate() * tau).exp() * c.lyapunov(&x);
            prop_assert!(c.lyapunov(&ds.flow(&x, tau)) <= bound * (1.0 + 1e-10) + 1e-14);
            let e = x - ds.attractor();
            prop_assert!(c.c1() * e.norm_squared() <= c.lyapunov(&x) * (1.0 + 1e-12) + 1e-15);
            prop_assert!(c.lyapunov(&x) <= c.c2().unwrap() * e.norm_squared() * (1.0 + 1e-12) + 1e-15);
        }
    }
}

#[test]
fn three_dimensional_linear_ds() {
    let a = Matrix3::new(-1.0, 2.0, 0.0, -2.0, -1.0, 0.5, 0.0, 0.0, -0.5);
    let ds = LinearDs::new(a, Vector3::new(0.1, 0.2, 0.3)).unwrap();
    let x = Vector3::new(1.0, -1.0, 2.0);
    let c = ds.certificate();
    c.check_samples(&ds, &[x, 2.0 * x, Vector3::new(-3.0, 0.0, 1.0)])
        .unwrap();
    assert!((ds.flow(&x, 30.0) - ds.attractor()).norm() < 1e-5);
}

#[test]
fn sampled_check_detects_a_wrong_certificate() {
    let ds = non_normal();
    // P = I is not a certificate of this non-normal A at rate 2.
    let wrong = StabilityCertificate::new(*ds.attractor(), Matrix2::identity(), 2.0).unwrap();
    let states: Vec<_> = (0..64)
        .map(|k| ds.attractor() + Vector2::new((k as f64 * 0.1).cos(), (k as f64 * 0.1).sin()))
        .collect();
    assert!(matches!(
        wrong.check_samples(&ds, &states),
        Err(Error::CertificateViolated { .. })
    ));
    ds.certificate().check_samples(&ds, &states).unwrap();
}

#[test]
fn constructors_reject_bad_input() {
    let x = Vector2::zeros();
    assert!(matches!(
        LinearDs::new(Matrix2::new(f64::NAN, 0.0, 0.0, -1.0), x),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        LinearDs::new(-Matrix2::identity(), Vector2::new(f64::INFINITY, 0.0)),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        LinearDs::new(Matrix2::new(0.1, 0.0, 0.0, -1.0), x),
        Err(Error::UnstableSystem { .. })
    ));
    // Marginally stable (a centre) is not exponentially stable.
    assert!(matches!(
        LinearDs::new(Matrix2::new(0.0, 1.0, -1.0, 0.0), x),
        Err(Error::UnstableSystem { .. })
    ));
    assert!(matches!(
        StabilityCertificate::new(x, Matrix2::new(1.0, 0.5, 0.0, 1.0), 1.0),
        Err(Error::NotSymmetric { .. })
    ));
    assert!(matches!(
        StabilityCertificate::new(x, Matrix2::new(1.0, 0.0, 0.0, -1.0), 1.0),
        Err(Error::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        StabilityCertificate::new(x, Matrix2::identity(), 0.0),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        StabilityCertificate::new(x, Matrix2::identity(), f64::NAN),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        StabilityCertificate::for_linear(
            &-Matrix2::identity(),
            x,
            &Matrix2::new(1.0, 0.0, 0.0, 0.0)
        ),
        Err(Error::NotPositiveDefinite { .. })
    ));
    let cert = StabilityCertificate::new(Vector2::new(1.0, 0.0), Matrix2::identity(), 1.0).unwrap();
    assert!(matches!(
        LinearDs::with_certificate(-Matrix2::identity(), x, cert),
        Err(Error::AttractorMismatch { .. })
    ));
    let bad = |s: f64, w: f64| {
        SpiralDs::new(
            SpiralSettings::default()
                .with_decay_rate(s)
                .with_angular_rate(w)
                .with_attractor(x),
        )
    };
    assert!(matches!(bad(0.0, 1.0), Err(Error::UnstableSystem { .. })));
    assert!(matches!(bad(-0.5, 1.0), Err(Error::UnstableSystem { .. })));
    assert!(matches!(bad(0.5, f64::NAN), Err(Error::NotFinite { .. })));
}
