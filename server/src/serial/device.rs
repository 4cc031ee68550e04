//! The device side of the serial link: a link thread that owns the device
//! (opens it, re-opens it after an unplug, sends CONFIG, writes what the loop
//! queues and the heartbeats) and a reader thread per connection that decodes
//! the board's replies.

use std::io::{Read, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU16, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};
use fingerlab_link::msg::{BoardConfig, flags};
use fingerlab_link::{BoardMsg, DecodeError, Decoder, Frame, HostMsg};

use super::LinkCounters;

/// The link thread's settings.
#[derive(Debug, Clone)]
pub(super) struct LinkSettings {
    pub(super) device: PathBuf,
    pub(super) baud: u32,
    pub(super) heartbeat: Duration,
    pub(super) reconnect: Duration,
    pub(super) board: BoardConfig,
    pub(super) loop_period: Duration,
    pub(super) epoch: Instant,
    pub(super) loop_frame_ns: Arc<AtomicU64>,
}

/// A reply as the reader thread hands it on.
#[derive(Debug, Clone, Copy)]
pub(super) struct Reply {
    pub(super) seq: u16,
    pub(super) msg: BoardMsg,
}

/// Opens the device, runs one connection, repeats until told to stop.
pub(super) fn link_thread(s: LinkSettings, out: Receiver<Frame>, replies: Sender<Reply>, c: Arc<LinkCounters>, seq: Arc<AtomicU16>, stop: Arc<AtomicBool>) {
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
