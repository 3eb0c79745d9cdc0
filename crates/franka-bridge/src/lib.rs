//! The robot side of dsreach: the control loop on an arm, what reaches it from outside and what
//! it leaves behind.
//!
//! The paper's robot experiment (Sec. "SE(3) LieFlow on the Franka Arm") filters a velocity at
//! 100 Hz around a 5 cm sphere streamed by motion capture. This crate holds that loop and its
//! I/O, around the pure maths of the other crates (`arm`, `safety-qp`, `reach-value`,
//! `ds-models`, `geometry`):
//!
//! - [`backend`]: the [`backend::ArmBackend`] trait (read q, dq and the TCP pose, command joint
//!   velocities, at 1 kHz); [`backend::SimulatedBackend`] on `arm::SimulatedArm`, paced in real
//!   time or run as fast as possible through an injectable [`backend::Clock`]; `FrankaArm`, the
//!   FR3 over FCI v10 through `franka-rs` (cargo feature `fci`).
//! - [`policy`]: the 100 Hz side: a task-space linear DS of the TCP point, its closed-form value
//!   function on the streamed sphere, the default filter (`safety_qp::BarrierFilter`), an
//!   orientation hold (docs/math.md, "Bridge: end-effector twist").
//! - [`control`]: [`control::BridgeLoop`], the 1 kHz loop: obstacle stream and watchdog, the
//!   policy every tenth step, `arm::ArmShaper` on the latest twist times the watchdog's scale,
//!   the backend command, the log; stops by a ramp.
//! - [`config`]: the `dsreach-franka` binary's TOML configuration.
//! - [`stream`]: the obstacle stream, one versioned fixed-size UDP datagram per sphere sample on
//!   127.0.0.1 ([`stream::ObstacleReceiver`], [`stream::ObstacleSender`]), malformed,
//!   duplicated and out-of-order datagrams dropped and counted, never a panic; the
//!   [`stream::ObstacleSource`] trait the loop polls.
//! - [`watchdog`]: how far the loop may trust the last sample (fresh, aging with the radius
//!   inflated by v_max * age, stale with a ramped, latched stop); pure logic, time injected.
//! - [`log`]: MCAP run logs readable in Foxglove, flushed so that `kill -9` loses at most
//!   100 ms; the reader (also for a killed writer's file) and the replay of a recorded obstacle
//!   channel as an [`stream::ObstacleSource`].
//!
//! Boundary: this crate (with `datasets` and `xtask`) does I/O at run time; it holds no safety
//! logic of its own beyond the watchdog's stop and the loop's ramped stop. Units are SI (m, s),
//! frames are the robot base frame. The loop's time comes from its backend (simulated steps or
//! the robot's time stamps); the wall clock is read only to pace the real-time simulation
//! ([`backend::RealTimeClock`]) and to measure computation times.
//!
//! The `fci` feature builds `FrankaArm` on `franka-rs` 0.4 (Apache-2.0, pure Rust, FR3 protocol
//! v10; not `libfranka-rs`, which speaks v5 only). It is checked against `franka-sim` by an
//! opt-in test (`DSREACH_FRANKA_SIM=1`, README).
//!
//! # Examples
//! ```
//! use franka_bridge::stream::{Obstacle, ObstacleReceiver, ObstacleSender, ObstacleSource};
//! use std::time::Duration;
//!
//! let mut receiver = ObstacleReceiver::bind(0)?;
//! let sender = ObstacleSender::connect(receiver.local_addr()?)?;
//! let sphere = Obstacle {
//!     sequence: 1,
//!     source_time_ns: 0,
//!     body: 0,
//!     centre: [0.5, 0.0, 0.3],
//!     radius: 0.05,
//!     valid: true,
//! };
//! sender.send(&sphere)?;
//! let mut got = Vec::new();
//! for _ in 0..1000 {
//!     receiver.poll(Duration::ZERO, &mut |r| got.push(r.obstacle));
//!     if !got.is_empty() {
//!         break;
//!     }
//!     std::thread::sleep(Duration::from_millis(1));
//! }
//! assert_eq!(got, vec![sphere]);
//! # Ok::<(), franka_bridge::stream::StreamError>(())
//! ```

pub mod backend;
pub mod config;
pub mod control;
pub mod log;
pub mod policy;
pub mod stream;
pub mod watchdog;
