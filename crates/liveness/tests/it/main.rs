//! Integration tests of the liveness benchmark: the small version of `cargo xtask liveness`
//! with the targets asserted on its scenes (`targets`), the scene generator's
//! guarantees (`scenes`), the moving-obstacle loop of closed-loop it runs on (`moving`), and
//! bad input (`bad_input`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod bad_input;
mod common;
mod moving;
mod regressions;
mod scenes;
mod targets;
