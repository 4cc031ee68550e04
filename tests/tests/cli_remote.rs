//! The `fingerlab` CLI against the real server: every remote command, the
//! experiment, and each error path's exit code.

use std::process::{Command, Output};
use std::time::Duration;

use fingerlab_tests::{ServerProc, binary, free_port};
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
    // stop and estop
    ok(&server, &["run", "twin", "start", "--duration", "30"]);
    ok(&server, &["run", "twin", "stop"]);
    ok(&server, &["run", "twin", "start", "--duration", "30"]);
    assert!(ok(&server, &["estop", "twin"]).contains("EMERGENCY STOP"));
    std::thread::sleep(Duration::from_millis(200));
    let v: Value = serde_json::from_str(&ok(&server, &["status", "twin", "--json"])).unwrap();
    assert_eq!(v["safety"]["code"], "safety.estop");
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
    let r = fingerlab_tests::query(&fingerlab_tests::session(&server.endpoint()), "fingerlab/twin/cmd/fault", Some(br#"{"schema":1,"fault":"stall_backend"}"#), Some(&me));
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

#[test]
fn watch_prints_every_sample_without_gaps() {
    let server = ServerProc::start(100.0, "");
    let out = ok(&server, &["watch", "twin", "--duration", "10"]);
    let seqs: Vec<u64> = out.lines().map(|l| l.split_whitespace().nth(1).unwrap().parse().unwrap()).collect();
    assert!(seqs.len() >= 950, "{} lines in 10 s at 100 Hz", seqs.len());
    for w in seqs.windows(2) {
        assert_eq!(w[1], w[0] + 1, "gap in seq");
    }
    let json = ok(&server, &["watch", "twin", "--duration", "1", "--json"]);
    let first: Value = serde_json::from_str(json.lines().next().unwrap()).unwrap();
    assert!(first["angle_rad"].is_number() && first["command_kpa"].is_number());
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
