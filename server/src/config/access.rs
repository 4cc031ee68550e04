//! `[lease]` and `[[tokens]]`: who may control the rig, and for how long.

use serde::{Deserialize, Serialize};

/// Control lease.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LeaseConfig {
    /// A lease expires after this long without a command from its holder
    /// (s); so does a place in line without news from its holder.
    pub timeout_s: f64,
    /// Turns (s): with `turn_s > 0` each holding of the lease is a turn of
    /// at most this long, and every turn's end (released, gone silent, run
    /// out, ended or taken over by an admin) resets the rig — the run
    /// stopped and recorded, 0 kPa, the configured reference, method and
    /// gains — before the next in line gets the lease. 0: no turns, no reset
    /// (the lease as before; the line still works).
    pub turn_s: f64,
    /// Warnings before a turn ends (s left): events, and the dashboard's countdown.
    pub warn_s: [f64; 2],
}

impl Default for LeaseConfig {
    fn default() -> Self {
        Self { timeout_s: 30.0, turn_s: 0.0, warn_s: [300.0, 60.0] }
    }
}

/// One access token, stored as its SHA-256.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TokenConfig {
    /// Who holds it (shown as the lease holder; never the token).
    pub name: String,
    /// `viewer`, `operator` or `admin` (any other word is refused when the
    /// file is read, with its line and the allowed roles).
    pub role: fingerlab_proto::Role,
    /// Hex SHA-256 of the token (`fingerlab-server hash-token`).
    pub sha256: String,
}
