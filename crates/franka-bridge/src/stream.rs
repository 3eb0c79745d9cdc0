//! The obstacle stream: one sphere per UDP datagram, from a motion-capture bridge (or a test) to
//! the control loop, on the loopback interface.
//!
//! # Datagram, version 1
//!
//! Fixed size, [`DATAGRAM_LEN`] = 64 bytes, every field little-endian:
//!
//! | offset | size | field            | type | meaning                                           |
//! |-------:|-----:|------------------|------|---------------------------------------------------|
//! |      0 |    4 | magic            | [u8] | `b"DSOB"` ([`MAGIC`])                             |
//! |      4 |    2 | version          | u16  | [`VERSION`] = 1                                   |
//! |      6 |    2 | flags            | u16  | bit 0: valid (the body is tracked); others zero   |
//! |      8 |    8 | sequence         | u64  | per body, strictly increasing                     |
//! |     16 |    8 | source time      | u64  | ns, the sender's clock (diagnostics only)         |
//! |     24 |    4 | body id          | u32  | which tracked body                                |
//! |     28 |    4 | reserved         | u32  | zero                                              |
//! |     32 |    8 | centre x         | f64  | m, robot base frame                               |
//! |     40 |    8 | centre y         | f64  | m, robot base frame                               |
//! |     48 |    8 | centre z         | f64  | m, robot base frame                               |
//! |     56 |    8 | radius           | f64  | m, >= 0                                           |
//!
//! A datagram of another length, another magic or version, set reserved bits or bytes, a
//! non-finite or out-of-range centre or radius (|coordinate| <= [`MAX_COORDINATE`],
//! 0 <= radius <= [`MAX_RADIUS`]) is refused with a [`DecodeError`] naming the defect. A sender
//! that lost track of the body sends its last centre with the valid flag cleared (the fields stay
//! finite).
//!
//! # Receiving
//!
//! [`ObstacleReceiver`] owns a non-blocking socket bound to 127.0.0.1 (never another address).
//! Each [`ObstacleSource::poll`] drains what is pending (at most [`MAX_DATAGRAMS_PER_POLL`]) and
//! hands each accepted datagram to the caller, stamped with the caller's time: the receiver reads
//! no clock. Malformed datagrams, duplicates (the body's last sequence number again) and
//! out-of-order ones (a lower sequence number) are dropped and counted in [`Counters`]; nothing
//! in a datagram can make it panic. At most [`MAX_BODIES`] bodies are tracked (first come); a
//! further body's datagrams are dropped and counted. Sequence numbers are per body and must keep
//! increasing across a sender restart: the example sender starts at the microseconds since the
//! UNIX epoch by default for that reason.
//!
//! Polling does not allocate.

use std::io::ErrorKind;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::time::Duration;

/// The first four bytes of every datagram.
pub const MAGIC: [u8; 4] = *b"DSOB";
/// The datagram version this crate writes and reads.
pub const VERSION: u16 = 1;
/// The size of a datagram, bytes.
pub const DATAGRAM_LEN: usize = 64;
/// The largest accepted |centre coordinate|, m (a robot's workspace is a few metres).
pub const MAX_COORDINATE: f64 = 1.0e3;
/// The largest accepted radius, m.
pub const MAX_RADIUS: f64 = 1.0e3;
/// The most bodies a receiver tracks (matches the default filter's obstacle limit).
pub const MAX_BODIES: usize = 16;
/// The most datagrams one poll takes; the rest wait for the next poll, so that a flood cannot
/// stretch a control tick.
pub const MAX_DATAGRAMS_PER_POLL: usize = 1024;

/// Flag bit 0: the body is tracked.
const FLAG_VALID: u16 = 1;

/// One obstacle sample: a sphere in the robot base frame, as carried by a datagram.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    /// Strictly increasing per body.
    pub sequence: u64,
    /// The sender's time of the sample, ns (its own clock; not used for ageing).
    pub source_time_ns: u64,
    /// Which tracked body.
    pub body: u32,
    /// Centre, m, robot base frame.
    pub centre: [f64; 3],
    /// Radius, m.
    pub radius: f64,
    /// Whether the body is tracked; an untracked sample must not be used.
    pub valid: bool,
}

/// An accepted obstacle sample with the time its poll took it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Received {
    /// The sample.
    pub obstacle: Obstacle,
    /// The caller's time when the poll took it (the clock the watchdog ages it by).
    pub received_at: Duration,
}

/// Why a datagram was refused.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// The datagram is not [`DATAGRAM_LEN`] bytes.
    #[error("obstacle datagram of {found} bytes, expected {expected}")]
    WrongLength {
        /// Bytes expected.
        expected: usize,
        /// Bytes received.
        found: usize,
    },
    /// The first four bytes are not [`MAGIC`].
    #[error("obstacle datagram magic {found:02x?}, expected {expected:02x?}")]
    WrongMagic {
        /// The magic expected.
        expected: [u8; 4],
        /// The bytes found.
        found: [u8; 4],
    },
    /// Another datagram version.
    #[error("obstacle datagram version {found}, this receiver reads {supported}")]
    UnsupportedVersion {
        /// The version read.
        supported: u16,
        /// The version found.
        found: u16,
    },
    /// Reserved flag bits or reserved bytes are not zero.
    #[error(
        "obstacle datagram has reserved bits set (flags {flags:#06x}, reserved {reserved:#010x})"
    )]
    ReservedBitsSet {
        /// The flags field.
        flags: u16,
        /// The reserved field.
        reserved: u32,
    },
    /// A centre coordinate or the radius is NaN or infinite.
    #[error("obstacle datagram {what} is not finite")]
    NotFinite {
        /// Which field.
        what: &'static str,
    },
    /// A centre coordinate beyond [`MAX_COORDINATE`].
    #[error("obstacle centre coordinate {value} m beyond +-{MAX_COORDINATE} m")]
    CoordinateOutOfRange {
        /// The coordinate, m.
        value: f64,
    },
    /// A negative radius, or one beyond [`MAX_RADIUS`].
    #[error("obstacle radius {radius} m outside [0, {MAX_RADIUS}] m")]
    RadiusOutOfRange {
        /// The radius, m.
        radius: f64,
    },
}

/// Errors of the stream's sockets and of encoding.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StreamError {
    /// Binding, connecting or configuring a socket failed.
    #[error("obstacle stream socket: {0}")]
    Socket(#[from] std::io::Error),
    /// The sample cannot be encoded (the same checks as decoding).
    #[error("obstacle cannot be sent: {0}")]
    Invalid(#[from] DecodeError),
    /// A sender was asked for an address outside the loopback interface.
    #[error("obstacle stream address {addr} is not on the loopback interface")]
    NotLoopback {
        /// The address asked for.
        addr: SocketAddr,
    },
    /// The socket sent fewer bytes than a datagram.
    #[error("obstacle datagram sent {sent} of {DATAGRAM_LEN} bytes")]
    ShortSend {
        /// Bytes sent.
        sent: usize,
    },
}

impl Obstacle {
    /// Checks the fields that decoding checks.
    pub fn validate(&self) -> Result<(), DecodeError> {
        const AXES: [&str; 3] = ["centre x", "centre y", "centre z"];
        for (value, what) in self.centre.iter().zip(AXES) {
            if !value.is_finite() {
                return Err(DecodeError::NotFinite { what });
            }
            if value.abs() > MAX_COORDINATE {
                return Err(DecodeError::CoordinateOutOfRange { value: *value });
            }
        }
        if !self.radius.is_finite() {
            return Err(DecodeError::NotFinite { what: "radius" });
        }
        if !(0.0..=MAX_RADIUS).contains(&self.radius) {
            return Err(DecodeError::RadiusOutOfRange {
                radius: self.radius,
            });
        }
        Ok(())
    }

    /// Encodes the sample as a version-1 datagram (layout in the module docs).
    pub fn encode(&self) -> Result<[u8; DATAGRAM_LEN], DecodeError> {
        self.validate()?;
        let mut out = [0u8; DATAGRAM_LEN];
        out[0..4].copy_from_slice(&MAGIC);
        out[4..6].copy_from_slice(&VERSION.to_le_bytes());
        let flags = if self.valid { FLAG_VALID } else { 0 };
        out[6..8].copy_from_slice(&flags.to_le_bytes());
        out[8..16].copy_from_slice(&self.sequence.to_le_bytes());
        out[16..24].copy_from_slice(&self.source_time_ns.to_le_bytes());
        out[24..28].copy_from_slice(&self.body.to_le_bytes());
        for (i, c) in self.centre.iter().enumerate() {
            out[32 + 8 * i..40 + 8 * i].copy_from_slice(&c.to_le_bytes());
        }
        out[56..64].copy_from_slice(&self.radius.to_le_bytes());
        Ok(out)
    }

    /// Decodes a datagram, checking length, magic, version, reserved bits and every field.
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        let bytes: &[u8; DATAGRAM_LEN] =
            bytes.try_into().map_err(|_| DecodeError::WrongLength {
                expected: DATAGRAM_LEN,
                found: bytes.len(),
            })?;
        let magic = [bytes[0], bytes[1], bytes[2], bytes[3]];
        if magic != MAGIC {
            return Err(DecodeError::WrongMagic {
                expected: MAGIC,
                found: magic,
            });
        }
        let version = u16::from_le_bytes([bytes[4], bytes[5]]);
        if version != VERSION {
            return Err(DecodeError::UnsupportedVersion {
                supported: VERSION,
                found: version,
            });
        }
        let flags = u16::from_le_bytes([bytes[6], bytes[7]]);
        let reserved = u32_at(bytes, 28);
        if flags & !FLAG_VALID != 0 || reserved != 0 {
            return Err(DecodeError::ReservedBitsSet { flags, reserved });
        }
        let obstacle = Obstacle {
            sequence: u64_at(bytes, 8),
            source_time_ns: u64_at(bytes, 16),
            body: u32_at(bytes, 24),
            centre: [f64_at(bytes, 32), f64_at(bytes, 40), f64_at(bytes, 48)],
            radius: f64_at(bytes, 56),
            valid: flags & FLAG_VALID != 0,
        };
        obstacle.validate()?;
        Ok(obstacle)
    }
}

fn u32_at(b: &[u8; DATAGRAM_LEN], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn u64_at(b: &[u8; DATAGRAM_LEN], at: usize) -> u64 {
    let mut word = [0u8; 8];
    word.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(word)
}

fn f64_at(b: &[u8; DATAGRAM_LEN], at: usize) -> f64 {
    f64::from_bits(u64_at(b, at))
}

/// What a source dropped, by reason, and what it accepted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Datagrams handed to the caller.
    pub accepted: u64,
    /// Not [`DATAGRAM_LEN`] bytes.
    pub wrong_length: u64,
    /// Wrong magic.
    pub wrong_magic: u64,
    /// Another version.
    pub wrong_version: u64,
    /// Reserved bits set, or a non-finite or out-of-range centre or radius.
    pub bad_field: u64,
    /// The body's last sequence number again.
    pub duplicate: u64,
    /// A lower sequence number than the body's last.
    pub out_of_order: u64,
    /// A body beyond the [`MAX_BODIES`] tracked.
    pub too_many_bodies: u64,
    /// Socket errors other than "nothing pending" (the poll stops at the first).
    pub socket_errors: u64,
}

impl Counters {
    /// Every dropped datagram, whatever the reason.
    pub fn dropped(&self) -> u64 {
        self.wrong_length
            + self.wrong_magic
            + self.wrong_version
            + self.bad_field
            + self.duplicate
            + self.out_of_order
            + self.too_many_bodies
    }

    fn count_decode_error(&mut self, error: DecodeError) {
        match error {
            DecodeError::WrongLength { .. } => self.wrong_length += 1,
            DecodeError::WrongMagic { .. } => self.wrong_magic += 1,
            DecodeError::UnsupportedVersion { .. } => self.wrong_version += 1,
            DecodeError::ReservedBitsSet { .. }
            | DecodeError::NotFinite { .. }
            | DecodeError::CoordinateOutOfRange { .. }
            | DecodeError::RadiusOutOfRange { .. } => self.bad_field += 1,
        }
    }
}

/// Where an obstacle stream comes from: the UDP [`ObstacleReceiver`] or a recorded log's
/// replay ([`crate::log::ObstacleReplay`]).
pub trait ObstacleSource {
    /// Takes every sample available by `now` (the caller's clock, time since the run's start),
    /// in arrival order, and passes each accepted one to `accept`. Never blocks; a socket error is
    /// counted, not returned.
    fn poll(&mut self, now: Duration, accept: &mut dyn FnMut(&Received));

    /// The counts so far.
    fn counters(&self) -> Counters;
}

impl<T: ObstacleSource + ?Sized> ObstacleSource for Box<T> {
    fn poll(&mut self, now: Duration, accept: &mut dyn FnMut(&Received)) {
        (**self).poll(now, accept);
    }

    fn counters(&self) -> Counters {
        (**self).counters()
    }
}

/// The last sequence number of each body, and the ordering rule on it: a sample is new when its
/// sequence number is above the body's last.
#[derive(Clone, Debug, Default)]
pub struct SequenceTable {
    bodies: [(u32, u64); MAX_BODIES],
    len: usize,
}

/// What the [`SequenceTable`] says of a sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ordering {
    /// Above the body's last sequence number (or the body's first sample): accept.
    New,
    /// Equal to the body's last.
    Duplicate,
    /// Below the body's last.
    OutOfOrder,
    /// A new body, and [`MAX_BODIES`] are already tracked.
    TooManyBodies,
}

impl SequenceTable {
    /// Classifies the sample and, when new, records its sequence number.
    pub fn admit(&mut self, body: u32, sequence: u64) -> Ordering {
        let tracked = &mut self.bodies[..self.len];
        if let Some(entry) = tracked.iter_mut().find(|(b, _)| *b == body) {
            return match sequence.cmp(&entry.1) {
                std::cmp::Ordering::Greater => {
                    entry.1 = sequence;
                    Ordering::New
                }
                std::cmp::Ordering::Equal => Ordering::Duplicate,
                std::cmp::Ordering::Less => Ordering::OutOfOrder,
            };
        }
        if self.len == MAX_BODIES {
            return Ordering::TooManyBodies;
        }
        self.bodies[self.len] = (body, sequence);
        self.len += 1;
        Ordering::New
    }

    /// Counts a refused sample, returns whether it is accepted.
    pub(crate) fn admit_counted(&mut self, obstacle: &Obstacle, counters: &mut Counters) -> bool {
        match self.admit(obstacle.body, obstacle.sequence) {
            Ordering::New => {
                counters.accepted += 1;
                true
            }
            Ordering::Duplicate => {
                counters.duplicate += 1;
                false
            }
            Ordering::OutOfOrder => {
                counters.out_of_order += 1;
                false
            }
            Ordering::TooManyBodies => {
                counters.too_many_bodies += 1;
                false
            }
        }
    }
}

/// The receiving end: a non-blocking UDP socket on 127.0.0.1 (module docs).
#[derive(Debug)]
pub struct ObstacleReceiver {
    socket: UdpSocket,
    sequences: SequenceTable,
    counters: Counters,
}

impl ObstacleReceiver {
    /// Binds 127.0.0.1:`port` (0: a free port, see [`Self::local_addr`]), non-blocking.
    pub fn bind(port: u16) -> Result<Self, StreamError> {
        let socket = UdpSocket::bind(SocketAddrV4::new(Ipv4Addr::LOCALHOST, port))?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            sequences: SequenceTable::default(),
            counters: Counters::default(),
        })
    }

    /// The bound address.
    pub fn local_addr(&self) -> Result<SocketAddr, StreamError> {
        Ok(self.socket.local_addr()?)
    }
}

impl ObstacleSource for ObstacleReceiver {
    fn poll(&mut self, now: Duration, accept: &mut dyn FnMut(&Received)) {
        // One byte more than a datagram, so that a longer one shows as too long rather than
        // truncated to the right length.
        let mut buffer = [0u8; DATAGRAM_LEN + 1];
        for _ in 0..MAX_DATAGRAMS_PER_POLL {
            let len = match self.socket.recv(&mut buffer) {
                Ok(len) => len,
                Err(e) if e.kind() == ErrorKind::WouldBlock => return,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(_) => {
                    self.counters.socket_errors += 1;
                    return;
                }
            };
            match Obstacle::decode(&buffer[..len]) {
                Ok(obstacle) => {
                    if self.sequences.admit_counted(&obstacle, &mut self.counters) {
                        accept(&Received {
                            obstacle,
                            received_at: now,
                        });
                    }
                }
                Err(error) => self.counters.count_decode_error(error),
            }
        }
    }

    fn counters(&self) -> Counters {
        self.counters
    }
}

/// The sending end: a UDP socket on 127.0.0.1 connected to a receiver's port.
#[derive(Debug)]
pub struct ObstacleSender {
    socket: UdpSocket,
}

impl ObstacleSender {
    /// Connects to `target`, which must be a loopback address.
    pub fn connect(target: SocketAddr) -> Result<Self, StreamError> {
        if !target.ip().is_loopback() {
            return Err(StreamError::NotLoopback { addr: target });
        }
        let local: SocketAddr = match target {
            SocketAddr::V4(_) => SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0).into(),
            SocketAddr::V6(_) => (std::net::Ipv6Addr::LOCALHOST, 0).into(),
        };
        let socket = UdpSocket::bind(local)?;
        socket.connect(target)?;
        Ok(Self { socket })
    }

    /// Encodes and sends one sample.
    pub fn send(&self, obstacle: &Obstacle) -> Result<(), StreamError> {
        let bytes = obstacle.encode()?;
        self.send_bytes(&bytes)
    }

    /// Sends raw bytes as one datagram (tests: malformed datagrams).
    pub fn send_bytes(&self, bytes: &[u8]) -> Result<(), StreamError> {
        let sent = self.socket.send(bytes)?;
        if sent != bytes.len() {
            return Err(StreamError::ShortSend { sent });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn sample() -> Obstacle {
        Obstacle {
            sequence: 0x0102_0304_0506_0708,
            source_time_ns: 42,
            body: 7,
            centre: [0.5, -0.25, 0.125],
            radius: 0.05,
            valid: true,
        }
    }

    #[test]
    fn layout_is_the_documented_one() {
        let bytes = sample().encode().unwrap();
        assert_eq!(&bytes[0..4], b"DSOB");
        assert_eq!(&bytes[4..6], &[1, 0]);
        assert_eq!(&bytes[6..8], &[1, 0]);
        assert_eq!(&bytes[8..16], &[8, 7, 6, 5, 4, 3, 2, 1]);
        assert_eq!(&bytes[24..28], &[7, 0, 0, 0]);
        assert_eq!(&bytes[28..32], &[0, 0, 0, 0]);
        assert_eq!(&bytes[40..48], &(-0.25f64).to_le_bytes());
        assert_eq!(&bytes[56..64], &0.05f64.to_le_bytes());
        assert_eq!(Obstacle::decode(&bytes).unwrap(), sample());
    }

    #[test]
    fn each_defect_has_its_error() {
        let good = sample().encode().unwrap();
        assert!(matches!(
            Obstacle::decode(&good[..63]),
            Err(DecodeError::WrongLength { found: 63, .. })
        ));
        let mut b = good;
        b[0] = b'X';
        assert!(matches!(
            Obstacle::decode(&b),
            Err(DecodeError::WrongMagic { .. })
        ));
        let mut b = good;
        b[4] = 2;
        assert!(matches!(
            Obstacle::decode(&b),
            Err(DecodeError::UnsupportedVersion { found: 2, .. })
        ));
        let mut b = good;
        b[6] = 3;
        assert!(matches!(
            Obstacle::decode(&b),
            Err(DecodeError::ReservedBitsSet { .. })
        ));
        let mut b = good;
        b[56..64].copy_from_slice(&(-0.1f64).to_le_bytes());
        assert!(matches!(
            Obstacle::decode(&b),
            Err(DecodeError::RadiusOutOfRange { .. })
        ));
        let mut b = good;
        b[32..40].copy_from_slice(&f64::NAN.to_le_bytes());
        assert!(matches!(
            Obstacle::decode(&b),
            Err(DecodeError::NotFinite { what: "centre x" })
        ));
        let mut b = good;
        b[48..56].copy_from_slice(&2e3f64.to_le_bytes());
        assert!(matches!(
            Obstacle::decode(&b),
            Err(DecodeError::CoordinateOutOfRange { .. })
        ));
        let bad = Obstacle {
            radius: f64::INFINITY,
            ..sample()
        };
        assert!(matches!(
            bad.encode(),
            Err(DecodeError::NotFinite { what: "radius" })
        ));
    }

    #[test]
    fn sequence_table_orders_per_body_and_caps_bodies() {
        let mut t = SequenceTable::default();
        assert_eq!(t.admit(1, 5), Ordering::New);
        assert_eq!(t.admit(1, 5), Ordering::Duplicate);
        assert_eq!(t.admit(1, 4), Ordering::OutOfOrder);
        assert_eq!(t.admit(2, 0), Ordering::New);
        assert_eq!(t.admit(1, 6), Ordering::New);
        for body in 3..(MAX_BODIES as u32 + 1) {
            assert_eq!(t.admit(body, 0), Ordering::New);
        }
        assert_eq!(t.admit(1000, 0), Ordering::TooManyBodies);
        assert_eq!(t.admit(2, 1), Ordering::New);
    }

    #[test]
    fn sender_refuses_other_addresses() {
        let addr: SocketAddr = "192.0.2.1:9".parse().unwrap();
        assert!(matches!(
            ObstacleSender::connect(addr),
            Err(StreamError::NotLoopback { .. })
        ));
    }
}
