//! Runs of the default filter that once failed, kept as they are now.

use crate::common::models;
use liveness::{Benchmark, Family, DEFAULT_METHOD};

/// LPV-DS scene 4, start 4 of seed 12 (the xtask's default): nearly parallel h and V rows of a
/// box put the QP's minimiser far away, and the filter commanded 235 m/s against ||f|| = 3 mm/s,
/// leaving the workspace in one step through the box (h = -1.1e-3). With the correction limit
/// (docs/math.md, "One filter over k obstacles") the run reaches the goal without collision.
#[test]
fn a_near_parallel_box_row_does_not_throw_the_state_through_the_box() {
    let bench = Benchmark::new(Family::Lpvds, 200, 12, models()).unwrap();
    let scene = bench.scene(4).unwrap();
    let record = bench.run_start(&scene, 4, &[DEFAULT_METHOD]).unwrap();
    let (_, run) = &record.runs[0];
    assert!(record.value < 0.0, "the start is unsafe: {}", record.value);
    assert!(!run.collided(), "{run:?}");
    assert!(run.reached(), "{run:?}");
}
