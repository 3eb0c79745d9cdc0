//! The latent-space DS trainer: a short training on synthetic demonstrations lowers the loss,
//! is deterministic for a seed and gives a DS that converges from every start; bad settings and
//! data are typed errors.

use ds_learn::evaluation::evaluate;
use ds_learn::{fit_latent_ds, Error, LatentSettings, Trajectory};
use ds_models::latent::LatentDynamics;
use ds_models::DynamicalSystem;
use nalgebra::{Matrix2, Vector2};

/// Three demonstrations of a bent spiral into the origin (metres, m/s), 300 samples at 0.02 s.
fn demonstrations() -> Vec<Trajectory> {
    let a = Matrix2::new(-1.0, 2.0, -2.0, -1.0);
    (0..3)
        .map(|k| {
            let angle = 2.0 * k as f64;
            let mut x = 0.05 * Vector2::new(angle.cos(), angle.sin());
            let (mut positions, mut velocities) = (vec![], vec![]);
            for _ in 0..300 {
                let v = a * x + Vector2::new(0.0, 3.0 * x.x * x.x);
                positions.push(x);
                velocities.push(v);
                x += 0.02 * v;
            }
            Trajectory {
                positions,
                velocities,
            }
        })
        .collect()
}

fn short() -> LatentSettings {
    LatentSettings::default()
        .with_layers(4)
        .with_features(8)
        .with_iterations(150)
        .with_stride(5)
}

#[test]
fn short_training_lowers_the_loss_converges_and_is_deterministic() {
    let demos = demonstrations();
    for dynamics in [
        LatentDynamics::UnitSpeed { core_radius: 0.02 },
        LatentDynamics::Exponential { rate: 1.0 },
    ] {
        let settings = short().with_dynamics(dynamics);
        let mut reports = Vec::new();
        let fit = fit_latent_ds(&demos, Vector2::zeros(), &settings, &mut |p| {
            reports.push(p)
        })
        .unwrap();
        assert!(
            fit.loss < 0.7 * fit.initial_loss,
            "{dynamics:?}: loss {} from {}",
            fit.loss,
            fit.initial_loss
        );
        assert_eq!(reports.first().unwrap().iteration, 0);
        assert_eq!(reports.last().unwrap().iteration, settings.iterations);
        let e = evaluate(&fit.ds, &demos, 0.02, 1e-3).unwrap();
        assert!(
            e.converged,
            "{dynamics:?}: worst final distance {}",
            e.worst_final_distance
        );
        let again = fit_latent_ds(&demos, Vector2::zeros(), &settings, &mut |_| {}).unwrap();
        assert_eq!(again.parameters, fit.parameters);
        // The certificate holds on the demonstrations.
        let states: Vec<_> = demos.iter().flat_map(|d| d.positions.clone()).collect();
        fit.ds
            .certificate()
            .check_samples(&fit.ds, &states[..states.len() - 1])
            .unwrap();
    }
}

#[test]
fn bad_settings_and_data_are_typed_errors() {
    let demos = demonstrations();
    let run = |s: LatentSettings| fit_latent_ds(&demos, Vector2::zeros(), &s, &mut |_| {});
    assert!(matches!(
        run(short().with_layers(0)),
        Err(Error::CountOutOfRange { .. })
    ));
    assert!(matches!(
        run(short().with_features(65)),
        Err(Error::CountOutOfRange { .. })
    ));
    assert!(matches!(
        run(short().with_learning_rate(f64::NAN)),
        Err(Error::OutOfRange { .. })
    ));
    assert!(matches!(
        run(short().with_dynamics(LatentDynamics::Exponential { rate: 0.0 })),
        Err(Error::OutOfRange { .. })
    ));
    assert!(matches!(
        run(short().with_dynamics(LatentDynamics::UnitSpeed { core_radius: -1.0 })),
        Err(Error::OutOfRange { .. })
    ));
    let mut bad = demos.clone();
    bad[1].velocities[7].x = f64::NAN;
    assert!(matches!(
        fit_latent_ds(&bad, Vector2::zeros(), &short(), &mut |_| {}),
        Err(Error::NonFiniteSample { .. })
    ));
    assert!(matches!(
        fit_latent_ds(&demos, Vector2::new(f64::NAN, 0.0), &short(), &mut |_| {}),
        Err(Error::NotFinite { .. })
    ));
}
