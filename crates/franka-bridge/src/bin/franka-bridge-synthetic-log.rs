//! Writes the MCAP log of a synthetic run in real time: an end-effector circling a static
//! sphere, a simulated obstacle stream through the watchdog. For checking a Foxglove layout, and
//! the writer that the `kill -9` test kills.
//!
//! ```text
//! franka-bridge-synthetic-log --out run.mcap [--rate 100] [--ticks 500] [--flush-ms 50]
//! ```
//!
//! `--ticks 0` runs until killed. After each tick is logged it prints `tick <index> <time_ns>`
//! (time since the run's start) on stdout, so that a parent knows how far it got.

use franka_bridge::log::{FilterStatusRecord, LogSettings, McapLog, Pose, TickRecord, Twist};
use franka_bridge::stream::{Obstacle, Received};
use franka_bridge::watchdog::{Watchdog, WatchdogSettings};
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

struct Options {
    out: PathBuf,
    rate: f64,
    ticks: u64,
    flush: Duration,
}

fn parse(args: &[String]) -> Result<Options, String> {
    let mut out = None;
    let mut rate = 100.0;
    let mut ticks = 500;
    let mut flush = Duration::from_millis(50);
    let mut it = args.iter();
    while let Some(flag) = it.next() {
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        let bad = || format!("{flag}: bad value {value:?}");
        match flag.as_str() {
            "--out" => out = Some(PathBuf::from(value)),
            "--rate" => rate = value.parse::<f64>().map_err(|_| bad())?,
            "--ticks" => ticks = value.parse::<u64>().map_err(|_| bad())?,
            "--flush-ms" => flush = Duration::from_millis(value.parse().map_err(|_| bad())?),
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    if !(rate.is_finite() && rate > 0.0 && rate <= 10_000.0) {
        return Err(format!("--rate {rate} outside (0, 10000] Hz"));
    }
    Ok(Options {
        out: out.ok_or("--out is required")?,
        rate,
        ticks,
        flush,
    })
}

fn run(o: &Options) -> Result<(), String> {
    let epoch = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_err(|e| e.to_string())?;
    let settings = LogSettings::default().with_flush_period(o.flush);
    let epoch_ns = u64::try_from(epoch.as_nanos()).unwrap_or(u64::MAX);
    let mut log = McapLog::create(&o.out, settings, epoch_ns).map_err(|e| e.to_string())?;
    let mut watchdog = Watchdog::new(WatchdogSettings::default()).map_err(|e| e.to_string())?;
    let period = Duration::from_secs_f64(1.0 / o.rate);
    let start = Instant::now();
    let mut previous = Duration::ZERO;
    let stdout = std::io::stdout();
    for tick in 0u64.. {
        if o.ticks != 0 && tick == o.ticks {
            break;
        }
        if let Some(wait) = period.mul_f64(tick as f64).checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        let now = start.elapsed();
        let t = now.as_secs_f64();
        let sample = Received {
            obstacle: Obstacle {
                sequence: tick,
                source_time_ns: u64::try_from(now.as_nanos()).unwrap_or(u64::MAX),
                body: 0,
                centre: [0.5, 0.0, 0.3],
                radius: 0.05,
                valid: true,
            },
            received_at: now,
        };
        watchdog.observe(&sample);
        log.log_obstacle(&sample).map_err(|e| e.to_string())?;
        let output = watchdog.update(now);
        let position = [0.5 + 0.2 * t.cos(), 0.2 * t.sin(), 0.3];
        let distance = ((position[0] - 0.5).powi(2) + position[1].powi(2)).sqrt() - 0.05;
        let nominal = Twist {
            linear: [-0.2 * t.sin(), 0.2 * t.cos(), 0.0],
            angular: [0.0; 3],
        };
        let record = TickRecord {
            tick,
            time: now,
            period: now - previous,
            compute: start.elapsed().saturating_sub(now),
            end_effector: Pose {
                position,
                orientation: [1.0, 0.0, 0.0, 0.0],
            },
            nominal_twist: nominal,
            filtered_twist: Twist {
                linear: nominal.linear.map(|v| v * output.scale),
                angular: [0.0; 3],
            },
            value: distance - 0.01,
            safety: distance,
            filter: FilterStatusRecord::Passthrough,
            watchdog: output,
        };
        previous = now;
        log.log_tick(&record).map_err(|e| e.to_string())?;
        writeln!(stdout.lock(), "tick {tick} {}", now.as_nanos()).map_err(|e| e.to_string())?;
    }
    log.finish().map_err(|e| e.to_string())?;
    writeln!(stdout.lock(), "finished").map_err(|e| e.to_string())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Err(e) = parse(&args).and_then(|o| run(&o)) {
        eprintln!("franka-bridge-synthetic-log: {e}");
        std::process::exit(1);
    }
}
