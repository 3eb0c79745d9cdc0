//! Integration tests of closed-loop: the integrators against exact flows, the metrics against
//! hand computations, the paper's claims (grazing, head-on, Monte Carlo safety at every RK4
//! stage) and bad input (typed errors or documented outcomes, never a panic or a hang).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod arm_skill;
mod bad_input;
mod claims;
mod monte_carlo;
mod sim;
