//! Filter a velocity in a 1 kHz control loop with the default filter (`BarrierFilter`: a CBF on
//! V, h rows and the escape to x* while recovering from V < 0).
//!
//! The nominal spiral runs into the disc from this start (V < 0); the filtered loop reaches the
//! attractor without touching it. Each tick evaluates V and grad V, solves the small QP and
//! returns the command; nothing is allocated in the loop.
//!
//! Run: `cargo run -p safety-qp --example filter_loop`

use ds_models::{DynamicalSystem, SpiralDs, SpiralSettings};
use geometry::{Ball, SafetyFunction};
use nalgebra::Vector2;
use reach_value::{ClosedFormSettings, ClosedFormValue, ValueFunction};
use safety_qp::{BarrierFilter, BarrierSettings, FilterStatus, SafetyFilter};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The paper's spiral (sigma = 0.5 1/s, omega = 2 rad/s, x* = 0) and a disc in its way.
    let ds = SpiralDs::new(SpiralSettings::default())?;
    let obstacle = Ball::new(Vector2::new(0.0, -1.2), 0.4)?;
    let value = ClosedFormValue::new(ds.clone(), obstacle, ClosedFormSettings::default())?;
    let start = Vector2::new(1.5, 0.0);
    let v0 = value.evaluate(&start)?.value;
    println!("V(x0) = {v0:+.3} m: the nominal rollout enters the disc");
    assert!(v0 < 0.0);

    let filter = BarrierFilter::new(vec![value], BarrierSettings::default())?;
    let period = 1e-3; // 1 kHz
    let mut x = start;
    let (mut lowest_h, mut corrected, mut slowest) = (f64::INFINITY, 0, 0.0f64);
    let ticks = 15_000;
    for _ in 0..ticks {
        let started = Instant::now();
        let outcome = filter.filter(&x)?;
        slowest = slowest.max(started.elapsed().as_secs_f64());
        if matches!(outcome.status, FilterStatus::Corrected) {
            corrected += 1;
        }
        // The plant: the command held for one period (explicit Euler at 1 kHz).
        x += period * outcome.command;
        lowest_h = lowest_h.min(obstacle.value(&x));
    }
    let distance = (x - ds.attractor()).norm();
    println!(
        "{ticks} ticks: {corrected} corrected, lowest h = {lowest_h:.4} m, final distance to x* = {distance:.2e} m, slowest tick {:.1} us",
        slowest * 1e6
    );
    assert!(lowest_h > 0.0, "the loop touched the obstacle");
    assert!(distance < 1e-2, "the loop did not reach the attractor");
    assert!(corrected > 0);
    Ok(())
}
