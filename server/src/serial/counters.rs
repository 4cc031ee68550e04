//! The serial link's counters (atomics behind an `Arc`, shared by the link
//! threads, the loop and any reader: `status.link`, `/metrics`) and the sink
//! for its events.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use fingerlab_proto::LinkStats;

/// Link counters, shared by the link threads, the loop and the readers.
#[derive(Debug, Default)]
pub struct LinkCounters {
    /// Frames written to the device.
    pub frames_sent: AtomicU64,
    /// Valid frames received.
    pub frames_received: AtomicU64,
    /// Received frames whose CRC did not match.
    pub bad_checksum: AtomicU64,
    /// Received chunks that were not frames (garbage, short, overlong) or not v1 messages.
    pub bad_frames: AtomicU64,
    /// Received bytes thrown away (garbage), counted as they come.
    pub bad_bytes: AtomicU64,
    /// Set-points whose reply did not come within the reply timeout.
    pub timeouts: AtomicU64,
    /// ERROR replies from the board.
    pub board_errors: AtomicU64,
    /// Successful re-opens of the device after it went away.
    pub reconnects: AtomicU64,
    /// Frames the loop could not queue (link thread behind) or the device did not take.
    pub dropped: AtomicU64,
    /// The device is open.
    pub connected: AtomicBool,
    /// The board accepted CONFIG on this connection.
    pub configured: AtomicBool,
    /// Where link events go (`link.up`, `link.down`, `link.unavailable`).
    pub notice: Notice,
    /// The board answered NOT_CONFIGURED (it restarted): send CONFIG again.
    pub(super) reconfigure: AtomicBool,
}

/// A sink for link events: `(code, sentence)`, set once (the handler's events).
#[derive(Default)]
pub struct Notice(std::sync::OnceLock<Box<dyn Fn(&'static str, String) + Send + Sync>>);

impl std::fmt::Debug for Notice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.get().is_some() { "Notice(set)" } else { "Notice(unset)" })
    }
}

impl Notice {
    /// Sends link events to `f` from now on.
    pub fn set(&self, f: Box<dyn Fn(&'static str, String) + Send + Sync>) {
        let _ = self.0.set(f);
    }

    pub(super) fn send(&self, code: &'static str, message: String) {
        if let Some(f) = self.0.get() {
            f(code, message);
        }
    }
}

impl LinkCounters {
    /// A snapshot for `status`.
    pub fn snapshot(&self, device: &str) -> LinkStats {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        LinkStats {
            device: device.into(),
            connected: self.connected.load(Ordering::Relaxed),
            configured: self.configured.load(Ordering::Relaxed),
            frames_sent: g(&self.frames_sent),
            frames_received: g(&self.frames_received),
            bad_checksum: g(&self.bad_checksum),
            bad_frames: g(&self.bad_frames),
            bad_bytes: g(&self.bad_bytes),
            timeouts: g(&self.timeouts),
            board_errors: g(&self.board_errors),
            reconnects: g(&self.reconnects),
            dropped: g(&self.dropped),
        }
    }
}
