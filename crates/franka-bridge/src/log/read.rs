//! Reading a log back (also one whose writer was killed) and replaying its obstacle stream.

use super::schema::*;
use super::{FilterStatusRecord, LogError, Pose, TickRecord, Twist};
use crate::stream::{Counters, Obstacle, ObstacleSource, Received, SequenceTable};
use crate::watchdog::{SphereEstimate, WatchdogOutput, WatchdogState};
use mcap::sans_io::LinearReaderOptions;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;
use std::time::Duration;

/// The largest record (chunk) the reader takes, bytes: our chunks hold at most
/// [`super::MAX_FLUSH_PERIOD`] of ticks, a few hundred kB; a longer record is refused, and so is
/// the placeholder length of a chunk a killed writer left unfinished.
pub const MAX_RECORD_BYTES: usize = 64 << 20;

/// How many messages a channel of the log holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelCount {
    /// The topic.
    pub topic: String,
    /// Its schema's name.
    pub schema: Option<String>,
    /// Messages read.
    pub messages: u64,
}

/// How reading ended.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LogEnd {
    /// Through the footer: the writer finished the file.
    Complete,
    /// Before the footer: the file ends early (a killed writer) or is damaged there. Everything
    /// before it was read; an unfinished chunk is never read.
    Truncated {
        /// The reader's error at that point.
        error: String,
    },
}

/// A log read back.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    /// Every complete tick, in order.
    pub ticks: Vec<TickRecord>,
    /// Every logged obstacle datagram, in order.
    pub obstacles: Vec<Received>,
    /// Every channel seen, in order of first appearance, with its message count.
    pub channels: Vec<ChannelCount>,
    /// Ticks with a channel missing, repeated or inconsistent (0 for a log this crate wrote,
    /// killed or not).
    pub incomplete_ticks: u64,
    /// How reading ended.
    pub end: LogEnd,
}

impl Recording {
    /// The message count of `topic` (0 if absent).
    pub fn messages(&self, topic: &str) -> u64 {
        self.channels
            .iter()
            .find(|c| c.topic == topic)
            .map_or(0, |c| c.messages)
    }
}

/// A tick being assembled from its channels' messages.
#[derive(Default)]
struct PendingTick {
    log_time: u64,
    broken: bool,
    timing: Option<TickTimingMsg>,
    pose: Option<PoseMsg>,
    scene: Option<SceneUpdateIn>,
    nominal: Option<Twist>,
    filtered: Option<Twist>,
    safety: Option<SafetyMsg>,
    filter: Option<FilterStatusRecord>,
    watchdog: Option<WatchdogOutput>,
}

impl PendingTick {
    fn finish(self) -> Option<TickRecord> {
        if self.broken {
            return None;
        }
        let timing = self.timing?;
        let pose = self.pose?;
        let safety = self.safety?;
        let watchdog = self.watchdog?;
        let scene = self.scene?;
        let scene_agrees = match &watchdog.obstacle {
            Some(o) => {
                scene.deletions.is_empty()
                    && scene.entities.len() == 1
                    && scene.entities[0].spheres.len() == 1
                    && <[f64; 3]>::from(scene.entities[0].spheres[0].pose.position) == o.centre
                    && scene.entities[0].spheres[0].size.x == 2.0 * o.radius
            }
            None => scene.entities.is_empty() && scene.deletions.len() == 1,
        };
        if !scene_agrees {
            return None;
        }
        let q = pose.orientation;
        Some(TickRecord {
            tick: timing.tick,
            time: Duration::from_nanos(timing.time_ns),
            period: Duration::from_nanos(timing.period_ns),
            compute: Duration::from_nanos(timing.compute_ns),
            end_effector: Pose {
                position: pose.position.into(),
                orientation: [q.x, q.y, q.z, q.w],
            },
            nominal_twist: self.nominal?,
            filtered_twist: self.filtered?,
            value: safety.value,
            safety: safety.safety,
            filter: self.filter?,
            watchdog,
        })
    }
}

fn parse<'a, T: serde::Deserialize<'a>>(
    topic: &'static str,
    data: &'a [u8],
) -> Result<T, LogError> {
    serde_json::from_slice(data).map_err(|source| LogError::Json { topic, source })
}

fn twist(m: TwistMsg<'_>) -> Twist {
    Twist {
        linear: m.linear.into(),
        angular: m.angular.into(),
    }
}

fn watchdog_output(m: WatchdogMsg, log_time: u64) -> Result<WatchdogOutput, LogError> {
    if !(0.0..=1.0).contains(&m.scale) {
        return Err(LogError::Malformed {
            topic: TOPIC_WATCHDOG,
            log_time,
            what: "command scale outside [0, 1]",
        });
    }
    Ok(WatchdogOutput {
        state: match m.state {
            WatchdogStateName::Fresh => WatchdogState::Fresh,
            WatchdogStateName::Aging => WatchdogState::Aging,
            WatchdogStateName::Stale => WatchdogState::Stale {
                fresh_frames: m.fresh_frames,
            },
        },
        scale: m.scale,
        obstacle: m.obstacle.map(|o| SphereEstimate {
            body: o.body,
            centre: o.centre.into(),
            radius: o.radius,
            inflation: o.inflation,
            age: Duration::from_nanos(o.age_ns),
        }),
    })
}

/// Reads every channel of the log at `path`, also when the writer was killed and left no
/// footer: the reading stops at the first unfinished or damaged record and says so in
/// [`Recording::end`]. Chunks are read only whole and with a matching CRC.
pub fn read_log(path: &Path) -> Result<Recording, LogError> {
    let mut file = File::open(path)?;
    let mut magic = [0u8; 8];
    let magic_ok = file.read_exact(&mut magic).is_ok() && magic == mcap::MAGIC;
    if !magic_ok {
        return Err(LogError::NotMcap {
            path: path.display().to_string(),
        });
    }
    let options = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        .with_record_length_limit(MAX_RECORD_BYTES)
        .with_prevalidate_chunk_crcs(true);
    let reader = mcap::io::MessageReader::new_with_options(BufReader::new(file), options);

    let mut recording = Recording {
        ticks: Vec::new(),
        obstacles: Vec::new(),
        channels: Vec::new(),
        incomplete_ticks: 0,
        end: LogEnd::Complete,
    };
    let mut pending: Option<PendingTick> = None;
    for message in reader {
        let message = match message {
            Ok(m) => m,
            Err(e) => {
                recording.end = LogEnd::Truncated {
                    error: e.to_string(),
                };
                break;
            }
        };
        let channel = &message.channel;
        let schema = channel.schema.as_ref().map(|s| s.name.clone());
        match recording
            .channels
            .iter_mut()
            .find(|c| c.topic == channel.topic)
        {
            Some(c) => c.messages += 1,
            None => recording.channels.push(ChannelCount {
                topic: channel.topic.clone(),
                schema: schema.clone(),
                messages: 1,
            }),
        }
        let Some(&(topic, expected, _)) = CHANNELS.iter().find(|(t, _, _)| *t == channel.topic)
        else {
            continue; // a channel this crate does not write: counted, not read
        };
        if schema.as_deref() != Some(expected) {
            return Err(LogError::WrongSchema {
                topic: channel.topic.clone(),
                found: schema,
                expected,
            });
        }
        let data: &[u8] = &message.data;
        let log_time = message.log_time;

        if topic == TOPIC_OBSTACLE_STREAM {
            let m: ObstacleMsg = parse(topic, data)?;
            let obstacle = Obstacle {
                sequence: m.sequence,
                source_time_ns: m.source_time_ns,
                body: m.body,
                centre: m.centre.into(),
                radius: m.radius,
                valid: m.valid,
            };
            if obstacle.validate().is_err() {
                return Err(LogError::Malformed {
                    topic,
                    log_time,
                    what: "obstacle centre or radius out of range",
                });
            }
            recording.obstacles.push(Received {
                obstacle,
                received_at: Duration::from_nanos(m.received_ns),
            });
            continue;
        }
        if topic == TOPIC_TICK_TIMING {
            if let Some(done) = pending.take() {
                match done.finish() {
                    Some(tick) => recording.ticks.push(tick),
                    None => recording.incomplete_ticks += 1,
                }
            }
            pending = Some(PendingTick {
                log_time,
                timing: Some(parse(topic, data)?),
                ..PendingTick::default()
            });
            continue;
        }
        let Some(tick) = pending.as_mut() else {
            recording.incomplete_ticks += 1; // a tick message before any tick's timing
            continue;
        };
        if tick.log_time != log_time {
            tick.broken = true;
            continue;
        }
        let repeated = match topic {
            TOPIC_POSE => tick
                .pose
                .replace(parse::<PoseInFrameMsg<'_>>(topic, data)?.pose)
                .is_some(),
            TOPIC_OBSTACLE_SCENE => tick.scene.replace(parse(topic, data)?).is_some(),
            TOPIC_TWIST_NOMINAL => tick.nominal.replace(twist(parse(topic, data)?)).is_some(),
            TOPIC_TWIST_FILTERED => tick.filtered.replace(twist(parse(topic, data)?)).is_some(),
            TOPIC_SAFETY => tick.safety.replace(parse(topic, data)?).is_some(),
            TOPIC_FILTER_STATUS => tick
                .filter
                .replace(parse::<FilterStatusMsg>(topic, data)?.status)
                .is_some(),
            TOPIC_WATCHDOG => tick
                .watchdog
                .replace(watchdog_output(parse(topic, data)?, log_time)?)
                .is_some(),
            _ => false,
        };
        tick.broken |= repeated;
    }
    if let Some(done) = pending.take() {
        match done.finish() {
            Some(tick) => recording.ticks.push(tick),
            None => recording.incomplete_ticks += 1,
        }
    }
    Ok(recording)
}

/// A recorded obstacle channel played back as an obstacle stream: each sample is delivered by
/// the first poll whose `now` reaches its recorded receive time, with that time, through the
/// same per-body ordering rule as the UDP receiver.
#[derive(Clone, Debug)]
pub struct ObstacleReplay {
    samples: Vec<Received>,
    next: usize,
    sequences: SequenceTable,
    counters: Counters,
}

impl ObstacleReplay {
    /// Replays `samples` (sorted by receive time here, stably).
    pub fn new(mut samples: Vec<Received>) -> Self {
        samples.sort_by_key(|s| s.received_at);
        Self {
            samples,
            next: 0,
            sequences: SequenceTable::default(),
            counters: Counters::default(),
        }
    }

    /// Replays a recording's obstacle channel.
    pub fn from_recording(recording: &Recording) -> Self {
        Self::new(recording.obstacles.clone())
    }

    /// Reads the log at `path` and replays its obstacle channel.
    pub fn open(path: &Path) -> Result<Self, LogError> {
        Ok(Self::new(read_log(path)?.obstacles))
    }

    /// Samples not yet delivered.
    pub fn remaining(&self) -> usize {
        self.samples.len() - self.next
    }
}

impl ObstacleSource for ObstacleReplay {
    fn poll(&mut self, now: Duration, accept: &mut dyn FnMut(&Received)) {
        while let Some(sample) = self.samples.get(self.next) {
            if sample.received_at > now {
                break;
            }
            self.next += 1;
            if self
                .sequences
                .admit_counted(&sample.obstacle, &mut self.counters)
            {
                accept(sample);
            }
        }
    }

    fn counters(&self) -> Counters {
        self.counters
    }
}
