//! A lab of issue 13 started in network namespaces ([`crate::netns::Lab`]):
//! the real `zenohd` on host `router` (10.77.0.1:7447), servers on the twin
//! as zenoh clients of it on hosts named after their rigs, and helpers to
//! run the CLI and `fingerlab-lab-peer` on the other hosts.
//!
//! Two kinds of lab: [`Site::tls`] is the lab docs/DEPLOY.md describes
//! (mutual TLS, the router's access control, the configuration
//! `fingerlab-server lab-certs` writes); [`Site::plain`] is a lab that has
//! not set that up (plain TCP, no access control, `zenoh.insecure = true` on
//! the rigs), where only the command proof stands (docs/DEPLOY.md, layer 1).
//!
//! Everything a [`Site`] started is killed, and its namespaces removed, when
//! it drops, also when a test panics.

use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::binary;
use crate::netns::{HostProc, Lab};

/// The router's address on the lab network.
pub const ROUTER_ADDR: &str = "10.77.0.1";

/// The official router (`zenohd` 1.10.2): on `PATH` or in `~/.cargo/bin`.
pub fn zenohd() -> PathBuf {
    let on_path = std::env::var_os("PATH")
        .and_then(|p| std::env::split_paths(&p).map(|d| d.join("zenohd")).find(|f| f.is_file()))
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo/bin/zenohd")).filter(|f| f.is_file()));
    on_path.expect("zenohd is not installed: `cargo install zenohd --version 1.10.2 --locked` (scripts/test.sh does)")
}

/// What a finished process printed, stdout then stderr.
pub fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// `[[tokens]]` tables for `(name, role, token)`.
pub fn tokens_toml(tokens: &[(&str, &str, &str)]) -> String {
    tokens
        .iter()
        .map(|(name, role, token)| {
            let hash = fingerlab_server::auth::hash_token(token);
            format!("[[tokens]]\nname = \"{name}\"\nrole = \"{role}\"\nsha256 = \"{hash}\"\n")
        })
        .collect()
}

/// A started lab: its processes, its namespaces, its files.
pub struct Site {
    // dropped in this order: processes, then namespaces, then files
    rigs: Vec<(String, HostProc)>,
    gateway: Option<(String, u16, HostProc)>,
    router: Option<HostProc>,
    /// The namespaces.
    pub lab: Lab,
    /// Configurations, logs and the rigs' data folders.
    pub tmp: tempfile::TempDir,
    /// The certificates (`lab-certs --out`), for a TLS lab.
    pub certs: Option<PathBuf>,
    /// The router's endpoint, as every participant connects to it.
    pub endpoint: String,
    router_config: PathBuf,
    /// The identity that probes the router (a client of the lab).
    probe: Option<String>,
    router_starts: usize,
}

impl Site {
    /// A lab over mutual TLS with access control: hosts `router` and
    /// `hosts`; certificates from `fingerlab-server lab-certs` with
    /// `identities` (e.g. `["--rig", "rig1", "--client", "ada"]`, the router's
    /// address added as a SAN), the router configured by its `router.json5`.
    /// The first `--client` is the identity that probes the router.
    pub fn tls(hosts: &[&str], identities: &[&str]) -> Self {
        let lab = Lab::new(hosts).expect("network namespaces");
        let tmp = tempfile::tempdir().expect("tempdir");
        let certs = tmp.path().join("certs");
        let o = std::process::Command::new(binary("fingerlab-server"))
            .args(["lab-certs", "--out", certs.to_str().expect("utf-8 path")])
            .args(identities)
            .args(["--san", ROUTER_ADDR])
            .output()
            .expect("fingerlab-server lab-certs");
        assert!(o.status.success(), "lab-certs: {}", text(&o));
        let probe = identities.windows(2).find(|w| w[0] == "--client").map(|w| w[1].to_string());
        let router_config = certs.join("router.json5");
        Site {
            rigs: vec![],
            gateway: None,
            router: None,
            lab,
            tmp,
            certs: Some(certs),
            endpoint: format!("tls/{ROUTER_ADDR}:7447"),
            router_config,
            probe,
            router_starts: 0,
        }
    }

    /// A lab that has not set TLS and access control up: the router listens
    /// on plain TCP and forwards everything to everyone (gossip and
    /// multicast scouting off, as in every configuration here).
    pub fn plain(hosts: &[&str]) -> Self {
        let lab = Lab::new(hosts).expect("network namespaces");
        let tmp = tempfile::tempdir().expect("tempdir");
        let router_config = tmp.path().join("router-plain.json5");
        let conf = format!(
            "{{\n  mode: \"router\",\n  listen: {{ endpoints: [\"tcp/{ROUTER_ADDR}:7447\"] }},\n  connect: {{ endpoints: [] }},\n  \
             scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }},\n}}\n"
        );
        std::fs::write(&router_config, conf).expect("write router config");
        Site {
            rigs: vec![],
            gateway: None,
            router: None,
            lab,
            tmp,
            certs: None,
            endpoint: format!("tcp/{ROUTER_ADDR}:7447"),
            router_config,
            probe: None,
            router_starts: 0,
        }
    }

    /// The file `name` in the lab's folder.
    pub fn path(&self, name: &str) -> PathBuf {
        self.tmp.path().join(name)
    }

    /// What the process logged to `<name>.log`.
    pub fn log(&self, name: &str) -> String {
        std::fs::read_to_string(self.path(&format!("{name}.log"))).unwrap_or_default()
    }

    /// Starts `zenohd` on host `router` and waits until a lab client can
    /// open a session to it. Returns how long that took.
    pub fn start_router(&mut self) -> Duration {
        assert!(self.router.is_none(), "the router is running");
        let log = format!("zenohd-{}", self.router_starts);
        self.router_starts += 1;
        let t0 = Instant::now();
        let cfg = self.router_config.to_str().expect("utf-8 path").to_string();
        self.router = Some(self.lab.spawn("router", &zenohd(), &["-c", &cfg], &self.path(&format!("{log}.log"))));
        let end = t0 + Duration::from_secs(15);
        loop {
            let mut args = self.peer_args(self.probe.as_deref());
            args.extend(["sub".into(), "fingerlab/nothing".into()]);
            let p = self.peer("client", "probe", &args);
            if p.wait_line(Duration::from_secs(5), |l| l == "open" || l.starts_with("refused")).as_deref() == Some("open") {
                return t0.elapsed();
            }
            assert!(Instant::now() < end, "zenohd did not come up: {}", self.log(&log));
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// Kills the router with SIGKILL (no goodbye to anyone) and reaps it.
    pub fn kill_router(&mut self) {
        if let Some(mut r) = self.router.take() {
            r.kill();
        }
    }

    /// The data folder of `rig` (on the machine's own filesystem: namespaces
    /// share it).
    pub fn data_dir(&self, rig: &str) -> PathBuf {
        self.path(&format!("{rig}-data"))
    }

    /// The configuration of `rig`'s server: the twin at 50 Hz, a zenoh
    /// client of the router (over TLS with its own certificate, or plain
    /// TCP with `insecure = true`), HTTP off; `tables` (TOML tables, e.g.
    /// [`tokens_toml`], `[lease]`) appended.
    pub fn server_toml(&self, rig: &str, tables: &str) -> String {
        let zenoh = match &self.certs {
            Some(certs) => {
                let c = |n: &str| certs.join(n).display().to_string();
                format!(
                    "[zenoh]\nmode = \"client\"\nlisten = []\nconnect = [\"{ep}\"]\n\n[zenoh.tls]\nca = \"{ca}\"\ncert = \"{cert}\"\nkey = \"{key}\"\n",
                    ep = self.endpoint,
                    ca = c("ca.pem"),
                    cert = c(&format!("{rig}.pem")),
                    key = c(&format!("{rig}.key")),
                )
            }
            None => format!("[zenoh]\nmode = \"client\"\nlisten = []\nconnect = [\"{}\"]\ninsecure = true\n", self.endpoint),
        };
        format!(
            "rig = \"{rig}\"\nrate_hz = 50.0\nmeasurement = \"twin\"\ndata_dir = \"{data}\"\n\n{zenoh}\n[http]\nenabled = false\n\n{tables}",
            data = self.data_dir(rig).display(),
        )
    }

    /// Starts `rig`'s server on host `rig` with [`Site::server_toml`] and
    /// waits until it says `ready`.
    pub fn start_rig(&mut self, rig: &str, tables: &str) {
        let cfg = self.path(&format!("{rig}.toml"));
        std::fs::write(&cfg, self.server_toml(rig, tables)).expect("write server config");
        let p = self.lab.spawn(rig, &binary("fingerlab-server"), &["--config", cfg.to_str().expect("utf-8 path")], &self.path(&format!("{rig}.log")));
        self.rigs.push((rig.to_string(), p));
    }

    /// Waits until every rig started says `ready`; returns what each printed
    /// before (its start banner), in the order they were started.
    pub fn wait_rigs_ready(&self) -> Vec<Vec<String>> {
        self.rigs
            .iter()
            .map(|(rig, p)| {
                let banner = std::cell::RefCell::new(vec![]);
                let ready = p.wait_line(Duration::from_secs(30), |l| {
                    banner.borrow_mut().push(l.to_string());
                    l == "ready"
                });
                assert!(ready.is_some(), "{rig} did not start: {:?} {}", banner.borrow(), self.log(rig));
                banner.into_inner()
            })
            .collect()
    }

    /// Starts `fingerlab-server gateway` on `host`, a zenoh client of the
    /// router as identity `who` (a `--client` of lab-certs; TLS lab only),
    /// its HTTP on that host's own loopback (plain HTTP: loopback needs no
    /// TLS, docs/DEPLOY.md), and waits until it says `ready`.
    pub fn start_gateway(&mut self, host: &str, who: &str) {
        let certs = self.certs.as_ref().expect("a TLS lab");
        let c = |n: &str| certs.join(n).display().to_string();
        // a free port inside a fresh namespace: nothing else listens there
        let port = 18443;
        let cfg = self.path("gateway.toml");
        let conf = format!(
            "[zenoh]\nmode = \"client\"\nconnect = [\"{ep}\"]\n\n[zenoh.tls]\nca = \"{ca}\"\ncert = \"{cert}\"\nkey = \"{key}\"\n\n\
             [http]\nlisten = \"127.0.0.1:{port}\"\n\n[gateway]\nname = \"{who}\"\nquery_timeout_s = 2.0\n",
            ep = self.endpoint,
            ca = c("ca.pem"),
            cert = c(&format!("{who}.pem")),
            key = c(&format!("{who}.key")),
        );
        std::fs::write(&cfg, conf).expect("write gateway config");
        let p = self.lab.spawn(host, &binary("fingerlab-server"), &["gateway", "--config", cfg.to_str().expect("utf-8 path")], &self.path("gateway.log"));
        assert!(p.wait_line(Duration::from_secs(30), |l| l == "ready").is_some(), "the gateway did not start: {}", self.log("gateway"));
        self.gateway = Some((host.to_string(), port, p));
    }

    /// The rigs the gateway's `/api/v1/rigs` (what the lab page shows)
    /// lists, read on the gateway's host; empty when it does not answer.
    pub fn gateway_rigs(&self) -> Vec<String> {
        let (host, port, _) = self.gateway.as_ref().expect("a gateway started");
        let script = format!(
            "import json, urllib.request\nr = urllib.request.urlopen('http://127.0.0.1:{port}/api/v1/rigs', timeout=10)\n\
             print(' '.join(e['rig'] for e in json.load(r)))\n"
        );
        let o = self.lab.run(host, Path::new("python3"), &["-c", &script], &[]);
        if !o.status.success() {
            return vec![];
        }
        String::from_utf8_lossy(&o.stdout).split_whitespace().map(str::to_string).collect()
    }

    /// Polls the gateway's rig list until `pred` holds; how long that took,
    /// or `None` after `timeout`.
    pub fn wait_gateway_lists(&self, timeout: Duration, pred: impl Fn(&[String]) -> bool) -> Option<Duration> {
        let t0 = Instant::now();
        loop {
            if pred(&self.gateway_rigs()) {
                return Some(t0.elapsed());
            }
            if t0.elapsed() > timeout {
                return None;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// The CLI's connection flags as identity `who` (TLS) or plain, with a
    /// 3 s reply timeout.
    pub fn cli(&self, who: &str) -> Vec<String> {
        let mut v = vec!["--connect".into(), self.endpoint.clone()];
        if let Some(dir) = &self.certs {
            let f = |n: &str| dir.join(n).display().to_string();
            v.extend(["--tls-ca".into(), f("ca.pem"), "--tls-cert".into(), f(&format!("{who}.pem")), "--tls-key".into(), f(&format!("{who}.key"))]);
        }
        v.extend(["--timeout".into(), "3".into()]);
        v
    }

    /// `fingerlab-lab-peer`'s first arguments: the router's endpoint, then
    /// the TLS files of identity `who` (in a TLS lab, when given).
    pub fn peer_args(&self, who: Option<&str>) -> Vec<String> {
        let mut v = vec![self.endpoint.clone()];
        if let (Some(dir), Some(who)) = (&self.certs, who) {
            let f = |n: &str| dir.join(n).display().to_string();
            v.extend(["--ca".into(), f("ca.pem"), "--cert".into(), f(&format!("{who}.pem")), "--key".into(), f(&format!("{who}.key"))]);
        }
        v
    }

    /// Starts `fingerlab-lab-peer args` on `host`, its stderr in `<name>.log`.
    pub fn peer(&self, host: &str, name: &str, args: &[String]) -> HostProc {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        self.lab.spawn(host, &binary("fingerlab-lab-peer"), &a, &self.path(&format!("{name}.log")))
    }

    /// Runs the CLI on `host`: `args`, then `conn`, with `env`.
    pub fn fingerlab(&self, host: &str, args: &[&str], conn: &[String], env: &[(&str, &str)]) -> Output {
        let mut all: Vec<&str> = args.to_vec();
        all.extend(conn.iter().map(String::as_str));
        self.lab.run(host, &binary("fingerlab"), &all, env)
    }

    /// The rigs `fingerlab rigs --json` lists from host `client` with `conn`.
    pub fn listed(&self, conn: &[String]) -> Vec<String> {
        let o = self.fingerlab("client", &["rigs", "--json"], conn, &[]);
        let v: Value = serde_json::from_slice(&o.stdout).unwrap_or(Value::Null);
        v.as_array().map(|a| a.iter().filter_map(|r| r["rig"].as_str().map(str::to_string)).collect()).unwrap_or_default()
    }

    /// Polls `fingerlab rigs` from `client` until `pred` holds of the list;
    /// returns how long that took, or `None` after `timeout`.
    pub fn wait_listed(&self, conn: &[String], timeout: Duration, pred: impl Fn(&[String]) -> bool) -> Option<Duration> {
        let t0 = Instant::now();
        loop {
            if pred(&self.listed(conn)) {
                return Some(t0.elapsed());
            }
            if t0.elapsed() > timeout {
                return None;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// The `seq` column of a run's `samples.csv` (the recorder's file, read
/// from the rig's data folder).
pub fn recorded_seqs(data_dir: &Path, run_id: &str) -> Vec<u64> {
    let path = data_dir.join("runs").join(run_id).join("samples.csv");
    let csv = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = header.iter().position(|h| *h == "seq").unwrap_or_else(|| panic!("no seq column in {}: {header:?}", path.display()));
    lines.map(|l| l.split(',').nth(col).and_then(|s| s.parse().ok()).unwrap_or_else(|| panic!("bad row in {}: {l}", path.display()))).collect()
}

/// How many sample rows of a run's `samples.csv` are written to the OS so
/// far (complete lines after the header; 0 before the file exists), read
/// while the run goes on.
pub fn recorded_rows(data_dir: &Path, run_id: &str) -> usize {
    let csv = std::fs::read(data_dir.join("runs").join(run_id).join("samples.csv")).unwrap_or_default();
    csv.iter().filter(|b| **b == b'\n').count().saturating_sub(1)
}

/// The events a run recorded (`events.jsonl`).
pub fn recorded_events(data_dir: &Path, run_id: &str) -> Vec<Value> {
    let text = std::fs::read_to_string(data_dir.join("runs").join(run_id).join("events.jsonl")).unwrap_or_default();
    text.lines().filter_map(|l| serde_json::from_str(l).ok()).collect()
}

/// Waits until run `run_id`'s `manifest.json` (in the rig's data folder) is
/// closed, any status but `running`, and returns it.
pub fn closed_manifest(data_dir: &Path, run_id: &str, timeout: Duration) -> Value {
    let path = data_dir.join("runs").join(run_id).join("manifest.json");
    let end = Instant::now() + timeout;
    loop {
        let m: Value = std::fs::read(&path).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or(Value::Null);
        if m["status"].is_string() && m["status"] != "running" {
            return m;
        }
        assert!(Instant::now() < end, "run {run_id} was not closed within {timeout:?}: {m}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// Whether `seqs` count up by one, each after the other.
pub fn gap_free(seqs: &[u64]) -> bool {
    seqs.windows(2).all(|w| w[1] == w[0] + 1)
}

/// Checks that `lines` of `fingerlab watch --json` hold every one of the `n`
/// samples of the one run they show, gap-free by `seq`; else panics saying
/// which are missing and where the run fell in the watch (`what` names the
/// watcher). Returns the run's seqs.
pub fn assert_whole_run(lines: &[String], n: usize, what: &str) -> Vec<u64> {
    let parsed: Vec<Value> = lines.iter().filter_map(|l| serde_json::from_str::<Value>(l).ok()).collect();
    let in_run: Vec<usize> = parsed.iter().enumerate().filter(|(_, v)| v["run"].is_u64()).map(|(i, _)| i).collect();
    let seqs: Vec<u64> = in_run.iter().filter_map(|&i| parsed[i]["seq"].as_u64()).collect();
    if seqs.len() == n && gap_free(&seqs) {
        return seqs;
    }
    let gaps: Vec<(u64, u64)> = seqs.windows(2).filter(|w| w[1] != w[0] + 1).map(|w| (w[0], w[1])).collect();
    let all: Vec<u64> = parsed.iter().filter_map(|v| v["seq"].as_u64()).collect();
    let all_gaps: Vec<(u64, u64)> = all.windows(2).filter(|w| w[1] != w[0] + 1).map(|w| (w[0], w[1])).collect();
    let (before, after) = match (in_run.first(), in_run.last()) {
        (Some(&f), Some(&l)) => (f, parsed.len() - 1 - l),
        _ => (parsed.len(), 0),
    };
    panic!(
        "{what} saw {} of the run's {n} samples ({} lines in all, {} samples): run seqs {:?}..{:?}, gaps in the run {gaps:?}, \
         {before} samples before the run and {after} after it, every gap of the watch {all_gaps:?}",
        seqs.len(),
        lines.len(),
        parsed.len(),
        seqs.first(),
        seqs.last(),
    );
}
