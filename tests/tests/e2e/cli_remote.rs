//! The `fingerlab` CLI against the real server: every remote command, the
//! experiment, and each error path's exit code.

use std::io::{BufRead, BufReader};
use std::process::{Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use fingerlab_tests::{ServerProc, binary, free_port, wait_for};
use serde_json::Value;

fn fl(server: &ServerProc, args: &[&str]) -> Output {
    Command::new(binary("fingerlab")).args(args).args(["--connect", &server.endpoint()]).output().expect("run fingerlab")
}

fn ok(server: &ServerProc, args: &[&str]) -> String {
    let out = fl(server, args);
    assert!(out.status.success(), "{args:?}: {}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

fn fails(server: &ServerProc, args: &[&str], exit: i32, code: &str) -> String {
    let out = fl(server, args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(exit), "{args:?}: {err}");
    assert!(err.contains(&format!("error[{code}]")), "{args:?}: {err}");
    err
}

#[test]
fn every_remote_command_against_the_twin() {
    let server = ServerProc::start(50.0, "");
    let rigs = ok(&server, &["rigs"]);
    assert!(rigs.contains("twin: twin backend, idle"), "{rigs}");
    let v: Value = serde_json::from_str(&ok(&server, &["rigs", "--json"])).unwrap();
    assert_eq!(v[0]["rig"], "twin");
    let st = ok(&server, &["status", "twin"]);
    assert!(st.contains("method proposed") && st.contains("gains: K 1.25"), "{st}");
    let tmp = tempfile::tempdir().unwrap();
    let reference = tmp.path().join("steps.csv");
    std::fs::write(&reference, "t_s,angle_rad\n0,0.4\n0.99,0.4\n1,0.9\n2,0.9\n").unwrap();
    assert!(ok(&server, &["upload", "twin", reference.to_str().unwrap()]).contains("4 points"));
    assert!(ok(&server, &["gains", "twin", "--kp", "-0.55", "--lambda", "4.0"]).contains("Kp -0.55"));
    assert!(ok(&server, &["method", "twin", "hs-c-pd-rcf"]).contains("hs-c-pd-rcf"));
    let v: Value = serde_json::from_str(&ok(&server, &["status", "twin", "--json"])).unwrap();
    assert_eq!((v["method"].as_str(), v["gains"]["kp"].as_f64(), v["reference"]["points"].as_u64()), (Some("hs-c-pd-rcf"), Some(-0.55), Some(4)));
    let out = ok(&server, &["run", "twin", "start", "--label", "cli", "--seed", "2", "--wait"]);
    assert!(out.contains("completed with 100 samples"), "{out}");
    let runs: Value = serde_json::from_str(&ok(&server, &["runs", "twin", "--json"])).unwrap();
    let run_id = runs[0]["run_id"].as_str().unwrap().to_string();
    assert_eq!(runs[0]["label"], "cli");
    assert!(ok(&server, &["runs", "twin"]).contains(&run_id));
    let fetched = tmp.path().join("fetched");
    ok(&server, &["fetch", "twin", &run_id, "--out", fetched.to_str().unwrap()]);
    let csv = std::fs::read_to_string(fetched.join(&run_id).join("samples.csv")).unwrap();
    assert_eq!(csv.lines().count(), 101);
    // a fetched run is scored and plotted like a simulated one
    let cmp = tmp.path().join("cmp");
    let out = Command::new(binary("fingerlab"))
        .args(["compare", "--methods", "proposed", "--seeds", "1", "--reference", reference.to_str().unwrap(), "--dt", "0.02", "--runs"])
        .arg(fetched.join(&run_id))
        .args(["--out", cmp.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let printed = String::from_utf8(out.stdout).unwrap();
    assert!(printed.contains("| `cli` |") && printed.contains("| `proposed` |"), "{printed}");
    assert!(cmp.join("figures/run_cli.png").exists() && cmp.join("figures/errors.svg").exists());
    // a run just started is listed and fetched at once, as running (issue 24)
    let started = ok(&server, &["run", "twin", "start", "--duration", "30"]);
    let runs: Value = serde_json::from_str(&ok(&server, &["runs", "twin", "--json"])).unwrap();
    let newest = runs.as_array().unwrap().iter().find(|r| r["run_id"] != run_id.as_str()).unwrap_or_else(|| panic!("{started}: not in {runs}"));
    assert_eq!(newest["status"], "running", "{runs}");
    let new_id = newest["run_id"].as_str().unwrap();
    assert!(started.contains(new_id), "{started} names {new_id}");
    ok(&server, &["fetch", "twin", new_id, "--out", fetched.to_str().unwrap()]);
    assert!(std::fs::read_to_string(fetched.join(new_id).join("samples.csv")).unwrap().starts_with("t_s,"));
    // stop and estop
    ok(&server, &["run", "twin", "stop"]);
    ok(&server, &["run", "twin", "start", "--duration", "30"]);
    assert!(ok(&server, &["estop", "twin"]).contains("EMERGENCY STOP"));
    // the loop takes it at its next step and reports back: wait for that, as a user of `status` would
    let mut v = Value::Null;
    let tripped = wait_for(Duration::from_secs(10), || {
        v = serde_json::from_str(&ok(&server, &["status", "twin", "--json"])).unwrap();
        v["safety"]["code"] == "safety.estop"
    });
    assert!(tripped, "status after the estop: {v}");
    assert_eq!((v["safety"]["state"].as_str(), v["run"]["active"].as_bool()), (Some("tripped"), Some(false)), "{v}");
    // completions
    let out = Command::new(binary("fingerlab")).args(["completions", "bash"]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("fingerlab"));
}

#[test]
fn error_paths_return_their_exit_codes() {
    let server = ServerProc::start(20.0, "");
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad.csv");
    std::fs::write(&bad, "t_s,angle_rad\n0,0.4\n0,0.5\n").unwrap();
    // a bad file is refused before anything is sent, with line and column
    let e = fails(&server, &["upload", "twin", bad.to_str().unwrap()], 3, "trajectory.time_not_increasing");
    assert!(e.contains("line 3, column 1"), "{e}");
    fails(&server, &["gains", "twin", "--kp", "-2"], 4, "gain.kp_out_of_range");
    fails(&server, &["gains", "twin"], 4, "gains.empty");
    fails(&server, &["gains", "twin", "--lambda", "1.0"], 4, "gain.breaks_reference_bound");
    fails(&server, &["method", "twin", "pid"], 4, "method.unknown");
    fails(&server, &["run", "twin", "stop"], 4, "run.not_active");
    fails(&server, &["fetch", "twin", "nope", "--out", tmp.path().to_str().unwrap()], 4, "runs.not_found");
    fails(&server, &["status", "Bad/Rig"], 4, "rig.invalid_id");
    // unreachable: nothing listens on this port
    let nowhere = format!("tcp/127.0.0.1:{}", free_port());
    let out = Command::new(binary("fingerlab")).args(["status", "twin", "--connect", &nowhere]).output().unwrap();
    assert_eq!(out.status.code(), Some(6), "{}", String::from_utf8_lossy(&out.stderr));
    // a rig that is not there: no reply
    let out = fl(&server, &["status", "other-rig", "--timeout", "1"]);
    assert_eq!(out.status.code(), Some(6));
    // a run ended by a safety trip: exit 7
    // (the fault comes from the name and host the CLI gives below, which then holds the lease)
    let host = std::fs::read_to_string("/etc/hostname").unwrap().trim().to_string();
    let me = serde_json::json!({"client": "ci", "host": host}).to_string();
    let r = fingerlab_tests::query(
        &fingerlab_tests::session(&server.endpoint()),
        "fingerlab/twin/cmd/fault",
        Some(br#"{"schema":1,"fault":"stall_backend"}"#),
        Some(&me),
    );
    assert_eq!(r["ok"], true);
    fails(&server, &["run", "twin", "start", "--duration", "5", "--wait", "--client", "ci"], 7, "safety.backend_silent");
}

#[test]
fn auth_failures_exit_5_and_tokens_are_never_echoed() {
    let hash = |t: &str| {
        let out = Command::new(binary("fingerlab-server")).args(["hash-token", t]).output().unwrap();
        String::from_utf8(out.stdout).unwrap().trim().to_string()
    };
    let tokens = format!(
        "[[tokens]]\nname = \"op\"\nrole = \"operator\"\nsha256 = \"{}\"\n[[tokens]]\nname = \"view\"\nrole = \"viewer\"\nsha256 = \"{}\"\n\
         [[tokens]]\nname = \"op2\"\nrole = \"operator\"\nsha256 = \"{}\"\n",
        hash("s3cret-op"),
        hash("s3cret-view"),
        hash("s3cret-op2")
    );
    let server = ServerProc::start(20.0, &tokens);
    let e = fails(&server, &["method", "twin", "rcf"], 5, "auth.missing_token");
    assert!(!e.contains("s3cret"));
    let e = fails(&server, &["method", "twin", "rcf", "--token", "s3cret-view"], 5, "auth.forbidden");
    assert!(!e.contains("s3cret"), "{e}");
    fails(&server, &["method", "twin", "rcf", "--token", "wrong-one"], 5, "auth.bad_token");
    let out = Command::new(binary("fingerlab"))
        .args(["method", "twin", "rcf", "--connect", &server.endpoint(), "--client", "lab"])
        .env("FINGERLAB_TOKEN", "s3cret-op")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(!String::from_utf8_lossy(&out.stdout).contains("s3cret"));
    // another operator while "op" holds the lease (the same token under another client name is the same person)
    fails(&server, &["method", "twin", "proposed", "--token", "s3cret-op2", "--client", "other"], 5, "lease.held");
    // --help never shows the token's value from the environment
    let out = Command::new(binary("fingerlab")).args(["status", "--help"]).env("FINGERLAB_TOKEN", "s3cret-op").output().unwrap();
    assert!(!String::from_utf8_lossy(&out.stdout).contains("s3cret"));
}

/// `fingerlab watch` running, its lines as they come.
struct Watching {
    child: std::process::Child,
    lines: mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Watching {
    fn start(server: &ServerProc, extra: &[&str]) -> Self {
        let mut child = Command::new(binary("fingerlab"))
            .args(["watch", "twin", "--duration", "120", "--connect", &server.endpoint()])
            .args(extra)
            .stdout(Stdio::piped())
            .spawn()
            .expect("run fingerlab watch");
        let out = child.stdout.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    break;
                }
            }
        });
        Self { child, lines, seen: vec![] }
    }

    /// Reads lines until `done` holds for what was printed (or `timeout`).
    fn until(&mut self, timeout: Duration, mut done: impl FnMut(&[String]) -> bool) -> bool {
        let deadline = Instant::now() + timeout;
        while !done(&self.seen) {
            match self.lines.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
                Ok(l) => self.seen.push(l),
                Err(_) => return false,
            }
        }
        true
    }
}

impl Drop for Watching {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn watch_prints_every_sample_without_gaps() {
    let server = ServerProc::start(100.0, "");
    let z = fingerlab_tests::session(&server.endpoint());
    let (events, _ev) = fingerlab_tests::collect(&z, "fingerlab/twin/events");
    // a run of known length while `watch --json` prints: every one of its samples, as the server recorded them
    let mut w = Watching::start(&server, &["--json"]);
    assert!(w.until(Duration::from_secs(20), |l| !l.is_empty()), "watch printed nothing");
    let r = fingerlab_tests::query(&z, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":3}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    let (run, run_id) = (r["data"]["run"].as_u64().unwrap(), r["data"]["run_id"].as_str().unwrap().to_string());
    let m = fingerlab_tests::closed_manifest(&z, &run_id, Duration::from_secs(30));
    let stop = events.lock().unwrap().iter().find(|e| e["kind"] == "run_stop").cloned().expect("a run_stop event");
    let last = stop["seq"].as_u64().unwrap();
    let json = |l: &String| serde_json::from_str::<Value>(l).unwrap();
    assert!(w.until(Duration::from_secs(20), |l| l.last().is_some_and(|l| json(l)["seq"].as_u64() > Some(last))), "watch stopped before step {last}");
    let lines: Vec<Value> = w.seen.iter().map(json).collect();
    drop(w);
    let seqs: Vec<u64> = lines.iter().map(|v| v["seq"].as_u64().unwrap()).collect();
    for pair in seqs.windows(2) {
        assert_eq!(pair[1], pair[0] + 1, "gap in seq");
    }
    let of_run: Vec<&Value> = lines.iter().filter(|v| v["run"] == run).collect();
    assert_eq!(of_run.len() as u64, m["samples"].as_u64().unwrap(), "watch printed every sample the server recorded ({m})");
    assert_eq!(of_run.len(), 300);
    assert!(of_run.iter().all(|v| v["angle_rad"].is_number() && v["command_kpa"].is_number() && v["reference_rad"].is_number()));
    // the plain form: one line per sample, with its step
    let mut w = Watching::start(&server, &[]);
    assert!(w.until(Duration::from_secs(20), |l| l.len() >= 50), "watch printed {} lines", w.seen.len());
    let seqs: Vec<u64> = w.seen.iter().map(|l| l.split_whitespace().nth(1).unwrap().parse().unwrap()).collect();
    for pair in seqs.windows(2) {
        assert_eq!(pair[1], pair[0] + 1, "gap in seq");
    }
    assert!(w.seen.iter().all(|l| l.starts_with("seq ") && l.contains(" kPa")), "{:?}", &w.seen[..3]);
}

#[test]
fn experiment_runs_a_two_method_plan_and_writes_the_comparison() {
    let server = ServerProc::start(100.0, "");
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("short.csv"), "t_s,angle_rad\n0,0.5\n0.99,0.5\n1,1.0\n2,1.0\n").unwrap();
    let plan = tmp.path().join("plan.toml");
    std::fs::write(&plan, "methods = [\"proposed\", \"c-rcf\"]\nreferences = [\"short.csv\"]\nseed = 3\nlabel = \"paper\"\n").unwrap();
    let out_dir = tmp.path().join("exp");
    let printed = ok(&server, &["experiment", "twin", plan.to_str().unwrap(), "--out", out_dir.to_str().unwrap()]);
    assert!(printed.contains("| `proposed` |") && printed.contains("| `c-rcf` |"), "{printed}");
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["methods"].as_array().unwrap().len(), 2);
    assert!(out_dir.join("figures/errors.png").exists());
    assert!(out_dir.join("figures/method_proposed.png").exists() && out_dir.join("figures/method_c-rcf.png").exists());
    let fetched: Vec<_> = std::fs::read_dir(out_dir.join("fetched")).unwrap().collect();
    assert_eq!(fetched.len(), 2);
    // a bad plan is a bad file
    std::fs::write(&plan, "methods = \"proposed\"\n").unwrap();
    fails(&server, &["experiment", "twin", plan.to_str().unwrap(), "--out", out_dir.to_str().unwrap()], 3, "plan.invalid");
}
