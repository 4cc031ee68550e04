//! The serial backend (system.md, Backends; issue 7): the loop's set-points go
//! to the rig's microcontroller over link protocol v1
//! (deploy/firmware/PROTOCOL.md), its STATUS replies come back as readings.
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

use std::io::{Read, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU16, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TrySendError};
use fingerlab_link::msg::{BoardConfig, centi_kpa, flags};
use fingerlab_link::{BoardMsg, DecodeError, Decoder, Frame, HostMsg};
use fingerlab_proto::LinkStats;

use crate::backend::{Backend, BackendError, Reading};
use crate::config::SerialConfig;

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
    reconfigure: AtomicBool,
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

    fn send(&self, code: &'static str, message: String) {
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

/// A reply as the reader thread hands it on.
#[derive(Debug, Clone, Copy)]
struct Reply {
    seq: u16,
    msg: BoardMsg,
}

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

/// The link thread's settings.
#[derive(Debug, Clone)]
struct LinkSettings {
    device: PathBuf,
    baud: u32,
    heartbeat: Duration,
    reconnect: Duration,
    board: BoardConfig,
    loop_period: Duration,
    epoch: Instant,
    loop_frame_ns: Arc<AtomicU64>,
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

/// Opens the device, runs one connection, repeats until told to stop.
fn link_thread(s: LinkSettings, out: Receiver<Frame>, replies: Sender<Reply>, c: Arc<LinkCounters>, seq: Arc<AtomicU16>, stop: Arc<AtomicBool>) {
    let device = s.device.to_string_lossy().into_owned();
    let mut connections = 0u64;
    let mut last_error = String::new();
    while !stop.load(Ordering::Acquire) {
        let port = serialport::new(&device, s.baud).timeout(Duration::from_millis(50)).open_native();
        let port = match port {
            Ok(p) => p,
            Err(e) => {
                let msg = e.to_string();
                if msg != last_error {
                    tracing::warn!(device, "serial device cannot be opened: {msg}; retrying every {:?}", s.reconnect);
                    c.notice.send("link.unavailable", format!("serial device {device} cannot be opened ({msg}); retrying every {:?}", s.reconnect));
                    last_error = msg;
                }
                sleep_unless(&stop, s.reconnect);
                continue;
            }
        };
        last_error.clear();
        connections += 1;
        if connections > 1 {
            c.reconnects.fetch_add(1, Ordering::Relaxed);
        }
        tracing::info!(device, "serial link up (connection {connections})");
        c.notice.send("link.up", format!("serial link up on {device} (connection {connections})"));
        let reason = connection(&s, port, &out, &replies, &c, &seq, &stop);
        c.connected.store(false, Ordering::Release);
        c.configured.store(false, Ordering::Release);
        if let Err(reason) = reason {
            tracing::warn!(device, "serial link down: {reason}");
            c.notice.send("link.down", format!("serial link down on {device}: {reason}; the loop holds 0 kPa in the safe state until a new run"));
            sleep_unless(&stop, s.reconnect);
        }
    }
}

fn sleep_unless(stop: &AtomicBool, d: Duration) {
    let until = Instant::now() + d;
    while !stop.load(Ordering::Acquire) && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(10).min(d));
    }
}

/// One open device: CONFIG, then the writer here and a reader thread, until either fails.
fn connection(
    s: &LinkSettings,
    mut port: serialport::TTYPort,
    out: &Receiver<Frame>,
    replies: &Sender<Reply>,
    c: &Arc<LinkCounters>,
    seq: &AtomicU16,
    stop: &AtomicBool,
) -> Result<(), String> {
    let reader_port = port.try_clone_native().map_err(|e| format!("cannot clone the port: {e}"))?;
    let alive = Arc::new(AtomicBool::new(true));
    // frames queued while the device was away are stale
    while out.try_recv().is_ok() {}
    let (a, rc, rt) = (alive.clone(), c.clone(), replies.clone());
    let reader = std::thread::Builder::new()
        .name("serial-read".into())
        .spawn(move || reader_thread(reader_port, rt, rc, a))
        .map_err(|e| format!("cannot start the reader: {e}"))?;
    let result = writer(s, &mut port, out, c, seq, stop, &alive);
    alive.store(false, Ordering::Release);
    let _ = reader.join();
    result
}

fn writer(
    s: &LinkSettings,
    port: &mut serialport::TTYPort,
    out: &Receiver<Frame>,
    c: &LinkCounters,
    seq: &AtomicU16,
    stop: &AtomicBool,
    alive: &AtomicBool,
) -> Result<(), String> {
    let mut write = |f: &Frame| -> Result<(), String> {
        match port.write_all(f.as_bytes()) {
            Ok(()) => {
                c.frames_sent.fetch_add(1, Ordering::Relaxed);
                Ok(())
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                c.dropped.fetch_add(1, Ordering::Relaxed);
                Ok(())
            }
            Err(e) => Err(format!("write failed: {e}")),
        }
    };
    let config = |seq: &AtomicU16| HostMsg::Config(s.board).encode(seq.fetch_add(1, Ordering::Relaxed));
    write(&config(seq))?;
    c.connected.store(true, Ordering::Release);
    let mut last_sent = Instant::now();
    loop {
        if !alive.load(Ordering::Acquire) {
            return Err("the device closed (unplugged?)".into());
        }
        if c.reconfigure.swap(false, Ordering::AcqRel) {
            tracing::warn!("the board lost its configuration (it restarted?): sending CONFIG again");
            write(&config(seq))?;
        }
        if stop.load(Ordering::Acquire) {
            while let Ok(f) = out.try_recv() {
                write(&f)?;
            }
            let _ = port.flush();
            return Ok(());
        }
        let wait = s.heartbeat.saturating_sub(last_sent.elapsed()).min(Duration::from_millis(50));
        match out.recv_timeout(wait) {
            Ok(f) => {
                write(&f)?;
                last_sent = Instant::now();
            }
            Err(RecvTimeoutError::Timeout) if last_sent.elapsed() >= s.heartbeat && loop_alive(s) => {
                write(&HostMsg::Heartbeat.encode(seq.fetch_add(1, Ordering::Relaxed)))?;
                last_sent = Instant::now();
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => return Ok(()),
        }
    }
}

/// The loop queued a frame within two of its periods.
fn loop_alive(s: &LinkSettings) -> bool {
    let last = Duration::from_nanos(s.loop_frame_ns.load(Ordering::Acquire));
    s.epoch.elapsed().saturating_sub(last) < 2 * s.loop_period
}

fn reader_thread(mut port: serialport::TTYPort, replies: Sender<Reply>, c: Arc<LinkCounters>, alive: Arc<AtomicBool>) {
    let mut decoder = Decoder::new();
    let mut discarded = 0u64;
    let mut buf = [0u8; 256];
    while alive.load(Ordering::Acquire) {
        let n = match port.read(&mut buf) {
            Ok(0) => return hang_up(&c, &alive),
            Ok(n) => n,
            Err(e) if matches!(e.kind(), std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted | std::io::ErrorKind::WouldBlock) => continue,
            Err(_) => return hang_up(&c, &alive),
        };
        decoder.feed(&buf[..n], |r| {
            let parsed = match r {
                Err(DecodeError::Checksum) => {
                    c.bad_checksum.fetch_add(1, Ordering::Relaxed);
                    return;
                }
                Err(_) => Err(()),
                Ok(p) => BoardMsg::parse(&p).map(|m| (p.seq, m)).map_err(|_| ()),
            };
            let Ok((seq, msg)) = parsed else {
                c.bad_frames.fetch_add(1, Ordering::Relaxed);
                return;
            };
            c.frames_received.fetch_add(1, Ordering::Relaxed);
            match msg {
                BoardMsg::Status(st) if st.flags & flags::CONFIGURED != 0 => c.configured.store(true, Ordering::Release),
                BoardMsg::Error { code, .. } => {
                    c.board_errors.fetch_add(1, Ordering::Relaxed);
                    if code == fingerlab_link::ErrorCode::NotConfigured as u8 {
                        c.configured.store(false, Ordering::Release);
                        c.reconfigure.store(true, Ordering::Release);
                    }
                }
                BoardMsg::Status(_) => {}
            }
            let _ = replies.try_send(Reply { seq, msg });
        });
        let d = decoder.discarded();
        if d > discarded {
            c.bad_bytes.fetch_add(d - discarded, Ordering::Relaxed);
            discarded = d;
        }
    }
}

/// The device went away: the loop learns it at its next read, the writer within 50 ms.
fn hang_up(c: &LinkCounters, alive: &AtomicBool) {
    c.connected.store(false, Ordering::Release);
    c.configured.store(false, Ordering::Release);
    alive.store(false, Ordering::Release);
}
