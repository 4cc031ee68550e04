//! Helpers for the end-to-end tests: start the real `fingerlab-server`
//! binary on a free loopback port with its own data folder, open zenoh
//! client sessions to it (explicit endpoint, no multicast), send commands.
//! Every process a test starts is killed when its handle drops.
//!
//! Waiting is for a condition with a deadline ([`wait_for`]), never a fixed
//! sleep before a count. A machine stall that trips the loop's deadline
//! watchdog is told apart from a failure: [`Stalled`] and
//! [`rerun_once_if_stalled`].

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde_json::Value;
use zenoh::Wait;

pub mod camera;
pub mod corpus;
pub mod http;
pub mod lab;
pub mod load;
pub mod netns;

/// A binary of this workspace (built by `cargo build --workspace --bins`, which the test script runs).
pub fn binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let dir = exe.parent().and_then(Path::parent).expect("target dir");
    let path = dir.join(name);
    assert!(path.exists(), "{} is not built; run `cargo build --workspace --bins` (scripts/test.sh does)", path.display());
    path
}

/// The official zenoh router, `zenohd` 1.10.2: on `PATH` or in `~/.cargo/bin`.
pub fn zenohd() -> PathBuf {
    let on_path = std::env::var_os("PATH").and_then(|p| std::env::split_paths(&p).map(|d| d.join("zenohd")).find(|f| f.is_file()));
    let in_cargo = || std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo/bin/zenohd")).filter(|f| f.is_file());
    on_path.or_else(in_cargo).expect("zenohd is not installed: `cargo install zenohd --version 1.10.2 --locked` (scripts/test.sh does)")
}

/// Whether a test may go on that needs `what` (`netns`, `systemd`, ...),
/// which `available` says is here or not. Missing, it fails the test,
/// unless the skip was asked for by name in `FINGERLAB_SKIP` (a comma
/// list, e.g. `FINGERLAB_SKIP=netns,systemd`): a check that cannot run is
/// never a silent pass (issue 24). The test command installs what they need.
pub fn required(what: &str, available: Result<(), String>) -> bool {
    let Err(why) = available else { return true };
    let skips = std::env::var("FINGERLAB_SKIP").unwrap_or_default();
    if skips.split(',').any(|s| s.trim() == what) {
        eprintln!("skipped as FINGERLAB_SKIP asks ({what}): {why}");
        return false;
    }
    panic!("this test needs {what}: {why} (set FINGERLAB_SKIP={what} to skip it on purpose)");
}

/// A free TCP port on 127.0.0.1 (bound, then released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("free port")
}

/// A running server process.
pub struct ServerProc {
    /// The child.
    pub child: Child,
    /// Its zenoh port.
    pub port: u16,
    /// Its HTTP port (127.0.0.1).
    pub http_port: u16,
    /// Its data folder.
    pub data_dir: PathBuf,
    /// Its config file.
    pub config: PathBuf,
    /// Its stderr log file.
    pub log: PathBuf,
    /// stdout lines after "ready".
    pub stdout: mpsc::Receiver<String>,
    /// What it printed up to "ready".
    pub banner: Vec<String>,
    _tmp: Option<tempfile::TempDir>,
}

impl ServerProc {
    /// Starts a server with `extra` TOML appended to a config that sets the
    /// port, a fresh data folder and the given rate.
    pub fn start(rate_hz: f64, extra: &str) -> Self {
        let tmp = tempfile::tempdir().expect("tempdir");
        let data = tmp.path().join("data");
        let mut s = Self::start_in(&data, tmp.path(), rate_hz, extra, free_port());
        s._tmp = Some(tmp);
        s
    }

    /// Starts a server on `port` with data in `data` (to restart on the same folder).
    pub fn start_in(data: &Path, dir: &Path, rate_hz: f64, extra: &str, port: u16) -> Self {
        Self::start_with_http(data, dir, rate_hz, extra, port, "")
    }

    /// Starts a server with `http` TOML added to its `[http]` table (which sets a free port).
    pub fn start_with_http(data: &Path, dir: &Path, rate_hz: f64, extra: &str, port: u16, http: &str) -> Self {
        let config = dir.join(format!("server-{port}.toml"));
        let http_port = free_port();
        // the twin's own measurement unless the test asks for the camera
        let measurement = if extra.contains("measurement") { "" } else { "measurement = \"twin\"\n" };
        let top = format!(
            "rig = \"twin\"\nrate_hz = {rate_hz:?}\ndata_dir = {:?}\nfault_injection = true\n{measurement}{extra}\n[zenoh]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n\
             [http]\nlisten = \"127.0.0.1:{http_port}\"\n{http}\n",
            data.display().to_string()
        );
        std::fs::write(&config, top).expect("write config");
        Self::start_file(&config, data, dir, port, http_port)
    }

    /// Starts a server with the config file `config` as it is; `port` and
    /// `http_port` are what it listens on (0 for none), `data` its data folder.
    pub fn start_file(config: &Path, data: &Path, dir: &Path, port: u16, http_port: u16) -> Self {
        let log = dir.join(format!("{}.log", config.file_stem().and_then(|s| s.to_str()).unwrap_or("server")));
        Self::spawn(config.to_path_buf(), log, data, port, http_port)
    }

    /// Starts a server with exactly the configuration `toml` (written to
    /// `dir/<name>.toml`; its log is `dir/<name>.log`), for a test that sets
    /// `[zenoh]` itself: a client of a router, TLS. `data`, `port` and
    /// `http_port` are what `toml` says (only recorded here; 0 for a
    /// listener the config does not have).
    pub fn start_toml(dir: &Path, name: &str, toml: &str, data: &Path, port: u16, http_port: u16) -> Self {
        let config = dir.join(format!("{name}.toml"));
        std::fs::write(&config, toml).expect("write config");
        Self::spawn(config, dir.join(format!("{name}.log")), data, port, http_port)
    }

    fn spawn(config: PathBuf, log: PathBuf, data: &Path, port: u16, http_port: u16) -> Self {
        let mut child = Command::new(binary("fingerlab-server"))
            .arg("--config")
            .arg(&config)
            .env("RUST_LOG", std::env::var("FINGERLAB_TEST_LOG").unwrap_or_else(|_| "info".into()))
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&log).expect("log file"))
            .spawn()
            .expect("start fingerlab-server");
        let stdout = child.stdout.take().expect("stdout");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut banner = vec![];
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(line) if line == "ready" => break,
                Ok(line) => banner.push(line),
                Err(_) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    let logged = std::fs::read_to_string(&log).unwrap_or_default();
                    panic!("server did not become ready; it printed: {banner:?}; its log:\n{logged}");
                }
            }
        }
        Self { child, port, http_port, data_dir: data.to_path_buf(), config, log, stdout: rx, banner, _tmp: None }
    }

    /// The loop's scheduling as the server reported it in its start banner
    /// (what the OS granted, e.g. "loop thread runs SCHED_FIFO priority 50",
    /// or that it refused), not what the configuration asked for.
    pub fn scheduling(&self) -> &str {
        self.banner.iter().find(|l| l.contains("SCHED_FIFO") || l.contains("default scheduler")).map_or("(not reported)", String::as_str)
    }

    /// Everything the server wrote to stderr (its log) so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// The HTTP base URL, e.g. `http://127.0.0.1:PORT`.
    pub fn http_url(&self) -> String {
        format!("http://127.0.0.1:{}", self.http_port)
    }

    /// The zenoh endpoint.
    pub fn endpoint(&self) -> String {
        format!("tcp/127.0.0.1:{}", self.port)
    }

    /// Sends a signal (libc-free: through `kill`).
    pub fn signal(&self, sig: &str) {
        let status = Command::new("kill").arg(format!("-{sig}")).arg(self.child.id().to_string()).status().expect("kill");
        assert!(status.success());
    }

    /// Waits for the process to exit.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

impl Drop for ServerProc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A zenoh session in client mode to `endpoint`, multicast scouting off.
pub fn session(endpoint: &str) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"client\"").unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]")).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    zenoh::open(c).wait().expect("open zenoh session")
}

/// Sends a query and returns the reply payload as JSON (or `{"_text": ..}` for text).
pub fn query(s: &zenoh::Session, key: &str, payload: Option<&[u8]>, attachment: Option<&str>) -> Value {
    let mut get = s.get(key).timeout(Duration::from_secs(20));
    if let Some(p) = payload {
        get = get.payload(p.to_vec());
    }
    if let Some(a) = attachment {
        get = get.attachment(a.as_bytes().to_vec());
    }
    let replies = get.wait().expect("get");
    let reply = replies.recv_timeout(Duration::from_secs(20)).expect("recv").unwrap_or_else(|| panic!("no reply to {key}"));
    let sample = reply.into_result().unwrap_or_else(|e| panic!("error reply to {key}: {e:?}"));
    let bytes = sample.payload().to_bytes().into_owned();
    serde_json::from_slice(&bytes).unwrap_or_else(|_| serde_json::json!({"_text": String::from_utf8_lossy(&bytes)}))
}

/// The attachment of a write to `key_expr` with `payload` signed with
/// `token`'s key, as the CLI makes it (docs/ZENOH.md, Access): a command
/// proof, never the token.
pub fn proof(token: &str, client: &str, key_expr: &str, payload: &[u8]) -> String {
    use fingerlab_proto::sign::{CommandProof, Key, now_ms};
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0);
    let mut nonce = [0u8; 16];
    nonce[..8].copy_from_slice(&n.to_le_bytes());
    nonce[8..].copy_from_slice(&(t ^ u64::from(std::process::id())).to_le_bytes());
    CommandProof::sign(&Key::of_token(token), key_expr, client, None, now_ms(), &nonce, payload).to_json()
}

/// The status data (panics if the query is refused).
pub fn status(s: &zenoh::Session) -> Value {
    let r = query(s, "fingerlab/twin/status", None, None);
    assert_eq!(r["ok"], true, "{r}");
    r["data"].clone()
}

/// What of the status a rejected command must leave unchanged.
pub fn settable(status: &Value) -> Value {
    serde_json::json!({
        "method": status["method"], "gains": status["gains"], "reference": status["reference"],
        "run": status["run"], "lease": status["lease"].get("holder"), "safety": status["safety"],
    })
}

/// Every JSON message on `key`, as it arrives (keep the subscriber alive).
pub type Collected = std::sync::Arc<std::sync::Mutex<Vec<Value>>>;

/// Subscribes to `key` and collects its JSON messages.
pub fn collect(s: &zenoh::Session, key: &str) -> (Collected, zenoh::pubsub::Subscriber<()>) {
    let v: Collected = Default::default();
    let sink = v.clone();
    let sub = s
        .declare_subscriber(key.to_string())
        .callback(move |sample| {
            if let Ok(m) = serde_json::from_slice(&sample.payload().to_bytes()) {
                sink.lock().unwrap_or_else(|p| p.into_inner()).push(m);
            }
        })
        .wait()
        .expect("subscribe");
    (v, sub)
}

/// Waits until `f` holds or `timeout` passes.
pub fn wait_for(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

/// A timing-sensitive attempt ended because the machine stalled the loop:
/// the deadline watchdog tripped (`safety.deadline_missed`), which a busy
/// machine can cause without any fault in the code under test.
#[derive(Debug, Clone)]
pub struct Stalled(pub String);

/// `Err(Stalled)` if `events` hold a `safety.deadline_missed` trip.
pub fn check_stalled(events: &Collected) -> Result<(), Stalled> {
    match events.lock().unwrap_or_else(|p| p.into_inner()).iter().find(|e| e["kind"] == "safety_trip" && e["code"] == "safety.deadline_missed") {
        Some(e) => Err(Stalled(format!("deadline watchdog trip at step {}: {}", e["seq"], e["message"]))),
        None => Ok(()),
    }
}

/// Runs `attempt`; if it ended in [`Stalled`] (and only then) says so and runs
/// it once more. A second stall fails, and so does anything else `attempt`
/// asserts.
/// Each rerun is also written to the file `FINGERLAB_RERUN_LOG` names (the
/// test command counts them in its summary).
pub fn rerun_once_if_stalled(name: &str, mut attempt: impl FnMut() -> Result<(), Stalled>) {
    if let Err(Stalled(why)) = attempt() {
        println!("{name}: the machine stalled the loop ({why}); this is not the failure under test, running it once more");
        note_rerun(name, &why);
        if let Err(Stalled(why)) = attempt() {
            panic!("{name}: the loop's deadline watchdog tripped on the rerun too ({why})");
        }
    }
}

/// Appends `name: why` to the file `FINGERLAB_RERUN_LOG` names, if any.
pub fn note_rerun(name: &str, why: &str) {
    use std::io::Write;
    let Some(path) = std::env::var_os("FINGERLAB_RERUN_LOG") else { return };
    if let Ok(mut f) = std::fs::OpenOptions::new().create(true).append(true).open(path) {
        let _ = writeln!(f, "{name}: {why}");
    }
}

/// A run's recording as the server keeps it (`runs/<id>/samples`): the
/// header and the rows, split at commas.
pub fn recording(s: &zenoh::Session, run_id: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let r = query(s, &format!("fingerlab/twin/runs/{run_id}/samples"), None, None);
    let text = r["_text"].as_str().unwrap_or_else(|| panic!("no recording of {run_id}: {r}"));
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default().split(',').map(str::to_string).collect();
    (header, lines.map(|l| l.split(',').map(str::to_string).collect()).collect())
}

/// Waits until run `run_id`'s manifest is closed (any status but `running`) and returns it.
pub fn closed_manifest(s: &zenoh::Session, run_id: &str, timeout: Duration) -> Value {
    let mut m = Value::Null;
    let closed = wait_for(timeout, || {
        m = query(s, &format!("fingerlab/twin/runs/{run_id}"), None, None)["data"].clone();
        m["status"].is_string() && m["status"] != "running"
    });
    assert!(closed, "run {run_id} was not closed: {m}");
    m
}
