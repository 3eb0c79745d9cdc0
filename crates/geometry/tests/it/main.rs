//! Integration tests of the geometry crate: exact distances against independent computations,
//! gradients against finite differences, the modulation geometry against the reference library,
//! the ball bounds of the minimum search, and bad input (`bad_input`: every defect found, and
//! property tests with huge, tiny, NaN and infinite states and constructor inputs).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod bad_input;
mod curvature;
mod modulation;
mod shapes;

use geometry::SafetyFunction;
use nalgebra::SVector;

/// Central-difference gradient of h.
pub fn fd_gradient<const N: usize>(
    h: &impl SafetyFunction<N>,
    x: &SVector<f64, N>,
) -> SVector<f64, N> {
    let step = 1e-6;
    let mut g = SVector::<f64, N>::zeros();
    for i in 0..N {
        let mut e = SVector::<f64, N>::zeros();
        e[i] = step;
        g[i] = (h.value(&(x + e)) - h.value(&(x - e))) / (2.0 * step);
    }
    g
}
