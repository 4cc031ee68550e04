//! P11 of docs/QUALITY.md: a lab across hosts, on loopback (127.0.0.1, free
//! ports, multicast scouting and gossip off), with the official `zenohd`
//! 1.10.2 and the real `fingerlab-server` on the twin. Latency is the
//! subscriber's receive time minus the `published_unix_us` the server stamps
//! on each `angle` message (the same machine clock); delivery is counted by
//! `seq`, which the loop numbers one step after another.
//!
//! Latency at 1 kHz: one rig at 1 kHz, a zenoh peer that listens on `tcp/`
//! and on `tls/` and connects to two routers, so that four subscribers see
//! the same samples at the same time, each over one path:
//! - direct TCP: a peer session connected to the rig's `tcp/` listener;
//! - direct TLS: a peer session on the rig's `tls/` listener, mutual TLS
//!   with the certificates `fingerlab-server lab-certs` makes;
//! - router TCP: a client of a plain `zenohd` (TCP, no access control);
//! - router TLS: a client of `zenohd` run with the `router.json5` that
//!   lab-certs writes (mutual TLS and access control), its listener moved to
//!   a free loopback port.
//!
//! Scale: 1, 5 and 10 twin rigs at 100 Hz, zenoh clients of one router (as
//! docs/DEPLOY.md deploys them), and 50 subscriber sessions in this process
//! (clients of the same router), each subscribed to `fingerlab/*/angle` as a
//! lab page would be: delivery to every subscriber, router and server CPU
//! (utime + stime from `/proc/<pid>/stat` over the window), latency, and how
//! each grows from 1 to 10 rigs. The router is the plain TCP one
//! (`BENCH_SCALE_LINK=tls`: the lab's TLS router with access control).
//!
//!     cargo build --release --workspace --bins
//!     cargo bench -p fingerlab-tests --bench benches -- lab
//!
//! Each part measures `BENCH_WINDOWS` (default 3) windows of `BENCH_SECONDS`
//! (default 20) one after the other on the same processes and reports each
//! window and the medians; `BENCH_ONLY` (`latency` or `scale`) runs one
//! part, `BENCH_SUBSCRIBERS` (default 50) sets the scale part's subscribers.
//! Under `cargo test` (no `--bench` argument) it runs a smoke version: one
//! 2 s window of each part, the scale part with one rig and 5 subscribers,
//! and fails unless every sample reached every subscriber.
//!
//! Every process it starts is killed when its handle drops, also on a panic.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use fingerlab_tests::{ServerProc, binary, free_port, query, wait_for, zenohd};
use serde_json::{Value, json};
use zenoh::Wait;

fn unix_us() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0)
}

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|s| s.parse().ok()).unwrap_or(default)
}

// ---- processes ---------------------------------------------------------

/// A `zenohd` this bench started: killed when dropped.
struct Router {
    child: Child,
    log: PathBuf,
}

impl Router {
    /// Starts `zenohd -c <dir>/<name>.json5` with `config` and waits until
    /// it accepts connections on `port`.
    fn start(dir: &Path, name: &str, config: &str, port: u16) -> Self {
        let file = dir.join(format!("{name}.json5"));
        std::fs::write(&file, config).expect("write router config");
        let log = dir.join(format!("{name}.log"));
        // no REST plugin (it would bind a fixed port; 1.10.2 starts none unless asked, this says so)
        let child = Command::new(zenohd())
            .arg("-c")
            .arg(&file)
            .args(["--rest-http-port", "none"])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).expect("router log"))
            .spawn()
            .expect("start zenohd");
        let mut r = Self { child, log };
        let up = wait_for(Duration::from_secs(20), || std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() || r.child.try_wait().ok().flatten().is_some());
        let exited = r.child.try_wait().ok().flatten();
        assert!(up && exited.is_none(), "P11.router_down: zenohd {name} did not come up on port {port} ({exited:?}): {}", r.log());
        r
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Router {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A plain TCP router on loopback: no TLS, no access control, scouting off.
fn plain_router_config(port: u16) -> String {
    json!({
        "mode": "router",
        "listen": { "endpoints": [format!("tcp/127.0.0.1:{port}")] },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
    })
    .to_string()
}

/// The lab's certificates (`fingerlab-server lab-certs`) for `rigs` and one
/// client `ada`, valid for 127.0.0.1, and the router configuration it
/// writes, listening on `tls/127.0.0.1:<router_port>`.
fn lab_certs(dir: &Path, rigs: &[String], router_port: u16) -> PathBuf {
    let certs = dir.join("certs");
    let mut cmd = Command::new(binary("fingerlab-server"));
    cmd.args(["lab-certs", "--out"]).arg(&certs).args(["--client", "ada", "--san", "127.0.0.1"]);
    cmd.args(["--router-listen", &format!("tls/127.0.0.1:{router_port}")]);
    for r in rigs {
        cmd.args(["--rig", r]);
    }
    let o = cmd.output().expect("lab-certs");
    assert!(o.status.success(), "P11.lab_certs: {}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    certs
}

/// CPU time (utime + stime, in clock ticks) of process `pid`.
fn cpu_ticks(pid: u32) -> u64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // fields after the command name, which is in parentheses and may hold spaces:
    // state is field 3 of stat(5), utime 14 and stime 15
    let rest: Vec<&str> = stat.rsplit_once(')').map(|(_, r)| r.split_whitespace().collect()).unwrap_or_default();
    let field = |i: usize| rest.get(i).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
    field(11) + field(12)
}

fn clock_ticks_per_second() -> f64 {
    Command::new("getconf").arg("CLK_TCK").output().ok().and_then(|o| String::from_utf8_lossy(&o.stdout).trim().parse().ok()).unwrap_or(100.0)
}

/// CPU used by `pids` over a window, as % of one core each.
struct CpuWindow {
    start: Instant,
    ticks: Vec<u64>,
    pids: Vec<u32>,
}

impl CpuWindow {
    fn begin(pids: Vec<u32>) -> Self {
        Self { start: Instant::now(), ticks: pids.iter().map(|&p| cpu_ticks(p)).collect(), pids }
    }

    fn end(&self) -> Vec<f64> {
        let secs = self.start.elapsed().as_secs_f64();
        let hz = clock_ticks_per_second();
        self.pids.iter().zip(&self.ticks).map(|(&p, &t0)| 100.0 * cpu_ticks(p).saturating_sub(t0) as f64 / hz / secs).collect()
    }
}

fn machine() -> String {
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0);
    format!("{cores} cores, load average {}", load.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
}

// ---- zenoh sessions ----------------------------------------------------

/// A lab identity's certificate files.
#[derive(Clone)]
struct Tls {
    ca: PathBuf,
    cert: PathBuf,
    key: PathBuf,
}

impl Tls {
    fn of(certs: &Path, who: &str) -> Self {
        Self { ca: certs.join("ca.pem"), cert: certs.join(format!("{who}.pem")), key: certs.join(format!("{who}.key")) }
    }

    /// The `[zenoh.tls]` table of a server's config.
    fn toml(&self) -> String {
        format!(
            "[zenoh.tls]\nca = {:?}\ncert = {:?}\nkey = {:?}\n",
            self.ca.display().to_string(),
            self.cert.display().to_string(),
            self.key.display().to_string()
        )
    }
}

/// A session in `mode` (`peer` or `client`) connected to `endpoint` only,
/// listening on nothing, scouting off.
fn session(mode: &str, endpoint: &str, tls: Option<&Tls>) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: &str| c.insert_json5(k, v).unwrap_or_else(|e| panic!("zenoh config {k}: {e}"));
    set(&mut c, "mode", &format!("{mode:?}"));
    set(&mut c, "connect/endpoints", &json!([endpoint]).to_string());
    set(&mut c, "listen/endpoints", "[]");
    set(&mut c, "scouting/multicast/enabled", "false");
    set(&mut c, "scouting/gossip/enabled", "false");
    if let Some(t) = tls {
        set(&mut c, "transport/link/tls/root_ca_certificate", &json!(t.ca).to_string());
        set(&mut c, "transport/link/tls/connect_certificate", &json!(t.cert).to_string());
        set(&mut c, "transport/link/tls/connect_private_key", &json!(t.key).to_string());
        set(&mut c, "transport/link/tls/enable_mtls", "true");
        set(&mut c, "transport/link/tls/verify_name_on_connect", "true");
    }
    zenoh::open(c).wait().unwrap_or_else(|e| panic!("P11.session: zenoh session to {endpoint}: {e}"))
}

/// A server config on the twin at `rate_hz`, HTTP off, with `zenoh` as its
/// `[zenoh]` table (and `[zenoh.tls]` after it).
fn server_toml(rig: &str, rate_hz: f64, data: &Path, zenoh: &str, tls: Option<&Tls>) -> String {
    format!(
        "rig = \"{rig}\"\nrate_hz = {rate_hz:?}\nmeasurement = \"twin\"\ndata_dir = {:?}\n\n[zenoh]\n{zenoh}\n{}\n[http]\nenabled = false\n",
        data.display().to_string(),
        tls.map(Tls::toml).unwrap_or_default()
    )
}

fn start_server(dir: &Path, rig: &str, rate_hz: f64, zenoh: &str, tls: Option<&Tls>) -> ServerProc {
    let data = dir.join(format!("{rig}-data"));
    ServerProc::start_toml(dir, rig, &server_toml(rig, rate_hz, &data, zenoh, tls), &data, 0, 0)
}

/// What the loop reported about itself: steps, deadline misses, telemetry
/// the server's hub dropped before zenoh (not a network loss).
fn timing(s: &zenoh::Session, rig: &str) -> Value {
    let r = query(s, &format!("fingerlab/{rig}/status"), None, None);
    r["data"]["timing"].clone()
}

fn counter(after: &Value, before: &Value, k: &str) -> u64 {
    after[k].as_u64().unwrap_or(0).saturating_sub(before[k].as_u64().unwrap_or(0))
}

// ---- recording ---------------------------------------------------------

/// The part of an `angle` message this bench reads.
#[derive(serde::Deserialize)]
struct Stamp {
    seq: u64,
    published_unix_us: u64,
}

/// One received sample: which rig, its `seq`, its latency.
#[derive(Clone, Copy)]
struct Rec {
    rig: u16,
    seq: u64,
    latency_us: u64,
}

/// Samples published in `[from_us, to_us]` are recorded while the window is
/// open (`from_us > 0`); none before it opens or after it closes.
#[derive(Default)]
struct Window {
    from_us: AtomicU64,
    to_us: AtomicU64,
}

impl Window {
    fn open(&self, seconds: f64) {
        let now = unix_us();
        self.to_us.store(now + (seconds * 1e6) as u64, Ordering::SeqCst);
        self.from_us.store(now, Ordering::SeqCst);
    }

    fn close(&self) {
        self.from_us.store(0, Ordering::SeqCst);
    }
}

/// Opens `window` for `seconds`, waits for it and for late samples, closes
/// it; returns CPU use of `pids` over the window.
fn measure(window: &Window, seconds: f64, pids: Vec<u32>) -> Vec<f64> {
    let cpu = CpuWindow::begin(pids);
    window.open(seconds);
    std::thread::sleep(Duration::from_secs_f64(seconds));
    let cpu = cpu.end();
    // a sample of the window that arrives late still counts
    std::thread::sleep(Duration::from_millis(1500));
    window.close();
    cpu
}

/// One subscriber: its records, and how many samples it has seen of each rig
/// (window or not).
struct Sub {
    recs: Arc<Mutex<Vec<Rec>>>,
    seen: Arc<Vec<AtomicU64>>,
    _sub: zenoh::pubsub::Subscriber<()>,
}

/// Subscribes to `key`; `rig_of` maps a sample's key to a rig index below `rigs`.
fn subscribe(s: &zenoh::Session, key: &str, rigs: usize, window: &Arc<Window>, rig_of: fn(&str) -> Option<u16>) -> Sub {
    let recs: Arc<Mutex<Vec<Rec>>> = Arc::default();
    let seen: Arc<Vec<AtomicU64>> = Arc::new((0..rigs).map(|_| AtomicU64::new(0)).collect());
    let (sink, count, w) = (recs.clone(), seen.clone(), window.clone());
    let sub = s
        .declare_subscriber(key.to_string())
        .callback(move |sample| {
            let now = unix_us();
            let Some(rig) = rig_of(sample.key_expr().as_str()) else { return };
            let Ok(m) = serde_json::from_slice::<Stamp>(&sample.payload().to_bytes()) else { return };
            if let Some(c) = count.get(usize::from(rig)) {
                c.fetch_add(1, Ordering::Relaxed);
            }
            let (from, to) = (w.from_us.load(Ordering::Relaxed), w.to_us.load(Ordering::Relaxed));
            if from > 0 && (from..=to).contains(&m.published_unix_us) {
                let r = Rec { rig, seq: m.seq, latency_us: now.saturating_sub(m.published_unix_us) };
                sink.lock().unwrap_or_else(|p| p.into_inner()).push(r);
            }
        })
        .wait()
        .unwrap_or_else(|e| panic!("P11.subscribe: {key}: {e}"));
    Sub { recs, seen, _sub: sub }
}

impl Sub {
    fn has_seen_every_rig(&self) -> bool {
        self.seen.iter().all(|c| c.load(Ordering::Relaxed) > 0)
    }

    fn take(&self) -> Vec<Rec> {
        std::mem::take(&mut *self.recs.lock().unwrap_or_else(|p| p.into_inner()))
    }
}

fn quantile(sorted: &[u64], q: f64) -> u64 {
    if sorted.is_empty() { 0 } else { sorted[((sorted.len() as f64 * q) as usize).min(sorted.len() - 1)] }
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

/// The window's `seq` range of each rig, from every subscriber's records:
/// from the first to the last sample anyone received that was published in
/// the window (the loop numbers steps one after another, so every `seq` in
/// between was published, or dropped by the server's hub, which it counts).
fn ranges(all: &[&[Rec]]) -> HashMap<u16, (u64, u64)> {
    let mut r: HashMap<u16, (u64, u64)> = HashMap::new();
    for rec in all.iter().flat_map(|v| v.iter()) {
        let e = r.entry(rec.rig).or_insert((rec.seq, rec.seq));
        e.0 = e.0.min(rec.seq);
        e.1 = e.1.max(rec.seq);
    }
    r
}

/// Delivery of one subscriber's records of `rig` against `range`: samples
/// expected, distinct ones delivered, runs of missing `seq`, duplicates.
#[derive(Debug, Clone, Copy, Default)]
struct Delivery {
    expected: u64,
    delivered: u64,
    gaps: u64,
    duplicates: u64,
}

impl std::ops::AddAssign for Delivery {
    fn add_assign(&mut self, o: Self) {
        self.expected += o.expected;
        self.delivered += o.delivered;
        self.gaps += o.gaps;
        self.duplicates += o.duplicates;
    }
}

fn delivery(recs: &[Rec], rig: u16, (lo, hi): (u64, u64)) -> Delivery {
    let mut seqs: Vec<u64> = recs.iter().filter(|r| r.rig == rig).map(|r| r.seq).collect();
    seqs.sort_unstable();
    let n = seqs.len() as u64;
    seqs.dedup();
    let mut gaps = 0;
    let mut next = lo;
    for &s in &seqs {
        if s > next {
            gaps += 1;
        }
        next = s + 1;
    }
    if next <= hi {
        gaps += 1;
    }
    Delivery { expected: hi - lo + 1, delivered: seqs.len() as u64, gaps, duplicates: n - seqs.len() as u64 }
}

// ---- latency: four paths at 1 kHz -------------------------------------

const PATHS: [&str; 4] = ["direct TCP", "direct TLS", "router TCP", "router TLS"];

/// One path in one window.
#[derive(Clone, Copy, Default)]
struct PathWindow {
    delivery: Delivery,
    p50: u64,
    p99: u64,
    max: u64,
}

/// The four paths of one rig's `angle` at 1 kHz over `windows` windows of
/// `seconds`: `[window][path]`.
fn latency(dir: &Path, seconds: f64, windows: usize) -> Vec<[PathWindow; 4]> {
    let (direct_tcp, direct_tls, router_tcp, router_tls) = (free_port(), free_port(), free_port(), free_port());
    let certs = lab_certs(dir, &["twin".into()], router_tls);
    let (rig_tls, ada) = (Tls::of(&certs, "twin"), Tls::of(&certs, "ada"));
    let tls_config = std::fs::read_to_string(certs.join("router.json5")).expect("router.json5");
    let r_tcp = Router::start(dir, "router-tcp", &plain_router_config(router_tcp), router_tcp);
    let r_tls = Router::start(dir, "router-tls", &tls_config, router_tls);
    let zenoh = format!(
        "mode = \"peer\"\nlisten = [\"tcp/127.0.0.1:{direct_tcp}\", \"tls/127.0.0.1:{direct_tls}\"]\n\
         connect = [\"tcp/127.0.0.1:{router_tcp}\", \"tls/127.0.0.1:{router_tls}\"]"
    );
    let rig = start_server(dir, "twin", 1000.0, &zenoh, Some(&rig_tls));

    let window = Arc::new(Window::default());
    let sessions = [
        session("peer", &format!("tcp/127.0.0.1:{direct_tcp}"), None),
        session("peer", &format!("tls/127.0.0.1:{direct_tls}"), Some(&ada)),
        session("client", &format!("tcp/127.0.0.1:{router_tcp}"), None),
        session("client", &format!("tls/127.0.0.1:{router_tls}"), Some(&ada)),
    ];
    let subs: Vec<Sub> = sessions.iter().map(|s| subscribe(s, "fingerlab/twin/angle", 1, &window, |_| Some(0))).collect();
    let all_up = wait_for(Duration::from_secs(30), || subs.iter().all(Sub::has_seen_every_rig));
    let silent: Vec<&str> = PATHS.iter().zip(&subs).filter(|(_, s)| !s.has_seen_every_rig()).map(|(p, _)| *p).collect();
    assert!(all_up, "P11.no_samples: no samples on {silent:?}; router TLS log: {}; rig log: {}", r_tls.log(), rig.log());
    std::thread::sleep(Duration::from_secs(1));

    let mut out = vec![];
    for w in 0..windows {
        let before = timing(&sessions[0], "twin");
        let cpu = measure(&window, seconds, vec![rig.child.id(), r_tcp.pid(), r_tls.pid()]);
        let after = timing(&sessions[0], "twin");
        let recs: Vec<Vec<Rec>> = subs.iter().map(Sub::take).collect();
        // every path carries the same samples: the window's range is what any of them received
        let slices: Vec<&[Rec]> = recs.iter().map(Vec::as_slice).collect();
        let range = ranges(&slices).get(&0).copied();
        let mut row = [PathWindow::default(); 4];
        for (p, r) in row.iter_mut().zip(&recs) {
            let mut lat: Vec<u64> = r.iter().map(|x| x.latency_us).collect();
            lat.sort_unstable();
            let d = range.map(|rg| delivery(r, 0, rg)).unwrap_or_default();
            *p = PathWindow { delivery: d, p50: quantile(&lat, 0.5), p99: quantile(&lat, 0.99), max: lat.last().copied().unwrap_or(0) };
        }
        println!(
            "P11 latency window {}: rig steps {}, deadline misses {}, telemetry dropped by its hub {}; CPU (% of one core): rig {:.1}, router TCP {:.1}, router TLS {:.1}",
            w + 1,
            counter(&after, &before, "steps"),
            counter(&after, &before, "deadline_misses"),
            counter(&after, &before, "telemetry_dropped"),
            cpu[0],
            cpu[1],
            cpu[2]
        );
        for (name, p) in PATHS.iter().zip(&row) {
            let d = p.delivery;
            println!(
                "P11 latency window {}: {name}: {} of {} delivered, {} gaps, {} duplicates, p50 {} us, p99 {} us, max {:.1} ms",
                w + 1,
                d.delivered,
                d.expected,
                d.gaps,
                d.duplicates,
                p.p50,
                p.p99,
                p.max as f64 / 1e3
            );
        }
        out.push(row);
    }
    drop(subs);
    out
}

fn report_latency(rows: &[[PathWindow; 4]]) {
    let ratio = |a: usize, b: usize, f: fn(&PathWindow) -> u64| median(&rows.iter().map(|r| f(&r[a]) as f64 / f(&r[b]).max(1) as f64).collect::<Vec<_>>());
    let (p50, p99) = (|p: &PathWindow| p.p50, |p: &PathWindow| p.p99);
    println!("\nP11 latency at 1 kHz, {} windows: medians over the windows", rows.len());
    println!("| path | samples | delivered | gaps | p50 | p99 | max | p50 / direct TCP | p99 / direct TCP |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for (i, name) in PATHS.iter().enumerate() {
        let mut d = Delivery::default();
        rows.iter().for_each(|r| d += r[i].delivery);
        let med = |f: fn(&PathWindow) -> u64| median(&rows.iter().map(|r| f(&r[i]) as f64).collect::<Vec<_>>());
        let max = rows.iter().map(|r| r[i].max).max().unwrap_or(0);
        println!(
            "| {name} | {} | {} | {} | {:.0} us | {:.0} us | {:.1} ms | {:.2} | {:.2} |",
            d.expected,
            d.delivered,
            d.gaps,
            med(p50),
            med(p99),
            max as f64 / 1e3,
            ratio(i, 0, p50),
            ratio(i, 0, p99)
        );
    }
    println!(
        "P11 latency p50 ratios (median of the windows' ratios): router / direct: TCP {:.2}, TLS {:.2} (target at most 1.5); \
         TLS / TCP: direct {:.2}, router {:.2} (target at most 1.2)",
        ratio(2, 0, p50),
        ratio(3, 1, p50),
        ratio(1, 0, p50),
        ratio(3, 2, p50)
    );
}

// ---- scale: N rigs at 100 Hz, 50 subscribers --------------------------

/// One rig count in one window.
#[derive(Clone, Copy, Default)]
struct ScaleWindow {
    /// Samples 100 Hz asks for in the window (sum over rigs).
    nominal: u64,
    /// Samples the rigs published in the window (sum over rigs): fewer than
    /// `nominal` when a loop missed deadlines (it skips the missed steps).
    expected: u64,
    /// Deadline misses of the rigs' loops (sum).
    deadline_misses: u64,
    /// % of those samples that reached every subscriber.
    every_subscriber: f64,
    /// Samples x subscribers not delivered.
    missing: u64,
    /// Dropped by the servers' hubs before zenoh.
    hub_dropped: u64,
    router_cpu: f64,
    server_cpu_mean: f64,
    server_cpu_max: f64,
    bench_cpu: f64,
    /// Router CPU per message delivered to a subscriber (us).
    router_us_per_msg: f64,
    /// Server CPU per sample it published (us; the loop's spin included).
    server_us_per_step: f64,
    p50: u64,
    p99: u64,
    max: u64,
}

fn rig_name(i: usize) -> String {
    format!("finger{}", i + 1)
}

/// `fingerlab/finger<k>/angle` -> k - 1.
fn finger_index(key: &str) -> Option<u16> {
    let k: u16 = key.strip_prefix("fingerlab/finger")?.split('/').next()?.parse().ok()?;
    k.checked_sub(1)
}

fn scale(dir: &Path, rigs: usize, subscribers: usize, seconds: f64, windows: usize, tls: bool) -> Vec<ScaleWindow> {
    let dir = dir.join(format!("scale-{rigs}"));
    std::fs::create_dir_all(&dir).expect("scale dir");
    let port = free_port();
    let names: Vec<String> = (0..rigs).map(rig_name).collect();
    let (router, endpoint, certs) = if tls {
        let certs = lab_certs(&dir, &names, port);
        let config = std::fs::read_to_string(certs.join("router.json5")).expect("router.json5");
        (Router::start(&dir, "router", &config, port), format!("tls/127.0.0.1:{port}"), Some(certs))
    } else {
        (Router::start(&dir, "router", &plain_router_config(port), port), format!("tcp/127.0.0.1:{port}"), None)
    };
    let ada = certs.as_ref().map(|c| Tls::of(c, "ada"));
    let servers: Vec<ServerProc> = names
        .iter()
        .map(|rig| {
            let own = certs.as_ref().map(|c| Tls::of(c, rig));
            start_server(&dir, rig, 100.0, &format!("mode = \"client\"\nlisten = []\nconnect = [\"{endpoint}\"]"), own.as_ref())
        })
        .collect();

    let window = Arc::new(Window::default());
    let sessions: Vec<zenoh::Session> = std::thread::scope(|s| {
        let opening: Vec<_> = (0..subscribers).map(|_| s.spawn(|| session("client", &endpoint, ada.as_ref()))).collect();
        opening.into_iter().map(|h| h.join().expect("open a subscriber session")).collect()
    });
    let subs: Vec<Sub> = sessions.iter().map(|s| subscribe(s, "fingerlab/*/angle", rigs, &window, finger_index)).collect();
    let all_up = wait_for(Duration::from_secs(60), || subs.iter().all(Sub::has_seen_every_rig));
    let waiting = subs.iter().filter(|s| !s.has_seen_every_rig()).count();
    assert!(all_up, "P11.no_samples: {waiting} of {subscribers} subscribers have not heard every one of {rigs} rigs; router log: {}", router.log());
    std::thread::sleep(Duration::from_secs(1));

    let mut out = vec![];
    for w in 0..windows {
        let before: Vec<Value> = names.iter().map(|r| timing(&sessions[0], r)).collect();
        let mut pids = vec![router.pid(), std::process::id()];
        pids.extend(servers.iter().map(|s| s.child.id()));
        let cpu = measure(&window, seconds, pids);
        let after: Vec<Value> = names.iter().map(|r| timing(&sessions[0], r)).collect();
        let recs: Vec<Vec<Rec>> = subs.iter().map(Sub::take).collect();

        let slices: Vec<&[Rec]> = recs.iter().map(Vec::as_slice).collect();
        let range = ranges(&slices);
        let (mut expected, mut delivered, mut every) = (0u64, 0u64, 0u64);
        // where deliveries went missing: samples no subscriber got (lost before
        // the router's fan-out, or in it for all), and subscribers short of any
        let (mut reached_none, mut short) = (0u64, vec![false; recs.len()]);
        for rig in 0..rigs as u16 {
            let Some(&(lo, hi)) = range.get(&rig) else {
                // nobody heard this rig in the window: what it should have published, none delivered
                expected += (100.0 * seconds) as u64;
                continue;
            };
            expected += hi - lo + 1;
            let mut reached = vec![0usize; (hi - lo + 1) as usize];
            for (i, r) in recs.iter().enumerate() {
                let mut seqs: Vec<u64> = r.iter().filter(|x| x.rig == rig).map(|x| x.seq).collect();
                seqs.sort_unstable();
                seqs.dedup();
                delivered += seqs.len() as u64;
                short[i] |= (seqs.len() as u64) < hi - lo + 1;
                for s in seqs {
                    reached[(s - lo) as usize] += 1;
                }
            }
            every += reached.iter().filter(|&&n| n == subscribers).count() as u64;
            reached_none += reached.iter().filter(|&&n| n == 0).count() as u64;
        }
        let short = short.iter().filter(|&&b| b).count();
        let mut lat: Vec<u64> = recs.iter().flatten().map(|r| r.latency_us).collect();
        lat.sort_unstable();
        let server_cpu = &cpu[2..];
        // CPU fractions over the window against the samples published in it
        let delivered_per_s = delivered as f64 / seconds;
        let published_per_s = expected as f64 / seconds;
        let r = ScaleWindow {
            nominal: (100.0 * seconds) as u64 * rigs as u64,
            expected,
            deadline_misses: after.iter().zip(&before).map(|(a, b)| counter(a, b, "deadline_misses")).sum(),
            every_subscriber: 100.0 * every as f64 / expected.max(1) as f64,
            missing: (expected * subscribers as u64).saturating_sub(delivered),
            hub_dropped: after.iter().zip(&before).map(|(a, b)| counter(a, b, "telemetry_dropped")).sum(),
            router_cpu: cpu[0],
            server_cpu_mean: server_cpu.iter().sum::<f64>() / server_cpu.len().max(1) as f64,
            server_cpu_max: server_cpu.iter().copied().fold(0.0, f64::max),
            bench_cpu: cpu[1],
            router_us_per_msg: cpu[0] / 100.0 * 1e6 / delivered_per_s.max(1e-9),
            server_us_per_step: server_cpu.iter().sum::<f64>() / 100.0 * 1e6 / published_per_s.max(1e-9),
            p50: quantile(&lat, 0.5),
            p99: quantile(&lat, 0.99),
            max: lat.last().copied().unwrap_or(0),
        };
        println!(
            "P11 scale {rigs} rigs window {}: {} of {} samples published, deadline misses {}; x {subscribers} subscribers: to every subscriber {:.3} %, missing {} \
             ({reached_none} samples no subscriber got, {short} subscribers short of any), dropped by the hubs {}; CPU (% of one core): router {:.1} ({:.1} us per message delivered), server mean {:.1} max {:.1} ({:.0} us per sample), \
             subscribers' process {:.1}; latency p50 {} us p99 {} us max {:.1} ms",
            w + 1,
            r.expected,
            r.nominal,
            r.deadline_misses,
            r.every_subscriber,
            r.missing,
            r.hub_dropped,
            r.router_cpu,
            r.router_us_per_msg,
            r.server_cpu_mean,
            r.server_cpu_max,
            r.server_us_per_step,
            r.bench_cpu,
            r.p50,
            r.p99,
            r.max as f64 / 1e3
        );
        out.push(r);
    }
    drop(subs);
    drop(sessions);
    out
}

/// The medians over one rig count's windows (sums for counts).
fn scale_summary(windows: &[ScaleWindow]) -> ScaleWindow {
    let med = |f: fn(&ScaleWindow) -> f64| median(&windows.iter().map(f).collect::<Vec<_>>());
    ScaleWindow {
        nominal: windows.iter().map(|w| w.nominal).sum(),
        expected: windows.iter().map(|w| w.expected).sum(),
        deadline_misses: windows.iter().map(|w| w.deadline_misses).sum(),
        every_subscriber: med(|w| w.every_subscriber),
        missing: windows.iter().map(|w| w.missing).sum(),
        hub_dropped: windows.iter().map(|w| w.hub_dropped).sum(),
        router_cpu: med(|w| w.router_cpu),
        server_cpu_mean: med(|w| w.server_cpu_mean),
        server_cpu_max: med(|w| w.server_cpu_max),
        bench_cpu: med(|w| w.bench_cpu),
        router_us_per_msg: med(|w| w.router_us_per_msg),
        server_us_per_step: med(|w| w.server_us_per_step),
        p50: med(|w| w.p50 as f64) as u64,
        p99: med(|w| w.p99 as f64) as u64,
        max: windows.iter().map(|w| w.max).max().unwrap_or(0),
    }
}

fn report_scale(rows: &[(usize, ScaleWindow)], subscribers: usize) {
    println!(
        "\nP11 scale: rigs at 100 Hz, {subscribers} subscribers on one router: medians over the windows \
         (samples, deadline misses and missing: sums; CPU in % of one core)"
    );
    println!(
        "| rigs | samples published (of nominal) | deadline misses | missing (of samples x subscribers) | router CPU | router CPU per rig | \
         router CPU per message | server CPU per rig | server CPU per sample | subscribers' process CPU | latency p50 | p99 | max |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (rigs, r) in rows {
        println!(
            "| {rigs} | {} ({}) | {} | {} | {:.1} % | {:.1} % | {:.1} us | {:.1} % | {:.0} us | {:.1} % | {} us | {} us | {:.1} ms |",
            r.expected,
            r.nominal,
            r.deadline_misses,
            r.missing,
            r.router_cpu,
            r.router_cpu / *rigs as f64,
            r.router_us_per_msg,
            r.server_cpu_mean,
            r.server_us_per_step,
            r.bench_cpu,
            r.p50,
            r.p99,
            r.max as f64 / 1e3
        );
    }
    if let (Some((n1, a)), Some((n2, b))) = (rows.first(), rows.last())
        && n2 > n1
    {
        println!(
            "P11 scale growth {n2} rigs / {n1} rig(s) ({:.0} x the rigs): router CPU {:.2} x, router CPU per message {:.2} x, \
             server CPU per rig {:.2} x, subscribers' process CPU {:.2} x, latency p50 {:.2} x, p99 {:.2} x",
            *n2 as f64 / *n1 as f64,
            b.router_cpu / a.router_cpu.max(0.01),
            b.router_us_per_msg / a.router_us_per_msg.max(0.001),
            b.server_cpu_mean / a.server_cpu_mean.max(0.01),
            b.bench_cpu / a.bench_cpu.max(0.01),
            b.p50 as f64 / a.p50.max(1) as f64,
            b.p99 as f64 / a.p99.max(1) as f64
        );
    }
}

pub fn main() {
    let bench = std::env::args().any(|a| a == "--bench");
    let (seconds, windows) = if bench { (env_or("BENCH_SECONDS", 20.0), env_or("BENCH_WINDOWS", 3usize).max(1)) } else { (2.0, 1) };
    let subscribers = if bench { env_or("BENCH_SUBSCRIBERS", 50usize).max(1) } else { 5 };
    let only = std::env::var("BENCH_ONLY").unwrap_or_default();
    let scale_tls = std::env::var("BENCH_SCALE_LINK").is_ok_and(|v| v == "tls");
    let tmp = tempfile::tempdir().expect("tempdir");
    println!("P11: {windows} window(s) of {seconds} s; machine: {}", machine());

    if only != "scale" {
        let rows = latency(tmp.path(), seconds, windows);
        report_latency(&rows);
        if !bench {
            for (name, p) in PATHS.iter().zip(&rows[0]) {
                let d = p.delivery;
                // at least a third of the steps of 1 kHz (a loaded debug build skips some), each one delivered
                assert!(d.expected as f64 >= 1000.0 * seconds / 3.0, "P11.too_few: {name}: only {} samples in a {seconds} s window", d.expected);
                assert!(d.delivered == d.expected && d.gaps == 0, "P11.lost: {name}: delivered {} of {} ({} gaps)", d.delivered, d.expected, d.gaps);
            }
        }
    }
    if only != "latency" {
        let counts: &[usize] = if bench { &[1, 5, 10] } else { &[1] };
        println!("P11 scale: {subscribers} subscribers, router over {}", if scale_tls { "TLS (lab-certs config, access control)" } else { "TCP (plain)" });
        let rows: Vec<(usize, ScaleWindow)> =
            counts.iter().map(|&n| (n, scale_summary(&scale(tmp.path(), n, subscribers, seconds, windows, scale_tls)))).collect();
        report_scale(&rows, subscribers);
        if !bench {
            for (rigs, r) in &rows {
                assert!(r.expected as f64 >= 100.0 * seconds / 3.0 * *rigs as f64, "P11.too_few: {rigs} rigs: only {} samples", r.expected);
                assert!(r.missing == 0, "P11.lost: {rigs} rigs: {} samples x subscribers were not delivered ({subscribers} subscribers)", r.missing);
            }
        }
    }
    println!("P11: machine at the end: {}", machine());
}
