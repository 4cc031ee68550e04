//! P3 and P4 of docs/QUALITY.md: the camera frame link.
//!
//! P3: publish-to-read latency of one frame, from the moment its pixels are
//!     complete (the header's capture time, taken just before `send`) to the
//!     moment a subscriber in another process holds it and has read its first
//!     and last byte; p50/p99 for 4 KB, 64 KB, 921 KB (640x480 RGB) and 8 MB
//!     over iceoryx2, and the same frames through zenoh (peer to peer, tcp on
//!     loopback) for the ratio. Both clocks are the system clock of this one
//!     machine.
//! P4: 640x480 RGB frames published at 1000 frames/s for 10 s (absolute
//!     schedule) to a subscriber process that reads every frame (a buffer of
//!     64 frames absorbs its being descheduled): sent, received, lost.
//! Writer: what writing through a [`FrameWriter`] costs the renderer, which
//!     draws in place into the loaned sample: the renderer, a zero-fill of
//!     the sample (what initialising it first would add) and the same bytes
//!     written through the writer and through a plain slice, side by side in
//!     one run, medians.
//!
//!     cargo bench -p fingerlab-tests --bench benches -- frame_link
//!
//! `BENCH_SECONDS` sets P4's length (default 10). Under `cargo test` (no
//! `--bench` argument) it runs a short smoke version whose subscriber
//! buffers hold every measured frame, so that no frame may be lost there
//! however loaded the machine: a lost frame fails the smoke run as it fails
//! the bench. The subscriber is this same executable started again with
//! `FRAME_BENCH_ROLE` set.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fingerlab_camera::frames::{self, FramePublisher, FrameSubscriber, FrameWriter, FramesConfig};
use fingerlab_camera::render::{RenderConfig, Renderer};
use zenoh::Wait;

/// Frames sent first to let the publisher see the new subscriber (not measured).
const WARMUP: u64 = 50;

/// Frame sizes: (label, width, height) of RGB frames.
const SIZES: [(&str, u32, u32); 4] = [("4 KB", 64, 21), ("64 KB", 128, 171), ("921 KB (640x480)", 640, 480), ("8 MB", 1920, 1456)];

fn link_cfg(prefix: &str, bytes: usize, buffer: usize) -> FramesConfig {
    FramesConfig { prefix: prefix.into(), max_frame_bytes: bytes, subscriber_buffer: buffer, max_subscribers: 2 }
}

fn env(name: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| panic!("{name} is not set"))
}

fn quantile(v: &mut [u64], q: f64) -> u64 {
    if v.is_empty() {
        return 0;
    }
    v.sort_unstable();
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Child: iceoryx2 subscriber. Reads `FRAMES` frames (or stops after `TIMEOUT_S`), prints a result line.
fn iox_subscriber() {
    let bytes: usize = env("BYTES").parse().unwrap();
    let frames: u64 = env("FRAMES").parse().unwrap();
    let buffer: usize = env("BUFFER").parse().unwrap();
    let node = frames::node(&format!("bench-sub-{}", std::process::id())).unwrap();
    let mut sub = FrameSubscriber::new(&node, &link_cfg(&env("PREFIX"), bytes, buffer)).unwrap();
    println!("ready");
    let deadline = Instant::now() + Duration::from_secs_f64(env("TIMEOUT_S").parse().unwrap());
    let mut lat = Vec::with_capacity(frames as usize);
    let mut checksum = 0u64;
    let (mut measured, mut lost, mut last) = (0u64, 0u64, None::<u64>);
    while measured < frames && Instant::now() < deadline {
        if let Some(f) = sub.next().unwrap() {
            let p = f.payload();
            // the vision's first and last touch of the pixels
            checksum += p[0] as u64 + p[p.len() - 1] as u64;
            let now = frames::unix_ns();

            let h = f.user_header();
            // frames before WARMUP only establish the connection
            if h.seq >= WARMUP {
                lost += h.seq - last.map_or(WARMUP, |l| l + 1);
                last = Some(h.seq);
                measured += 1;
                lat.push(now.saturating_sub(h.capture_unix_ns));
            }
        } else {
            std::hint::spin_loop();
        }
    }
    let lost = lost + frames.saturating_sub(measured + lost);
    let (p50, p99) = (quantile(&mut lat, 0.5), quantile(&mut lat, 0.99));
    println!("result {measured} {lost} {p50} {p99} {}", checksum % 7);
}

/// Child: zenoh subscriber (peer, connects to `ENDPOINT`); the first 8 bytes carry the send time.
fn zenoh_subscriber() {
    let frames: u64 = env("FRAMES").parse().unwrap();
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").unwrap();
    c.insert_json5("listen/endpoints", "[]").unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"{}\"]", env("ENDPOINT"))).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    let s = zenoh::open(c).wait().unwrap();
    let sub = s.declare_subscriber("bench/frames").wait().unwrap();
    println!("ready");
    let deadline = Instant::now() + Duration::from_secs_f64(env("TIMEOUT_S").parse().unwrap());
    let mut lat = Vec::new();
    while (lat.len() as u64) < frames && Instant::now() < deadline {
        if let Ok(Some(sample)) = sub.recv_timeout(Duration::from_millis(100)) {
            let bytes = sample.payload().to_bytes();
            let now = frames::unix_ns();
            let sent = u64::from_le_bytes(bytes[..8].try_into().unwrap());
            lat.push(now.saturating_sub(sent));
        }
    }
    let n = lat.len();
    let (p50, p99) = (quantile(&mut lat, 0.5), quantile(&mut lat, 0.99));
    println!("result {n} 0 {p50} {p99} 0");
}

struct Sub {
    child: Child,
    lines: std::io::Lines<BufReader<std::process::ChildStdout>>,
}

impl Sub {
    fn start(role: &str, vars: &[(&str, String)]) -> Self {
        let mut cmd = Command::new(std::env::current_exe().unwrap());
        cmd.env("FRAME_BENCH_ROLE", role).stdout(Stdio::piped()).stderr(Stdio::inherit());
        for (k, v) in vars {
            cmd.env(k, v);
        }
        let mut child = cmd.spawn().unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        assert_eq!(lines.next().unwrap().unwrap(), "ready");
        Self { child, lines }
    }

    /// (received, lost, p50 ns, p99 ns)
    fn result(mut self) -> (u64, u64, u64, u64) {
        let line = self.lines.find_map(|l| l.ok().filter(|l| l.starts_with("result "))).expect("a result line");
        let _ = self.child.wait();
        let v: Vec<u64> = line.split_whitespace().skip(1).map(|x| x.parse().unwrap()).collect();
        (v[0], v[1], v[2], v[3])
    }
}

fn fill(out: &mut FrameWriter<'_>, k: u64) -> bool {
    let b = (k % 251) as u8;
    for i in 0..out.len() {
        out.push(b ^ (i as u8));
    }
    true
}

fn prefix(tag: &str) -> String {
    format!("fingerlab-bench/{tag}-{}-{}", std::process::id(), frames::unix_ns())
}

/// P3 over iceoryx2 for one size, the subscriber buffering `buffer` frames: p50, p99 (ns).
fn p3_iceoryx2(w: u32, h: u32, frames: u64, buffer: usize) -> (u64, u64) {
    let bytes = (w * h * 3) as usize;
    let p = prefix("p3");
    let node = frames::node(&format!("bench-pub-{}", std::process::id())).unwrap();
    let cfg = link_cfg(&p, bytes, buffer);
    let mut publ = FramePublisher::new(&node, &cfg).unwrap();
    let sub = Sub::start(
        "iox-sub",
        &[("PREFIX", p.clone()), ("BYTES", bytes.to_string()), ("FRAMES", frames.to_string()), ("BUFFER", buffer.to_string()), ("TIMEOUT_S", "60".into())],
    );
    std::thread::sleep(Duration::from_millis(300));
    for k in 0..WARMUP + frames {
        publ.publish(w, h, None, |out| fill(out, k));
        // one frame in flight at a time: latency, not throughput
        std::thread::sleep(Duration::from_millis(2));
    }
    let (received, lost, p50, p99) = sub.result();
    assert!(received == frames && lost == 0, "iceoryx2 delivered {received} of {frames} frames at {bytes} B ({lost} lost)");
    (p50, p99)
}

/// P3 over zenoh for one size: p50, p99 (ns).
fn p3_zenoh(w: u32, h: u32, frames: u64, strict: bool) -> (u64, u64) {
    let bytes = (w * h * 3) as usize;
    let port = fingerlab_tests::free_port();
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").unwrap();
    c.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]")).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    let s = zenoh::open(c).wait().unwrap();
    let publ = s.declare_publisher("bench/frames").congestion_control(zenoh::qos::CongestionControl::Block).wait().unwrap();
    let sub = Sub::start("zenoh-sub", &[("ENDPOINT", format!("tcp/127.0.0.1:{port}")), ("FRAMES", frames.to_string()), ("TIMEOUT_S", "60".into())]);
    std::thread::sleep(Duration::from_millis(1500));
    let mut frame = vec![0u8; bytes];
    for k in 0..frames {
        fill(&mut FrameWriter::over(&mut frame), k);
        // the same instant as iceoryx2's: the pixels are complete
        frame[..8].copy_from_slice(&frames::unix_ns().to_le_bytes());
        publ.put(frame.clone()).wait().unwrap();
        std::thread::sleep(Duration::from_millis(2) + Duration::from_micros(bytes as u64 / 1000));
    }
    let (received, _, p50, p99) = sub.result();
    assert!(!strict || received >= frames * 9 / 10, "zenoh delivered {received} of {frames} at {bytes} B");
    (p50, p99)
}

/// P4: `n` frames at 1000 frames/s: (sent, received, lost, achieved frames/s).
fn p4(n: u64) -> (u64, u64, u64, f64) {
    let (w, h) = (640u32, 480u32);
    let bytes = (w * h * 3) as usize;
    let p = prefix("p4");
    let node = frames::node(&format!("bench-pub4-{}", std::process::id())).unwrap();
    // 64 frames (64 ms) of buffer absorb the reader being descheduled
    let cfg = link_cfg(&p, bytes, 64);
    let mut publ = FramePublisher::new(&node, &cfg).unwrap();
    let seconds = n as f64 / 1000.0;
    let sub = Sub::start(
        "iox-sub",
        &[("PREFIX", p.clone()), ("BYTES", bytes.to_string()), ("FRAMES", n.to_string()), ("BUFFER", "64".into()), ("TIMEOUT_S", (seconds + 10.0).to_string())],
    );
    std::thread::sleep(Duration::from_millis(300));
    for k in 0..WARMUP {
        publ.publish(w, h, None, |out| fill(out, k));
        std::thread::sleep(Duration::from_millis(2));
    }
    let start = Instant::now();
    for k in 0..n {
        let due = start + Duration::from_micros(1000 * k);
        while Instant::now() < due {
            std::hint::spin_loop();
        }
        publ.publish(w, h, None, |out| fill(out, k));
    }
    let elapsed = start.elapsed().as_secs_f64();
    let (received, lost, _, _) = sub.result();
    (publ.sent - WARMUP, received, lost, n as f64 / elapsed)
}

/// The median of `reps` timings of `f` (ns).
fn median_ns(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<u64> = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_nanos() as u64
        })
        .collect();
    quantile(&mut t, 0.5) as f64
}

/// Writer: what the renderer, a zero-fill and a plain write of every byte cost per 640x480 frame (ns, medians).
fn writer_cost(reps: usize) {
    let p = prefix("writer");
    let node = frames::node(&format!("bench-pubw-{}", std::process::id())).unwrap();
    let mut publ = FramePublisher::new(&node, &link_cfg(&p, 640 * 480 * 3, 2)).unwrap();
    let mut renderer = Renderer::new(RenderConfig::default(), 1);
    let (w, h) = (640u32, 480u32);
    let pixels = (w * h) as usize;
    let mut theta = 0.0;
    // all four into loaned samples, sent: the path the camera takes
    let render = median_ns(reps, || {
        theta += 1e-3;
        assert!(
            publ.publish(w, h, None, |out| {
                renderer.render_into(theta, out);
                true
            })
            .is_some()
        );
    });
    let zero_fill = median_ns(reps, || {
        assert!(
            publ.publish(w, h, None, |out| {
                out.fill(0);
                true
            })
            .is_some()
        );
    });
    let through_writer = median_ns(reps, || {
        assert!(
            publ.publish(w, h, None, |out| {
                for i in 0..pixels {
                    out.push_rgb([i as u8, (i >> 8) as u8, (i >> 16) as u8]);
                }
                true
            })
            .is_some()
        );
    });
    // the same bytes into a plain initialised slice (a Vec), for the writer's own cost
    let mut plain = vec![0u8; pixels * 3];
    let through_slice = median_ns(reps, || {
        for (i, px) in plain.chunks_exact_mut(3).enumerate() {
            px[0] = i as u8;
            px[1] = (i >> 8) as u8;
            px[2] = (i >> 16) as u8;
        }
        std::hint::black_box(&mut plain);
    });
    let mut plain_w = vec![0u8; pixels * 3];
    let writer_on_vec = median_ns(reps, || {
        let mut out = FrameWriter::over(&mut plain_w);
        for i in 0..pixels {
            out.push_rgb([i as u8, (i >> 8) as u8, (i >> 16) as u8]);
        }
        std::hint::black_box(out.is_full());
    });
    // (under `cargo test` the bench is built at the dev profile's opt-level 1: its figures mean nothing there)
    println!("Writer: 640x480 RGB frames, medians of {reps}");
    println!("| what | time | / render |");
    println!("|---|---|---|");
    for (what, t) in [
        ("render in place into the loaned sample (the camera's path)", render),
        ("zero-fill of the loaned sample (what initialising it first would add)", zero_fill),
        ("every pixel pushed through the writer into a loaned sample", through_writer),
        ("the same pixels through the writer into a Vec", writer_on_vec),
        ("the same pixels through a plain slice into a Vec", through_slice),
    ] {
        println!("| {what} | {:.0} us | {:.3} |", t / 1e3, t / render.max(1.0));
    }
    println!("writer / plain slice (same bytes, same Vec): {:.2}", writer_on_vec / through_slice.max(1.0));
}

pub fn main() {
    match std::env::var("FRAME_BENCH_ROLE").as_deref() {
        Ok("iox-sub") => return iox_subscriber(),
        Ok("zenoh-sub") => return zenoh_subscriber(),
        _ => {}
    }
    let bench = std::env::args().any(|a| a == "--bench");
    let frames = if bench { 1000 } else { 30 };
    let seconds: f64 = std::env::var("BENCH_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(10.0);

    // in-process and first: its figures do not depend on the other process being scheduled
    writer_cost(if bench { 200 } else { 5 });

    println!("P3: frame publish-to-read latency, subscriber in another process ({frames} frames per size)");
    println!("| frame | iceoryx2 p50 | iceoryx2 p99 | zenoh p50 | zenoh p99 | zenoh / iceoryx2 (p50) |");
    println!("|---|---|---|---|---|---|");
    let mut iox_p50 = vec![];
    for (label, w, h) in SIZES {
        let n = if w * h * 3 > 4_000_000 { frames / 4 } else { frames };
        // the bench: 4 frames (8 ms) of buffer; the smoke run: every measured frame fits
        let buffer = if bench { 4 } else { n as usize };
        let (ip50, ip99) = p3_iceoryx2(w, h, n, buffer);
        let (zp50, zp99) = p3_zenoh(w, h, n, bench);
        iox_p50.push(ip50);
        println!(
            "| {label} | {:.1} us | {:.1} us | {:.1} us | {:.1} us | {:.1} x |",
            ip50 as f64 / 1e3,
            ip99 as f64 / 1e3,
            zp50 as f64 / 1e3,
            zp99 as f64 / 1e3,
            zp50 as f64 / ip50.max(1) as f64
        );
    }
    println!("iceoryx2 p50 8 MB / 4 KB: {:.2} (target <= 2)", iox_p50[3] as f64 / iox_p50[0].max(1) as f64);

    // the smoke run: 60 frames, fewer than the 64 the subscriber buffers
    let n = if bench { (seconds * 1000.0) as u64 } else { 60 };
    let (sent, received, lost, rate) = p4(n);
    println!("P4: 640x480 RGB at {rate:.0} frames/s for {} s: sent {sent}, received {received}, lost {lost}", n as f64 / 1000.0);
    assert_eq!((sent, received, lost), (n, n, 0), "P4: frames lost");
}
