//! Integration tests of the arm crate: kinematics against the FR3 URDF and an independent
//! textbook DH, the Jacobian against finite differences, bad input, the resolution, the shapers
//! and the simulated arm.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod alloc;
mod bad_input;
mod bad_urdf;
mod control_path;
mod kinematics;
mod resolve;
mod shaper;
mod sim;
mod support;
