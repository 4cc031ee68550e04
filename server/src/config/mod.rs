//! The server's one typed configuration, loaded from TOML. Every default sits
//! in the `Default` impls of this module, one file per section (or small
//! group of sections); `deploy/twin.toml` mirrors them (a test keeps the two
//! equal). The checks of values that serde cannot make are in `checks`.

mod access;
mod backends;
mod camera;
mod checks;
mod http;
mod realtime;
mod recording;
mod safety;
mod zenoh;

use std::path::{Path, PathBuf};

use fingerlab_control::{GainUpdate, Gains, Method};
use serde::{Deserialize, Serialize};

pub use access::{LeaseConfig, TokenConfig};
pub use backends::{SerialConfig, SerialScaling, TwinConfig};
pub use camera::CameraConfig;
pub use checks::is_loopback_endpoint;
pub use http::{HttpConfig, HttpTls};
pub use realtime::RealtimeConfig;
pub use recording::{AuditConfig, RecorderConfig};
pub use safety::SafetyConfig;
pub use zenoh::{ZenohConfig, ZenohMode, ZenohTls};

/// Everything the server is configured with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServerConfig {
    /// Rig id: the `<rig>` of every key expression.
    pub rig: String,
    /// Loop rate (Hz); also the controller's and the twin's `1/dt`.
    pub rate_hz: f64,
    /// Backend: `twin` (the digital twin of docs/MODEL.md §7) or `serial`
    /// (the rig's microcontroller, `[serial]`).
    pub backend: BackendKind,
    /// Where the loop's angle comes from: `camera` (frames from the camera
    /// process through iceoryx2 and the vision, `[camera]`) or `twin` (the
    /// twin's measurement model, no images; also runs at up to 1 kHz).
    pub measurement: MeasurementKind,
    /// The method at start (docs/MODEL.md §6).
    pub method: Method,
    /// The reference installed at start: a preset name or a trajectory file.
    pub reference: String,
    /// The gains at start (any subset of Table 1's, the rest default).
    pub gains: GainUpdate,
    /// Where runs are recorded.
    pub data_dir: PathBuf,
    /// zenoh session settings.
    pub zenoh: ZenohConfig,
    /// HTTP interface and dashboard (docs/ARCHITECTURE.md, HTTP interface).
    pub http: HttpConfig,
    /// The twin backend.
    pub twin: TwinConfig,
    /// The serial backend (firmware/PROTOCOL.md).
    pub serial: SerialConfig,
    /// The camera process and the vision (`measurement = "camera"`).
    pub camera: CameraConfig,
    /// The safety supervisor.
    pub safety: SafetyConfig,
    /// Control lease.
    pub lease: LeaseConfig,
    /// Loop thread scheduling.
    pub realtime: RealtimeConfig,
    /// Recorder.
    pub recorder: RecorderConfig,
    /// The audit log of commands (`data/audit.jsonl`).
    pub audit: AuditConfig,
    /// Access tokens (hashes only). Without any, the server binds loopback only.
    pub tokens: Vec<TokenConfig>,
    /// Accept `cmd/fault` (fault injection, for tests only).
    pub fault_injection: bool,
}

/// Which plant the loop drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// The digital twin (docs/MODEL.md §7).
    Twin,
    /// The rig's microcontroller over a serial device (`[serial]`).
    Serial,
}

impl BackendKind {
    /// The name, as in the config and in `status.backend`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Twin => "twin",
            Self::Serial => "serial",
        }
    }
}

impl std::fmt::Display for BackendKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Where the loop's angle comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MeasurementKind {
    /// Camera frames through iceoryx2 and the vision (`[camera]`).
    Camera,
    /// The backend's own angle: the twin's measurement model, or the angle a
    /// simulated board (`fingerlab-mcu-sim`) reports; no images.
    Twin,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            rig: "twin".into(),
            rate_hz: 30.0,
            backend: BackendKind::Twin,
            measurement: MeasurementKind::Camera,
            method: Method::Proposed,
            reference: "staircase".into(),
            gains: GainUpdate::default(),
            data_dir: PathBuf::from("data"),
            zenoh: ZenohConfig::default(),
            http: HttpConfig::default(),
            twin: TwinConfig::default(),
            serial: SerialConfig::default(),
            camera: CameraConfig::default(),
            safety: SafetyConfig::default(),
            lease: LeaseConfig::default(),
            realtime: RealtimeConfig::default(),
            recorder: RecorderConfig::default(),
            audit: AuditConfig::default(),
            tokens: Vec::new(),
            fault_injection: false,
        }
    }
}

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this configuration.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// serde's message with line and column.
        message: String,
    },
    /// A value is out of range.
    #[error("config: {0}")]
    Invalid(String),
}

impl ServerConfig {
    /// Loads a TOML file; fields it leaves out take their defaults.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.into(), source })?;
        toml::from_str(&text).map_err(|e| ConfigError::Parse { path: path.into(), message: e.to_string() })
    }

    /// The admissible gains at start.
    pub fn start_gains(&self) -> Result<Gains, ConfigError> {
        self.gains.apply(&Gains::default()).map_err(|e| ConfigError::Invalid(format!("gains.{}: {e}", e.field())))
    }
}

#[cfg(test)]
mod tests;
