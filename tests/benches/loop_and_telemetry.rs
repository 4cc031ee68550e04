//! P6 and P7 of docs/QUALITY.md, on the real server binary.
//!
//! P6: loop timing at 1 kHz on the twin for 60 s with recording on, without
//!     clients and with 2 zenoh subscribers: deadline misses, wake-up lateness
//!     p50/p99/max (from the server's own histogram), and the p99 ratio. Side
//!     by side in every phase, a bare timer thread in this process does what
//!     the loop does with no work (sleep, then spin the last 200 us to each
//!     absolute 1 ms deadline; the same skip-and-count on a miss, the same
//!     histogram): its misses are the machine's, not the loop's. Each row is
//!     labelled with the scheduling the server reported in its start banner
//!     (what the OS granted), and the timer's with what the OS granted it.
//! P7: telemetry latency over zenoh to another process at 1 kHz: every sample
//!     must arrive; p50/p99 against a bare zenoh publisher process sending a
//!     payload of the same size at the same rate, measured at the same time.
//!
//!     cargo bench -p fingerlab-tests --bench benches -- loop_and_telemetry
//!
//! `BENCH_SECONDS` (default 60) sets each phase's length. Under `cargo test`
//! (no `--bench` argument) it runs a 2 s smoke version.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use fingerlab_server::histogram::LatencyHistogram;
use fingerlab_tests::{ServerProc, free_port, query, status};
use serde_json::Value;
use zenoh::Wait;

fn peer(connect: &[String]) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").unwrap();
    c.insert_json5("listen/endpoints", "[]").unwrap();
    c.insert_json5("connect/endpoints", &serde_json::to_string(connect).unwrap()).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    zenoh::open(c).wait().unwrap()
}

fn unix_us() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_micros() as u64
}

/// The bare publisher: a separate process publishing `size`-byte JSON at 1 kHz.
fn bare_publisher(port: u16, size: usize, seconds: f64) {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").unwrap();
    c.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]")).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    let s = zenoh::open(c).wait().unwrap();
    let p = s.declare_publisher("bench/bare").congestion_control(zenoh::qos::CongestionControl::Block).wait().unwrap();
    println!("ready");
    std::thread::sleep(Duration::from_millis(1500));
    let start = Instant::now();
    let n = (seconds * 1000.0) as u64;
    for seq in 0..n {
        let deadline = start + Duration::from_micros(1000 * seq);
        if let Some(d) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        let mut msg = serde_json::json!({"schema": 1, "seq": seq, "published_unix_us": unix_us(), "pad": ""}).to_string();
        let pad = size.saturating_sub(msg.len());
        msg = serde_json::json!({"schema": 1, "seq": seq, "published_unix_us": unix_us(), "pad": "x".repeat(pad)}).to_string();
        p.put(msg).wait().unwrap();
    }
    std::thread::sleep(Duration::from_millis(500));
}

fn quantile(v: &mut [u64], q: f64) -> u64 {
    v.sort_unstable();
    if v.is_empty() { 0 } else { v[((v.len() as f64 * q) as usize).min(v.len() - 1)] }
}

/// The loop's timing with no work: the same sleep-then-spin to absolute 1 ms
/// deadlines as `fingerlab-server`'s loop thread (`rt::sleep_then_spin`, spin 200 us),
/// the same skip-and-count on a miss and the same histogram, for `seconds`,
/// on a thread scheduled as `rt::apply(priority, cpu)` grants.
fn bare_timer(seconds: f64, priority: i32, cpu: Option<usize>) -> Value {
    let scheduling = fingerlab_server::rt::apply(priority, cpu);
    let (period, spin) = (Duration::from_millis(1), Duration::from_micros(200));
    let lateness = LatencyHistogram::default();
    let (mut k, mut steps, mut misses) = (0u64, 0u64, 0u64);
    let start = Instant::now();
    let end = start + Duration::from_secs_f64(seconds);
    loop {
        let deadline = start + Duration::from_nanos(1_000_000 * k);
        if deadline >= end {
            break;
        }
        fingerlab_server::rt::sleep_then_spin(deadline, spin);
        let late = Instant::now().saturating_duration_since(deadline);
        lateness.record(late.as_micros() as u64);
        if late >= period {
            let skipped = (late.as_nanos() / period.as_nanos()) as u64;
            misses += skipped;
            k += skipped;
        }
        k += 1;
        steps += 1;
    }
    serde_json::json!({
        "scheduling": scheduling, "steps": steps, "deadline_misses": misses,
        "lateness_p50_us": lateness.quantile(0.5), "lateness_p99_us": lateness.quantile(0.99), "lateness_max_us": lateness.max(),
    })
}

/// A server at 1 kHz running a `seconds` run with `subscribers` zenoh
/// subscribers, and a bare timer beside it for the same time.
fn run_phase(seconds: f64, subscribers: usize, realtime: Option<(i32, usize)>) -> Value {
    let extra = realtime.map(|(priority, cpu)| format!("[realtime]\npriority = {priority}\ncpu = {cpu}\n")).unwrap_or_default();
    let server = ServerProc::start(1000.0, &extra);
    let mut sessions = vec![];
    let counts: Arc<Mutex<Vec<u64>>> = Arc::new(Mutex::new(vec![0; subscribers]));
    let mut subs = vec![];
    for i in 0..subscribers {
        let s = peer(&[server.endpoint()]);
        let c = counts.clone();
        subs.push(s.declare_subscriber("fingerlab/twin/*").callback(move |_| c.lock().unwrap()[i] += 1).wait().unwrap());
        sessions.push(s);
    }
    let ctl = fingerlab_tests::session(&server.endpoint());
    let before = status(&ctl)["timing"].clone();
    let start = format!(r#"{{"schema":1,"action":"start","duration_s":{seconds}}}"#);
    let r = query(&ctl, "fingerlab/twin/cmd/run", Some(start.as_bytes()), None);
    assert_eq!(r["ok"], true, "{r}");
    // the timer asks for the loop's priority, on the other CPU (two spinning
    // SCHED_FIFO threads on one CPU would delay each other)
    let bare = std::thread::spawn(move || bare_timer(seconds, realtime.map_or(0, |r| r.0), realtime.map(|r| 1 - r.1.min(1))));
    std::thread::sleep(Duration::from_secs_f64(seconds + 0.5));
    let bare = bare.join().unwrap();
    let st = status(&ctl);
    let t = &st["timing"];
    serde_json::json!({
        "scheduling": server.scheduling(), "subscribers": subscribers, "steps": t["steps"],
        "deadline_misses": t["deadline_misses"].as_u64().unwrap_or(0) - before["deadline_misses"].as_u64().unwrap_or(0),
        "lateness_p50_us": t["lateness_p50_us"], "lateness_p99_us": t["lateness_p99_us"], "lateness_max_us": t["lateness_max_us"],
        "telemetry_dropped": t["telemetry_dropped"], "recorder_dropped": t["recorder_dropped"],
        "messages_per_subscriber": *counts.lock().unwrap(),
        "bare_timer": bare,
    })
}

fn p7(seconds: f64) -> Value {
    let server = ServerProc::start(1000.0, "");
    let bare_port = free_port();
    let exe = std::env::current_exe().unwrap();
    let mut bare = std::process::Command::new(exe)
        .args(["--bare-publisher", &bare_port.to_string(), "208", &seconds.to_string()])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    {
        use std::io::BufRead;
        let mut line = String::new();
        std::io::BufReader::new(bare.stdout.as_mut().unwrap()).read_line(&mut line).unwrap();
    }
    let s = peer(&[server.endpoint(), format!("tcp/127.0.0.1:{bare_port}")]);
    type Rx = Arc<Mutex<Vec<(u64, u64, usize)>>>;
    // (seq, latency us, payload bytes) of every message on `key`
    let latencies = |key: &str| -> (Rx, zenoh::pubsub::Subscriber<()>) {
        let rx: Rx = Arc::default();
        let sink = rx.clone();
        let sub = s
            .declare_subscriber(key.to_string())
            .callback(move |m| {
                let now = unix_us();
                let b = m.payload().to_bytes();
                let v: Value = serde_json::from_slice(&b).unwrap();
                sink.lock().unwrap().push((v["seq"].as_u64().unwrap(), now.saturating_sub(v["published_unix_us"].as_u64().unwrap()), b.len()));
            })
            .wait()
            .unwrap();
        (rx, sub)
    };
    let (srv, _a) = latencies("fingerlab/twin/angle");
    let (bar, _b) = latencies("bench/bare");
    let _ = bare.wait();
    let srv = srv.lock().unwrap().clone();
    let bar = bar.lock().unwrap().clone();
    drop(server);
    let gaps = |v: &[(u64, u64, usize)]| v.windows(2).filter(|w| w[1].0 != w[0].0 + 1).count();
    let gap_at = |v: &[(u64, u64, usize)]| v.windows(2).position(|w| w[1].0 != w[0].0 + 1).map(|i| (i, v[i].0, v[i + 1].0));
    let (mut ls, mut lb): (Vec<u64>, Vec<u64>) = (srv.iter().map(|x| x.1).collect(), bar.iter().map(|x| x.1).collect());
    let (s50, s99, b50, b99) = (quantile(&mut ls, 0.5), quantile(&mut ls, 0.99), quantile(&mut lb, 0.5), quantile(&mut lb, 0.99));
    serde_json::json!({
        "server_messages": srv.len(), "server_seq_gaps": gaps(&srv), "server_first_gap": gap_at(&srv), "server_payload_bytes": srv.first().map(|x| x.2),
        "bare_messages": bar.len(), "bare_seq_gaps": gaps(&bar), "bare_payload_bytes": bar.first().map(|x| x.2),
        "server_latency_p50_us": s50, "server_latency_p99_us": s99, "bare_latency_p50_us": b50, "bare_latency_p99_us": b99,
        "p50_ratio": s50 as f64 / b50.max(1) as f64,
    })
}

pub fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--bare-publisher") {
        bare_publisher(args[2].parse().unwrap(), args[3].parse().unwrap(), args[4].parse().unwrap());
        return;
    }
    let bench = args.iter().any(|a| a == "--bench");
    let seconds: f64 = if bench { std::env::var("BENCH_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(60.0) } else { 2.0 };
    let only_p7 = std::env::var("BENCH_ONLY").is_ok_and(|v| v == "p7");
    for realtime in [None, Some((50, 1))].into_iter().filter(|_| !only_p7) {
        let quiet = run_phase(seconds, 0, realtime);
        let loaded = run_phase(seconds, 2, realtime);
        let ratio = loaded["lateness_p99_us"].as_f64().unwrap() / quiet["lateness_p99_us"].as_f64().unwrap().max(1.0);
        println!("P6 no clients:      {quiet}");
        println!("P6 2 subscribers:   {loaded}");
        println!("P6 p99 lateness ratio (2 subscribers / none): {ratio:.2}");
        println!("| server's report | clients | steps | misses | p50 | p99 | max | bare timer (its scheduling) | misses | p50 | p99 | max |");
        for (row, clients) in [(&quiet, "none"), (&loaded, "2 zenoh subscribers")] {
            let b = &row["bare_timer"];
            let us = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
            println!(
                "| {} | {clients} | {} | {} | {:.0} us | {:.0} us | {:.1} ms | {} | {} | {:.0} us | {:.0} us | {:.1} ms |",
                row["scheduling"].as_str().unwrap_or("?"),
                row["steps"],
                row["deadline_misses"],
                us(&row["lateness_p50_us"]),
                us(&row["lateness_p99_us"]),
                us(&row["lateness_max_us"]) / 1e3,
                b["scheduling"].as_str().unwrap_or("?"),
                b["deadline_misses"],
                us(&b["lateness_p50_us"]),
                us(&b["lateness_p99_us"]),
                us(&b["lateness_max_us"]) / 1e3,
            );
        }
    }
    let p7 = p7(seconds.min(20.0));
    println!("P7: {p7}");
}
