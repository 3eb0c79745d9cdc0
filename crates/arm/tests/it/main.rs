//! Integration tests of the arm crate: kinematics against the FR3 URDF and an independent
//! textbook DH, the Jacobian against finite differences, bad input, the resolution, the shapers
//! and the simulated arm.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod bad_urdf;
mod kinematics;
mod support;
