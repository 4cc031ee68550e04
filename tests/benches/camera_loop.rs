//! The loop through images at the main job's 30 Hz (`bash scripts/serve.sh`
//! runs the server at the camera's 30 frames/s), side by side with the
//! paper's 10 Hz in one run: the same scenarios as `tests/tests/e2e/camera_loop.rs`
//! (`fingerlab_tests::camera`), with the same assertions. And first the
//! camera path's latency (issue 25), idle and under busy loops.
//!
//!     cargo build --release -p fingerlab-server && cargo bench -p fingerlab-tests --bench benches -- camera_loop
//!     cargo bench -p fingerlab-tests --bench benches -- camera_loop --latency-only --busy=6 --window-s=30
//!
//! Latency: a server in this process with the main job's default
//! configuration (30 Hz, the twin measured through the camera process,
//! `[realtime] priority = "auto"`) and, beside it, the same with
//! `priority = 0` (the default scheduler: what a user without real-time
//! rights gets). Each runs the staircase for `--window-s` seconds idle and
//! again with `--busy` busy loops (`sh -c 'while :; do :; done'`, started
//! here and killed at the end, also when the bench panics). Per window: the
//! time from capture (the frame's pixels complete, the header's time) to
//! the angle posted for the loop, and from the loop posting the twin's truth
//! to that frame's angle (the whole camera path: the camera process waking,
//! rendering, the frame link and the vision), p50 and p99 (the server's own
//! histograms, `CameraShared::capture_to_angle`, `truth_to_angle`); the
//! camera process's CPU per frame (its threads' `schedstat`); frames lost;
//! trips. Before them, the render alone in this process (median per frame
//! over the angles 0 to pi).
//!
//! A bench, not a test: a stale frame trips the safe state after 3 periods,
//! 100 ms at 30 Hz, and a camera process (debug build) on a machine loaded
//! by other builds misses 100 ms without any fault; the tests run at 10 Hz
//! (300 ms). Each 30 Hz scenario stalled by the deadline watchdog is run once
//! more, as in the tests; any other failure fails the bench. Under
//! `cargo test` it runs 5 s of the staircase at 10 Hz and one 2 s latency
//! window with one busy loop.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

use fingerlab_camera::render::{RenderConfig, Renderer};
use fingerlab_server::camera::CameraShared;
use fingerlab_server::config::ServerConfig;
use fingerlab_server::histogram::LatencyHistogram;
use fingerlab_server::server::Server;
use fingerlab_tests::camera::{killed_camera, prefix, staircase_through_images};
use fingerlab_tests::load::BusyLoops;
use fingerlab_tests::{binary, collect, free_port, query, rerun_once_if_stalled, session, wait_for};

/// `--NAME=VALUE` from the command line (the dispatcher passes every argument on).
fn flag<T: std::str::FromStr>(name: &str) -> Option<T> {
    let key = format!("--{name}=");
    std::env::args().find_map(|a| a.strip_prefix(&key).map(str::to_string)).map(|v| v.parse().unwrap_or_else(|_| panic!("--{name}={v}: not a value")))
}

pub fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        rerun_once_if_stalled("staircase through images, 5 s at 10 Hz", || staircase_through_images(10.0, Some(5.0)));
        latency(&[("auto", 1)], Duration::from_secs(2));
        return;
    }
    let busy = flag("busy").unwrap_or(6);
    let window = Duration::from_secs_f64(flag("window-s").unwrap_or(20.0));
    render_alone(200);
    latency(&[("auto", 0), ("auto", busy), ("0", 0), ("0", busy)], window);
    if std::env::args().any(|a| a == "--latency-only") {
        return;
    }
    for rate in [30.0, 10.0] {
        rerun_once_if_stalled(&format!("staircase through images at {rate} Hz"), || staircase_through_images(rate, None));
        rerun_once_if_stalled(&format!("killed camera at {rate} Hz"), || killed_camera(rate));
    }
}

/// CPU time (ns) of every thread of process `pid` so far (`/proc/PID/task/*/schedstat`), if it runs.
fn cpu_ns(pid: u32) -> Option<u64> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).ok()?;
    Some(
        tasks
            .filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("schedstat")).ok())
            .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
            .sum(),
    )
}

/// A histogram's non-empty buckets (lower edge us -> count).
fn buckets(h: &LatencyHistogram) -> BTreeMap<u64, u64> {
    h.buckets().into_iter().collect()
}

/// Quantile `q` (us, a bucket's lower edge) of what `h` recorded since `before`, and how many.
fn quantile_since(h: &LatencyHistogram, before: &BTreeMap<u64, u64>, q: f64) -> (u64, u64) {
    let window: Vec<(u64, u64)> = buckets(h).into_iter().map(|(v, c)| (v, c - before.get(&v).copied().unwrap_or(0))).filter(|&(_, c)| c > 0).collect();
    let total: u64 = window.iter().map(|&(_, c)| c).sum();
    let rank = ((q * total as f64).ceil() as u64).max(1);
    let mut seen = 0;
    for &(v, c) in &window {
        seen += c;
        if seen >= rank {
            return (v, total);
        }
    }
    (0, total)
}

/// The renderer alone in this process: median time per 640x480 frame over `n`
/// frames at angles spread over 0 to pi.
fn render_alone(n: usize) {
    let mut r = Renderer::new(RenderConfig::default(), 1);
    let mut frame = vec![0u8; r.frame_len()];
    let mut t: Vec<f64> = (0..n)
        .map(|i| {
            let theta = std::f64::consts::PI * i as f64 / (n - 1) as f64;
            let t0 = Instant::now();
            r.render(theta, &mut frame);
            std::hint::black_box(&frame);
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    println!("render alone, 640x480, angles 0 to pi: median {:.2} ms a frame, max {:.2} ms ({n} frames)", t[n / 2], t[n - 1]);
}

/// One window's figures.
struct Window {
    scheduling: String,
    busy: usize,
    frames: u64,
    lost: u64,
    trips: usize,
    capture: (u64, u64),
    truth: (u64, u64),
    camera_ms_per_frame: Option<f64>,
}

/// The camera path's latency with the default configuration and
/// `[realtime] priority` as given, for each (priority, busy loops) of
/// `plan`, one server per priority; prints a table.
fn latency(plan: &[(&str, usize)], window: Duration) {
    let mut rows = vec![];
    let mut priorities: Vec<&str> = plan.iter().map(|&(p, _)| p).collect();
    priorities.dedup();
    for priority in priorities {
        let loads: Vec<usize> = plan.iter().filter(|&&(p, _)| p == priority).map(|&(_, b)| b).collect();
        rows.extend(latency_with(priority, &loads, window));
    }
    println!("camera path at 30 Hz, {:.0} s windows of the staircase (capture and truth to the angle posted for the loop):", window.as_secs_f64());
    println!("| scheduling | busy loops | frames | lost | trips | capture to angle p50 / p99 | truth to angle p50 / p99 | camera CPU a frame |");
    println!("|---|---|---|---|---|---|---|---|");
    for w in &rows {
        println!(
            "| {} | {} | {} | {} | {} | {:.2} / {:.2} ms | {:.2} / {:.2} ms | {} |",
            w.scheduling,
            w.busy,
            w.frames,
            w.lost,
            w.trips,
            w.capture.0 as f64 / 1e3,
            w.capture.1 as f64 / 1e3,
            w.truth.0 as f64 / 1e3,
            w.truth.1 as f64 / 1e3,
            w.camera_ms_per_frame.map_or("?".into(), |c| format!("{c:.2} ms"))
        );
    }
}

fn latency_with(priority: &str, loads: &[usize], window: Duration) -> Vec<Window> {
    let tmp = tempfile::tempdir().unwrap();
    let (port, http_port) = (free_port(), free_port());
    let camera = binary("fingerlab-server");
    // the defaults (30 Hz, measurement through the camera, its process
    // started by the server) but for where it listens, keeps its data and
    // finds its camera binary (this process is not fingerlab-server)
    let toml = format!(
        "data_dir = {:?}\n[realtime]\npriority = {}\n[zenoh]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n[http]\nlisten = \"127.0.0.1:{http_port}\"\n\
         [camera]\nprefix = {:?}\ncommand = [{:?}, \"camera\"]\n",
        tmp.path().join("data").display().to_string(),
        if priority == "auto" { "\"auto\"".to_string() } else { priority.to_string() },
        prefix("latency"),
        camera.display().to_string()
    );
    let cfg: ServerConfig = toml::from_str(&toml).unwrap_or_else(|e| panic!("{e}\n{toml}"));
    assert_eq!((cfg.rate_hz, format!("{:?}", cfg.measurement)), (30.0, "Camera".to_string()), "the main job's defaults");
    let server = Server::start(cfg).expect("start the server");
    let scheduling = server.banner.iter().find(|l| l.contains("SCHED_FIFO") || l.contains("default scheduler")).cloned().unwrap_or_default();
    let shared: Arc<CameraShared> = server.camera().expect("measurement through the camera");
    let s = session(&format!("tcp/127.0.0.1:{port}"));
    let (events, _ev) = collect(&s, "fingerlab/twin/events");
    assert!(wait_for(Duration::from_secs(20), || shared.base_dir().is_some()), "the camera never calibrated");
    let label = if scheduling.contains("SCHED_FIFO") { format!("{priority} (FIFO)") } else { format!("{priority} (default scheduler)") };
    let mut rows = vec![];
    for &busy in loads {
        let _busy = BusyLoops::start(busy);
        // the busy loops take the cores first
        std::thread::sleep(Duration::from_millis(500));
        let trips_before = events.lock().unwrap().iter().filter(|e| e["kind"] == "safety_trip").count();
        let start = format!(r#"{{"schema":1,"action":"start","label":"latency","seed":9,"duration_s":{}}}"#, window.as_secs_f64());
        let r = query(&s, "fingerlab/twin/cmd/run", Some(start.as_bytes()), None);
        assert_eq!(r["ok"], true, "{r}");
        let (capture0, truth0) = (buckets(&shared.capture_to_angle), buckets(&shared.truth_to_angle));
        let (received0, lost0) = (shared.received.load(Relaxed), shared.lost.load(Relaxed));
        let pid = shared.pid.load(Relaxed);
        let cpu0 = cpu_ns(pid);
        std::thread::sleep(window);
        let cpu1 = cpu_ns(pid);
        let frames = shared.received.load(Relaxed) - received0;
        let lost = shared.lost.load(Relaxed) - lost0;
        let same_camera = shared.pid.load(Relaxed) == pid;
        let camera_ms_per_frame = match (cpu0, cpu1) {
            (Some(a), Some(b)) if same_camera && frames > 0 => Some((b - a) as f64 / 1e6 / frames as f64),
            _ => None,
        };
        let q = |h: &LatencyHistogram, before: &BTreeMap<u64, u64>| (quantile_since(h, before, 0.5).0, quantile_since(h, before, 0.99).0);
        let (capture, truth) = (q(&shared.capture_to_angle, &capture0), q(&shared.truth_to_angle, &truth0));
        // the run ends by itself; a tripped one has ended already
        wait_for(Duration::from_secs(10), || fingerlab_tests::status(&s)["run"]["active"] == false);
        let trips = events.lock().unwrap().iter().filter(|e| e["kind"] == "safety_trip").count() - trips_before;
        assert!(frames > 0, "no frames in the window ({label}, {busy} busy loops)");
        // (a new run starts after a trip too)
        rows.push(Window { scheduling: label.clone(), busy, frames, lost, trips, capture, truth, camera_ms_per_frame });
    }
    drop(s);
    server.shutdown();
    rows
}
