//! Integration tests of safety-qp: the exact QP paths against Clarabel, the filters' barrier
//! inequalities and passthrough, modulation against the reference library, allocation counts, and
//! rejection of bad input.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod alloc;
mod barrier;
mod clarabel;
mod control_path;
mod escape;
mod filters;
mod forwarding;
mod last_layer;
mod modulation;
