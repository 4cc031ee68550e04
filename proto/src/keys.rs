//! Key expressions of one rig (docs/ARCHITECTURE.md, zenoh interface).
//!
//! Everything lives under `fingerlab/<rig>/`. A rig id is 1-64 characters of
//! `a-z`, `0-9`, `-` and `_`, so it can never carry a zenoh wildcard.

use crate::ErrorCode;
use crate::error::ProtoError;

/// The root of every key.
pub const ROOT: &str = "fingerlab";

/// A validated rig id.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct RigId(String);

impl RigId {
    /// Checks a rig id.
    pub fn new(id: &str) -> Result<Self, ProtoError> {
        let ok = !id.is_empty() && id.len() <= 64 && id.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_');
        if ok {
            Ok(Self(id.to_string()))
        } else {
            Err(ProtoError::new(ErrorCode::RigInvalidId, format!("rig id '{id}' must be 1-64 characters of a-z, 0-9, '-' and '_'")).field("rig"))
        }
    }

    /// The id.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for RigId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// Builds the key expressions of one rig.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    base: String,
}

impl Keys {
    /// Keys for `rig`.
    pub fn new(rig: &RigId) -> Self {
        Self { base: format!("{ROOT}/{rig}") }
    }

    fn key(&self, rest: &str) -> String {
        format!("{}/{rest}", self.base)
    }

    /// Stream: one sample per loop step (t, seq, reference, angle, nominal, error).
    pub fn angle(&self) -> String {
        self.key("angle")
    }
    /// Stream: command and measured pressure per loop step.
    pub fn pressure(&self) -> String {
        self.key("pressure")
    }
    /// Stream: run status, method, gains, safety; on change and at 1 Hz.
    pub fn state(&self) -> String {
        self.key("state")
    }
    /// Stream: safety trips, method switches, run start/stop, rejected commands.
    pub fn events(&self) -> String {
        self.key("events")
    }
    /// Query: the write command `name` (see [`crate::Command::key`]).
    pub fn cmd(&self, name: &str) -> String {
        self.key(&format!("cmd/{name}"))
    }
    /// The queryable's key expression for every command.
    pub fn cmd_all(&self) -> String {
        self.key("cmd/**")
    }
    /// Query: the server's status.
    pub fn status(&self) -> String {
        self.key("status")
    }
    /// Query: the gain bounds, methods, presets and limits the dashboard checks against.
    pub fn limits(&self) -> String {
        self.key("limits")
    }
    /// Query (proven like a command): who the caller is for this rig (role, name, whether it may write).
    pub fn session(&self) -> String {
        self.key("session")
    }
    /// Query (proven like a command, admins only): the audit log, `{"schema":1,"since_s":S,"limit":N}`.
    pub fn audit(&self) -> String {
        self.key("audit")
    }
    /// Query: `runs` lists runs; `runs/<id>` is a manifest; `runs/<id>/samples` the samples.
    pub fn runs(&self) -> String {
        self.key("runs")
    }
    /// The queryable's key expression for every runs query.
    pub fn runs_all(&self) -> String {
        self.key("runs/**")
    }
    /// One run's manifest.
    pub fn run(&self, run_id: &str) -> String {
        self.key(&format!("runs/{run_id}"))
    }
    /// One run's samples (CSV).
    pub fn run_samples(&self, run_id: &str) -> String {
        self.key(&format!("runs/{run_id}/samples"))
    }
    /// Query: `snapshots` lists trip snapshots; `snapshots/<id>` one manifest; `snapshots/<id>/samples` its samples.
    pub fn snapshots(&self) -> String {
        self.key("snapshots")
    }
    /// The queryable's key expression for every snapshots query.
    pub fn snapshots_all(&self) -> String {
        self.key("snapshots/**")
    }
    /// Liveliness token: present while the server runs.
    pub fn alive(&self) -> String {
        self.key("alive")
    }
    /// Liveliness of every rig (for discovery).
    pub fn all_alive() -> String {
        format!("{ROOT}/*/alive")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rig_ids_and_keys() {
        let rig = RigId::new("twin").unwrap();
        let k = Keys::new(&rig);
        assert_eq!(k.angle(), "fingerlab/twin/angle");
        assert_eq!(k.cmd("gains"), "fingerlab/twin/cmd/gains");
        assert_eq!(k.run_samples("r1"), "fingerlab/twin/runs/r1/samples");
        for bad in ["", "Twin", "a/b", "*", "a$", &"x".repeat(65)] {
            assert_eq!(RigId::new(bad).unwrap_err().code, "rig.invalid_id", "{bad}");
        }
    }
}
