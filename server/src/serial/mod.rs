//! The serial backend (docs/ARCHITECTURE.md, Backends; issue 7): the loop's set-points go
//! to the rig's microcontroller over link protocol v1
//! (firmware/PROTOCOL.md), its STATUS replies come back as readings.
//!
//! Threads: a link thread owns the device. It opens it (and re-opens it
//! after an unplug, every `reconnect_interval_s`), sends CONFIG, then writes
//! what the loop queues (CONFIG again if the board restarted and answers
//! NOT_CONFIGURED) and a HEARTBEAT whenever nothing was sent for
//! `heartbeat_period_s` while the loop lives (it queued a frame within two
//! loop periods: a hung loop must let the board vent, not be covered by the
//! link thread's heartbeats); a reader thread per connection decodes replies into
//! a bounded channel. The loop side ([`SerialBackend`]) only `try_send`s and
//! waits for the reply to its last frame at most `min(reply_timeout, dt/2)`:
//! no call blocks beyond the sample budget.
//!
//! [`LinkCounters`] (atomics behind an `Arc`) count frames and faults; the
//! status carries them as `link`, and any other reader (metrics) can hold
//! the same `Arc`.
//!
//! - [`device`]: the link and reader threads;
//! - [`counters`]: the counters and the events sink.

mod counters;
mod device;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU16, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TrySendError};
use fingerlab_link::msg::centi_kpa;
use fingerlab_link::{BoardMsg, Frame, HostMsg};

pub use counters::{LinkCounters, Notice};
use device::{LinkSettings, Reply, link_thread};

use crate::backend::{Backend, BackendError, Reading};
use crate::config::SerialConfig;

/// The loop's side of the serial link.
pub struct SerialBackend {
    out: Sender<Frame>,
    replies: Receiver<Reply>,
    counters: Arc<LinkCounters>,
    seq: Arc<AtomicU16>,
    /// The seq awaiting its reply, and the checksum and garbage counts when it was sent.
    pending: Option<(u16, u64, u64)>,
    budget: Duration,
    stalled: bool,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    epoch: Instant,
    /// When the loop last queued a frame (ns since `epoch`).
    loop_frame_ns: Arc<AtomicU64>,
}

impl std::fmt::Debug for SerialBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialBackend").field("pending", &self.pending).field("budget", &self.budget).finish_non_exhaustive()
    }
}

impl SerialBackend {
    /// Starts the link to `cfg.device` for a loop of period `dt_s`. It waits
    /// up to `wait` for the first connection (none is not an error: the
    /// device may be plugged in later).
    pub fn start(cfg: &SerialConfig, dt_s: f64, wait: Duration) -> std::io::Result<Self> {
        let counters = Arc::new(LinkCounters::default());
        let (out_tx, out_rx) = crossbeam_channel::bounded::<Frame>(64);
        let (rep_tx, rep_rx) = crossbeam_channel::bounded::<Reply>(256);
        let seq = Arc::new(AtomicU16::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let epoch = Instant::now();
        let loop_frame_ns = Arc::new(AtomicU64::new(0));
        let settings = LinkSettings {
            device: cfg.device.clone(),
            baud: cfg.baud,
            heartbeat: Duration::from_secs_f64(cfg.heartbeat_period_s),
            reconnect: Duration::from_secs_f64(cfg.reconnect_interval_s),
            board: cfg.board_config(),
            loop_period: Duration::from_secs_f64(dt_s),
            epoch,
            loop_frame_ns: loop_frame_ns.clone(),
        };
        let (c, s, st) = (counters.clone(), seq.clone(), stop.clone());
        let thread = std::thread::Builder::new().name("serial-link".into()).spawn(move || link_thread(settings, out_rx, rep_tx, c, s, st))?;
        let deadline = Instant::now() + wait;
        while !counters.configured.load(Ordering::Acquire) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(Self {
            out: out_tx,
            replies: rep_rx,
            counters,
            seq,
            pending: None,
            budget: Duration::from_secs_f64(cfg.reply_timeout_s.min(dt_s / 2.0)),
            stalled: false,
            stop,
            thread: Some(thread),
            epoch,
            loop_frame_ns,
        })
    }

    /// The counters (for status and metrics).
    pub fn counters(&self) -> Arc<LinkCounters> {
        self.counters.clone()
    }

    fn send(&mut self, msg: HostMsg) -> Result<(), BackendError> {
        if !self.counters.connected.load(Ordering::Acquire) {
            self.pending = None;
            return Err(BackendError::Disconnected);
        }
        let seq = self.seq.fetch_add(1, Ordering::Relaxed);
        let c = &self.counters;
        let marks = (c.bad_checksum.load(Ordering::Relaxed), c.bad_bytes.load(Ordering::Relaxed));
        match self.out.try_send(msg.encode(seq)) {
            Ok(()) => {
                self.pending = Some((seq, marks.0, marks.1));
                self.loop_frame_ns.store(self.epoch.elapsed().as_nanos() as u64, Ordering::Release);
                Ok(())
            }
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                c.dropped.fetch_add(1, Ordering::Relaxed);
                self.pending = None;
                Err(BackendError::Silent)
            }
        }
    }

    /// Why no reply came: what else arrived since the frame was sent.
    fn missing_reply(&self, bad_checksum_mark: u64, bad_bytes_mark: u64) -> BackendError {
        let c = &self.counters;
        c.timeouts.fetch_add(1, Ordering::Relaxed);
        if !c.connected.load(Ordering::Acquire) {
            BackendError::Disconnected
        } else if c.bad_checksum.load(Ordering::Relaxed) > bad_checksum_mark {
            BackendError::BadChecksum
        } else if c.bad_bytes.load(Ordering::Relaxed) > bad_bytes_mark {
            BackendError::Garbage
        } else {
            BackendError::Silent
        }
    }
}

impl Backend for SerialBackend {
    fn name(&self) -> &'static str {
        "serial"
    }

    fn read(&mut self) -> Result<Reading, BackendError> {
        if self.stalled {
            return Err(BackendError::Silent);
        }
        let Some((seq, ck, bf)) = self.pending.take() else {
            return Err(if self.counters.connected.load(Ordering::Acquire) { BackendError::Silent } else { BackendError::Disconnected });
        };
        let deadline = Instant::now() + self.budget;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.replies.recv_timeout(left) {
                // replies to earlier frames (late ones, heartbeats) are not this sample's
                Ok(r) if r.seq != seq => continue,
                Ok(Reply { msg: BoardMsg::Status(s), .. }) => {
                    return Ok(Reading { angle_rad: s.angle_rad(), pressure_pa: s.pressure_pa(), truth: None });
                }
                Ok(Reply { msg: BoardMsg::Error { code, .. }, .. }) => return Err(BackendError::Refused(code)),
                Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => return Err(self.missing_reply(ck, bf)),
            }
        }
    }

    fn apply(&mut self, u_pa: f64) -> Result<(), BackendError> {
        if self.stalled {
            return Err(BackendError::Silent);
        }
        self.send(HostMsg::Setpoint { centi_kpa: centi_kpa(u_pa) })
    }

    fn begin_run(&mut self, seed: u64) {
        if !self.stalled {
            let _ = self.send(HostMsg::Begin { seed });
        }
    }

    fn set_stalled(&mut self, stalled: bool) {
        self.stalled = stalled;
    }
}

impl Drop for SerialBackend {
    fn drop(&mut self) {
        // the link thread writes what is queued (the final 0 kPa) and closes the device
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
