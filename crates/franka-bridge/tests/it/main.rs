//! Integration tests of franka-bridge: the obstacle stream over loopback UDP, the watchdog, the
//! MCAP logs (also after `kill -9` of the writer), the closed loop on the simulated arm, the
//! `dsreach-franka` binary, and the opt-in run against franka-sim.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod binary;
mod closed_loop;
mod franka_sim;
mod log;
mod stream;
mod watchdog;
