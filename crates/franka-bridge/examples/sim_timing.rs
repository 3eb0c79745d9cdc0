//! A 60 s run of the example configuration's loop on the simulated arm, as fast as possible,
//! printing the step computation times (p50 / p99 / max over all 60,000 steps, and of the
//! 6,000 steps that ran the policy), for docs/benchmarks.md:
//!
//! ```text
//! cargo run --release -p franka-bridge --example sim_timing [-- --seconds 60]
//! ```
//!
//! The sphere sits in the straight path from home to the goal; the run restarts from home every
//! 8 s (the goal is reached in about 6 s), so that most of the minute is spent moving around the
//! sphere with the filter correcting. The measured time of a step includes the simulated
//! plant's step (a few hundred nanoseconds), not the real arm's network round trip.

use arm::{fr3, fr3_hand_tcp, ArmShaper, ArmShaperSettings, JointLimits, JointVector, SerialChain};
use franka_bridge::backend::{SimulatedBackend, SimulatedClock};
use franka_bridge::config::Config;
use franka_bridge::control::{BridgeLoop, Obstacles, StepTimes};
use franka_bridge::policy::TaskPolicy;
use franka_bridge::stream::ObstacleReceiver;
use franka_bridge::watchdog::SphereEstimate;
use std::time::{Duration, Instant};

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let mut seconds = 60u64;
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let [flag, value] = args.as_slice() {
        if flag == "--seconds" {
            seconds = value.parse()?;
        }
    }
    let config = Config::parse(include_str!("sim.toml"))?;
    let chain = SerialChain::fr3().with_tool(fr3_hand_tcp())?;
    let home = JointVector::from(fr3::HOME);
    let tcp0 = chain.tcp_pose(&home)?;
    let sphere = SphereEstimate {
        body: 0,
        centre: config
            .obstacle
            .centre
            .ok_or("the example has a fixed sphere")?,
        radius: config
            .obstacle
            .radius
            .ok_or("the example has a fixed sphere")?,
        inflation: 0.0,
        age: Duration::ZERO,
    };
    let make = || -> Result<_, Error> {
        let backend = SimulatedBackend::new(
            chain.clone(),
            &JointLimits::fr3(),
            &home,
            config.control_period(),
            SimulatedClock,
        )?;
        let policy = TaskPolicy::new(config.policy_settings(), tcp0.rotation, &sphere)?;
        let shaper = ArmShaper::new(
            chain.clone(),
            &config.shaper_limits()?,
            &ArmShaperSettings::default(),
            &home,
        )?;
        Ok(BridgeLoop::<_, ObstacleReceiver>::new(
            backend,
            Obstacles::Fixed(sphere),
            policy,
            shaper,
            None,
            config.loop_settings(),
        )?)
    };
    let mut all = StepTimes::new();
    let mut ticks = StepTimes::new();
    let mut bridge = make()?;
    let steps = seconds * 1000;
    let wall = Instant::now();
    for k in 0..steps {
        if k > 0 && k.is_multiple_of(8000) {
            bridge = make()?;
        }
        let started = Instant::now();
        let report = bridge.step()?;
        let took = started.elapsed();
        all.record(took);
        if report.tick.is_some() {
            ticks.record(took);
        }
        if bridge.backend().violations() > 0 {
            return Err(format!(
                "a joint limit broken: {:?}",
                bridge.backend().first_violation()
            )
            .into());
        }
    }
    let show = |name: &str, t: &StepTimes| {
        if let Some(s) = t.summary() {
            println!(
                "{name}: {} steps, p50 {:.1} us, p99 {:.1} us, max {:.1} us",
                s.count,
                s.p50.as_secs_f64() * 1e6,
                s.p99.as_secs_f64() * 1e6,
                s.max.as_secs_f64() * 1e6
            );
        }
    };
    println!(
        "{seconds} s simulated in {:.2} s of wall time",
        wall.elapsed().as_secs_f64()
    );
    show("every 1 kHz step", &all);
    show("steps with a 100 Hz policy tick", &ticks);
    Ok(())
}
