//! `[realtime]`: the loop thread's scheduling, and how its priority is spelt.

use serde::{Deserialize, Serialize};

/// Loop thread scheduling (`server/src/rt.rs`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// `"auto"`: SCHED_FIFO 50 for the loop thread and memory locked where
    /// the process may (root, CAP_SYS_NICE, RLIMIT_RTPRIO), else the default
    /// scheduler and one warning; `0`: the default scheduler; `1`-`99`: that
    /// SCHED_FIFO level. The camera process and the vision thread run 10
    /// levels below the loop when it runs SCHED_FIFO.
    pub priority: crate::rt::Priority,
    /// Pin the loop thread to this CPU.
    pub cpu: Option<usize>,
    /// Sleep until this long before a deadline, then spin (us; at most
    /// 2000 and below the period: the bound on the CPU a real-time loop
    /// keeps from others).
    pub spin_us: u64,
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        Self { priority: crate::rt::Priority::Auto, cpu: None, spin_us: 200 }
    }
}

impl Serialize for crate::rt::Priority {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Auto => s.serialize_str("auto"),
            Self::Fixed(p) => s.serialize_i32(*p),
        }
    }
}

impl<'de> Deserialize<'de> for crate::rt::Priority {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Word(String),
            Level(i64),
        }
        let bad = || serde::de::Error::custom("realtime.priority must be \"auto\", 0 (the default scheduler) or a SCHED_FIFO level 1-99");
        match Raw::deserialize(d).map_err(|_| bad())? {
            Raw::Word(w) if w == "auto" => Ok(Self::Auto),
            Raw::Level(p) if (0..=99).contains(&p) => Ok(Self::Fixed(p as i32)),
            _ => Err(bad()),
        }
    }
}
