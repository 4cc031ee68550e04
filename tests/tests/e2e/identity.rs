//! Who holds control, as a person reads it (issue 11): lease holders named by
//! who, through what and from where; a refusal that says how to take over;
//! two local callers without tokens told apart; names that are not names refused.

use std::process::Command;

use fingerlab_tests::http::Http;
use fingerlab_tests::{ServerProc, binary, query, session, settable, status};

fn cmd(s: &zenoh::Session, name: &str, payload: &[u8], attachment: Option<&str>) -> serde_json::Value {
    query(s, &format!("fingerlab/twin/cmd/{name}"), Some(payload), attachment)
}

/// Seconds left as the refusal says them (`... expires in N s ...`).
fn seconds_left(message: &str) -> f64 {
    let rest = message.split("expires in ").nth(1).unwrap_or_else(|| panic!("no time left in: {message}"));
    rest.split(' ').next().unwrap().parse().unwrap_or_else(|_| panic!("no number in: {message}"))
}

#[test]
fn two_local_callers_without_tokens_are_distinct_and_the_refusal_says_how_to_take_over() {
    let server = ServerProc::start(20.0, "[lease]\ntimeout_s = 30.0\n");
    let h = Http::new(&server.http_url());
    // the dashboard (HTTP, its own name) takes control
    let r = h.post_with("/api/v1/method", br#"{"schema":1,"method":"rcf"}"#, &[("content-type", "application/json"), ("x-fingerlab-client", "dashboard")]);
    assert_eq!(r.status, 200, "{}", r.text());
    let lease = &h.status()["lease"];
    assert_eq!(lease["holder"], "dashboard");
    assert_eq!((lease["via"].as_str(), lease["host"].as_str(), lease["authenticated"].as_bool()), (Some("http"), Some("127.0.0.1"), Some(false)));

    // the CLI (zenoh, also local, no token) is refused with who, through what, from where, how long, and what to do
    let out = Command::new(binary("fingerlab")).args(["method", "twin", "proposed", "--client", "ada", "--connect", &server.endpoint()]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(5), "{err}");
    assert!(err.contains("error[lease.held]"), "{err}");
    assert!(err.contains("held by dashboard via http from 127.0.0.1 (no token)"), "{err}");
    let left = seconds_left(&err);
    assert!((20.0..=30.0).contains(&left), "{left} s left: {err}");
    assert!(err.contains("fingerlab lease <rig> take"), "the way to take over: {err}");

    // without tokens any local caller may take over, and is then named as itself
    let out = Command::new(binary("fingerlab")).args(["lease", "twin", "take", "--client", "ada", "--connect", &server.endpoint()]).output().unwrap();
    let said = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "{said}{}", String::from_utf8_lossy(&out.stderr));
    let host = std::fs::read_to_string("/etc/hostname").unwrap().trim().to_string();
    assert!(said.contains(&format!("held by ada via zenoh from {host} (no token)")), "{said}");
    assert_eq!(h.status()["lease"]["via"], "zenoh");

    // and the dashboard is now the one refused, told the same way
    let r = h.post_with("/api/v1/method", br#"{"schema":1,"method":"rcf"}"#, &[("content-type", "application/json"), ("x-fingerlab-client", "dashboard")]);
    assert_eq!((r.status, r.json()["code"].as_str()), (409, Some("lease.held")));
    assert!(r.json()["message"].as_str().unwrap().contains(&format!("held by ada via zenoh from {host} (no token)")), "{}", r.text());
}

fn hash(token: &str) -> String {
    let out = Command::new(binary("fingerlab-server")).args(["hash-token", token]).output().unwrap();
    String::from_utf8(out.stdout).unwrap().trim().to_string()
}

#[test]
fn with_tokens_the_holder_is_the_token_s_name_and_the_refusal_sends_to_an_admin() {
    let tokens = format!(
        "[[tokens]]\nname = \"ada\"\nrole = \"operator\"\nsha256 = \"{}\"\n[[tokens]]\nname = \"bob\"\nrole = \"operator\"\nsha256 = \"{}\"\n",
        hash("ada-token"),
        hash("bob-token")
    );
    let server = ServerProc::start(20.0, &tokens);
    let s = session(&server.endpoint());
    // ada from two interfaces is one holder (one person, one token)
    let key = "fingerlab/twin/cmd/gains";
    let ada = fingerlab_proto::sign::CommandProof::sign(
        &fingerlab_proto::sign::Key::of_token("ada-token"),
        key,
        "lab-pc",
        Some("bench-3"),
        fingerlab_proto::sign::now_ms(),
        &[42; 16],
        br#"{"schema":1,"kp":-0.5}"#,
    );
    assert_eq!(cmd(&s, "gains", br#"{"schema":1,"kp":-0.5}"#, Some(&ada.to_json()))["ok"], true);
    assert_eq!(status(&s)["lease"]["description"], "ada (lab-pc) via zenoh from bench-3");
    let h = Http::new(&server.http_url());
    assert_eq!(h.cmd("gains", br#"{"schema":1,"kp":-0.55}"#, Some("ada-token")).status, 200, "ada through HTTP holds it too");
    // bob is refused, told who and what to do; a name bob gives himself does not pass for ada
    let payload = br#"{"schema":1,"method":"rcf"}"#;
    let r = cmd(&s, "method", payload, Some(&fingerlab_tests::proof("bob-token", "ada", "fingerlab/twin/cmd/method", payload)));
    assert_eq!(r["code"], "lease.held", "{r}");
    let m = r["message"].as_str().unwrap();
    assert!(m.contains("held by ada via http from 127.0.0.1;") && m.contains("ask an admin to take it over"), "{m}");
    assert!(seconds_left(m) > 20.0, "{m}");
    // the take-over needs an admin here
    let payload = br#"{"schema":1,"action":"take"}"#;
    assert_eq!(cmd(&s, "lease", payload, Some(&fingerlab_tests::proof("bob-token", "bob", "fingerlab/twin/cmd/lease", payload)))["code"], "auth.forbidden");
}

#[test]
fn names_that_are_not_names_are_refused_over_both_interfaces_and_change_nothing() {
    let server = ServerProc::start(20.0, "");
    let s = session(&server.endpoint());
    let before = settable(&status(&s));
    let h = Http::new(&server.http_url());
    for bad in ["<svg onload=alert(1)>", "a b", "\"><script>alert(1)</script>"] {
        let att = serde_json::json!({ "client": bad }).to_string();
        let r = cmd(&s, "gains", br#"{"schema":1,"kp":-0.5}"#, Some(&att));
        assert_eq!(r["code"], "client.bad_name", "{bad}: {r}");
        let r = h.post_with("/api/v1/gains", br#"{"schema":1,"kp":-0.5}"#, &[("content-type", "application/json"), ("x-fingerlab-client", bad)]);
        assert_eq!((r.status, r.json()["code"].as_str()), (400, Some("client.bad_name")), "{bad}: {}", r.text());
        // the host a zenoh client names follows the same rule
        let att = serde_json::json!({ "client": "ok", "host": bad }).to_string();
        assert_eq!(cmd(&s, "gains", br#"{"schema":1,"kp":-0.5}"#, Some(&att))["code"], "client.bad_name");
    }
    assert_eq!(cmd(&s, "gains", br#"{"schema":1,"kp":-0.5}"#, Some(r#"{"client":"#))["code"], "auth.bad_attachment");
    assert_eq!(settable(&status(&s)), before);
    // the CLI checks --client before it sends anything
    let out = Command::new(binary("fingerlab")).args(["method", "twin", "rcf", "--client", "<b>x</b>", "--connect", &server.endpoint()]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("error[client.bad_name]"), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(settable(&status(&s)), before);
}
