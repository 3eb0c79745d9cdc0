//! The watchdog, on simulated time and on a real loopback stream.

use franka_bridge::stream::{Obstacle, ObstacleReceiver, ObstacleSender, ObstacleSource, Received};
use franka_bridge::watchdog::{Watchdog, WatchdogOutput, WatchdogSettings, WatchdogState};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use std::time::{Duration, Instant};

const MS: Duration = Duration::from_millis(1);
const TICK: Duration = Duration::from_millis(10);

fn frame(sequence: u64, at: Duration, valid: bool) -> Received {
    Received {
        obstacle: Obstacle {
            sequence,
            source_time_ns: 0,
            body: 3,
            centre: [0.5, 0.1, 0.2],
            radius: 0.05,
            valid,
        },
        received_at: at,
    }
}

/// A 100 Hz loop on simulated time with one frame per tick while `streaming(t)`.
struct Run {
    watchdog: Watchdog,
    now: Duration,
    sequence: u64,
    outputs: Vec<(Duration, WatchdogOutput)>,
}

impl Run {
    fn new(settings: WatchdogSettings) -> Self {
        Self {
            watchdog: Watchdog::new(settings).unwrap(),
            now: Duration::ZERO,
            sequence: 0,
            outputs: Vec::new(),
        }
    }

    fn ticks(&mut self, n: usize, streaming: bool) {
        for _ in 0..n {
            self.now += TICK;
            if streaming {
                self.sequence += 1;
                self.watchdog.observe(&frame(self.sequence, self.now, true));
            }
            let out = self.watchdog.update(self.now);
            self.outputs.push((self.now, out));
        }
    }

    fn last(&self) -> WatchdogOutput {
        self.outputs.last().unwrap().1
    }
}

#[test]
fn a_stopped_stream_ramps_the_command_to_zero_within_the_configured_time() {
    let settings = WatchdogSettings::default();
    let mut run = Run::new(settings);
    run.ticks(100, true);
    assert_eq!(run.last().state, WatchdogState::Fresh);
    assert_eq!(run.last().scale, 1.0);
    let last_frame = run.now;
    let from = run.outputs.len();
    run.ticks(60, false);
    let stop = &run.outputs[from..];

    // Fresh up to 25 ms, aging up to 100 ms, then stale.
    for (t, out) in stop {
        let age = *t - last_frame;
        let expected = if age <= settings.fresh_age {
            WatchdogState::Fresh
        } else if age <= settings.stale_age {
            WatchdogState::Aging
        } else {
            WatchdogState::Stale { fresh_frames: 0 }
        };
        assert_eq!(out.state, expected, "age {age:?}");
    }
    // The scale is 1 until the stream is stale (the last frame plus stale_age), then falls
    // linearly at 1/ramp_time per second from that moment.
    let onset = last_frame + settings.stale_age;
    for (t, out) in stop {
        let since = t.saturating_sub(onset).as_secs_f64();
        let expected = (1.0 - since / settings.ramp_time.as_secs_f64()).max(0.0);
        assert!(
            (out.scale - expected).abs() < 1e-9,
            "{t:?}: {} vs {expected}",
            out.scale
        );
    }
    // Zero within the configured time: stale_age + ramp_time after the last frame.
    let stopped_at = stop.iter().find(|(_, o)| o.scale == 0.0).unwrap().0;
    assert!(stopped_at - last_frame <= settings.stale_age + settings.ramp_time);
    // Not a jump: never more than one tick's share of the ramp at once.
    for w in run.outputs.windows(2) {
        let step = (w[1].1.scale - w[0].1.scale).abs();
        assert!(step <= TICK.as_secs_f64() / settings.ramp_time.as_secs_f64() + 1e-12);
    }
}

#[test]
fn motion_resumes_only_after_the_configured_number_of_fresh_frames() {
    for release_frames in [1, 5, 12] {
        let settings = WatchdogSettings::default().with_release_frames(release_frames);
        let mut run = Run::new(settings);
        run.ticks(50, true);
        run.ticks(80, false);
        assert_eq!(run.last().scale, 0.0);
        for k in 1..release_frames {
            run.ticks(1, true);
            assert_eq!(
                run.last().state,
                WatchdogState::Stale { fresh_frames: k },
                "release after {release_frames}"
            );
            assert_eq!(run.last().scale, 0.0);
        }
        run.ticks(1, true);
        assert_eq!(run.last().state, WatchdogState::Fresh);
        assert!(run.last().scale > 0.0);
        // Back to full speed over the ramp, not at once.
        assert!(run.last().scale <= TICK.as_secs_f64() / settings.ramp_time.as_secs_f64() + 1e-12);
        run.ticks(25, true);
        assert_eq!(run.last().scale, 1.0);
    }
}

#[test]
fn frames_far_apart_or_untracked_do_not_release_the_stop() {
    let settings = WatchdogSettings::default();
    let mut w = Watchdog::new(settings).unwrap();
    // 30 frames 50 ms apart: each is fresh when it arrives, but no two are consecutive.
    let mut t = Duration::ZERO;
    for k in 0..30 {
        t += 50 * MS;
        w.observe(&frame(k, t, true));
        let out = w.update(t + MS);
        assert_eq!(out.state, WatchdogState::Stale { fresh_frames: 1 });
        assert_eq!(out.scale, 0.0);
    }
    // Consecutive frames with an untracked one among them start the count again.
    let mut seq = 100;
    for k in 0..3 {
        t += 10 * MS;
        seq += 1;
        w.observe(&frame(seq, t, true));
        assert_eq!(
            w.update(t).state,
            WatchdogState::Stale {
                fresh_frames: k + 2
            }
        );
    }
    t += 10 * MS;
    seq += 1;
    w.observe(&frame(seq, t, false));
    assert_eq!(w.update(t).state, WatchdogState::Stale { fresh_frames: 0 });
    for k in 1..=5 {
        t += 10 * MS;
        seq += 1;
        w.observe(&frame(seq, t, true));
        let out = w.update(t);
        if k < 5 {
            assert_eq!(out.state, WatchdogState::Stale { fresh_frames: k });
        } else {
            assert_eq!(out.state, WatchdogState::Fresh);
        }
    }
}

#[test]
fn an_aging_sample_is_inflated_by_the_speed_bound_times_its_age() {
    let settings = WatchdogSettings::default()
        .with_max_obstacle_speed(2.0)
        .with_release_frames(1);
    let mut w = Watchdog::new(settings).unwrap();
    let t0 = Duration::from_secs(3);
    w.observe(&frame(1, t0, true));
    for age_ms in [0u32, 10, 25, 26, 40, 60, 99, 100, 101, 150, 1000] {
        let age = age_ms * MS;
        let out = w.update(t0 + age);
        let o = out.obstacle.unwrap();
        assert_eq!(o.centre, [0.5, 0.1, 0.2]);
        assert_eq!(o.age, age);
        let (state, inflation) = if age_ms <= 25 {
            (WatchdogState::Fresh, 0.0)
        } else if age_ms <= 100 {
            (WatchdogState::Aging, 2.0 * age.as_secs_f64())
        } else {
            // Stale: the largest aging inflation, and the command stops.
            (WatchdogState::Stale { fresh_frames: 0 }, 2.0 * 0.1)
        };
        assert_eq!(out.state, state, "age {age_ms} ms");
        assert!((o.inflation - inflation).abs() < 1e-15, "age {age_ms} ms");
        assert!((o.radius - (0.05 + inflation)).abs() < 1e-15);
    }
}

#[test]
fn random_streams_keep_the_watchdog_invariants() {
    let settings = WatchdogSettings::default();
    let ramp_rate = 1.0 / settings.ramp_time.as_secs_f64();
    let mut rng = SmallRng::seed_from_u64(13);
    for _ in 0..50 {
        let mut w = Watchdog::new(settings).unwrap();
        let mut now = Duration::ZERO;
        let mut last_valid: Option<Duration> = None;
        let mut previous = 0.0;
        let mut seq = 0;
        for _ in 0..2000 {
            let dt = Duration::from_micros(rng.random_range(0..30_000));
            now += dt;
            if rng.random_bool(0.7) {
                seq += 1;
                let valid = rng.random_bool(0.95);
                w.observe(&frame(seq, now, valid));
                if valid {
                    last_valid = Some(now);
                }
            }
            let out = w.update(now);
            assert!((0.0..=1.0).contains(&out.scale));
            assert!((out.scale - previous).abs() <= dt.as_secs_f64() * ramp_rate + 1e-12);
            let age = last_valid.map(|t| now - t);
            match out.state {
                WatchdogState::Fresh => assert!(age.unwrap() <= settings.fresh_age),
                WatchdogState::Aging => assert!(age.unwrap() <= settings.stale_age),
                WatchdogState::Stale { .. } => assert!(out.scale <= previous),
            }
            if age.is_none_or(|a| a > settings.stale_age) {
                assert!(matches!(out.state, WatchdogState::Stale { .. }));
            }
            assert_eq!(out.obstacle.is_some(), last_valid.is_some());
            previous = out.scale;
        }
    }
}

/// The same on a real stream: a sender thread at 200 Hz on loopback, a 100 Hz loop on the
/// wall clock; the bounds are checked against the measured times.
#[test]
fn a_real_stream_that_stops_stops_the_command_and_resumes_it() {
    let settings = WatchdogSettings::default();
    let mut receiver = ObstacleReceiver::bind(0).unwrap();
    let sender = ObstacleSender::connect(receiver.local_addr().unwrap()).unwrap();
    let start = Instant::now();
    // Stream for 0.4 s, pause 0.5 s, stream again for 0.4 s.
    let streamer = std::thread::spawn(move || {
        let mut seq = 0u64;
        for (from, to) in [(0.0, 0.4), (0.9, 1.3)] {
            while start.elapsed().as_secs_f64() < from {
                std::thread::sleep(Duration::from_millis(1));
            }
            while start.elapsed().as_secs_f64() < to {
                seq += 1;
                let o = frame(seq, Duration::ZERO, true).obstacle;
                sender.send(&o).unwrap();
                std::thread::sleep(Duration::from_millis(5));
            }
        }
    });
    let mut w = Watchdog::new(settings).unwrap();
    let mut arrivals = Vec::new();
    let mut outputs = Vec::new();
    while start.elapsed() < Duration::from_millis(1500) {
        let now = start.elapsed();
        receiver.poll(now, &mut |r| {
            w.observe(r);
            arrivals.push(r.received_at);
        });
        outputs.push((now, w.update(now)));
        std::thread::sleep(TICK);
    }
    streamer.join().unwrap();
    // Full speed reached in the first phase, zero reached in the pause, and full speed again.
    let gap_start = *arrivals
        .iter()
        .take_while(|t| t.as_secs_f64() < 0.7)
        .last()
        .unwrap();
    let resumed = *arrivals.iter().find(|t| t.as_secs_f64() > 0.7).unwrap();
    assert!(outputs
        .iter()
        .any(|(t, o)| *t < gap_start && o.scale == 1.0));
    let zero_at = outputs
        .iter()
        .find(|(t, o)| *t > gap_start && o.scale == 0.0)
        .expect("the command never stopped")
        .0;
    // Within stale_age + ramp_time of the last frame, plus one loop period (with slack for a
    // late wake-up of this thread).
    assert!(
        zero_at - gap_start <= settings.stale_age + settings.ramp_time + 4 * TICK,
        "stopped {:?} after the last frame",
        zero_at - gap_start
    );
    // Nothing moves between the stop and the resumed stream's fifth frame.
    let fifth = arrivals.iter().filter(|t| **t >= resumed).nth(4).unwrap();
    for (t, o) in &outputs {
        if *t >= zero_at && *t < *fifth {
            assert_eq!(o.scale, 0.0, "moved at {t:?} before five fresh frames");
        }
    }
    assert!(outputs.iter().any(|(t, o)| *t > *fifth && o.scale > 0.0));
    assert_eq!(receiver.counters().dropped(), 0);
}
