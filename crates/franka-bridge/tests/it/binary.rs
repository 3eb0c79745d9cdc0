//! The `dsreach-franka` binary on the simulated arm: a complete log with every channel, a
//! ramped stop on SIGINT, and a log that survives `kill -9` missing at most the last 100 ms.

use franka_bridge::log::schema::{TICK_TOPICS, TOPIC_OBSTACLE_STREAM};
use franka_bridge::log::{read_log, LogEnd, Recording};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dsreach-franka-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The example configuration with its obstacle, log path and run section replaced.
fn config(dir: &Path, real_time: bool, obstacle: &str, run: &str) -> PathBuf {
    let example = include_str!("../../examples/sim.toml");
    let head = example.split("[obstacle]").next().unwrap();
    let limits = example.split("[limits]").nth(1).unwrap();
    let limits = limits.split("[log]").next().unwrap();
    let text = format!(
        "{}[obstacle]\n{obstacle}\n[limits]{limits}[log]\npath = {:?}\nflush_ms = 50\n{run}\n",
        head.replace("real_time = true", &format!("real_time = {real_time}")),
        dir.join("run.mcap").to_str().unwrap()
    );
    let path = dir.join("config.toml");
    std::fs::write(&path, text).unwrap();
    path
}

const FIXED: &str = "source = \"fixed\"\ncentre = [0.477, 0.15, 0.46]\nradius = 0.05";

/// Every tick channel holds one message per tick, ticks are consecutive, 10 ms apart.
fn assert_ticks_whole(read: &Recording) {
    assert_eq!(read.incomplete_ticks, 0);
    for topic in TICK_TOPICS {
        assert_eq!(read.messages(topic), read.ticks.len() as u64, "{topic}");
    }
    for (i, t) in read.ticks.iter().enumerate() {
        assert_eq!(t.tick, i as u64);
        assert_eq!(t.time, Duration::from_millis(10 * i as u64));
    }
}

#[test]
fn a_run_reads_back_complete_with_every_channel_and_the_replayed_stream() {
    let dir = folder("complete");
    // A recorded obstacle stream (1 kHz for 2 s) to replay.
    let recorded = dir.join("recorded.mcap");
    let status = Command::new(env!("CARGO_BIN_EXE_franka-bridge-synthetic-log"))
        .args([
            "--out",
            recorded.to_str().unwrap(),
            "--rate",
            "1000",
            "--ticks",
            "2000",
        ])
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    let obstacle = format!(
        "source = \"replay\"\nfile = {:?}",
        recorded.to_str().unwrap()
    );
    let path = config(&dir, false, &obstacle, "[run]\nduration_s = 1.5");
    let out = Command::new(env!("CARGO_BIN_EXE_dsreach-franka"))
        .args(["--config", path.to_str().unwrap()])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("stopped: requested"), "{stdout}");
    // A status line about once a second of loop time.
    assert!(
        stdout
            .lines()
            .any(|l| l.contains("p99") && l.contains("watchdog")),
        "{stdout}"
    );
    let read = read_log(&dir.join("run.mcap")).unwrap();
    assert_eq!(read.end, LogEnd::Complete);
    assert_ticks_whole(&read);
    // 1.5 s at 100 Hz, then the ramped stop (a fraction of a second).
    assert!(
        (151..=200).contains(&read.ticks.len()),
        "{} ticks",
        read.ticks.len()
    );
    let last = read.ticks.last().unwrap().time;
    // Every replayed sample up to the last step was received and logged, in order.
    let source = read_log(&recorded).unwrap();
    let due = source
        .obstacles
        .iter()
        .filter(|r| r.received_at <= last)
        .count() as u64;
    let logged = read.messages(TOPIC_OBSTACLE_STREAM);
    assert!(
        logged >= due && logged <= due + 10,
        "{logged} logged, {due} due"
    );
    for pair in read.obstacles.windows(2) {
        assert!(pair[0].obstacle.sequence < pair[1].obstacle.sequence);
    }
    // After the watchdog released the arm (5 fresh frames), it was fresh throughout.
    assert!(read.ticks[5..]
        .iter()
        .all(|t| t.watchdog.scale > 0.0 || t.time < Duration::from_millis(300)));
    std::fs::remove_dir_all(dir).unwrap();
}

fn spawn(path: &Path) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_dsreach-franka"))
        .args(["--config", path.to_str().unwrap(), "--print-ticks"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// `tick <index> <time_ns>` lines of the child until `count` of them (then the rest after it
/// dies, with `rest`).
fn ticks_from(line: &str) -> Option<(u64, u64)> {
    let mut f = line.split(' ');
    (f.next()? == "tick").then_some(())?;
    Some((f.next()?.parse().ok()?, f.next()?.parse().ok()?))
}

#[test]
fn sigint_stops_the_arm_with_a_ramp_and_finishes_the_log() {
    let dir = folder("sigint");
    let path = config(&dir, true, FIXED, "");
    let mut child = spawn(&path);
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    // Run for a second (100 logged ticks), moving.
    let mut seen = 0;
    while seen < 100 {
        if ticks_from(&lines.next().unwrap().unwrap()).is_some() {
            seen += 1;
        }
    }
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let rest: Vec<String> = lines.map(|l| l.unwrap()).collect();
    let exit = child.wait().unwrap();
    assert!(exit.success(), "{rest:?}");
    assert!(
        rest.iter().any(|l| l.contains("stopped: requested")),
        "{rest:?}"
    );
    let read = read_log(&dir.join("run.mcap")).unwrap();
    assert_eq!(read.end, LogEnd::Complete);
    assert_ticks_whole(&read);
    let n = read.ticks.len();
    let speed = |a: usize, b: usize| {
        let (p, q) = (
            read.ticks[a].end_effector.position,
            read.ticks[b].end_effector.position,
        );
        let d: f64 = (0..3).map(|i| (p[i] - q[i]).powi(2)).sum::<f64>().sqrt();
        d / (read.ticks[b].time - read.ticks[a].time).as_secs_f64()
    };
    // Moving at the signal, at rest at the end, and the stop took well under a second.
    assert!(speed(90, 99) > 0.02, "{}", speed(90, 99));
    assert!(speed(n - 2, n - 1) < 1e-3, "{}", speed(n - 2, n - 1));
    assert!(n < 100 + 100, "{n} ticks");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn after_kill_9_the_log_reads_back_missing_at_most_100_ms() {
    let dir = folder("kill");
    let path = config(&dir, true, FIXED, "");
    for (run, kill_after) in [(0, 37usize), (1, 73)] {
        let mut child = spawn(&path);
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let mut reported = Vec::new();
        while reported.len() < kill_after {
            if let Some(t) = ticks_from(&lines.next().unwrap().unwrap()) {
                reported.push(t);
            }
        }
        // Somewhere inside a tick period: SIGKILL, no destructor, no footer.
        std::thread::sleep(Duration::from_millis(2 + 3 * run as u64));
        child.kill().unwrap();
        child.wait().unwrap();
        reported.extend(lines.map_while(|l| l.ok()).filter_map(|l| ticks_from(&l)));
        let (_, killed_at) = *reported.last().unwrap();
        let read = read_log(&dir.join("run.mcap")).unwrap();
        assert!(
            matches!(read.end, LogEnd::Truncated { .. }),
            "{:?}",
            read.end
        );
        assert_ticks_whole(&read);
        let last = read.ticks.last().unwrap().time;
        let lost = Duration::from_nanos(killed_at).saturating_sub(last);
        eprintln!(
            "run {run}: killed after {killed_at} ns, the log ends at {last:?}: lost {lost:?}"
        );
        assert!(lost <= Duration::from_millis(100), "lost {lost:?}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}
