//! Integration tests of reach-value: V against independent computations, grad V against finite
//! differences, Proposition 1 by Monte Carlo, monotonicity along the nominal flow, the head-on
//! tie-break, the softmin bound, moved obstacles and predicted obstacle motion, and rejection of
//! bad input.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod bad_input;
mod common;
mod gradient;
mod invariance;
mod latent;
mod moving;
mod neural;
mod predicted;
mod se3;
mod se3_scene;
mod settings;
mod shared;
mod soundness;
mod value;
