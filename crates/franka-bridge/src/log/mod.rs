//! Run logs in MCAP, readable in Foxglove, that survive `kill -9`.
//!
//! The loop fills one [`TickRecord`] per control tick and hands it to [`McapLog::log_tick`],
//! which writes one JSON message on each of the tick channels ([`schema::TICK_TOPICS`]: tick
//! timing first, then end-effector pose, obstacle sphere, nominal and filtered twist, V and h,
//! filter status, watchdog), all with the tick's log time. Each accepted obstacle datagram goes
//! to [`McapLog::log_obstacle`] (channel [`schema::TOPIC_OBSTACLE_STREAM`]), which is what
//! [`ObstacleReplay`] feeds back as an obstacle stream.
//!
//! # Durability
//!
//! Messages go into uncompressed chunks (the mcap crate's zstd and lz4 features are off: both
//! build C libraries). After a tick whose time is `flush_period` (default 50 ms, at most
//! [`MAX_FLUSH_PERIOD`]) past the last flush, the chunk is finished and the file flushed to the
//! operating system, so a killed writer (`kill -9`: the kernel keeps what was written) loses at
//! most `flush_period` plus one tick period of ticks. Chunks end only between ticks, and the
//! reader ([`read_log`]) takes a chunk only when it is complete and its CRC matches, so a
//! recovered log never holds half a tick.
//!
//! Log times are `epoch_unix_ns` (given at creation) plus the tick's time since the run's start.
//! Writing allocates only as the mcap writer's chunk indexes grow (amortised); a 1 kHz thread may
//! prefer to hand records to a logging thread.

mod read;
pub mod schema;

pub use read::{read_log, ChannelCount, LogEnd, ObstacleReplay, Recording, MAX_RECORD_BYTES};

use crate::stream::Received;
use crate::watchdog::{SphereEstimate, WatchdogOutput, WatchdogState};
use schema::*;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::Duration;

/// The longest `flush_period` accepted: a killed writer loses at most this (plus a tick).
pub const MAX_FLUSH_PERIOD: Duration = Duration::from_millis(100);

/// A pose in the robot base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Position, m.
    pub position: [f64; 3],
    /// Orientation, unit quaternion (x, y, z, w).
    pub orientation: [f64; 4],
}

/// A twist in the robot base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: [f64; 3],
    /// Angular velocity, rad/s.
    pub angular: [f64; 3],
}

/// The filter's outcome, as logged. Mirrors `safety_qp::FilterStatus` (plus `Failed`, a tick
/// whose filter returned an error), so that this crate does not need the filters to log.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum FilterStatusRecord {
    /// The nominal twist passed unchanged.
    Passthrough,
    /// The nominal twist was corrected.
    Corrected,
    /// Infeasible: the correction of the `kept` highest-priority constraints was applied.
    InfeasiblePriority {
        /// Constraints kept.
        kept: u32,
    },
    /// Infeasible: zero velocity commanded.
    InfeasibleStop,
    /// The filter returned an error (the loop stops).
    Failed,
}

/// What one control tick did: the loop fills it, [`McapLog::log_tick`] writes it, [`read_log`]
/// reads it back equal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickRecord {
    /// The tick's index, from 0.
    pub tick: u64,
    /// The tick's time since the run's start (its log time less the epoch).
    pub time: Duration,
    /// Time since the previous tick (zero for the first).
    pub period: Duration,
    /// The tick's own computation time.
    pub compute: Duration,
    /// The end-effector pose.
    pub end_effector: Pose,
    /// The nominal twist f(x).
    pub nominal_twist: Twist,
    /// The filtered twist (before the watchdog's scale).
    pub filtered_twist: Twist,
    /// The value V(x), m.
    pub value: f64,
    /// The safety function h(x), m.
    pub safety: f64,
    /// The filter's outcome.
    pub filter: FilterStatusRecord,
    /// The watchdog's answer: state, command scale and the sphere in use. A loop with a fixed
    /// obstacle and no stream logs `Fresh`, scale 1 and that sphere at age 0.
    pub watchdog: WatchdogOutput,
}

/// Settings of a log.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct LogSettings {
    /// Log time between chunk flushes; (0, [`MAX_FLUSH_PERIOD`]]. Default 50 ms.
    pub flush_period: Duration,
    /// The frame the poses, twists and spheres are in (Foxglove's frame id). Default `"base"`.
    pub frame_id: String,
}

impl Default for LogSettings {
    fn default() -> Self {
        Self {
            flush_period: Duration::from_millis(50),
            frame_id: "base".into(),
        }
    }
}

impl LogSettings {
    /// These settings with [`LogSettings::flush_period`] set to `flush_period`.
    pub fn with_flush_period(mut self, flush_period: Duration) -> Self {
        self.flush_period = flush_period;
        self
    }
    /// These settings with [`LogSettings::frame_id`] set to `frame_id`.
    pub fn with_frame_id(mut self, frame_id: String) -> Self {
        self.frame_id = frame_id;
        self
    }
}

/// Errors of writing and reading logs.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LogError {
    /// A file operation failed.
    #[error("log file: {0}")]
    Io(#[from] std::io::Error),
    /// The mcap writer or reader failed.
    #[error("mcap: {0}")]
    Mcap(#[from] mcap::McapError),
    /// A message could not be encoded or decoded.
    #[error("log message on {topic}: {source}")]
    Json {
        /// The channel.
        topic: &'static str,
        /// The decoder's error.
        source: serde_json::Error,
    },
    /// `flush_period` outside (0, [`MAX_FLUSH_PERIOD`]].
    #[error("log flush period {period:?} outside (0, {MAX_FLUSH_PERIOD:?}]")]
    BadFlushPeriod {
        /// The period given.
        period: Duration,
    },
    /// The file does not start with the MCAP magic.
    #[error("{path} is not an MCAP file")]
    NotMcap {
        /// The file.
        path: String,
    },
    /// A channel of the log has another schema than this crate writes.
    #[error("log channel {topic} has schema {found:?}, expected {expected}")]
    WrongSchema {
        /// The channel.
        topic: String,
        /// Its schema's name.
        found: Option<String>,
        /// The one this crate writes.
        expected: &'static str,
    },
    /// A logged value this crate cannot have written (a watchdog state without its scale...).
    #[error("log message on {topic} at log time {log_time} ns: {what}")]
    Malformed {
        /// The channel.
        topic: &'static str,
        /// The message's log time, ns.
        log_time: u64,
        /// What is wrong.
        what: &'static str,
    },
}

/// An MCAP log being written (module docs).
pub struct McapLog {
    writer: mcap::Writer<BufWriter<File>>,
    /// Channel ids in [`CHANNELS`] order.
    channels: [u16; CHANNELS.len()],
    settings: LogSettings,
    epoch_unix_ns: u64,
    last_flush: Option<Duration>,
    buffer: Vec<u8>,
    obstacle_sequence: u32,
}

impl std::fmt::Debug for McapLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapLog")
            .field("settings", &self.settings)
            .field("epoch_unix_ns", &self.epoch_unix_ns)
            .finish_non_exhaustive()
    }
}

impl McapLog {
    /// Creates (or replaces) the log at `path`. Log times are `epoch_unix_ns` plus the times
    /// since the run's start that the records carry.
    pub fn create(
        path: &Path,
        settings: LogSettings,
        epoch_unix_ns: u64,
    ) -> Result<Self, LogError> {
        if settings.flush_period.is_zero() || settings.flush_period > MAX_FLUSH_PERIOD {
            return Err(LogError::BadFlushPeriod {
                period: settings.flush_period,
            });
        }
        let file = BufWriter::new(File::create(path)?);
        let mut writer = mcap::WriteOptions::new()
            .compression(None)
            // Chunks end only at our flushes, which fall between ticks.
            .chunk_size(None)
            .profile("")
            .library(concat!("dsreach franka-bridge ", env!("CARGO_PKG_VERSION")))
            .create(file)?;
        let mut channels = [0u16; CHANNELS.len()];
        let mut schemas = BTreeMap::new();
        for (slot, (topic, name, schema)) in channels.iter_mut().zip(CHANNELS) {
            let schema_id = match schemas.get(name) {
                Some(&id) => id,
                None => {
                    let id = writer.add_schema(name, "jsonschema", schema.as_bytes())?;
                    schemas.insert(name, id);
                    id
                }
            };
            *slot = writer.add_channel(schema_id, topic, "json", &BTreeMap::new())?;
        }
        // The schemas and channels reach the disk before the first tick.
        writer.flush()?;
        Ok(Self {
            writer,
            channels,
            settings,
            epoch_unix_ns,
            last_flush: None,
            buffer: Vec::with_capacity(4096),
            obstacle_sequence: 0,
        })
    }

    fn log_time(&self, since_start: Duration) -> u64 {
        let ns = u64::try_from(since_start.as_nanos()).unwrap_or(u64::MAX);
        self.epoch_unix_ns.saturating_add(ns)
    }

    fn write<T: Serialize>(
        &mut self,
        topic_index: usize,
        sequence: u32,
        log_time: u64,
        message: &T,
    ) -> Result<(), LogError> {
        self.buffer.clear();
        serde_json::to_writer(&mut self.buffer, message).map_err(|source| LogError::Json {
            topic: CHANNELS[topic_index].0,
            source,
        })?;
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[topic_index],
            sequence,
            log_time,
            publish_time: log_time,
        };
        self.writer.write_to_known_channel(&header, &self.buffer)?;
        Ok(())
    }

    /// Writes one tick on every tick channel, then finishes the chunk and flushes the file if
    /// `flush_period` has passed since the last flush.
    pub fn log_tick(&mut self, record: &TickRecord) -> Result<(), LogError> {
        let log_time = self.log_time(record.time);
        let timestamp = Time::from_ns(log_time);
        // MCAP's per-message sequence is 32 bits; the tick channel carries the full index.
        let sequence = record.tick as u32;
        let frame_id = std::mem::take(&mut self.settings.frame_id);
        let result = self.write_tick(record, log_time, timestamp, sequence, &frame_id);
        self.settings.frame_id = frame_id;
        result?;
        let due = self
            .last_flush
            .is_none_or(|t| record.time.saturating_sub(t) >= self.settings.flush_period);
        if due {
            self.writer.flush()?;
            self.last_flush = Some(record.time);
        }
        Ok(())
    }

    fn write_tick(
        &mut self,
        r: &TickRecord,
        log_time: u64,
        timestamp: Time,
        sequence: u32,
        frame_id: &str,
    ) -> Result<(), LogError> {
        let ns = |d: Duration| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
        let timing = TickTimingMsg {
            timestamp,
            tick: r.tick,
            time_ns: ns(r.time),
            period_ns: ns(r.period),
            compute_ns: ns(r.compute),
        };
        self.write(0, sequence, log_time, &timing)?;
        let pose = PoseInFrameMsg {
            timestamp,
            frame_id: Cow::Borrowed(frame_id),
            pose: pose_msg(r.end_effector.position, r.end_effector.orientation),
        };
        self.write(1, sequence, log_time, &pose)?;
        let entity;
        let deletion;
        let scene = match &r.watchdog.obstacle {
            Some(sphere) => {
                entity = [scene_entity(sphere, timestamp, frame_id)];
                SceneUpdateOut {
                    deletions: &[],
                    entities: &entity,
                }
            }
            None => {
                deletion = [SceneDeletion {
                    timestamp,
                    kind: 1,
                    id: Cow::Borrowed(""),
                }];
                SceneUpdateOut {
                    deletions: &deletion,
                    entities: &[],
                }
            }
        };
        self.write(2, sequence, log_time, &scene)?;
        for (index, twist) in [(3, &r.nominal_twist), (4, &r.filtered_twist)] {
            let message = TwistMsg {
                timestamp,
                frame_id: Cow::Borrowed(frame_id),
                linear: twist.linear.into(),
                angular: twist.angular.into(),
            };
            self.write(index, sequence, log_time, &message)?;
        }
        let safety = SafetyMsg {
            timestamp,
            value: r.value,
            safety: r.safety,
        };
        self.write(5, sequence, log_time, &safety)?;
        let filter = FilterStatusMsg {
            timestamp,
            status: r.filter,
        };
        self.write(6, sequence, log_time, &filter)?;
        let (state, fresh_frames) = match r.watchdog.state {
            WatchdogState::Fresh => (WatchdogStateName::Fresh, 0),
            WatchdogState::Aging => (WatchdogStateName::Aging, 0),
            WatchdogState::Stale { fresh_frames } => (WatchdogStateName::Stale, fresh_frames),
        };
        let watchdog = WatchdogMsg {
            timestamp,
            state,
            fresh_frames,
            scale: r.watchdog.scale,
            obstacle: r.watchdog.obstacle.map(|o| SphereMsg {
                body: o.body,
                centre: o.centre.into(),
                radius: o.radius,
                inflation: o.inflation,
                age_ns: ns(o.age),
            }),
        };
        self.write(7, sequence, log_time, &watchdog)
    }

    /// Writes one accepted obstacle datagram (at its receive time).
    pub fn log_obstacle(&mut self, received: &Received) -> Result<(), LogError> {
        let log_time = self.log_time(received.received_at);
        let o = &received.obstacle;
        let message = ObstacleMsg {
            timestamp: Time::from_ns(log_time),
            received_ns: u64::try_from(received.received_at.as_nanos()).unwrap_or(u64::MAX),
            sequence: o.sequence,
            source_time_ns: o.source_time_ns,
            body: o.body,
            centre: o.centre.into(),
            radius: o.radius,
            valid: o.valid,
        };
        let sequence = self.obstacle_sequence;
        self.obstacle_sequence = self.obstacle_sequence.wrapping_add(1);
        self.write(8, sequence, log_time, &message)
    }

    /// Finishes the chunk and flushes the file now.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.writer.flush()?;
        Ok(())
    }

    /// Writes the summary and footer and closes the file.
    pub fn finish(mut self) -> Result<(), LogError> {
        self.writer.finish()?;
        let mut file = self.writer.into_inner();
        file.flush()?;
        file.get_ref().sync_all()?;
        Ok(())
    }
}

fn pose_msg(position: [f64; 3], [x, y, z, w]: [f64; 4]) -> PoseMsg {
    PoseMsg {
        position: position.into(),
        orientation: Quaternion { x, y, z, w },
    }
}

fn scene_entity<'a>(
    sphere: &SphereEstimate,
    timestamp: Time,
    frame_id: &'a str,
) -> SceneEntityOut<'a> {
    let diameter = 2.0 * sphere.radius;
    SceneEntityOut {
        timestamp,
        frame_id,
        id: "obstacle",
        lifetime: DurationMsg { sec: 0, nsec: 0 },
        frame_locked: false,
        metadata: &[],
        arrows: &[],
        cubes: &[],
        spheres: [SpherePrimitive {
            pose: pose_msg(sphere.centre, [0.0, 0.0, 0.0, 1.0]),
            size: [diameter; 3].into(),
            color: Color {
                r: 0.9,
                g: 0.2,
                b: 0.1,
                a: 0.5,
            },
        }],
        cylinders: &[],
        lines: &[],
        triangles: &[],
        texts: &[],
        models: &[],
    }
}
