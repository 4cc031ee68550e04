//! P6 (with WebSocket clients), P8 and P9 over HTTP (docs/QUALITY.md), on the
//! real server binary.
//!
//! - loop timing at 1 kHz on the twin, recording on, 2 zenoh subscribers, in
//!   three phases side by side: no WebSocket client; 20 clients taking every
//!   sample (as the dashboard does); 100 clients at 50 samples/s (P8). Deadline
//!   misses and the p99 wake-up lateness of each, and the p99 ratio to the first;
//! - `GET /api/v1/status` at 500 requests/s (open loop: latency from each
//!   request's scheduled time, so a stall is not hidden), p50/p99/max;
//! - P9: a 1 000 000-point CSV reference uploaded over HTTP, the time to the
//!   reply, median of several, and the loop's deadline misses meanwhile.
//!
//!     cargo bench -p fingerlab-tests --bench benches -- http
//!
//! `BENCH_SECONDS` (default 60) sets each loop phase's length;
//! `BENCH_REALTIME=1` asks every server for `[realtime] priority = 50, cpu = 1`
//! (SCHED_FIFO and locked memory); each phase reports the scheduling the
//! server itself reported in its start banner (what the OS granted). Under
//! `cargo test` (no `--bench` argument) it runs a 2 s smoke version.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use fingerlab_tests::http::{Http, stream};
use fingerlab_tests::{ServerProc, collect, query, session};
use serde_json::{Value, json};

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { 0.0 } else { v[((v.len() as f64 * q) as usize).min(v.len() - 1)] }
}

/// WebSocket clients reading until `stop`; returns the samples each received.
fn ws_clients(port: u16, n: usize, query: &str, stop: Arc<AtomicBool>) -> Vec<std::thread::JoinHandle<(u64, u64)>> {
    (0..n)
        .map(|_| {
            let stop = stop.clone();
            let q = query.to_string();
            std::thread::spawn(move || {
                let mut ws = stream(port, &q);
                let (mut samples, mut dropped) = (0u64, 0u64);
                while !stop.load(Ordering::Relaxed) {
                    match ws.read() {
                        Ok(tungstenite::Message::Text(t)) => {
                            let m: Value = serde_json::from_str(&t).unwrap_or_default();
                            if m["type"] == "telemetry" {
                                samples += m["seq"].as_array().map_or(0, |a| a.len() as u64);
                                dropped += m["dropped"].as_u64().unwrap_or(0);
                            }
                        }
                        Ok(_) => {}
                        Err(_) => break,
                    }
                }
                (samples, dropped)
            })
        })
        .collect()
}

/// The servers' extra config: real-time scheduling when `BENCH_REALTIME=1`.
fn extra() -> &'static str {
    if std::env::var("BENCH_REALTIME").is_ok_and(|v| v == "1") { "[realtime]\npriority = 50\ncpu = 1\n" } else { "" }
}

fn loop_phase(seconds: f64, clients: usize, query: &str) -> Value {
    let server = ServerProc::start(1000.0, extra());
    let z = session(&server.endpoint());
    let subs: Vec<_> = (0..2).map(|_| collect(&z, "fingerlab/twin/angle")).collect();
    let stop = Arc::new(AtomicBool::new(false));
    let threads = ws_clients(server.http_port, clients, query, stop.clone());
    std::thread::sleep(Duration::from_millis(500));
    let h = Http::new(&server.http_url());
    let before = h.status()["timing"].clone();
    let start = format!(r#"{{"schema":1,"action":"start","duration_s":{seconds}}}"#);
    let r = query_run(&z, &start);
    assert_eq!(r["ok"], true, "{r}");
    std::thread::sleep(Duration::from_secs_f64(seconds + 0.3));
    let st = h.status();
    stop.store(true, Ordering::Relaxed);
    let server_scheduling = server.scheduling().to_string();
    drop(server); // closes the sockets the clients read
    let per_client: Vec<(u64, u64)> = threads.into_iter().map(|t| t.join().unwrap_or((0, 0))).collect();
    let t = &st["timing"];
    json!({
        "scheduling": server_scheduling, "ws_clients": clients, "stream": query, "steps": t["steps"],
        "deadline_misses": t["deadline_misses"].as_u64().unwrap_or(0) - before["deadline_misses"].as_u64().unwrap_or(0),
        "lateness_p50_us": t["lateness_p50_us"], "lateness_p99_us": t["lateness_p99_us"], "lateness_max_us": t["lateness_max_us"],
        "telemetry_dropped": t["telemetry_dropped"], "recorder_dropped": t["recorder_dropped"],
        "zenoh_messages_per_subscriber": subs.iter().map(|(c, _)| c.lock().unwrap().len()).collect::<Vec<_>>(),
        "ws_samples_min": per_client.iter().map(|c| c.0).min(), "ws_dropped_total": per_client.iter().map(|c| c.1).sum::<u64>(),
    })
}

fn query_run(z: &zenoh::Session, payload: &str) -> Value {
    query(z, "fingerlab/twin/cmd/run", Some(payload.as_bytes()), None)
}

/// `GET /api/v1/status` at `rate` requests/s for `seconds`, over `workers` keep-alive connections.
fn status_load(rate: f64, seconds: f64, workers: usize) -> Value {
    let server = ServerProc::start(1000.0, extra());
    let base = server.http_url();
    let lat: Arc<Mutex<Vec<f64>>> = Arc::default();
    let errors = Arc::new(AtomicU64::new(0));
    let t0 = Instant::now() + Duration::from_millis(300);
    let per = rate / workers as f64;
    let n = (per * seconds) as u64;
    let threads: Vec<_> = (0..workers)
        .map(|w| {
            let (lat, errors, base) = (lat.clone(), errors.clone(), base.clone());
            std::thread::spawn(move || {
                let h = Http::new(&base);
                let offset = Duration::from_secs_f64(w as f64 / rate);
                let mut mine = Vec::with_capacity(n as usize);
                for i in 0..n {
                    let due = t0 + offset + Duration::from_secs_f64(i as f64 / per);
                    if let Some(d) = due.checked_duration_since(Instant::now()) {
                        std::thread::sleep(d);
                    }
                    let r = h.get("/api/v1/status", None);
                    if r.status != 200 {
                        errors.fetch_add(1, Ordering::Relaxed);
                    }
                    mine.push(due.elapsed().as_secs_f64() * 1e3);
                }
                lat.lock().unwrap().extend(mine);
            })
        })
        .collect();
    for t in threads {
        let _ = t.join();
    }
    let mut v = lat.lock().unwrap().clone();
    let achieved = v.len() as f64 / seconds;
    json!({
        "scheduling": server.scheduling(), "requests": v.len(), "rate_asked": rate, "rate_achieved": achieved, "errors": errors.load(Ordering::Relaxed), "workers": workers,
        "p50_ms": quantile(&mut v, 0.5), "p99_ms": quantile(&mut v, 0.99), "max_ms": quantile(&mut v, 1.0),
    })
}

/// P9 over HTTP: `points`-point CSV uploads, time to the reply.
fn upload(points: usize, repeats: usize) -> Value {
    let server = ServerProc::start(1000.0, extra());
    let h = Http::new(&server.http_url());
    let mut csv = String::with_capacity(points * 24 + 16);
    csv.push_str("t_s,angle_rad\n");
    for i in 0..points {
        use std::fmt::Write;
        let _ = writeln!(csv, "{},{}", i as f64 * 1e-3, 0.5 + 0.4 * (i as f64 * 1e-3).sin());
    }
    let misses_before = h.status()["timing"]["deadline_misses"].as_u64().unwrap_or(0);
    let mut times = vec![];
    for _ in 0..repeats {
        let t = Instant::now();
        let r = h.cmd("reference", csv.as_bytes(), None);
        times.push(t.elapsed().as_secs_f64());
        assert_eq!(r.status, 200, "{}", r.text());
        assert_eq!(r.json()["data"]["points"], points);
    }
    let st = h.status();
    json!({
        "scheduling": server.scheduling(), "points": points, "bytes": csv.len(), "repeats": repeats, "seconds": times.clone(),
        "median_s": quantile(&mut times, 0.5), "deadline_misses_during": st["timing"]["deadline_misses"].as_u64().unwrap_or(0) - misses_before,
    })
}

pub fn main() {
    let bench = std::env::args().any(|a| a == "--bench");
    let seconds: f64 = if bench { std::env::var("BENCH_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(60.0) } else { 2.0 };
    let base = loop_phase(seconds, 0, "");
    let p6 = loop_phase(seconds, 20, "rate_hz=1000&frame_hz=20");
    let p8 = loop_phase(seconds, 100, "rate_hz=50&frame_hz=10");
    let ratio = |v: &Value| v["lateness_p99_us"].as_f64().unwrap_or(0.0) / base["lateness_p99_us"].as_f64().unwrap_or(1.0).max(1.0);
    let status = status_load(500.0, if bench { 20.0 } else { 1.0 }, 4);
    let p9 = upload(if bench { 1_000_000 } else { 10_000 }, if bench { 5 } else { 1 });
    let report = json!({
        "realtime_asked": extra(), "loop_no_ws": base, "p6_20_ws_clients": p6, "p6_p99_ratio": ratio(&p6), "p8_100_ws_clients_50hz": p8, "p8_p99_ratio": ratio(&p8),
        "p8_status_500_rps": status, "p9_http_upload": p9,
    });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
}
