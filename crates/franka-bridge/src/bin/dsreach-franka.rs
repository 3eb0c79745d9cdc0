//! Runs the filtered task-space policy on an arm: the simulated FR3, or the real one over FCI
//! (cargo feature `fci`), as the configuration file says (`franka_bridge::config`).
//!
//! ```text
//! dsreach-franka --config FILE [--print-ticks]
//! ```
//!
//! Prints a status line about once a second (step computation p50 / p99 / max, V, h, distance
//! to the goal, the watchdog's state and scale). Ctrl-C, the end of `run.duration_s` or any error
//! on the loop's side stops the arm with a ramp, finishes the log and exits (status 0 for a
//! requested stop, 1 otherwise). `--print-ticks` also prints `tick <index> <time_ns>` after each
//! logged policy tick, so that a parent process knows how far the log got.

use arm::{fr3, fr3_hand_tcp, ArmShaper, JointLimits, JointVector, SerialChain};
use franka_bridge::backend::{ArmBackend, RealTimeClock, SimulatedBackend, SimulatedClock};
use franka_bridge::config::{BackendKind, Config, ObstacleKind};
use franka_bridge::control::{BridgeLoop, Obstacles, StopReason};
use franka_bridge::log::{LogSettings, McapLog, ObstacleReplay};
use franka_bridge::policy::TaskPolicy;
use franka_bridge::stream::{ObstacleReceiver, ObstacleSource};
use franka_bridge::watchdog::{SphereEstimate, Watchdog};
use nalgebra::Isometry3;
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

type Error = Box<dyn std::error::Error>;

struct Options {
    config: PathBuf,
    print_ticks: bool,
}

const USAGE: &str = "usage: dsreach-franka --config FILE [--print-ticks]";

fn parse(args: &[String]) -> Result<Options, String> {
    let mut config = None;
    let mut print_ticks = false;
    let mut it = args.iter();
    while let Some(flag) = it.next() {
        match flag.as_str() {
            "--config" => {
                config = Some(PathBuf::from(
                    it.next().ok_or("--config needs a file")?.as_str(),
                ))
            }
            "--print-ticks" => print_ticks = true,
            "--help" | "-h" => return Err(USAGE.into()),
            other => return Err(format!("unknown argument {other:?}; {USAGE}")),
        }
    }
    Ok(Options {
        config: config.ok_or(USAGE)?,
        print_ticks,
    })
}

/// The arm's chain: the built-in FR3 with the Franka Hand's TCP.
fn chain() -> Result<SerialChain, Error> {
    Ok(SerialChain::fr3().with_tool(fr3_hand_tcp())?)
}

fn obstacles(
    config: &Config,
    parked: SphereEstimate,
) -> Result<Obstacles<Box<dyn ObstacleSource>>, Error> {
    let o = &config.obstacle;
    let watchdog = || Watchdog::new(config.watchdog.settings());
    Ok(match o.source {
        ObstacleKind::Fixed => Obstacles::Fixed(parked),
        ObstacleKind::Udp => {
            let receiver = ObstacleReceiver::bind(o.port.unwrap_or(0))?;
            println!(
                "obstacle stream: listening on {} for body {}",
                receiver.local_addr()?,
                o.body
            );
            Obstacles::Stream {
                source: Box::new(receiver),
                watchdog: watchdog()?,
                body: o.body,
            }
        }
        ObstacleKind::Replay => {
            let file = o.file.clone().unwrap_or_default();
            let replay = ObstacleReplay::open(&file)
                .map_err(|e| format!("obstacle replay {}: {e}", file.display()))?;
            println!(
                "obstacle stream: replaying {} samples from {}",
                replay.remaining(),
                file.display()
            );
            Obstacles::Stream {
                source: Box::new(replay),
                watchdog: watchdog()?,
                body: o.body,
            }
        }
    })
}

/// The sphere the policy starts with: the fixed one, or the parked placeholder of a stream
/// (used while the watchdog holds the arm, before the first sample).
fn first_sphere(config: &Config) -> SphereEstimate {
    let o = &config.obstacle;
    let goal = config.policy.goal;
    let (centre, radius) = match (o.centre, o.radius) {
        (Some(c), Some(r)) => (c, r),
        _ => (
            o.parked_centre
                .unwrap_or([goal[0], goal[1], goal[2] + 10.0]),
            0.05,
        ),
    };
    SphereEstimate {
        body: o.body,
        centre,
        radius,
        inflation: 0.0,
        age: Duration::ZERO,
    }
}

fn run_loop<B: ArmBackend>(
    config: &Config,
    options: &Options,
    backend: B,
    q0: &JointVector,
    tcp0: &Isometry3<f64>,
    stop: &AtomicBool,
) -> Result<bool, Error> {
    let chain = chain()?;
    let limits = config.shaper_limits()?;
    let sphere = first_sphere(config);
    let policy = TaskPolicy::new(config.policy_settings(), tcp0.rotation, &sphere)?;
    let shaper = ArmShaper::new(chain, &limits, &config.shaper_settings(), q0)?;
    let obstacles = obstacles(config, sphere)?;
    let epoch = SystemTime::now().duration_since(UNIX_EPOCH)?;
    let log_settings = LogSettings::default().with_flush_period(
        config
            .log
            .flush_ms
            .map_or(LogSettings::default().flush_period, Duration::from_millis),
    );
    let log = McapLog::create(
        &config.log.path,
        log_settings,
        u64::try_from(epoch.as_nanos()).unwrap_or(u64::MAX),
    )
    .map_err(|e| format!("log {}: {e}", config.log.path.display()))?;
    println!("log: {}", config.log.path.display());
    let mut bridge = BridgeLoop::new(
        backend,
        obstacles,
        policy,
        shaper,
        Some(log),
        config.loop_settings(),
    )?;
    let duration = config.run.duration_s.map(Duration::from_secs_f64);
    let stdout = std::io::stdout();
    let print_ticks = options.print_ticks;
    let result = bridge.run(stop, duration, &mut |report, status| {
        let mut out = stdout.lock();
        if let (true, Some(index)) = (print_ticks, report.logged_tick) {
            let _ = writeln!(out, "tick {index} {}", report.reading.time.as_nanos());
        }
        if let Some(status) = status {
            let _ = writeln!(out, "{status}");
        }
    });
    let finish = bridge.take_log().map(McapLog::finish);
    let reason = result?;
    if let Some(Err(e)) = finish {
        return Err(format!("log: {e}").into());
    }
    match &reason {
        StopReason::Requested => {
            println!("stopped: requested; the arm is at rest");
            Ok(true)
        }
        other => {
            eprintln!("dsreach-franka: stopped: {other:?}");
            Ok(false)
        }
    }
}

fn run_sim(config: &Config, options: &Options, stop: &AtomicBool) -> Result<bool, Error> {
    let chain = chain()?;
    let q0 = JointVector::from(config.backend.start.unwrap_or(fr3::HOME));
    let tcp0 = chain.tcp_pose(&q0)?;
    // The plant enforces (and reports breaking) the FR3's own limits; the shaper keeps the
    // configured margins inside them.
    let plant_limits = JointLimits::fr3();
    let period = config.control_period();
    if config.backend.real_time {
        let backend =
            SimulatedBackend::new(chain, &plant_limits, &q0, period, RealTimeClock::start())?;
        run_loop(config, options, backend, &q0, &tcp0, stop)
    } else {
        let backend = SimulatedBackend::new(chain, &plant_limits, &q0, period, SimulatedClock)?;
        run_loop(config, options, backend, &q0, &tcp0, stop)
    }
}

#[cfg(feature = "fci")]
fn run_fci(config: &Config, options: &Options, stop: &AtomicBool) -> Result<bool, Error> {
    use franka_bridge::backend::{FrankaArm, FrankaSettings};
    let Some(fci) = &config.backend.fci else {
        return Err("backend.fci is required with kind = \"fci\"".into());
    };
    let settings = FrankaSettings {
        address: fci.address.clone(),
        require_realtime: fci.require_realtime,
        lower_torque: fci.lower_torque,
        upper_torque: fci.upper_torque,
        lower_force: fci.lower_force,
        upper_force: fci.upper_force,
        joint_impedance: fci.joint_impedance,
    };
    println!("connecting to {}", settings.address);
    let robot = settings.connect()?;
    let start = FrankaArm::read_idle(&robot)?;
    // The policy and the filter act on our chain's TCP; the robot's O_T_EE must agree, or the
    // end-effector set in Desk is not the Franka Hand this loop assumes.
    let ours = chain()?.tcp_pose(&start.position)?;
    let offset = (ours.translation.vector - start.tcp.translation.vector).norm();
    let turn = ours.rotation.angle_to(&start.tcp.rotation);
    if offset > 0.01 || turn > 0.05 {
        return Err(format!(
            "the robot's TCP (O_T_EE) is {offset:.4} m and {turn:.3} rad from the Franka Hand \
             TCP of the built-in chain: check the end-effector configured in Desk"
        )
        .into());
    }
    let backend = FrankaArm::start(&robot)?;
    run_loop(config, options, backend, &start.position, &ours, stop)
}

#[cfg(not(feature = "fci"))]
fn run_fci(_: &Config, _: &Options, _: &AtomicBool) -> Result<bool, Error> {
    Err(
        "this dsreach-franka was built without the `fci` feature: rebuild with \
         `cargo run --release -p franka-bridge --features fci --bin dsreach-franka -- ...`"
            .into(),
    )
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let options = match parse(&args) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("dsreach-franka: {e}");
            std::process::exit(2);
        }
    };
    let result = (|| -> Result<bool, Error> {
        let config = Config::load(&options.config)?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))?;
        match config.backend.kind {
            BackendKind::Sim => run_sim(&config, &options, &stop),
            BackendKind::Fci => run_fci(&config, &options, &stop),
        }
    })();
    match result {
        Ok(true) => {}
        Ok(false) => std::process::exit(1),
        Err(e) => {
            eprintln!("dsreach-franka: {e}");
            std::process::exit(1);
        }
    }
}
