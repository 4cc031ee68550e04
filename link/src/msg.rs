//! The messages of protocol version 1 (firmware/PROTOCOL.md,
//! "Messages"): what the host sends, what the board answers, their byte
//! layouts (little-endian, fixed length per type).

use crate::frame::{Frame, Packet, VERSION};

/// Message types.
pub mod kind {
    /// Host: scaling and vent timeout.
    pub const CONFIG: u8 = 0x01;
    /// Host: pressure set-point.
    pub const SETPOINT: u8 = 0x02;
    /// Host: keep-alive.
    pub const HEARTBEAT: u8 = 0x03;
    /// Host: a run begins.
    pub const BEGIN: u8 = 0x04;
    /// Board: state and read-back.
    pub const STATUS: u8 = 0x81;
    /// Board: a refused frame.
    pub const ERROR: u8 = 0x82;
}

/// The board's scaling of kPa to its analogue output and its vent timeout (CONFIG).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoardConfig {
    /// No valid frame for this long (ms) and the board vents to 0 kPa.
    pub vent_timeout_ms: u16,
    /// The set-point (0.01 kPa) that `output_max` produces.
    pub full_scale_centi_kpa: u16,
    /// Output counts at full scale (4095 for a 12-bit DAC, 255 for 8-bit PWM).
    pub output_max: u16,
    /// Output counts at 0 kPa.
    pub output_zero: u16,
}

impl BoardConfig {
    /// Output counts for a set-point: `zero + sp * (max - zero) / full_scale`, rounded, at most `max`.
    pub fn counts(&self, centi_kpa: u16) -> u16 {
        let span = u32::from(self.output_max.saturating_sub(self.output_zero));
        let fs = u32::from(self.full_scale_centi_kpa.max(1));
        let c = u32::from(self.output_zero) + (u32::from(centi_kpa) * span + fs / 2) / fs;
        c.min(u32::from(self.output_max)) as u16
    }

    /// Whether the board accepts it: timeout 10..=10000 ms, full scale > 0, max > zero.
    pub fn valid(&self) -> bool {
        (10..=10_000).contains(&self.vent_timeout_ms) && self.full_scale_centi_kpa > 0 && self.output_max > self.output_zero
    }
}

/// Host to board.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HostMsg {
    /// Sent on every (re)connect; until it, the board holds 0 kPa and refuses set-points.
    Config(BoardConfig),
    /// Hold this pressure (0.01 kPa).
    Setpoint {
        /// Set-point in 0.01 kPa.
        centi_kpa: u16,
    },
    /// Nothing to change; keeps the board from venting.
    Heartbeat,
    /// A run begins (a board may log it; a simulated board restarts its plant from `seed`).
    Begin {
        /// The run's seed.
        seed: u64,
    },
}

/// STATUS flags.
pub mod flags {
    /// CONFIG was accepted.
    pub const CONFIGURED: u8 = 1 << 0;
    /// The output is at 0 kPa because heartbeats stopped (or never came).
    pub const VENTED: u8 = 1 << 1;
    /// `pressure` is a sensor reading.
    pub const HAS_PRESSURE: u8 = 1 << 2;
    /// `angle` is a sensor reading.
    pub const HAS_ANGLE: u8 = 1 << 3;
}

/// The board's state after handling a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Status {
    /// [`flags`].
    pub flags: u8,
    /// The set-point held (0.01 kPa).
    pub setpoint_centi_kpa: u16,
    /// Measured pressure (0.01 kPa), if `HAS_PRESSURE`.
    pub pressure_centi_kpa: u16,
    /// Measured angle (urad), if `HAS_ANGLE`.
    pub angle_urad: i32,
}

impl Status {
    /// The pressure (Pa), if measured.
    pub fn pressure_pa(&self) -> Option<f64> {
        (self.flags & flags::HAS_PRESSURE != 0).then(|| f64::from(self.pressure_centi_kpa) * 10.0)
    }

    /// The angle (rad), if measured.
    pub fn angle_rad(&self) -> Option<f64> {
        (self.flags & flags::HAS_ANGLE != 0).then(|| f64::from(self.angle_urad) * 1e-6)
    }
}

/// ERROR codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum ErrorCode {
    /// The packet's version is not the board's (detail: the board's version).
    Version = 1,
    /// Unknown message type (detail: the type).
    UnknownType = 2,
    /// Wrong payload length for the type (detail: the type).
    BadLength = 3,
    /// A set-point before CONFIG.
    NotConfigured = 4,
    /// CONFIG out of range.
    BadConfig = 5,
    /// Set-point above full scale (the board keeps the previous one).
    OutOfRange = 6,
}

impl ErrorCode {
    /// From the wire.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            1 => Self::Version,
            2 => Self::UnknownType,
            3 => Self::BadLength,
            4 => Self::NotConfigured,
            5 => Self::BadConfig,
            6 => Self::OutOfRange,
            _ => return None,
        })
    }

    /// Stable code.
    pub fn code(self) -> &'static str {
        match self {
            Self::Version => "board.version",
            Self::UnknownType => "board.unknown_type",
            Self::BadLength => "board.bad_length",
            Self::NotConfigured => "board.not_configured",
            Self::BadConfig => "board.bad_config",
            Self::OutOfRange => "board.out_of_range",
        }
    }
}

/// Board to host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoardMsg {
    /// The answer to a valid frame.
    Status(Status),
    /// The answer to a refused frame.
    Error {
        /// Why (raw, see [`ErrorCode`]).
        code: u8,
        /// A byte of context.
        detail: u8,
    },
}

/// Why a checked packet is not a message of this version.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum MsgError {
    /// Another protocol version.
    #[error("protocol version {0}, expected {VERSION}")]
    Version(u8),
    /// Unknown type.
    #[error("unknown message type 0x{0:02x}")]
    UnknownType(u8),
    /// Wrong payload length.
    #[error("message type 0x{0:02x} with a wrong payload length")]
    BadLength(u8),
}

impl MsgError {
    /// The ERROR a board answers with.
    pub fn reply(self) -> BoardMsg {
        let (code, detail) = match self {
            Self::Version(_) => (ErrorCode::Version, VERSION),
            Self::UnknownType(t) => (ErrorCode::UnknownType, t),
            Self::BadLength(t) => (ErrorCode::BadLength, t),
        };
        BoardMsg::Error { code: code as u8, detail }
    }
}

fn u16_at(p: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([p[i], p[i + 1]])
}

fn expect(p: &Packet, len: usize) -> Result<&[u8], MsgError> {
    if p.version != VERSION {
        return Err(MsgError::Version(p.version));
    }
    let pl = p.payload();
    if pl.len() == len { Ok(pl) } else { Err(MsgError::BadLength(p.kind)) }
}

impl HostMsg {
    /// The packet with sequence number `seq`.
    pub fn packet(&self, seq: u16) -> Packet {
        match *self {
            Self::Config(c) => {
                let mut b = [0u8; 8];
                b[0..2].copy_from_slice(&c.vent_timeout_ms.to_le_bytes());
                b[2..4].copy_from_slice(&c.full_scale_centi_kpa.to_le_bytes());
                b[4..6].copy_from_slice(&c.output_max.to_le_bytes());
                b[6..8].copy_from_slice(&c.output_zero.to_le_bytes());
                Packet::new(kind::CONFIG, seq, &b)
            }
            Self::Setpoint { centi_kpa } => Packet::new(kind::SETPOINT, seq, &centi_kpa.to_le_bytes()),
            Self::Heartbeat => Packet::new(kind::HEARTBEAT, seq, &[]),
            Self::Begin { seed } => Packet::new(kind::BEGIN, seq, &seed.to_le_bytes()),
        }
    }

    /// The frame with sequence number `seq`.
    pub fn encode(&self, seq: u16) -> Frame {
        self.packet(seq).encode()
    }

    /// Reads a checked packet.
    pub fn parse(p: &Packet) -> Result<Self, MsgError> {
        match p.kind {
            kind::CONFIG => {
                let b = expect(p, 8)?;
                Ok(Self::Config(BoardConfig {
                    vent_timeout_ms: u16_at(b, 0),
                    full_scale_centi_kpa: u16_at(b, 2),
                    output_max: u16_at(b, 4),
                    output_zero: u16_at(b, 6),
                }))
            }
            kind::SETPOINT => Ok(Self::Setpoint { centi_kpa: u16_at(expect(p, 2)?, 0) }),
            kind::HEARTBEAT => expect(p, 0).map(|_| Self::Heartbeat),
            kind::BEGIN => {
                let b = expect(p, 8)?;
                let mut s = [0u8; 8];
                s.copy_from_slice(b);
                Ok(Self::Begin { seed: u64::from_le_bytes(s) })
            }
            _ if p.version != VERSION => Err(MsgError::Version(p.version)),
            k => Err(MsgError::UnknownType(k)),
        }
    }
}

impl BoardMsg {
    /// The packet with sequence number `seq` (a reply carries the seq of the frame it answers).
    pub fn packet(&self, seq: u16) -> Packet {
        match *self {
            Self::Status(s) => {
                let mut b = [0u8; 9];
                b[0] = s.flags;
                b[1..3].copy_from_slice(&s.setpoint_centi_kpa.to_le_bytes());
                b[3..5].copy_from_slice(&s.pressure_centi_kpa.to_le_bytes());
                b[5..9].copy_from_slice(&s.angle_urad.to_le_bytes());
                Packet::new(kind::STATUS, seq, &b)
            }
            Self::Error { code, detail } => Packet::new(kind::ERROR, seq, &[code, detail]),
        }
    }

    /// The frame with sequence number `seq`.
    pub fn encode(&self, seq: u16) -> Frame {
        self.packet(seq).encode()
    }

    /// Reads a checked packet.
    pub fn parse(p: &Packet) -> Result<Self, MsgError> {
        match p.kind {
            kind::STATUS => {
                let b = expect(p, 9)?;
                Ok(Self::Status(Status {
                    flags: b[0],
                    setpoint_centi_kpa: u16_at(b, 1),
                    pressure_centi_kpa: u16_at(b, 3),
                    angle_urad: i32::from_le_bytes([b[5], b[6], b[7], b[8]]),
                }))
            }
            kind::ERROR => {
                let b = expect(p, 2)?;
                Ok(Self::Error { code: b[0], detail: b[1] })
            }
            _ if p.version != VERSION => Err(MsgError::Version(p.version)),
            k => Err(MsgError::UnknownType(k)),
        }
    }
}

/// A set-point in Pa as it travels: 0.01 kPa steps, rounded, clamped to `0..=655.35 kPa`; NaN is 0.
pub fn centi_kpa(u_pa: f64) -> u16 {
    if u_pa.is_nan() { 0 } else { (u_pa / 10.0).round().clamp(0.0, f64::from(u16::MAX)) as u16 }
}
