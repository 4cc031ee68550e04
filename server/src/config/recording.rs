//! `[recorder]` and `[audit]`: what the server writes down, runs and commands.

use serde::{Deserialize, Serialize};

/// Recorder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderConfig {
    /// Flush to the OS at least this often (s); a SIGKILL loses at most this much.
    pub flush_interval_s: f64,
    /// Write each run's `run.mcap` beside its CSV (for Foxglove, Lichtblick, MCAP readers).
    pub mcap: bool,
    /// Annotated camera frames into the MCAP per second (0: none; at most 5).
    pub camera_frames_hz: f64,
    /// Seconds of samples kept for a trip snapshot (`data/snapshots/`; 0: no snapshots; at most 60).
    pub trip_snapshot_s: f64,
    /// Trip snapshots kept: after each one the oldest beyond this many are
    /// removed, so that a rig that trips again and again cannot fill its disk
    /// (0: keep all).
    pub keep_snapshots: usize,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        Self { flush_interval_s: 0.5, mcap: true, camera_frames_hz: 0.0, trip_snapshot_s: 10.0, keep_snapshots: 100 }
    }
}

/// The audit log: every command, accepted or refused (docs/ARCHITECTURE.md, Audit log).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AuditConfig {
    /// `audit.jsonl` is rotated (to `audit.1.jsonl`, ...) before it grows past this many bytes.
    pub max_bytes: u64,
    /// Rotated files kept besides the current one (the oldest beyond are removed).
    pub keep: u32,
}

impl Default for AuditConfig {
    fn default() -> Self {
        Self { max_bytes: 10_000_000, keep: 4 }
    }
}
