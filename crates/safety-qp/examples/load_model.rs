//! Load a learned model (an LPV-DS JSON, schema `ds_models::LpvDsParameters`, as written by
//! `cargo xtask fit-lpvds`) and run the default filter on it around an obstacle.
//!
//! The value function is the certified rollout (any DS); the loop runs at 100 Hz from every
//! start and must stay out of the obstacle and reach the attractor.
//!
//! Run: `cargo run -p safety-qp --example load_model [-- path/to/model.json]`

use ds_models::{DynamicalSystem, LpvDs, LpvDsParameters};
use geometry::{Ball, SafetyFunction};
use nalgebra::Vector2;
use reach_value::{Horizon, HorizonRule, RolloutSettings, RolloutValue, ValueFunction};
use safety_qp::{BarrierFilter, BarrierSettings, SafetyFilter};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../fixtures/models/lpvds_jshape.json"
        )
        .into()
    });
    let parameters: LpvDsParameters<2> = serde_json::from_str(&std::fs::read_to_string(&path)?)?;
    // The constructor checks the model and its stability certificate.
    let ds = LpvDs::new(parameters)?;
    println!(
        "{path}: {} components, certified decay rate {:.3} 1/s",
        ds.parameters().priors.len(),
        ds.certificate().decay_rate()
    );

    // The obstacle on the bottom of the J (metres), eta = 1 mm for the mm-sized LASA model.
    let obstacle = Ball::new(Vector2::new(0.009, -0.0195), 0.0025)?;
    let settings = RolloutSettings::default().with_horizon(
        Horizon::default()
            .with_rule(HorizonRule::LyapunovLevel)
            .with_eta(1e-3),
    );
    let value = RolloutValue::new(&ds, obstacle, settings)?;
    let filter = BarrierFilter::new(vec![value], BarrierSettings::default())?;

    let period = 0.01; // 100 Hz
    for start in [
        Vector2::new(-0.005, 0.005),
        Vector2::new(0.02, 0.0),
        Vector2::new(0.005, 0.01),
    ] {
        let v0 = filter.values()[0].evaluate(&start)?.value;
        filter.reset();
        let mut x = start;
        let mut lowest_h = f64::INFINITY;
        for _ in 0..1500 {
            let outcome = filter.filter(&x)?;
            x += period * outcome.command;
            lowest_h = lowest_h.min(obstacle.value(&x));
        }
        let distance = (x - ds.attractor()).norm();
        println!(
            "start ({:+.3}, {:+.3}) m: V(x0) = {v0:+.4} m, lowest h = {lowest_h:.4} m, final distance {distance:.1e} m",
            start.x, start.y
        );
        assert!(lowest_h > 0.0, "the loop touched the obstacle");
        assert!(distance < 1e-3, "the loop did not reach the attractor");
    }
    Ok(())
}
