//! The serial frame protocol between the host and the STM32 motor board.
//!
//! # Frame layout
//!
//! Every frame, in either direction, is
//!
//! | bytes | field | value |
//! |---|---|---|
//! | 2 | header | `0xAA 0x55` |
//! | 1 | type | see below |
//! | 1 | length | number of payload bytes (fixed per type) |
//! | length | payload | little-endian fields (the STM32's native order) |
//! | 1 | checksum | CRC-8 (polynomial `0x07`, initial value `0x00`, no reflection, no final XOR) over type, length and payload |
//! | 1 | tail | `0x0D` |
//!
//! # Frame types
//!
//! | type | direction | payload (length) | meaning |
//! |---|---|---|---|
//! | `0x01` | host to board | `vx: i16` mm/s, `vy: i16` mm/s, `wz: i16` mrad/s (6) | body velocity command, held until the next one |
//! | `0x02` | host to board | none (0) | stop: zero velocity, motors braked |
//! | `0x81` | board to host | `time: u32` ms (board clock, wrapping), `vx: i16` mm/s, `vy: i16` mm/s, `wz: i16` mrad/s (10) | measured body velocity from the wheel encoders |
//! | `0x82` | board to host | `voltage: u16` mV, `flags: u8` (3) | battery and state: flag bit 0 motor fault, bit 1 emergency stop, bit 2 low battery |
//!
//! The host integrates odometry from successive `0x81` frames over the board's clock (see
//! [`crate::serial`]). Velocities use the body frame of [`crate::kinematics`] (x forward, y
//! left, yaw counter-clockwise).
//!
//! # Decoding a stream
//!
//! [`FrameDecoder`] takes bytes as they arrive in chunks of any size and yields whole messages.
//! It resynchronises on the header after any damage and counts what it rejects
//! ([`DecoderStats`]): frames whose checksum fails, frames cut short by the start of a new
//! frame, frames with an unknown type, a wrong length or a bad tail, and stray bytes outside any
//! frame.
//!
//! ```
//! use sg_robot::protocol::{encode, FrameDecoder, Message, VelocityCommand};
//!
//! let command = Message::Velocity(VelocityCommand { vx_mm_s: 250, vy_mm_s: -40, wz_mrad_s: 300 });
//! let mut bytes = vec![0x13, 0x37]; // garbage before the frame
//! bytes.extend(encode(&command));
//! let mut decoder = FrameDecoder::new();
//! let (first, rest) = bytes.split_at(5); // arrives in two chunks
//! assert!(decoder.push(first).is_empty());
//! assert_eq!(decoder.push(rest), vec![command]);
//! assert_eq!(decoder.stats().garbage_bytes, 2);
//! ```

use crate::kinematics::Twist;

/// The two header bytes that start every frame.
pub const HEADER: [u8; 2] = [0xAA, 0x55];
/// The byte that ends every frame.
pub const TAIL: u8 = 0x0D;
/// Frame type of [`Message::Velocity`].
pub const TYPE_VELOCITY: u8 = 0x01;
/// Frame type of [`Message::Stop`].
pub const TYPE_STOP: u8 = 0x02;
/// Frame type of [`Message::Odometry`].
pub const TYPE_ODOMETRY: u8 = 0x81;
/// Frame type of [`Message::Battery`].
pub const TYPE_BATTERY: u8 = 0x82;
/// Bytes around the payload: header (2), type, length, checksum, tail.
pub const FRAME_OVERHEAD: usize = 6;
/// Length of the longest frame (odometry).
pub const MAX_FRAME_LEN: usize = 10 + FRAME_OVERHEAD;
/// Battery flag: a motor or driver fault is active.
pub const FLAG_MOTOR_FAULT: u8 = 1 << 0;
/// Battery flag: the emergency stop is engaged.
pub const FLAG_EMERGENCY_STOP: u8 = 1 << 1;
/// Battery flag: the battery is low.
pub const FLAG_LOW_BATTERY: u8 = 1 << 2;

/// A body velocity command in the protocol's integer units.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct VelocityCommand {
    /// Forward velocity, mm/s.
    pub vx_mm_s: i16,
    /// Leftward velocity, mm/s.
    pub vy_mm_s: i16,
    /// Yaw rate, mrad/s.
    pub wz_mrad_s: i16,
}

/// A twist component does not fit the protocol's int16 range.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("twist ({vx}, {vy}, {wz}) does not fit int16 mm/s and mrad/s (|v| <= 32.767 m/s, |w| <= 32.767 rad/s, finite)")]
pub struct OutOfRange {
    /// Requested vx, m/s.
    pub vx: f64,
    /// Requested vy, m/s.
    pub vy: f64,
    /// Requested wz, rad/s.
    pub wz: f64,
}

fn to_milli(value: f64) -> Option<i16> {
    let scaled = (value * 1000.0).round();
    if scaled.is_finite() && scaled >= f64::from(i16::MIN) && scaled <= f64::from(i16::MAX) {
        Some(scaled as i16)
    } else {
        None
    }
}

impl VelocityCommand {
    /// Rounds a twist to the nearest mm/s and mrad/s.
    pub fn from_twist(twist: Twist) -> Result<Self, OutOfRange> {
        let err = OutOfRange {
            vx: twist.vx,
            vy: twist.vy,
            wz: twist.wz,
        };
        Ok(Self {
            vx_mm_s: to_milli(twist.vx).ok_or(err)?,
            vy_mm_s: to_milli(twist.vy).ok_or(err)?,
            wz_mrad_s: to_milli(twist.wz).ok_or(err)?,
        })
    }

    /// The twist in SI units.
    pub fn to_twist(self) -> Twist {
        Twist::new(
            f64::from(self.vx_mm_s) / 1000.0,
            f64::from(self.vy_mm_s) / 1000.0,
            f64::from(self.wz_mrad_s) / 1000.0,
        )
    }
}

/// Measured body velocity reported by the board.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OdometryFeedback {
    /// Board clock, milliseconds (wraps at 2^32).
    pub time_ms: u32,
    /// Measured velocity.
    pub velocity: VelocityCommand,
}

/// Battery and state report of the board.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BatteryFeedback {
    /// Battery voltage, millivolts.
    pub millivolts: u16,
    /// State flags ([`FLAG_MOTOR_FAULT`], [`FLAG_EMERGENCY_STOP`], [`FLAG_LOW_BATTERY`]).
    pub flags: u8,
}

/// One protocol message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Message {
    /// Host to board: body velocity command.
    Velocity(VelocityCommand),
    /// Host to board: stop.
    Stop,
    /// Board to host: measured velocity.
    Odometry(OdometryFeedback),
    /// Board to host: battery and state.
    Battery(BatteryFeedback),
}

impl Message {
    /// The frame type byte.
    pub fn frame_type(&self) -> u8 {
        match self {
            Message::Velocity(_) => TYPE_VELOCITY,
            Message::Stop => TYPE_STOP,
            Message::Odometry(_) => TYPE_ODOMETRY,
            Message::Battery(_) => TYPE_BATTERY,
        }
    }
}

/// Payload length of a frame type, or `None` for an unknown type.
pub fn payload_len(frame_type: u8) -> Option<usize> {
    match frame_type {
        TYPE_VELOCITY => Some(6),
        TYPE_STOP => Some(0),
        TYPE_ODOMETRY => Some(10),
        TYPE_BATTERY => Some(3),
        _ => None,
    }
}

/// CRC-8 with polynomial `0x07`, initial value 0 (CRC-8/SMBUS).
pub fn crc8(bytes: &[u8]) -> u8 {
    let mut crc = 0u8;
    for &byte in bytes {
        crc ^= byte;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x07
            } else {
                crc << 1
            };
        }
    }
    crc
}

fn payload(message: &Message) -> Vec<u8> {
    let mut out = Vec::with_capacity(10);
    let velocity = |out: &mut Vec<u8>, v: &VelocityCommand| {
        out.extend_from_slice(&v.vx_mm_s.to_le_bytes());
        out.extend_from_slice(&v.vy_mm_s.to_le_bytes());
        out.extend_from_slice(&v.wz_mrad_s.to_le_bytes());
    };
    match message {
        Message::Velocity(v) => velocity(&mut out, v),
        Message::Stop => {}
        Message::Odometry(o) => {
            out.extend_from_slice(&o.time_ms.to_le_bytes());
            velocity(&mut out, &o.velocity);
        }
        Message::Battery(b) => {
            out.extend_from_slice(&b.millivolts.to_le_bytes());
            out.push(b.flags);
        }
    }
    out
}

/// Encodes one message as a complete frame.
pub fn encode(message: &Message) -> Vec<u8> {
    let body = payload(message);
    let mut frame = Vec::with_capacity(body.len() + FRAME_OVERHEAD);
    frame.extend_from_slice(&HEADER);
    frame.push(message.frame_type());
    // Payloads are at most 10 bytes, so the length always fits.
    frame.push(body.len() as u8);
    frame.extend_from_slice(&body);
    let crc = crc8(&frame[2..]);
    frame.push(crc);
    frame.push(TAIL);
    frame
}

/// Why a single frame was rejected by [`decode_frame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// Fewer bytes than the frame needs.
    #[error("frame truncated: {got} bytes, need {need}")]
    Truncated {
        /// Bytes present.
        got: usize,
        /// Bytes needed.
        need: usize,
    },
    /// The first two bytes are not the header.
    #[error("frame does not start with 0xAA 0x55")]
    BadHeader,
    /// Unknown frame type.
    #[error("unknown frame type 0x{0:02X}")]
    UnknownType(u8),
    /// The length byte does not match the frame type.
    #[error(
        "frame type 0x{frame_type:02X} needs {expected} payload bytes, length byte says {got}"
    )]
    BadLength {
        /// Frame type.
        frame_type: u8,
        /// Length the type needs.
        expected: usize,
        /// Length byte received.
        got: usize,
    },
    /// The checksum does not match.
    #[error("checksum 0x{got:02X} does not match computed 0x{computed:02X}")]
    BadChecksum {
        /// Received checksum.
        got: u8,
        /// Computed checksum.
        computed: u8,
    },
    /// The tail byte is wrong.
    #[error("tail byte 0x{0:02X} is not 0x0D")]
    BadTail(u8),
}

fn le_i16(bytes: &[u8], at: usize) -> i16 {
    i16::from_le_bytes([bytes[at], bytes[at + 1]])
}

fn parse_payload(frame_type: u8, body: &[u8]) -> Message {
    let velocity = |at: usize| VelocityCommand {
        vx_mm_s: le_i16(body, at),
        vy_mm_s: le_i16(body, at + 2),
        wz_mrad_s: le_i16(body, at + 4),
    };
    match frame_type {
        TYPE_VELOCITY => Message::Velocity(velocity(0)),
        TYPE_ODOMETRY => Message::Odometry(OdometryFeedback {
            time_ms: u32::from_le_bytes([body[0], body[1], body[2], body[3]]),
            velocity: velocity(4),
        }),
        TYPE_BATTERY => Message::Battery(BatteryFeedback {
            millivolts: u16::from_le_bytes([body[0], body[1]]),
            flags: body[2],
        }),
        _ => Message::Stop,
    }
}

/// Decodes one complete frame (exactly the frame's bytes, or more: extra bytes are ignored).
/// Returns the message and the number of bytes the frame used.
pub fn decode_frame(bytes: &[u8]) -> Result<(Message, usize), FrameError> {
    if bytes.len() < 4 {
        return Err(FrameError::Truncated {
            got: bytes.len(),
            need: FRAME_OVERHEAD,
        });
    }
    if bytes[..2] != HEADER {
        return Err(FrameError::BadHeader);
    }
    let frame_type = bytes[2];
    let expected = payload_len(frame_type).ok_or(FrameError::UnknownType(frame_type))?;
    let got = usize::from(bytes[3]);
    if got != expected {
        return Err(FrameError::BadLength {
            frame_type,
            expected,
            got,
        });
    }
    let total = expected + FRAME_OVERHEAD;
    if bytes.len() < total {
        return Err(FrameError::Truncated {
            got: bytes.len(),
            need: total,
        });
    }
    let tail = bytes[total - 1];
    if tail != TAIL {
        return Err(FrameError::BadTail(tail));
    }
    let computed = crc8(&bytes[2..4 + expected]);
    let received = bytes[4 + expected];
    if computed != received {
        return Err(FrameError::BadChecksum {
            got: received,
            computed,
        });
    }
    Ok((parse_payload(frame_type, &bytes[4..4 + expected]), total))
}

/// Counters of a [`FrameDecoder`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecoderStats {
    /// Frames decoded successfully.
    pub frames_ok: u64,
    /// Complete frames (correct tail, no header inside) whose checksum failed.
    pub bad_checksum: u64,
    /// Frames cut short: a new header started before the frame was complete, or the stream
    /// ended (see [`FrameDecoder::finish`]) in the middle of one.
    pub truncated: u64,
    /// Frames with an unknown type, a length that does not match the type, or a bad tail.
    pub malformed: u64,
    /// Bytes outside any frame that were skipped while looking for a header.
    pub garbage_bytes: u64,
}

impl DecoderStats {
    /// Frames rejected for any reason (checksum, truncation, malformation).
    pub fn rejected_frames(&self) -> u64 {
        self.bad_checksum + self.truncated + self.malformed
    }
}

/// A streaming decoder: push bytes as they arrive, get whole messages out.
#[derive(Debug, Clone, Default)]
pub struct FrameDecoder {
    buffer: Vec<u8>,
    stats: DecoderStats,
}

/// Position of the first header at or after `from` in `bytes`.
fn find_header(bytes: &[u8], from: usize) -> Option<usize> {
    if bytes.len() < 2 {
        return None;
    }
    (from..bytes.len() - 1).find(|&k| bytes[k] == HEADER[0] && bytes[k + 1] == HEADER[1])
}

impl FrameDecoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// The counters so far.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Bytes waiting for the rest of their frame.
    pub fn pending(&self) -> usize {
        self.buffer.len()
    }

    /// Feeds bytes; returns the messages completed by them, in order.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Message> {
        self.buffer.extend_from_slice(bytes);
        let mut messages = Vec::new();
        let mut start = 0usize;
        loop {
            let buf = &self.buffer[start..];
            // Skip to a header.
            match find_header(buf, 0) {
                Some(0) => {}
                Some(k) => {
                    self.stats.garbage_bytes += k as u64;
                    start += k;
                    continue;
                }
                None => {
                    // Keep a trailing 0xAA: it may be the first header byte.
                    let keep = usize::from(buf.last() == Some(&HEADER[0]));
                    let skip = buf.len() - keep;
                    self.stats.garbage_bytes += skip as u64;
                    start += skip;
                    break;
                }
            }
            if buf.len() < 4 {
                break;
            }
            let frame_type = buf[2];
            let length = usize::from(buf[3]);
            let expected = payload_len(frame_type);
            if expected != Some(length) {
                // Unknown type or wrong length: a header inside means this frame was cut short.
                if let Some(k) = find_header(buf, 2) {
                    self.stats.truncated += 1;
                    start += k;
                } else if buf.len() < MAX_FRAME_LEN {
                    // A new header may still arrive within the longest frame's span.
                    break;
                } else {
                    self.stats.malformed += 1;
                    start += 2;
                }
                continue;
            }
            let total = length + FRAME_OVERHEAD;
            if buf.len() < total {
                // A complete, valid frame starting inside this one's span means this one was cut
                // short (without this, a short frame right after a cut would wait for bytes
                // that never come).
                if let Some(k) = find_header(buf, 2) {
                    if decode_frame(&buf[k..]).is_ok() {
                        self.stats.truncated += 1;
                        start += k;
                        continue;
                    }
                }
                break;
            }
            match decode_frame(&buf[..total]) {
                Ok((message, used)) => {
                    self.stats.frames_ok += 1;
                    messages.push(message);
                    start += used;
                }
                Err(error) => {
                    let inner = find_header(&buf[..total], 2);
                    // A header inside the frame's span means it was cut short by a new frame
                    // (whatever byte happens to sit at its tail position).
                    match (inner, error) {
                        (Some(_), _) => self.stats.truncated += 1,
                        (None, FrameError::BadChecksum { .. }) => self.stats.bad_checksum += 1,
                        (None, _) => self.stats.malformed += 1,
                    }
                    // Never skip past an inner header: the next good frame may start there.
                    start += match (inner, error) {
                        (Some(k), _) => k,
                        (None, FrameError::BadChecksum { .. }) => total,
                        (None, _) => 2,
                    };
                }
            }
        }
        self.buffer.drain(..start);
        messages
    }

    /// Declares the end of the stream (or a receive timeout): an incomplete frame still buffered
    /// is counted as truncated (a lone trailing header byte as garbage) and dropped.
    pub fn finish(&mut self) {
        match self.buffer.len() {
            0 => {}
            1 => self.stats.garbage_bytes += 1,
            _ => self.stats.truncated += 1,
        }
        self.buffer.clear();
    }
}
