//! `[twin]` and `[serial]`: the two backends the loop can drive.

use std::path::PathBuf;

use fingerlab_control::TwinParams;
use serde::{Deserialize, Serialize};

/// The twin backend.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TwinConfig {
    /// The twin's parameters (docs/MODEL.md §7), `[twin.plant]`.
    pub plant: TwinParams,
    /// Seed of a run that names none.
    pub seed: u64,
    /// Start every run from a fresh twin seeded with the run's seed, so a
    /// server run reproduces `fingerlab sim` with the same seed.
    pub reset_on_run: bool,
}

impl Default for TwinConfig {
    fn default() -> Self {
        Self { plant: TwinParams::default(), seed: 0, reset_on_run: true }
    }
}

/// The serial backend: the rig's microcontroller behind a USB serial device,
/// link protocol v1 (firmware/PROTOCOL.md); `deploy/serial.toml`
/// shows these defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SerialConfig {
    /// The device, e.g. `/dev/ttyACM0` (better a stable `/dev/serial/by-id/...` path).
    pub device: PathBuf,
    /// Baud rate.
    pub baud: u32,
    /// Send a HEARTBEAT when nothing else was sent for this long (s), while the loop lives.
    pub heartbeat_period_s: f64,
    /// The board vents to 0 kPa after this long without a valid frame (s; sent to it in CONFIG).
    pub vent_timeout_s: f64,
    /// A command's reply counts as lost after this long (s; at most half a loop period is waited).
    pub reply_timeout_s: f64,
    /// Try to open the device again this often while it is away (s).
    pub reconnect_interval_s: f64,
    /// The board's scaling of kPa to its DAC/PWM output.
    pub scaling: SerialScaling,
}

impl Default for SerialConfig {
    fn default() -> Self {
        Self {
            device: PathBuf::from("/dev/ttyACM0"),
            baud: 115_200,
            heartbeat_period_s: 0.1,
            vent_timeout_s: 0.3,
            reply_timeout_s: 0.02,
            reconnect_interval_s: 0.2,
            scaling: SerialScaling::default(),
        }
    }
}

/// kPa to output counts on the board: `zero + kPa * (max - zero) / full_scale_kpa`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SerialScaling {
    /// The pressure the regulator gives at full output (kPa; SMC ITV0010: 100 kPa at 10 V).
    pub full_scale_kpa: f64,
    /// Output counts at full scale (4095: 12-bit DAC; 255: 8-bit PWM).
    pub output_max: u16,
    /// Output counts at 0 kPa.
    pub output_zero: u16,
}

impl Default for SerialScaling {
    fn default() -> Self {
        Self { full_scale_kpa: 100.0, output_max: 4095, output_zero: 0 }
    }
}

impl SerialConfig {
    /// What CONFIG tells the board.
    pub fn board_config(&self) -> fingerlab_link::BoardConfig {
        fingerlab_link::BoardConfig {
            vent_timeout_ms: (self.vent_timeout_s * 1e3).round() as u16,
            full_scale_centi_kpa: fingerlab_link::msg::centi_kpa(self.scaling.full_scale_kpa * 1e3),
            output_max: self.scaling.output_max,
            output_zero: self.scaling.output_zero,
        }
    }
}
