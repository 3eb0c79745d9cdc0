//! Integration tests of franka-bridge: the obstacle stream over loopback UDP, the watchdog, and
//! the MCAP logs (also after `kill -9` of the writer).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod log;
mod stream;
mod watchdog;
