//! Sends a sphere on the obstacle stream (franka_bridge::stream), static or moving, to a
//! receiver on 127.0.0.1: for tests, and as the template of a motion-capture bridge.
//!
//! ```text
//! cargo run -p franka-bridge --example obstacle_sender -- --port 47000 \
//!     [--body 0] [--rate 200] [--centre 0.5,0,0.3] [--radius 0.05] \
//!     [--motion static|circle|line] [--amplitude 0.1] [--period 4] \
//!     [--axis 0,1,0] [--duration 10] [--first-sequence N] [--invalid]
//! ```
//!
//! `circle` moves the centre on a circle of radius `amplitude` (m) in the base frame's x-y
//! plane, `line` back and forth along `axis` by +-`amplitude` (m), both with `period` (s).
//! Sequence numbers start at `--first-sequence`, by default the microseconds since the UNIX
//! epoch, so that a restarted sender keeps increasing. `--duration 0` sends until killed.

use franka_bridge::stream::{Obstacle, ObstacleSender};
use std::net::{Ipv4Addr, SocketAddr};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

#[derive(Clone, Copy, Debug, PartialEq)]
enum Motion {
    Static,
    Circle,
    Line,
}

#[derive(Debug)]
struct Options {
    port: u16,
    body: u32,
    rate: f64,
    centre: [f64; 3],
    radius: f64,
    motion: Motion,
    amplitude: f64,
    period: f64,
    axis: [f64; 3],
    duration: f64,
    first_sequence: Option<u64>,
    valid: bool,
}

fn vector(flag: &str, text: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = text.split(',').collect();
    let [x, y, z] = parts.as_slice() else {
        return Err(format!("{flag} wants x,y,z, got {text:?}"));
    };
    let n = |s: &str| number(flag, s);
    Ok([n(x)?, n(y)?, n(z)?])
}

fn number(flag: &str, text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("{flag} wants a finite number, got {text:?}")),
    }
}

fn parse(args: &[String]) -> Result<Options, String> {
    let mut o = Options {
        port: 0,
        body: 0,
        rate: 200.0,
        centre: [0.5, 0.0, 0.3],
        radius: 0.05,
        motion: Motion::Static,
        amplitude: 0.1,
        period: 4.0,
        axis: [0.0, 1.0, 0.0],
        duration: 10.0,
        first_sequence: None,
        valid: true,
    };
    let mut it = args.iter();
    while let Some(flag) = it.next() {
        if flag == "--invalid" {
            o.valid = false;
            continue;
        }
        let value = it
            .next()
            .ok_or_else(|| format!("{flag} needs a value"))?
            .as_str();
        let integer = |v: &str| {
            v.parse::<u64>()
                .map_err(|_| format!("{flag} wants a whole number, got {v:?}"))
        };
        match flag.as_str() {
            "--port" => {
                o.port = u16::try_from(integer(value)?)
                    .map_err(|_| format!("--port {value} is not a port"))?
            }
            "--body" => {
                o.body = u32::try_from(integer(value)?)
                    .map_err(|_| format!("--body {value} is too large"))?
            }
            "--rate" => o.rate = number(flag, value)?,
            "--centre" => o.centre = vector(flag, value)?,
            "--radius" => o.radius = number(flag, value)?,
            "--motion" => {
                o.motion = match value {
                    "static" => Motion::Static,
                    "circle" => Motion::Circle,
                    "line" => Motion::Line,
                    _ => return Err(format!("--motion is static, circle or line, not {value:?}")),
                }
            }
            "--amplitude" => o.amplitude = number(flag, value)?,
            "--period" => o.period = number(flag, value)?,
            "--axis" => o.axis = vector(flag, value)?,
            "--duration" => o.duration = number(flag, value)?,
            "--first-sequence" => o.first_sequence = Some(integer(value)?),
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    if o.port == 0 {
        return Err("--port is required (the receiver's port on 127.0.0.1)".into());
    }
    if !(o.rate > 0.0 && o.rate <= 10_000.0) {
        return Err(format!("--rate {} outside (0, 10000] Hz", o.rate));
    }
    if o.period <= 0.0 {
        return Err(format!("--period {} must be positive", o.period));
    }
    if o.duration < 0.0 {
        return Err(format!("--duration {} must not be negative", o.duration));
    }
    let norm = o.axis.iter().map(|a| a * a).sum::<f64>().sqrt();
    if norm == 0.0 {
        return Err("--axis must not be zero".into());
    }
    o.axis = o.axis.map(|a| a / norm);
    Ok(o)
}

/// The centre at time `t` (s).
fn centre(o: &Options, t: f64) -> [f64; 3] {
    let phase = std::f64::consts::TAU * t / o.period;
    let [x, y, z] = o.centre;
    match o.motion {
        Motion::Static => o.centre,
        Motion::Circle => [
            x + o.amplitude * phase.cos(),
            y + o.amplitude * phase.sin(),
            z,
        ],
        Motion::Line => {
            let s = o.amplitude * phase.sin();
            [x + s * o.axis[0], y + s * o.axis[1], z + s * o.axis[2]]
        }
    }
}

fn run(o: &Options) -> Result<u64, String> {
    let target = SocketAddr::from((Ipv4Addr::LOCALHOST, o.port));
    let sender = ObstacleSender::connect(target).map_err(|e| e.to_string())?;
    let unix_now = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_err(|e| e.to_string())?;
    let mut sequence = o
        .first_sequence
        .unwrap_or(u64::try_from(unix_now.as_micros()).unwrap_or(u64::MAX));
    let start = Instant::now();
    let period = Duration::from_secs_f64(1.0 / o.rate);
    let mut sent = 0u64;
    for k in 1u64.. {
        let t = start.elapsed();
        if o.duration > 0.0 && t.as_secs_f64() >= o.duration {
            return Ok(sent);
        }
        let sample = Obstacle {
            sequence,
            source_time_ns: u64::try_from((unix_now + t).as_nanos()).unwrap_or(u64::MAX),
            body: o.body,
            centre: centre(o, t.as_secs_f64()),
            radius: o.radius,
            valid: o.valid,
        };
        // A receiver that is not up yet is not an error for a stream: keep sending.
        match sender.send(&sample) {
            Ok(()) => sent += 1,
            Err(franka_bridge::stream::StreamError::Socket(_)) => {}
            Err(e) => return Err(e.to_string()),
        }
        sequence = sequence.saturating_add(1);
        if let Some(wait) = period.mul_f64(k as f64).checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
    }
    Ok(sent)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = parse(&args).and_then(|o| run(&o));
    match result {
        Ok(sent) => println!("sent {sent} obstacle datagrams"),
        Err(e) => {
            eprintln!("obstacle_sender: {e}");
            std::process::exit(1);
        }
    }
}
