//! The robot side of dsreach: what reaches the control loop from outside and what it leaves
//! behind.
//!
//! The paper's robot experiment (Sec. "SE(3) LieFlow on the Franka Arm") filters a velocity at
//! 100 Hz around a 5 cm sphere streamed by motion capture. This crate holds the I/O of that
//! loop, around the pure maths of the other crates:
//!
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
//! logic of its own beyond the watchdog's stop. Units are SI (m, s), frames are the robot base
//! frame. Nothing reads a clock except the binaries: the loop passes its time in.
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

pub mod log;
pub mod stream;
pub mod watchdog;
