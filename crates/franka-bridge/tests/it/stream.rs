//! The obstacle stream over real loopback UDP.

use franka_bridge::stream::{
    Counters, Obstacle, ObstacleReceiver, ObstacleSender, ObstacleSource, Received, DATAGRAM_LEN,
};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use std::time::{Duration, Instant};

fn sample(body: u32, sequence: u64) -> Obstacle {
    Obstacle {
        sequence,
        source_time_ns: sequence * 5_000_000,
        body,
        centre: [0.4 + 0.001 * sequence as f64, -0.1 * body as f64, 0.3],
        radius: 0.05,
        valid: sequence % 7 != 3,
    }
}

fn pair() -> (ObstacleReceiver, ObstacleSender) {
    let receiver = ObstacleReceiver::bind(0).unwrap();
    let addr = receiver.local_addr().unwrap();
    assert!(addr.ip().is_loopback());
    let sender = ObstacleSender::connect(addr).unwrap();
    (receiver, sender)
}

/// Polls until the receiver has counted `total` datagrams (accepted or dropped), collecting the
/// accepted ones. Fails after 5 s.
fn drain(receiver: &mut ObstacleReceiver, total: u64, got: &mut Vec<Received>, now: Duration) {
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        receiver.poll(now, &mut |r| got.push(*r));
        let c = receiver.counters();
        if c.accepted + c.dropped() >= total {
            assert_eq!(c.accepted + c.dropped(), total, "more datagrams than sent");
            return;
        }
        assert!(
            Instant::now() < deadline,
            "datagrams lost: {c:?}, sent {total}"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn loopback_round_trip_keeps_every_field_and_the_order() {
    let (mut receiver, sender) = pair();
    let sent: Vec<Obstacle> = (0..100).map(|k| sample(k % 2, 10 + k as u64)).collect();
    for o in &sent {
        sender.send(o).unwrap();
    }
    let mut got = Vec::new();
    drain(
        &mut receiver,
        sent.len() as u64,
        &mut got,
        Duration::from_millis(42),
    );
    let obstacles: Vec<Obstacle> = got.iter().map(|r| r.obstacle).collect();
    assert_eq!(obstacles, sent);
    assert!(got
        .iter()
        .all(|r| r.received_at == Duration::from_millis(42)));
    assert_eq!(
        receiver.counters(),
        Counters {
            accepted: 100,
            ..Counters::default()
        }
    );
    // Nothing pending: a poll hands out nothing.
    receiver.poll(Duration::ZERO, &mut |_| panic!("nothing was sent"));
}

#[test]
fn duplicates_and_out_of_order_datagrams_are_dropped_per_body() {
    let (mut receiver, sender) = pair();
    for (body, seq) in [
        (1, 1),
        (1, 2),
        (1, 2),
        (1, 1),
        (2, 5),
        (1, 3),
        (2, 4),
        (2, 5),
        (2, 6),
    ] {
        sender.send(&sample(body, seq)).unwrap();
    }
    let mut got = Vec::new();
    drain(&mut receiver, 9, &mut got, Duration::ZERO);
    let kept: Vec<(u32, u64)> = got
        .iter()
        .map(|r| (r.obstacle.body, r.obstacle.sequence))
        .collect();
    assert_eq!(kept, vec![(1, 1), (1, 2), (2, 5), (1, 3), (2, 6)]);
    let c = receiver.counters();
    assert_eq!((c.accepted, c.duplicate, c.out_of_order), (5, 2, 2));
    assert_eq!(c.dropped(), 4);
}

/// A datagram that must be refused, and the counter it must land in.
enum Garbage {
    Length(Vec<u8>),
    Magic([u8; DATAGRAM_LEN]),
    Version([u8; DATAGRAM_LEN]),
    Field([u8; DATAGRAM_LEN]),
    Resend([u8; DATAGRAM_LEN]),
}

/// Builds a datagram that is refused for a known reason, from a valid one.
fn garbage(rng: &mut SmallRng, valid: &Obstacle, sent: &[[u8; DATAGRAM_LEN]]) -> Garbage {
    let mut bytes = valid.encode().unwrap();
    match rng.random_range(0..6) {
        0 => {
            let mut len = rng.random_range(0..200);
            if len == DATAGRAM_LEN {
                len += 1;
            }
            Garbage::Length((0..len).map(|_| rng.random()).collect())
        }
        1 => {
            // Random bytes throughout, magic included (forced wrong in the 2^-32 case).
            rng.fill(&mut bytes[..]);
            if bytes[..4] == *b"DSOB" {
                bytes[0] ^= 1;
            }
            Garbage::Magic(bytes)
        }
        2 => {
            let version: u16 = rng.random_range(2..=u16::MAX);
            let version = if rng.random_bool(0.2) { 0 } else { version };
            bytes[4..6].copy_from_slice(&version.to_le_bytes());
            Garbage::Version(bytes)
        }
        3 => {
            match rng.random_range(0..5) {
                0 => bytes[6] |= 1 << rng.random_range(1..8),
                1 => bytes[28 + rng.random_range(0..4)] = rng.random_range(1..=255),
                2 => {
                    let bad = [f64::NAN, f64::INFINITY, -f64::INFINITY, -1e-9, -0.05, 1e4];
                    let at = 56;
                    bytes[at..at + 8]
                        .copy_from_slice(&bad[rng.random_range(0..bad.len())].to_le_bytes());
                }
                3 => {
                    let bad = [f64::NAN, f64::INFINITY, 1.0e3 + 1.0, -5.0e6];
                    let at = 32 + 8 * rng.random_range(0..3);
                    bytes[at..at + 8]
                        .copy_from_slice(&bad[rng.random_range(0..bad.len())].to_le_bytes());
                }
                _ => {
                    // A NaN with a random payload.
                    let bits = 0x7ff8_0000_0000_0000u64 | rng.random_range(0..1u64 << 51);
                    bytes[40..48].copy_from_slice(&bits.to_le_bytes());
                }
            }
            Garbage::Field(bytes)
        }
        _ => match sent.len() {
            0 => Garbage::Length(Vec::new()),
            n => Garbage::Resend(sent[rng.random_range(0..n)]),
        },
    }
}

#[test]
fn ten_thousand_bad_datagrams_change_nothing_but_the_counters() {
    let (mut receiver, sender) = pair();
    let mut rng = SmallRng::seed_from_u64(0x5eed_0b57);
    let mut expected = Counters::default();
    let mut sent_valid: Vec<Obstacle> = Vec::new();
    let mut sent_bytes: Vec<[u8; DATAGRAM_LEN]> = Vec::new();
    let mut next_seq = [0u64; 3];
    let mut got = Vec::new();
    let mut total = 0u64;
    let mut bad = 0;
    while bad < 10_000 {
        // A batch, then drain it, so that the socket's receive buffer never overflows.
        for _ in 0..64 {
            if bad == 10_000 {
                break;
            }
            if rng.random_bool(0.05) {
                let body = rng.random_range(0..3);
                next_seq[body as usize] += 1 + rng.random_range(0..3);
                let o = sample(body, next_seq[body as usize]);
                sender.send(&o).unwrap();
                sent_valid.push(o);
                sent_bytes.push(o.encode().unwrap());
                expected.accepted += 1;
            } else {
                let template = sample(rng.random_range(0..3), rng.random_range(0..1000));
                match garbage(&mut rng, &template, &sent_bytes) {
                    Garbage::Length(b) => {
                        sender.send_bytes(&b).unwrap();
                        expected.wrong_length += 1;
                    }
                    Garbage::Magic(b) => {
                        sender.send_bytes(&b).unwrap();
                        expected.wrong_magic += 1;
                    }
                    Garbage::Version(b) => {
                        sender.send_bytes(&b).unwrap();
                        expected.wrong_version += 1;
                    }
                    Garbage::Field(b) => {
                        sender.send_bytes(&b).unwrap();
                        expected.bad_field += 1;
                    }
                    Garbage::Resend(b) => {
                        sender.send_bytes(&b).unwrap();
                        let o = Obstacle::decode(&b).unwrap();
                        if o.sequence == next_seq[o.body as usize] {
                            expected.duplicate += 1;
                        } else {
                            expected.out_of_order += 1;
                        }
                    }
                }
                bad += 1;
            }
            total += 1;
        }
        drain(&mut receiver, total, &mut got, Duration::ZERO);
    }
    let accepted: Vec<Obstacle> = got.iter().map(|r| r.obstacle).collect();
    assert_eq!(accepted, sent_valid, "the bad datagrams changed the stream");
    assert_eq!(receiver.counters(), expected);
    assert_eq!(receiver.counters().dropped(), 10_000);
    assert!(expected.wrong_length > 1000 && expected.bad_field > 1000 && expected.duplicate > 0);
}
