//! P6 and P7 of spec/quality.md, on the real server binary.
//!
//! P6: loop timing at 1 kHz on the twin for 60 s with recording on, without
//!     clients and with 2 zenoh subscribers: deadline misses, wake-up lateness
//!     p50/p99/max (from the server's own histogram), and the p99 ratio.
//! P7: telemetry latency over zenoh to another process at 1 kHz: every sample
//!     must arrive; p50/p99 against a bare zenoh publisher process sending a
//!     payload of the same size at the same rate, measured at the same time.
//!
//!     cargo bench -p fingerlab-tests --bench loop_and_telemetry
//!
//! `BENCH_SECONDS` (default 60) sets each phase's length. Under `cargo test`
//! (no `--bench` argument) it runs a 2 s smoke version.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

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

fn run_phase(seconds: f64, subscribers: usize, extra: &str) -> Value {
    let server = ServerProc::start(1000.0, extra);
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
    let start = format!(r#"{{"schema":1,"action":"start","duration_s":{seconds}}}"#);
    let r = query(&ctl, "fingerlab/twin/cmd/run", Some(start.as_bytes()), None);
    assert_eq!(r["ok"], true, "{r}");
    std::thread::sleep(Duration::from_secs_f64(seconds + 0.5));
    let st = status(&ctl);
    let t = &st["timing"];
    serde_json::json!({
        "subscribers": subscribers, "config": extra, "steps": t["steps"], "deadline_misses": t["deadline_misses"],
        "lateness_p50_us": t["lateness_p50_us"], "lateness_p99_us": t["lateness_p99_us"], "lateness_max_us": t["lateness_max_us"],
        "telemetry_dropped": t["telemetry_dropped"], "recorder_dropped": t["recorder_dropped"],
        "messages_per_subscriber": *counts.lock().unwrap(),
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

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--bare-publisher") {
        bare_publisher(args[2].parse().unwrap(), args[3].parse().unwrap(), args[4].parse().unwrap());
        return;
    }
    let bench = args.iter().any(|a| a == "--bench");
    let seconds: f64 = if bench { std::env::var("BENCH_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(60.0) } else { 2.0 };
    let only_p7 = std::env::var("BENCH_ONLY").is_ok_and(|v| v == "p7");
    for extra in ["", "[realtime]\npriority = 50\ncpu = 1\n"].into_iter().filter(|_| !only_p7) {
        let quiet = run_phase(seconds, 0, extra);
        let loaded = run_phase(seconds, 2, extra);
        let ratio = loaded["lateness_p99_us"].as_f64().unwrap() / quiet["lateness_p99_us"].as_f64().unwrap().max(1.0);
        println!("P6 no clients:      {quiet}");
        println!("P6 2 subscribers:   {loaded}");
        println!("P6 p99 lateness ratio (2 subscribers / none): {ratio:.2}");
    }
    let p7 = p7(seconds.min(20.0));
    println!("P7: {p7}");
}
