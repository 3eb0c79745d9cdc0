//! Integration tests of closed-loop: the integrators against exact flows, the metrics against
//! hand computations, and the paper's claims (grazing, head-on, Monte Carlo safety).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod claims;
mod monte_carlo;
mod sim;
