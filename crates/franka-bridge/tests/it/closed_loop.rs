//! The whole loop on the simulated FR3, as fast as possible, with the sphere sent over loopback
//! UDP: no contact, the goal reached, no joint limit broken at any 1 kHz step; the watchdog's
//! ramped stop and its release inside the loop.

use arm::SerialChain;
use arm::{
    fr3, fr3_hand_tcp, ArmShaper, ArmShaperSettings, JointLimits, JointVector, LimitMargins,
};
use franka_bridge::backend::{SimulatedBackend, SimulatedClock};
use franka_bridge::control::{BridgeLoop, LoopSettings, Obstacles, StepReport, StopReason};
use franka_bridge::policy::{PolicySettings, PolicyStatus, TaskPolicy};
use franka_bridge::stream::{
    Counters, Obstacle, ObstacleReceiver, ObstacleSender, ObstacleSource, Received,
};
use franka_bridge::watchdog::{SphereEstimate, Watchdog, WatchdogSettings, WatchdogState};
use nalgebra::Vector3;
use reach_value::ClosedFormSettings;
use safety_qp::{BarrierSettings, FilterStatus};
use std::cell::Cell;
use std::rc::Rc;
use std::time::{Duration, Instant};

const RADIUS: f64 = 0.05;
const GOAL: [f64; 3] = [0.40, 0.30, 0.40];

/// The UDP receiver, polled until every datagram the test has sent so far has arrived (loopback
/// delivery is fast but not synchronous with `send`), so that a run as fast as possible sees
/// the stream at the simulated times it was sent.
struct Synced {
    receiver: ObstacleReceiver,
    sent: Rc<Cell<u64>>,
    got: u64,
}

impl ObstacleSource for Synced {
    fn poll(&mut self, now: Duration, accept: &mut dyn FnMut(&Received)) {
        let deadline = Instant::now() + Duration::from_secs(2);
        loop {
            let got = &mut self.got;
            self.receiver.poll(now, &mut |r| {
                *got = (*got).max(r.obstacle.sequence);
                accept(r);
            });
            if self.got >= self.sent.get() || Instant::now() > deadline {
                return;
            }
            std::thread::yield_now();
        }
    }

    fn counters(&self) -> Counters {
        self.receiver.counters()
    }
}

struct Rig {
    bridge: BridgeLoop<SimulatedBackend<SimulatedClock>, Synced>,
    sender: ObstacleSender,
    sent: Rc<Cell<u64>>,
    chain: SerialChain,
}

impl Rig {
    fn new(first: [f64; 3]) -> Self {
        let chain = SerialChain::fr3().with_tool(fr3_hand_tcp()).unwrap();
        let q0 = JointVector::from(fr3::HOME);
        let tcp0 = chain.tcp_pose(&q0).unwrap();
        let plant = JointLimits::fr3();
        let margins = LimitMargins {
            position: 0.1,
            velocity: 0.5,
            acceleration: 0.5,
            jerk: 0.5,
        };
        let limits = plant.with_margins(&margins).unwrap();
        let backend = SimulatedBackend::new(
            chain.clone(),
            &plant,
            &q0,
            Duration::from_millis(1),
            SimulatedClock,
        )
        .unwrap();
        let settings = PolicySettings {
            goal: GOAL,
            gain: 1.0,
            max_linear_speed: 0.1,
            orientation_gain: 1.0,
            max_angular_speed: 0.3,
            safety_buffer: 0.02,
            filter: BarrierSettings::default(),
            value: ClosedFormSettings::default(),
        };
        let sphere = SphereEstimate {
            body: 0,
            centre: first,
            radius: RADIUS,
            inflation: 0.0,
            age: Duration::ZERO,
        };
        let policy = TaskPolicy::new(settings, tcp0.rotation, &sphere).unwrap();
        let shaper =
            ArmShaper::new(chain.clone(), &limits, &ArmShaperSettings::default(), &q0).unwrap();
        let receiver = ObstacleReceiver::bind(0).unwrap();
        let sender = ObstacleSender::connect(receiver.local_addr().unwrap()).unwrap();
        let sent = Rc::new(Cell::new(0));
        let source = Synced {
            receiver,
            sent: Rc::clone(&sent),
            got: 0,
        };
        let obstacles = Obstacles::Stream {
            source,
            watchdog: Watchdog::new(WatchdogSettings::default()).unwrap(),
            body: 0,
        };
        let bridge = BridgeLoop::new(
            backend,
            obstacles,
            policy,
            shaper,
            None,
            LoopSettings::default(),
        )
        .unwrap();
        Self {
            bridge,
            sender,
            sent,
            chain,
        }
    }

    fn send(&self, centre: [f64; 3], time: Duration) {
        let sequence = self.sent.get() + 1;
        self.sender
            .send(&Obstacle {
                sequence,
                source_time_ns: time.as_nanos() as u64,
                body: 0,
                centre,
                radius: RADIUS,
                valid: true,
            })
            .unwrap();
        self.sent.set(sequence);
    }

    /// The TCP point of the plant's state now.
    fn tcp(&self) -> Vector3<f64> {
        let q = self.bridge.backend().plant().state().position;
        self.chain.tcp_pose(&q).unwrap().translation.vector
    }
}

/// An independent check of the plant's trajectory: finite differences of the commanded
/// velocities against the FR3's limits (the plant reports the same; this does not trust it).
#[derive(Default)]
struct Derivatives {
    previous: Option<(JointVector, JointVector)>,
    worst: [f64; 4],
}

impl Derivatives {
    fn add(&mut self, q: &JointVector, dq: &JointVector) {
        let l = JointLimits::fr3();
        let h = 1e-3;
        let mut acceleration = JointVector::zeros();
        if let Some((dq0, a0)) = self.previous {
            acceleration = (dq - dq0) / h;
            for i in 0..7 {
                let jerk = (acceleration[i] - a0[i]) / h;
                self.worst[2] = self.worst[2].max(acceleration[i].abs() / l.acceleration[i]);
                self.worst[3] = self.worst[3].max(jerk.abs() / l.jerk[i]);
            }
        }
        for i in 0..7 {
            self.worst[1] = self.worst[1].max(dq[i].abs() / l.velocity[i]);
            let inside = (q[i] - l.lower[i]).min(l.upper[i] - q[i]);
            self.worst[0] = self.worst[0].max(-inside);
        }
        self.previous = Some((*dq, acceleration));
    }

    /// Every limit kept: positions inside, |dq|, |ddq|, |dddq| at most their limits.
    fn assert_within(&self) {
        assert!(
            self.worst[0] <= 0.0,
            "position outside by {}",
            self.worst[0]
        );
        for (k, what) in [(1, "velocity"), (2, "acceleration"), (3, "jerk")] {
            assert!(
                self.worst[k] <= 1.0 + 1e-9,
                "{what} at {} of its limit",
                self.worst[k]
            );
        }
    }
}

fn point_to_segment(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (a + t * ab - p).norm()
}

#[test]
fn the_arm_reaches_the_goal_around_a_sphere_moved_into_its_path_over_udp() {
    let aside = [0.45, -0.25, 0.45];
    let mut rig = Rig::new(aside);
    let start = rig.tcp();
    let goal = Vector3::from(GOAL);
    // Where the sphere ends up: on the straight line to the goal, 70 % of the way.
    let blocking = start + 0.7 * (goal - start);
    assert!(point_to_segment(&blocking, &start, &goal) < RADIUS);
    let slide = |t: f64| -> [f64; 3] {
        // Slides from aside into the path between 0.3 s and 1.3 s, then stays.
        let s = ((t - 0.3) / 1.0).clamp(0.0, 1.0);
        let a = Vector3::from(aside);
        (a + s * (blocking - a)).into()
    };
    let mut derivatives = Derivatives::default();
    let mut lowest = f64::INFINITY;
    let mut corrected = 0;
    let mut centre = aside;
    let mut reached = None;
    for step in 0..30_000u64 {
        let t = Duration::from_millis(step);
        // 100 Hz from the motion-capture side, at the simulated time.
        if step % 10 == 0 {
            centre = slide(t.as_secs_f64());
            rig.send(centre, t);
        }
        let report: StepReport = rig.bridge.step().unwrap();
        assert_eq!(report.reading.time, t);
        if let Some(tick) = report.tick {
            if tick.status == PolicyStatus::Filter(FilterStatus::Corrected) {
                corrected += 1;
            }
        }
        // The TCP point after this step's command, against the sphere as last sent (the
        // plant moves at most 0.1 mm per step, far less than the buffer).
        let p = rig.tcp();
        let h = (p - Vector3::from(centre)).norm() - RADIUS;
        lowest = lowest.min(h);
        assert!(h > 0.0, "contact at {t:?}: h = {h}");
        let state = *rig.bridge.backend().plant().state();
        derivatives.add(&state.position, &state.velocity);
        if (p - goal).norm() < 5e-3 && state.velocity.norm() < 1e-3 {
            reached = Some(t);
            break;
        }
    }
    let reached = reached.expect("the goal was not reached in 30 s");
    assert_eq!(
        rig.bridge.backend().violations(),
        0,
        "{:?}",
        rig.bridge.backend().first_violation()
    );
    derivatives.assert_within();
    assert!(corrected > 10, "the filter corrected {corrected} ticks");
    // The sphere was in the way and the arm went around it, within a few buffers.
    assert!(lowest < 0.06, "closest approach {lowest} m");
    eprintln!("goal reached at {reached:?}, closest approach h = {lowest:.4} m, {corrected} corrected ticks");
}

#[test]
fn stopping_the_stream_ramps_the_arm_to_rest_and_fresh_frames_resume_it() {
    // A sphere well off the path: only the watchdog stops the arm here.
    let off = [0.2, -0.5, 0.2];
    let mut rig = Rig::new(off);
    let goal = Vector3::from(GOAL);
    let settings = WatchdogSettings::default();
    let pause = (Duration::from_millis(1000), Duration::from_millis(2000));
    let mut last_sent = Duration::ZERO;
    let mut resumed_frames = 0;
    let mut derivatives = Derivatives::default();
    let mut moving_at_pause = 0.0;
    let mut reached = false;
    for step in 0..40_000u64 {
        let t = Duration::from_millis(step);
        let paused = t >= pause.0 && t < pause.1;
        if step % 10 == 0 && !paused {
            rig.send(off, t);
            last_sent = t;
            if t >= pause.1 {
                resumed_frames += 1;
            }
        }
        let before = rig.tcp();
        let report = rig.bridge.step().unwrap();
        let speed = (rig.tcp() - before).norm() / 1e-3;
        let state = *rig.bridge.backend().plant().state();
        derivatives.add(&state.position, &state.velocity);
        // Before the first five fresh frames the watchdog holds the arm.
        if step < 40 {
            assert_eq!(report.watchdog.scale, 0.0);
            assert!(speed < 1e-9, "moved at {t:?} before the stream was trusted");
        }
        if t == pause.0 {
            moving_at_pause = speed;
        }
        if paused {
            let since = t.saturating_sub(last_sent);
            // Stale at stale_age, the scale at 0 within the ramp, the arm at rest within
            // the shaper's own ramp (a_max 1 m/s^2, j_max 200 m/s^3: 0.2 s from 0.1 m/s).
            if since > settings.stale_age {
                assert!(matches!(report.watchdog.state, WatchdogState::Stale { .. }));
            }
            if since > settings.stale_age + settings.ramp_time {
                assert_eq!(report.watchdog.scale, 0.0, "at {t:?}");
            }
            if since > settings.stale_age + settings.ramp_time + Duration::from_millis(400) {
                assert!(speed < 1e-4, "still moving at {speed} m/s at {t:?}");
                // Every joint, not only the TCP (no null-space drift while stopped).
                assert!(state.velocity.amax() < 1e-3, "joints moving at {t:?}");
            }
        }
        if t >= pause.1 && resumed_frames < settings.release_frames {
            // Latched: fresh frames are not enough until release_frames of them.
            assert!(matches!(report.watchdog.state, WatchdogState::Stale { .. }));
            assert_eq!(report.watchdog.scale, 0.0);
            assert!(
                speed < 1e-4,
                "resumed at {t:?} after {resumed_frames} frames"
            );
        }
        if (rig.tcp() - goal).norm() < 5e-3 && state.velocity.norm() < 1e-3 {
            reached = t > pause.1;
            break;
        }
    }
    assert!(
        moving_at_pause > 0.05,
        "the arm was not moving when the stream stopped"
    );
    assert!(reached, "the arm did not resume and reach the goal");
    assert_eq!(rig.bridge.backend().violations(), 0);
    derivatives.assert_within();
}

#[test]
fn a_requested_stop_ramps_to_rest_and_finishes_the_motion() {
    let off = [0.2, -0.5, 0.2];
    let mut rig = Rig::new(off);
    let mut stopped_at = None;
    let mut derivatives = Derivatives::default();
    for step in 0..10_000u64 {
        let t = Duration::from_millis(step);
        if step % 10 == 0 {
            rig.send(off, t);
        }
        if step == 1500 {
            rig.bridge.request_stop();
            stopped_at = Some(t);
        }
        let report = rig.bridge.step().unwrap();
        let state = *rig.bridge.backend().plant().state();
        derivatives.add(&state.position, &state.velocity);
        if report.finished {
            let took = t - stopped_at.unwrap();
            assert!(took < Duration::from_millis(600), "the stop took {took:?}");
            assert!(state.velocity.iter().all(|v| v.abs() < 1e-3));
            assert_eq!(rig.bridge.finished(), Some(&StopReason::Requested));
            assert!(rig.bridge.step().is_err(), "a step after the finish");
            assert_eq!(rig.bridge.backend().violations(), 0);
            derivatives.assert_within();
            return;
        }
    }
    panic!("the loop did not finish");
}
