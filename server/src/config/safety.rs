//! `[safety]`: the safety supervisor.

use serde::{Deserialize, Serialize};

/// The safety supervisor (docs/ARCHITECTURE.md, Safety).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Upper command limit (kPa); the regulator's range.
    pub u_max_kpa: f64,
    /// Largest command change per second (kPa/s).
    pub slew_kpa_per_s: f64,
    /// Consecutive silent backend periods that trip the safe state.
    pub backend_silent_periods: u32,
    /// How long the regulator may hold a stale command (ms): the deadline
    /// watchdog trips when no loop step has run for this long (time, not
    /// periods; docs/ARCHITECTURE.md, Safety, gives the figure).
    pub max_stale_command_ms: f64,
    /// Replaced by `max_stale_command_ms` (the deadline watchdog counts
    /// time, not periods): still read so that old files load, but ignored,
    /// and warned about at start.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deadline_miss_periods: Option<u32>,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self { u_max_kpa: 60.0, slew_kpa_per_s: 1000.0, backend_silent_periods: 3, max_stale_command_ms: 100.0, deadline_miss_periods: None }
    }
}

impl SafetyConfig {
    /// The deadline watchdog's time.
    pub fn max_stale_command(&self) -> std::time::Duration {
        std::time::Duration::from_secs_f64(self.max_stale_command_ms / 1e3)
    }

    /// The warning at start for a file that still sets `deadline_miss_periods`.
    pub fn deprecation_warning(&self) -> Option<String> {
        self.deadline_miss_periods.map(|n| {
            format!(
                "WARNING: safety.deadline_miss_periods = {n} is ignored: the deadline watchdog counts time, not periods; \
                 set safety.max_stale_command_ms (now {} ms) instead",
                self.max_stale_command_ms
            )
        })
    }
}
