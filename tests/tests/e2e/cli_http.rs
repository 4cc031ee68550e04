//! The `fingerlab` CLI's remote commands over the server's HTTP interface
//! (`--http URL`): the same commands, replies, codes and exit codes as over zenoh.

use std::process::{Command, Output};
use std::time::Duration;

use fingerlab_tests::http::Http;
use fingerlab_tests::{ServerProc, binary, settable, wait_for};
use serde_json::Value;

fn fl(server: &ServerProc, args: &[&str], token: Option<&str>) -> Output {
    let mut c = Command::new(binary("fingerlab"));
    c.args(args).args(["--http", &server.http_url()]);
    if let Some(t) = token {
        c.env("FINGERLAB_TOKEN", t);
    }
    c.output().expect("run fingerlab")
}

fn ok(server: &ServerProc, args: &[&str], token: Option<&str>) -> String {
    let out = fl(server, args, token);
    assert!(out.status.success(), "{args:?}: {}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

fn fails(server: &ServerProc, args: &[&str], token: Option<&str>, exit: i32, code: &str) {
    let out = fl(server, args, token);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(exit), "{args:?}: {err}");
    assert!(err.contains(&format!("error[{code}]")), "{args:?}: {err}");
}

#[test]
fn remote_commands_over_http() {
    let out = Command::new(binary("fingerlab-server")).args(["hash-token", "op-token"]).output().unwrap();
    let op = String::from_utf8(out.stdout).unwrap().trim().to_string();
    let out = Command::new(binary("fingerlab-server")).args(["hash-token", "view-token"]).output().unwrap();
    let view = String::from_utf8(out.stdout).unwrap().trim().to_string();
    let tokens =
        format!("[[tokens]]\nname = \"ada\"\nrole = \"operator\"\nsha256 = \"{op}\"\n[[tokens]]\nname = \"vic\"\nrole = \"viewer\"\nsha256 = \"{view}\"\n");
    let server = ServerProc::start(50.0, &tokens);
    let h = Http::new(&server.http_url());
    let t = Some("op-token");
    assert!(ok(&server, &["rigs"], None).contains("twin: twin backend, idle"));
    assert!(ok(&server, &["status", "twin"], None).contains("method proposed"));
    let tmp = tempfile::tempdir().unwrap();
    let reference = tmp.path().join("steps.csv");
    std::fs::write(&reference, "t_s,angle_rad\n0,0.4\n0.99,0.4\n1,0.9\n2,0.9\n").unwrap();
    // refused without a token, with a viewer's, and when out of bounds: exit codes 5 and 4, nothing changed
    let before = settable(&h.status());
    fails(&server, &["gains", "twin", "--kp", "-0.5"], None, 5, "auth.missing_token");
    fails(&server, &["upload", "twin", reference.to_str().unwrap()], Some("view-token"), 5, "auth.forbidden");
    fails(&server, &["estop", "twin"], Some("wrong"), 5, "auth.bad_token");
    assert_eq!(settable(&h.status()), before);
    assert!(ok(&server, &["upload", "twin", reference.to_str().unwrap()], t).contains("4 points"));
    assert!(ok(&server, &["gains", "twin", "--kp", "-0.55"], t).contains("Kp -0.55"));
    assert!(ok(&server, &["method", "twin", "c-rcf"], t).contains("c-rcf"));
    let out = ok(&server, &["run", "twin", "start", "--label", "over-http", "--wait"], t);
    assert!(out.contains("completed with 100 samples"), "{out}");
    let runs: Value = serde_json::from_str(&ok(&server, &["runs", "twin", "--json"], None)).unwrap();
    let run_id = runs[0]["run_id"].as_str().unwrap().to_string();
    assert_eq!(runs[0]["label"], "over-http");
    let fetched = tmp.path().join("fetched");
    ok(&server, &["fetch", "twin", &run_id, "--out", fetched.to_str().unwrap()], None);
    assert_eq!(std::fs::read_to_string(fetched.join(&run_id).join("samples.csv")).unwrap().lines().count(), 101);
    assert!(ok(&server, &["estop", "twin"], t).contains("twin"));
    assert!(wait_for(Duration::from_secs(5), || h.status()["safety"]["code"] == "safety.estop"));
    fails(&server, &["watch", "twin"], None, 4, "watch.needs_zenoh");
    assert!(!server.log().contains("op-token"));
}
