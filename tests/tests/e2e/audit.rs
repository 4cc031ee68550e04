//! The audit log (issue 16, item 6), against the real server: every command,
//! accepted or refused, over HTTP and zenoh, lands in `data/audit.jsonl`
//! with caller, interface, host, time and result code; an admin reads it
//! over HTTP, zenoh and the CLI (`fingerlab audit twin --since 1h`), nobody
//! else does; no token (nor its hash) ever appears in it; it survives a
//! restart and is rotated by size.

use std::process::{Command, Output};
use std::time::Duration;

use fingerlab_tests::http::Http;
use fingerlab_tests::lab::tokens_toml;
use fingerlab_tests::{ServerProc, binary, free_port, proof, query, session};
use serde_json::Value;

const TOKENS: [(&str, &str, &str); 4] = [
    ("ada", "operator", "ada-secret-token"),
    ("bob", "operator", "bob-secret-token"),
    ("vic", "viewer", "vic-secret-token"),
    ("root", "admin", "root-secret-token"),
];

fn fl(args: &[&str], token: Option<&str>) -> Output {
    let mut c = Command::new(binary("fingerlab"));
    c.args(args);
    if let Some(t) = token {
        c.env("FINGERLAB_TOKEN", t);
    }
    c.output().expect("run fingerlab")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// `(command, caller, interface, code)` of each line.
fn summary(lines: &Value) -> Vec<(String, String, String, String)> {
    lines
        .as_array()
        .expect("an array of lines")
        .iter()
        .map(|l| {
            let s = |k: &str| l[k].as_str().unwrap_or("-").to_string();
            (s("command"), s("caller"), s("interface"), s("code"))
        })
        .collect()
}

fn row(command: &str, caller: &str, interface: &str, code: &str) -> (String, String, String, String) {
    (command.into(), caller.into(), interface.into(), code.into())
}

#[test]
fn every_command_accepted_or_refused_is_logged_an_admin_reads_it_and_no_token_is_in_it() {
    let server = ServerProc::start(50.0, &tokens_toml(&TOKENS));
    let h = Http::new(&server.http_url());
    let s = session(&server.endpoint());
    let gains = br#"{"schema":1,"kp":-0.5}"#;
    // over HTTP: accepted, held by another, a viewer, no token, a wrong token, another site's page
    assert_eq!(h.cmd("gains", gains, Some("ada-secret-token")).status, 200);
    assert_eq!(h.cmd("gains", gains, Some("bob-secret-token")).json()["code"], "lease.held");
    assert_eq!(h.cmd("gains", gains, Some("vic-secret-token")).json()["code"], "auth.forbidden");
    assert_eq!(h.cmd("estop", b"", None).json()["code"], "auth.missing_token");
    assert_eq!(h.cmd("method", br#"{"schema":1,"method":"rcf"}"#, Some("not-a-token")).json()["code"], "auth.bad_token");
    let r = h.post_with(
        "/api/v1/gains",
        gains,
        &[("content-type", "application/json"), ("authorization", "Bearer ada-secret-token"), ("origin", "https://elsewhere.example")],
    );
    assert_eq!(r.json()["code"], "http.cross_origin");
    // over zenoh, with command proofs: accepted, a take-over refused to an operator, taken by an admin
    let key = "fingerlab/twin/cmd/method";
    let m = br#"{"schema":1,"method":"c-rcf"}"#;
    assert_eq!(query(&s, key, Some(m), Some(&proof("ada-secret-token", "lab-pc", key, m)))["ok"], true);
    let key = "fingerlab/twin/cmd/lease";
    let take = br#"{"schema":1,"action":"take"}"#;
    assert_eq!(query(&s, key, Some(take), Some(&proof("bob-secret-token", "bob-laptop", key, take)))["code"], "auth.forbidden");
    assert_eq!(query(&s, key, Some(take), Some(&proof("root-secret-token", "console", key, take)))["ok"], true);

    // reading it: admins only, over HTTP and zenoh; each read is logged too
    let r = h.get("/api/v1/audit", None);
    assert_eq!((r.status, r.json()["code"].as_str()), (401, Some("auth.missing_token")));
    let r = h.get("/api/v1/audit", Some("ada-secret-token"));
    assert_eq!((r.status, r.json()["code"].as_str()), (403, Some("auth.forbidden")));
    let r = h.get("/api/v1/audit?since_s=-5", Some("root-secret-token"));
    assert_eq!((r.status, r.json()["code"].as_str()), (400, Some("audit.bad_query")));
    let r = h.get("/api/v1/audit?since_s=3600", Some("root-secret-token"));
    assert_eq!(r.status, 200, "{}", r.text());
    let lines = r.json();
    let expected = vec![
        row("gains", "ada", "http", "ok"),
        row("gains", "bob", "http", "lease.held"),
        row("gains", "vic", "http", "auth.forbidden"),
        row("estop", "http-client", "http", "auth.missing_token"),
        row("method", "http-client", "http", "auth.bad_token"),
        row("gains", "ada", "http", "http.cross_origin"),
        row("method", "ada", "zenoh", "ok"),
        row("lease", "bob", "zenoh", "auth.forbidden"),
        row("lease", "root", "zenoh", "ok"),
        row("audit", "http-client", "http", "auth.missing_token"),
        row("audit", "ada", "http", "auth.forbidden"),
        row("audit", "root", "http", "audit.bad_query"),
        row("audit", "root", "http", "ok"),
    ];
    let got = summary(&lines);
    // the caller names of refused anonymous callers are whatever the server calls them: checked loosely
    assert_eq!(got.len(), expected.len(), "{got:#?}");
    for (g, e) in got.iter().zip(&expected) {
        if e.1 == "http-client" {
            assert_eq!((&g.0, &g.2, &g.3), (&e.0, &e.2, &e.3), "{got:#?}");
        } else {
            assert_eq!(g, e, "{got:#?}");
        }
    }
    // what a line holds: host, client, role, authenticated, time, message of a refusal, payload size
    let l = &lines[1];
    assert_eq!(
        (l["host"].as_str(), l["authenticated"].as_bool(), l["role"].as_str(), l["ok"].as_bool()),
        (Some("127.0.0.1"), Some(true), Some("operator"), Some(false))
    );
    assert!(l["message"].as_str().unwrap().contains("held by ada"), "{l}");
    assert_eq!(l["payload_bytes"], gains.len());
    assert_eq!(lines[6]["client"], "lab-pc");
    let t0 = humantime::parse_rfc3339(lines[0]["time"].as_str().unwrap()).unwrap();
    assert!(t0.elapsed().unwrap() < Duration::from_secs(120));
    // over zenoh, proven like a command; refused to an operator
    let key = "fingerlab/twin/audit";
    let q = br#"{"schema":1,"limit":3}"#;
    let r = query(&s, key, Some(q), Some(&proof("bob-secret-token", "bob-laptop", key, q)));
    assert_eq!(r["code"], "auth.forbidden", "{r}");
    let r = query(&s, key, Some(q), Some(&proof("root-secret-token", "console", key, q)));
    assert_eq!(r["ok"], true, "{r}");
    assert_eq!(
        summary(&r["data"]),
        vec![row("audit", "root", "http", "ok"), row("audit", "bob", "zenoh", "auth.forbidden"), row("audit", "root", "zenoh", "ok")]
    );

    // the CLI, over zenoh and over HTTP: the same lines
    let endpoint = server.endpoint();
    let out = fl(&["audit", "twin", "--since", "1h", "--connect", &endpoint], Some("root-secret-token"));
    assert!(out.status.success(), "{}", text(&out));
    let printed = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(printed.contains("gains      bob via http from 127.0.0.1  REFUSED lease.held: the control lease is held by ada"), "{printed}");
    assert!(printed.contains("method     ada (lab-pc) via zenoh"), "{printed}");
    let out = fl(&["audit", "twin", "--since", "1h", "--json", "--http", &server.http_url()], Some("root-secret-token"));
    assert!(out.status.success(), "{}", text(&out));
    let over_http: Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut all = got.clone();
    all.extend([
        row("audit", "bob", "zenoh", "auth.forbidden"),
        row("audit", "root", "zenoh", "ok"),
        row("audit", "root", "zenoh", "ok"), // the CLI over zenoh
        row("audit", "root", "http", "ok"),  // the CLI over HTTP: this read
    ]);
    assert_eq!(summary(&over_http), all);
    let out = fl(&["audit", "twin", "--connect", &endpoint], Some("ada-secret-token"));
    assert_eq!(out.status.code(), Some(5), "{}", text(&out));
    assert!(text(&out).contains("error[auth.forbidden]"), "{}", text(&out));
    let out = fl(&["audit", "twin", "--since", "an hour", "--connect", &endpoint], Some("root-secret-token"));
    assert!(text(&out).contains("error[audit.bad_query]"), "{}", text(&out));

    // no token, nor any token's hash, anywhere in the log's files
    let log = std::fs::read_to_string(server.data_dir.join("audit.jsonl")).unwrap();
    assert!(log.lines().count() >= expected.len() + 5, "{log}");
    for (_, _, token) in TOKENS {
        let hash = fingerlab_server::auth::hash_token(token);
        assert!(!log.contains(token) && !log.contains(&hash), "a token or its hash is in the audit log");
    }
    assert!(!log.contains("not-a-token"), "even a wrong token is not kept");
}

#[test]
fn the_log_survives_a_restart_and_is_rotated_by_size() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let extra = format!("{}[audit]\nmax_bytes = 4096\nkeep = 2\n", tokens_toml(&TOKENS));
    // lease commands: the handler answers them without the loop (which takes a few commands per step)
    let method = |k: usize| format!(r#"{{"schema":1,"action":"{}"}}"#, ["acquire", "renew"][k % 2]).into_bytes();
    let mut server = ServerProc::start_in(&data, tmp.path(), 20.0, &extra, free_port());
    let h = Http::new(&server.http_url());
    for k in 0..10 {
        assert_eq!(h.cmd("lease", &method(k), Some("ada-secret-token")).status, 200);
    }
    server.signal("TERM");
    assert!(server.wait_exit(Duration::from_secs(20)).is_some(), "the server did not stop");
    drop(server);
    let server = ServerProc::start_in(&data, tmp.path(), 20.0, &extra, free_port());
    let h = Http::new(&server.http_url());
    let r = h.get("/api/v1/audit", Some("root-secret-token")).json();
    assert_eq!(r.as_array().unwrap().len(), 11, "the 10 commands before the restart, then this read: {r}");
    // enough lines for three files of 4 KiB: the current one and two rotated, the oldest removed
    for k in 10..100 {
        assert_eq!(h.cmd("lease", &method(k), Some("ada-secret-token")).status, 200);
    }
    for f in ["audit.jsonl", "audit.1.jsonl", "audit.2.jsonl"] {
        let len = std::fs::metadata(data.join(f)).unwrap_or_else(|e| panic!("{f}: {e}")).len();
        assert!(len <= 4096 && len > 0, "{f}: {len} bytes");
    }
    assert!(!data.join("audit.3.jsonl").exists());
    let r = h.get("/api/v1/audit", Some("root-secret-token")).json();
    let lines = r.as_array().unwrap();
    // what is kept is the newest, in order, ending with the last command
    assert!(lines.len() > 30 && lines.len() < 101, "{} lines", lines.len());
    assert_eq!(lines.last().unwrap()["command"], "audit");
    assert_eq!(lines[lines.len() - 2]["command"], "lease");
    let times: Vec<u64> = lines.iter().map(|l| l["unix_ms"].as_u64().unwrap()).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "oldest first");
}
