//! MCAP logs: every channel read back, killed writers, replay.

use franka_bridge::log::schema::{TICK_TOPICS, TOPIC_OBSTACLE_STREAM};
use franka_bridge::log::{
    read_log, FilterStatusRecord, LogEnd, LogError, LogSettings, McapLog, ObstacleReplay, Pose,
    Recording, TickRecord, Twist,
};
use franka_bridge::stream::{Obstacle, ObstacleSource, Received};
use franka_bridge::watchdog::{SphereEstimate, WatchdogOutput, WatchdogState};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

const TICK: Duration = Duration::from_millis(10);
const EPOCH_NS: u64 = 1_700_000_000_123_456_789;

/// A fresh folder for this test's files.
fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("franka-bridge-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn vector(rng: &mut SmallRng, scale: f64) -> [f64; 3] {
    [0; 3].map(|_| scale * rng.random_range(-1.0..1.0))
}

/// A tick with every field varied (all filter statuses and watchdog states appear).
fn record(k: u64, rng: &mut SmallRng) -> TickRecord {
    let filter = match k % 5 {
        0 => FilterStatusRecord::Passthrough,
        1 => FilterStatusRecord::Corrected,
        2 => FilterStatusRecord::InfeasiblePriority {
            kept: (k % 3) as u32,
        },
        3 => FilterStatusRecord::InfeasibleStop,
        _ => FilterStatusRecord::Failed,
    };
    let state = match k % 3 {
        0 => WatchdogState::Fresh,
        1 => WatchdogState::Aging,
        _ => WatchdogState::Stale {
            fresh_frames: (k % 4) as u32,
        },
    };
    let obstacle = (!k.is_multiple_of(7)).then(|| SphereEstimate {
        body: (k % 2) as u32,
        centre: vector(rng, 1.0),
        radius: 0.05 + rng.random_range(0.0..0.1),
        inflation: rng.random_range(0.0..0.1),
        age: Duration::from_micros(rng.random_range(0..200_000)),
    });
    let q: [f64; 4] = [0; 4].map(|_| rng.random_range(-1.0..1.0));
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    TickRecord {
        tick: k,
        time: TICK * k as u32 + Duration::from_nanos(rng.random_range(0..1000)),
        period: TICK,
        compute: Duration::from_nanos(rng.random_range(10_000..900_000)),
        end_effector: Pose {
            position: vector(rng, 0.8),
            orientation: q.map(|v| v / norm),
        },
        nominal_twist: Twist {
            linear: vector(rng, 0.3),
            angular: vector(rng, 1.0),
        },
        filtered_twist: Twist {
            linear: vector(rng, 0.3),
            angular: vector(rng, 1.0),
        },
        value: rng.random_range(-0.2..0.5),
        safety: rng.random_range(-0.1..0.5),
        filter,
        watchdog: WatchdogOutput {
            state,
            scale: rng.random_range(0.0..=1.0),
            obstacle,
        },
    }
}

fn datagram(k: u64, rng: &mut SmallRng) -> Received {
    Received {
        obstacle: Obstacle {
            sequence: 1000 + k,
            source_time_ns: rng.random(),
            body: (k % 3) as u32,
            centre: vector(rng, 1.0),
            radius: rng.random_range(0.0..0.2),
            valid: !k.is_multiple_of(5),
        },
        received_at: TICK * k as u32 + Duration::from_micros(rng.random_range(0..10_000)),
    }
}

/// Writes `n` ticks with two obstacle datagrams before each, returning what was written.
fn write_run(
    path: &Path,
    n: u64,
    finish: bool,
    mut after_tick: impl FnMut(u64),
) -> (Vec<TickRecord>, Vec<Received>) {
    let mut rng = SmallRng::seed_from_u64(n);
    let mut log = McapLog::create(path, LogSettings::default(), EPOCH_NS).unwrap();
    let (mut ticks, mut obstacles) = (Vec::new(), Vec::new());
    for k in 0..n {
        for j in 0..2 {
            let d = datagram(2 * k + j, &mut rng);
            log.log_obstacle(&d).unwrap();
            obstacles.push(d);
        }
        let r = record(k, &mut rng);
        log.log_tick(&r).unwrap();
        ticks.push(r);
        after_tick(k);
    }
    if finish {
        log.finish().unwrap();
    }
    (ticks, obstacles)
}

fn assert_prefix(read: &Recording, ticks: &[TickRecord], obstacles: &[Received]) {
    assert_eq!(read.incomplete_ticks, 0);
    assert!(read.ticks.len() <= ticks.len());
    assert_eq!(read.ticks[..], ticks[..read.ticks.len()]);
    assert_eq!(read.obstacles[..], obstacles[..read.obstacles.len()]);
}

#[test]
fn a_finished_log_reads_back_every_channel_complete_and_equal() {
    let dir = folder("complete");
    let path = dir.join("run.mcap");
    let (ticks, obstacles) = write_run(&path, 300, true, |_| {});
    let read = read_log(&path).unwrap();
    assert_eq!(read.end, LogEnd::Complete);
    assert_eq!(read.incomplete_ticks, 0);
    assert_eq!(read.ticks, ticks);
    assert_eq!(read.obstacles, obstacles);
    for topic in TICK_TOPICS {
        assert_eq!(read.messages(topic), 300, "{topic}");
    }
    assert_eq!(read.messages(TOPIC_OBSTACLE_STREAM), 600);
    assert_eq!(read.channels.len(), TICK_TOPICS.len() + 1);
    let schemas: Vec<&str> = read
        .channels
        .iter()
        .filter_map(|c| c.schema.as_deref())
        .collect();
    assert!(schemas.contains(&"foxglove.PoseInFrame"));
    assert!(schemas.contains(&"foxglove.SceneUpdate"));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_log_cut_anywhere_reads_back_a_whole_prefix() {
    let dir = folder("cut");
    let path = dir.join("run.mcap");
    let (ticks, obstacles) = write_run(&path, 200, true, |_| {});
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.join("cut.mcap");
    let mut rng = SmallRng::seed_from_u64(99);
    let mut lengths: Vec<usize> = (0..60).map(|_| rng.random_range(8..bytes.len())).collect();
    lengths.extend([8, 9, 100, bytes.len() - 1]);
    let mut longest = 0;
    for len in lengths {
        std::fs::write(&cut, &bytes[..len]).unwrap();
        let read = read_log(&cut).unwrap();
        assert!(matches!(read.end, LogEnd::Truncated { .. }), "cut at {len}");
        assert_prefix(&read, &ticks, &obstacles);
        longest = longest.max(read.ticks.len());
    }
    // The cut just before the end magic keeps every tick.
    assert_eq!(longest, ticks.len());
    // Shorter than the magic, or not MCAP at all: a typed error.
    std::fs::write(&cut, &bytes[..5]).unwrap();
    assert!(matches!(read_log(&cut), Err(LogError::NotMcap { .. })));
    std::fs::write(&cut, b"definitely not an mcap file").unwrap();
    assert!(matches!(read_log(&cut), Err(LogError::NotMcap { .. })));
    // The magic followed by noise: nothing read, no panic.
    let mut noise = bytes[..8].to_vec();
    noise.extend((0..5000).map(|_| rng.random::<u8>()));
    std::fs::write(&cut, &noise).unwrap();
    let read = read_log(&cut).unwrap();
    assert!(read.ticks.is_empty() && matches!(read.end, LogEnd::Truncated { .. }));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn what_is_on_disk_while_writing_lags_by_at_most_the_flush_period() {
    let dir = folder("lag");
    let path = dir.join("run.mcap");
    let copy = dir.join("copy.mcap");
    let mut worst = Duration::ZERO;
    let (ticks, _) = write_run(&path, 120, false, |k| {
        // What a kill after this tick would leave: the bytes the OS has now.
        std::fs::copy(&path, &copy).unwrap();
        let read = read_log(&copy).unwrap();
        let written = TICK * k as u32;
        let on_disk = read.ticks.last().map_or(Duration::ZERO, |t| t.time);
        worst = worst.max(written.saturating_sub(on_disk));
    });
    assert_eq!(ticks.len(), 120);
    // Flushed every 50 ms of log time: at most 50 ms plus a tick behind.
    assert!(
        worst <= LogSettings::default().flush_period + TICK + TICK / 10,
        "{worst:?}"
    );
    assert!(worst >= LogSettings::default().flush_period - TICK);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_writer_killed_with_sigkill_leaves_a_log_missing_at_most_100_ms() {
    let dir = folder("kill");
    for (run, kill_after) in [(0, 23usize), (1, 41), (2, 67)] {
        let path = dir.join(format!("killed-{run}.mcap"));
        let mut child = Command::new(env!("CARGO_BIN_EXE_franka-bridge-synthetic-log"))
            .args([
                "--out",
                path.to_str().unwrap(),
                "--rate",
                "100",
                "--ticks",
                "0",
            ])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        // `tick <index> <time_ns>` for every tick the child logged (the pipe keeps the lines
        // written before it died).
        let mut reported = Vec::new();
        let mut take = |line: String| {
            let fields: Vec<&str> = line.split(' ').collect();
            assert_eq!(fields[0], "tick", "{line}");
            reported.push((
                fields[1].parse::<u64>().unwrap(),
                fields[2].parse::<u64>().unwrap(),
            ));
        };
        for _ in 0..kill_after {
            take(lines.next().unwrap().unwrap());
        }
        // At some point inside a tick period, SIGKILL, as `kill -9`: no destructor, no footer.
        std::thread::sleep(Duration::from_millis(1 + 3 * run as u64));
        child.kill().unwrap();
        child.wait().unwrap();
        for line in lines {
            take(line.unwrap());
        }
        let (last_index, killed_at) = *reported.last().unwrap();
        assert!(last_index >= kill_after as u64 - 1);
        let read = read_log(&path).unwrap();
        assert!(
            matches!(read.end, LogEnd::Truncated { .. }),
            "{:?}",
            read.end
        );
        assert_eq!(read.incomplete_ticks, 0);
        assert!(
            read.ticks.len() >= kill_after - 11,
            "{} ticks",
            read.ticks.len()
        );
        for (i, t) in read.ticks.iter().enumerate() {
            assert_eq!(t.tick, i as u64);
        }
        for topic in TICK_TOPICS {
            assert_eq!(read.messages(topic), read.ticks.len() as u64, "{topic}");
        }
        let last_logged = read.ticks.last().unwrap().time;
        let lost = Duration::from_nanos(killed_at).saturating_sub(last_logged);
        eprintln!(
            "run {run}: killed after tick {last_index} at {killed_at} ns, the log ends at tick {} \
             ({last_logged:?}): lost {lost:?}",
            read.ticks.len() - 1
        );
        assert!(read.ticks.len() as u64 <= last_index + 1);
        assert!(
            lost <= Duration::from_millis(100),
            "run {run}: lost {lost:?} of ticks (last logged {last_logged:?})"
        );
        // The recovered obstacle channel replays.
        let replay = ObstacleReplay::from_recording(&read);
        assert_eq!(replay.remaining(), read.obstacles.len());
        assert!(read.obstacles.len() >= read.ticks.len());
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_replay_feeds_the_recorded_obstacles_back_at_their_times() {
    let dir = folder("replay");
    let path = dir.join("run.mcap");
    let (_, obstacles) = write_run(&path, 100, true, |_| {});
    let mut replay = ObstacleReplay::open(&path).unwrap();
    let mut got = Vec::new();
    let mut now = Duration::ZERO;
    while replay.remaining() > 0 {
        let before = got.len();
        replay.poll(now, &mut |r| got.push((now, *r)));
        for (polled, r) in &got[before..] {
            assert!(r.received_at <= *polled);
            assert!(*polled - r.received_at < TICK, "delivered late");
        }
        now += TICK;
    }
    let replayed: Vec<Received> = got.iter().map(|(_, r)| *r).collect();
    assert_eq!(replayed, obstacles);
    assert_eq!(replay.counters().accepted, obstacles.len() as u64);
    assert_eq!(replay.counters().dropped(), 0);
    // The same rule as the receiver: a repeated sample is dropped and counted.
    let mut twice = ObstacleReplay::new(vec![obstacles[0], obstacles[0], obstacles[3]]);
    let mut n = 0;
    twice.poll(Duration::from_secs(100), &mut |_| n += 1);
    assert_eq!(n, 2);
    assert_eq!(twice.counters().duplicate, 1);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_flush_period_beyond_100_ms_is_refused() {
    let dir = folder("settings");
    for period in [Duration::ZERO, Duration::from_millis(101)] {
        let settings = LogSettings::default().with_flush_period(period);
        assert!(matches!(
            McapLog::create(&dir.join("x.mcap"), settings, 0),
            Err(LogError::BadFlushPeriod { .. })
        ));
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// Copies a log message by message through the mcap crate, letting `keep` drop messages, and
/// `schema_name` rename schemas.
fn rewrite(
    from: &Path,
    to: &Path,
    mut keep: impl FnMut(&mcap::Message<'_>) -> bool,
    schema_name: impl Fn(&str) -> String,
) {
    let bytes = std::fs::read(from).unwrap();
    let mut out = mcap::WriteOptions::new()
        .compression(None)
        .create(std::io::BufWriter::new(std::fs::File::create(to).unwrap()))
        .unwrap();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let mut message = message.unwrap();
        if !keep(&message) {
            continue;
        }
        let mut channel = (*message.channel).clone();
        if let Some(schema) = &channel.schema {
            let mut renamed = (**schema).clone();
            renamed.name = schema_name(&schema.name);
            channel.schema = Some(std::sync::Arc::new(renamed));
        }
        message.channel = std::sync::Arc::new(channel);
        out.write(&message).unwrap();
    }
    out.finish().unwrap();
}

#[test]
fn a_tick_missing_a_channel_is_counted_and_a_foreign_schema_refused() {
    let dir = folder("missing");
    let path = dir.join("run.mcap");
    let (ticks, _) = write_run(&path, 20, true, |_| {});
    let holed = dir.join("holed.mcap");
    let tick_5 = EPOCH_NS + u64::try_from(ticks[5].time.as_nanos()).unwrap();
    rewrite(
        &path,
        &holed,
        |m| !(m.channel.topic == "/safety" && m.log_time == tick_5),
        |name| name.to_string(),
    );
    let read = read_log(&holed).unwrap();
    assert_eq!(read.end, LogEnd::Complete);
    assert_eq!(read.incomplete_ticks, 1);
    let mut expected = ticks.clone();
    expected.remove(5);
    assert_eq!(read.ticks, expected);

    let foreign = dir.join("foreign.mcap");
    rewrite(
        &path,
        &foreign,
        |_| true,
        |name| name.replace("foxglove.PoseInFrame", "geometry_msgs/PoseStamped"),
    );
    assert!(matches!(
        read_log(&foreign),
        Err(LogError::WrongSchema { found: Some(f), .. }) if f == "geometry_msgs/PoseStamped"
    ));
    std::fs::remove_dir_all(dir).unwrap();
}
