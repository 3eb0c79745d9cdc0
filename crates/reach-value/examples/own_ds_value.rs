//! Evaluate the reachability value V for your own DS and your own obstacle.
//!
//! A new DS needs three methods: `velocity`, `attractor` and `certificate`. The Jacobian the
//! rollout's variational equation uses comes from the trait's default (a central finite
//! difference), and the certificate from `StabilityCertificate::quadratic_from_samples` (V_L =
//! ||x - x*||^2, half the smallest decay rate on a grid of states). V comes from the certified
//! rollout, and each value is checked against an independent fine RK4 integration.
//!
//! Run: `cargo run -p reach-value --example own_ds_value`

use ds_models::{sample_grid, DynamicalSystem, StabilityCertificate};
use geometry::{Ball, SafetyFunction};
use nalgebra::{Matrix2, Vector2};
use reach_value::{RolloutSettings, RolloutValue, ValueFunction};

/// Your DS: a nonlinear spiral into x* = 0 (m, m/s), x_dot = -x - |x|^2 x + R x.
fn field(x: &Vector2<f64>) -> Vector2<f64> {
    let r2 = x.norm_squared();
    Vector2::new(-x.x - r2 * x.x + 1.5 * x.y, -x.y - r2 * x.y - 1.5 * x.x)
}

struct CubicSpiral {
    attractor: Vector2<f64>,
    certificate: StabilityCertificate<2>,
}

impl DynamicalSystem<2> for CubicSpiral {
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

/// min h along the rollout from x over [0, horizon] by plain RK4 at 1 ms (the reference).
fn reference_minimum(ds: &CubicSpiral, h: &Ball<2>, mut x: Vector2<f64>, horizon: f64) -> f64 {
    let dt = 1e-3;
    let mut lowest = h.value(&x);
    for _ in 0..(horizon / dt).ceil() as usize {
        let k1 = ds.velocity(&x);
        let k2 = ds.velocity(&(x + 0.5 * dt * k1));
        let k3 = ds.velocity(&(x + 0.5 * dt * k2));
        let k4 = ds.velocity(&(x + dt * k3));
        x += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        lowest = lowest.min(h.value(&x));
    }
    lowest
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The certificate, checked on a 61 x 61 grid over [-3, 3]^2 m.
    let states = sample_grid(&Vector2::zeros(), 3.0, 61)?;
    let certificate = StabilityCertificate::quadratic_from_samples(
        Vector2::zeros(),
        Matrix2::identity(),
        field,
        &states,
    )?;
    println!(
        "certified decay rate alpha_L = {:.3} 1/s",
        certificate.decay_rate()
    );
    let ds = CubicSpiral {
        attractor: Vector2::zeros(),
        certificate,
    };

    // Your obstacle: a disc of radius 0.3 m centred at (0, -1) m.
    let obstacle = Ball::new(Vector2::new(0.0, -1.0), 0.3)?;
    let value = RolloutValue::new(&ds, obstacle, RolloutSettings::default())?;

    let (mut unsafe_starts, mut safe_starts) = (0, 0);
    for k in 0..12 {
        let angle = std::f64::consts::TAU * k as f64 / 12.0;
        let x = 1.5 * Vector2::new(angle.cos(), angle.sin());
        let v = value.evaluate(&x)?;
        let reference = reference_minimum(&ds, &obstacle, x, v.horizon);
        println!(
            "x = ({:+.2}, {:+.2}) m: V = {:+.4} m (reference {:+.4}), grad V = ({:+.3}, {:+.3}), T(x) = {:.2} s",
            x.x, x.y, v.value, reference, v.gradient.x, v.gradient.y, v.horizon
        );
        // V is the rollout's minimum of h: within 1 mm of the sampled reference, never above it
        // by more than the search tolerance, and with the same sign.
        assert!(
            (v.value - reference).abs() < 1e-3,
            "V {} vs {}",
            v.value,
            reference
        );
        assert_eq!(v.value < 0.0, reference < 0.0);
        if v.value < 0.0 {
            unsafe_starts += 1;
        } else {
            safe_starts += 1;
        }
    }
    println!("{unsafe_starts} starts collide nominally (V < 0), {safe_starts} do not");
    assert!(unsafe_starts > 0 && safe_starts > 0);
    Ok(())
}
