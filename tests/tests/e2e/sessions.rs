//! Remote-lab sessions (issue 16) against the real server, three operators,
//! a viewer and an admin over zenoh with command proofs: the line's order, a
//! turn running out with both warnings, the reset read back after it, a
//! holder going silent, the line surviving a restart, and every one of these
//! commands in the audit log with no token in it.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use fingerlab_tests::http::Http;
use fingerlab_tests::lab::tokens_toml;
use fingerlab_tests::netns::HostProc;
use fingerlab_tests::{Collected, ServerProc, binary, closed_manifest, collect, free_port, proof, query, session, status, wait_for};
use serde_json::Value;

const TOKENS: [(&str, &str, &str); 5] = [
    ("ada", "operator", "ada-turn-token"),
    ("bob", "operator", "bob-turn-token"),
    ("cyd", "operator", "cyd-turn-token"),
    ("vic", "viewer", "vic-turn-token"),
    ("root", "admin", "root-turn-token"),
];

/// Turns of 10 s, warnings at 5 and 2 s left, places and leases kept 3 s without news.
const SESSIONS: &str = "[lease]\ntimeout_s = 3.0\nturn_s = 10.0\nwarn_s = [5.0, 2.0]\n";

fn token(name: &str) -> &'static str {
    TOKENS.iter().find(|t| t.0 == name).map(|t| t.2).unwrap()
}

/// `name` sends `cmd/<cmd>` with `payload`, proven with their token.
fn send(s: &zenoh::Session, name: &str, cmd: &str, payload: &str) -> Value {
    let key = format!("fingerlab/twin/cmd/{cmd}");
    query(s, &key, Some(payload.as_bytes()), Some(&proof(token(name), &format!("{name}-pc"), &key, payload.as_bytes())))
}

fn lease(s: &zenoh::Session, name: &str, action: &str) -> Value {
    send(s, name, "lease", &format!(r#"{{"schema":1,"action":"{action}"}}"#))
}

/// Keeps `name` in touch every 500 ms with `action` (`renew` for a holder,
/// `queue` for one in line) while `on` holds.
fn keep_in_touch(s: &zenoh::Session, name: &'static str, on: Arc<AtomicBool>) -> std::thread::JoinHandle<()> {
    let s = s.clone();
    std::thread::spawn(move || {
        while on.load(Ordering::Relaxed) {
            let st = status(&s);
            let holding = st["lease"]["holder"] == name;
            let in_line = st["queue"].as_array().is_some_and(|q| q.iter().any(|e| e["name"] == name));
            if holding {
                lease(&s, name, "renew");
            } else if in_line {
                lease(&s, name, "queue");
            }
            std::thread::sleep(Duration::from_millis(500));
        }
    })
}

fn queue_names(st: &Value) -> Vec<String> {
    st["queue"].as_array().unwrap().iter().map(|e| e["name"].as_str().unwrap().to_string()).collect()
}

fn lease_events(events: &Collected) -> Vec<(String, String)> {
    events
        .lock()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "lease" && e["code"].is_string())
        .map(|e| (e["code"].as_str().unwrap().to_string(), e["message"].as_str().unwrap().to_string()))
        .collect()
}

fn wait_event(events: &Collected, code: &str, mentions: &str, timeout: Duration) -> Value {
    let mut found = Value::Null;
    let ok = wait_for(timeout, || {
        found = events
            .lock()
            .unwrap()
            .iter()
            .find(|e| e["code"] == code && e["message"].as_str().is_some_and(|m| m.contains(mentions)))
            .cloned()
            .unwrap_or(Value::Null);
        !found.is_null()
    });
    assert!(ok, "no {code} event naming {mentions} in {timeout:?}: {:#?}", lease_events(events));
    found
}

#[test]
fn a_line_of_three_turns_that_run_out_or_go_silent_reset_the_rig_and_the_line_survives_a_restart() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let extra = format!("{}{SESSIONS}", tokens_toml(&TOKENS));
    let port = free_port();
    let mut server = ServerProc::start_in(&data, tmp.path(), 50.0, &extra, port);
    let s = session(&server.endpoint());
    let (events, _ev) = collect(&s, "fingerlab/twin/events");
    let (pressure, _p) = collect(&s, "fingerlab/twin/pressure");
    let start = status(&s);
    let defaults = (start["gains"].clone(), start["method"].clone(), start["reference"].clone());

    // ada changes the rig and starts a long run: her turn begins
    assert_eq!(send(&s, "ada", "gains", r#"{"schema":1,"kp":-0.55}"#)["ok"], true);
    assert_eq!(send(&s, "ada", "method", r#"{"schema":1,"method":"rcf"}"#)["ok"], true);
    assert_eq!(send(&s, "ada", "reference", "t_s,angle_rad\n0,0.3\n60,0.3\n")["ok"], true);
    let r = send(&s, "ada", "run", r#"{"schema":1,"action":"start","duration_s":60}"#);
    assert_eq!(r["ok"], true, "{r}");
    let run_id = r["data"]["run_id"].as_str().unwrap().to_string();
    let granted_at = Instant::now();
    // bob, then cyd, wait in line; a viewer may not
    let r = lease(&s, "bob", "queue");
    assert_eq!((r["ok"].as_bool(), r["data"]["position"].as_u64()), (Some(true), Some(1)), "{r}");
    let wait = r["data"]["expected_wait_s"].as_f64().unwrap();
    assert!(wait > 7.0 && wait <= 10.0, "bob's expected wait is what is left of ada's turn: {wait}");
    let r = lease(&s, "cyd", "queue");
    assert_eq!(r["data"]["position"], 2, "{r}");
    let cyd_wait = r["data"]["expected_wait_s"].as_f64().unwrap();
    assert!((cyd_wait - wait - 10.0).abs() < 1.0, "cyd waits a whole turn more: {cyd_wait} vs {wait}");
    assert_eq!(lease(&s, "vic", "queue")["code"], "auth.forbidden");
    // in line is not in control
    assert_eq!(send(&s, "bob", "gains", r#"{"schema":1,"kp":-0.6}"#)["code"], "lease.held");
    // everyone sees the line, in order
    let st = status(&s);
    assert_eq!(queue_names(&st), ["bob", "cyd"]);
    assert_eq!(st["lease"]["holder"], "ada");
    assert!(st["lease"]["turn_left_s"].as_f64().unwrap() <= 10.0);

    let on = |_: &str| Arc::new(AtomicBool::new(true));
    let (ada_on, bob_on, cyd_on) = (on("ada"), on("bob"), on("cyd"));
    let keepers = [keep_in_touch(&s, "ada", ada_on.clone()), keep_in_touch(&s, "bob", bob_on.clone()), keep_in_touch(&s, "cyd", cyd_on.clone())];

    // ada's turn runs out although she keeps in touch: both warnings, the end, the reset, bob
    let granted = wait_event(&events, "lease.granted", "bob", Duration::from_secs(15));
    let took = granted_at.elapsed().as_secs_f64();
    assert!((9.0..=13.0).contains(&took), "ada's turn of 10 s lasted {took:.1} s");
    let codes: Vec<String> = lease_events(&events).into_iter().map(|(c, _)| c).collect();
    let at = |c: &str| codes.iter().position(|x| x == c).unwrap_or_else(|| panic!("no {c}: {codes:?}"));
    assert!(codes.iter().filter(|c| *c == "lease.turn_warning").count() == 2, "{codes:?}");
    assert!(
        at("lease.turn_warning") < at("lease.turn_ended") && at("lease.turn_ended") < at("lease.reset") && at("lease.reset") < at("lease.granted"),
        "{codes:?}"
    );
    let warnings: Vec<String> = lease_events(&events).into_iter().filter(|(c, _)| c == "lease.turn_warning").map(|(_, m)| m).collect();
    assert!(warnings[0].contains("ends in 5 s") && warnings[1].contains("ends in 2 s"), "{warnings:?}");
    // the reset, read back: the run stopped and recorded, 0 kPa, the starting gains, method and reference
    let m = closed_manifest(&s, &run_id, Duration::from_secs(10));
    assert_eq!(m["status"], "stopped", "{m}");
    assert!(wait_for(Duration::from_secs(5), || {
        let st = status(&s);
        (st["gains"].clone(), st["method"].clone(), st["reference"].clone()) == defaults && st["run"]["active"] == false
    }));
    let reset_seq = events.lock().unwrap().iter().find(|e| e["code"] == "lease.reset").unwrap()["seq"].as_u64().unwrap();
    assert!(wait_for(Duration::from_secs(5), || pressure.lock().unwrap().iter().any(|p| p["seq"].as_u64().unwrap() > reset_seq + 10)));
    let after: Vec<f64> =
        pressure.lock().unwrap().iter().filter(|p| p["seq"].as_u64().unwrap() > reset_seq + 2).map(|p| p["command_kpa"].as_f64().unwrap()).collect();
    assert!(after.iter().all(|u| *u == 0.0), "the finger is vented after the reset: {after:?}");
    let st = status(&s);
    assert_eq!((st["lease"]["holder"].as_str(), queue_names(&st)), (Some("bob"), vec!["cyd".to_string()]));
    assert!(granted["message"].as_str().unwrap().contains("bob"), "{granted}");
    // ada is out of control now; she may join the line again
    assert_eq!(send(&s, "ada", "gains", r#"{"schema":1,"kp":-0.6}"#)["code"], "lease.held");

    // bob goes silent: after the lease timeout his turn ends, the rig is reset again, cyd is next
    bob_on.store(false, Ordering::Relaxed);
    let silent_from = Instant::now();
    wait_event(&events, "lease.turn_ended", "bob-pc) via zenoh went silent", Duration::from_secs(10));
    wait_event(&events, "lease.granted", "cyd", Duration::from_secs(5));
    let took = silent_from.elapsed().as_secs_f64();
    assert!((2.0..=6.0).contains(&took), "bob's silence of 3 s ended his turn after {took:.1} s");
    assert_eq!(events.lock().unwrap().iter().filter(|e| e["code"] == "lease.reset").count(), 2);

    // the line survives a restart: bob and ada wait while cyd holds
    assert_eq!(lease(&s, "bob", "queue")["data"]["position"], 1);
    assert_eq!(lease(&s, "ada", "queue")["data"]["position"], 2);
    for on in [&ada_on, &bob_on, &cyd_on] {
        on.store(false, Ordering::Relaxed);
    }
    for k in keepers {
        k.join().unwrap();
    }
    server.signal("TERM");
    assert!(server.wait_exit(Duration::from_secs(20)).is_some(), "the server did not stop");
    drop(server);
    let saved = std::fs::read_to_string(data.join("lease-queue.json")).unwrap();
    for (_, _, t) in TOKENS {
        assert!(!saved.contains(t), "a token in the line's file");
    }
    let server = ServerProc::start_in(&data, tmp.path(), 50.0, &extra, free_port());
    let s2 = session(&server.endpoint());
    let st = status(&s2);
    let line_then = (st["lease"]["holder"].as_str().map(str::to_string), queue_names(&st));
    assert!(
        line_then == (None, vec!["bob".into(), "ada".into()]) || line_then == (Some("bob".into()), vec!["ada".into()]),
        "after the restart the line is bob, ada (and bob may already hold the lease): {line_then:?}"
    );
    assert!(wait_for(Duration::from_secs(5), || status(&s2)["lease"]["holder"] == "bob"), "bob, first in line, gets the free lease");
    assert_eq!(queue_names(&status(&s2)), ["ada"]);

    // the audit log holds every command of the session, and no token
    let key = "fingerlab/twin/audit";
    let q = br#"{"schema":1}"#;
    let r = query(&s2, key, Some(q), Some(&proof(token("root"), "console", key, q)));
    let lines = r["data"].as_array().unwrap_or_else(|| panic!("{r}"));
    let count = |who: &str, code: &str| lines.iter().filter(|l| l["caller"] == who && l["command"] == "lease" && l["code"] == code).count();
    assert!(count("bob", "ok") >= 3 && count("cyd", "ok") >= 3, "the queue and renew commands are logged");
    assert_eq!(lines.iter().filter(|l| l["caller"] == "vic" && l["code"] == "auth.forbidden").count(), 1);
    assert!(lines.iter().any(|l| l["caller"] == "bob" && l["command"] == "gains" && l["code"] == "lease.held"));
    let log = std::fs::read_to_string(data.join("audit.jsonl")).unwrap();
    for (_, _, t) in TOKENS {
        assert!(!log.contains(t) && !log.contains(&fingerlab_server::auth::hash_token(t)), "a token in the audit log");
    }
}

#[test]
fn without_turns_the_lease_is_as_before_and_the_line_still_hands_it_over() {
    let server = ServerProc::start(20.0, &format!("{}[lease]\ntimeout_s = 2.0\n", tokens_toml(&TOKENS)));
    let s = session(&server.endpoint());
    let (events, _ev) = collect(&s, "fingerlab/twin/events");
    assert_eq!(send(&s, "ada", "gains", r#"{"schema":1,"kp":-0.55}"#)["ok"], true);
    assert!(status(&s)["lease"]["turn_left_s"].is_null());
    // extend needs turns; end needs an admin
    assert_eq!(send(&s, "root", "lease", r#"{"schema":1,"action":"extend","seconds":60}"#)["code"], "lease.no_turns");
    assert_eq!(lease(&s, "bob", "end")["code"], "auth.forbidden");
    let r = lease(&s, "bob", "queue");
    assert_eq!((r["data"]["position"].as_u64(), r["data"]["expected_wait_s"].is_null()), (Some(1), true), "{r}");
    // ada releases: bob has it at once, and nothing was reset
    assert_eq!(lease(&s, "ada", "release")["ok"], true);
    let st = status(&s);
    assert_eq!(st["lease"]["holder"], "bob");
    assert_eq!(st["gains"]["kp"], -0.55);
    assert!(events.lock().unwrap().iter().all(|e| e["code"] != "lease.reset"));
    wait_event(&events, "lease.granted", "bob", Duration::from_secs(3));
    // an admin ends bob's holding: it goes to nobody (the line is empty)
    assert_eq!(lease(&s, "root", "end")["ok"], true);
    assert!(status(&s)["lease"].is_null());
    // bad lease payloads change nothing
    for (payload, code) in [
        (r#"{"schema":1,"action":"extend"}"#, "lease.seconds_out_of_range"),
        (r#"{"schema":1,"action":"extend","seconds":0.5}"#, "lease.seconds_out_of_range"),
        (r#"{"schema":1,"action":"queue","seconds":5}"#, "lease.unknown_field"),
        (r#"{"schema":1,"action":"wait"}"#, "lease.unknown_action"),
    ] {
        assert_eq!(send(&s, "root", "lease", payload)["code"], code, "{payload}");
    }
    assert!(status(&s)["lease"].is_null() && status(&s)["queue"].as_array().unwrap().is_empty());
}

#[test]
fn a_booking_is_honoured_and_the_line_resumes_after_it() {
    let server = ServerProc::start(20.0, &format!("{}[lease]\ntimeout_s = 3.0\nturn_s = 60.0\nwarn_s = [5.0, 2.0]\n", tokens_toml(&TOKENS)));
    let s = session(&server.endpoint());
    let h = Http::new(&server.http_url());
    let (events, _ev) = collect(&s, "fingerlab/twin/events");
    let defaults = status(&s)["gains"].clone();
    assert_eq!(send(&s, "ada", "gains", r#"{"schema":1,"kp":-0.55}"#)["ok"], true);
    assert_eq!(lease(&s, "bob", "queue")["data"]["position"], 1);
    let on = Arc::new(AtomicBool::new(true));
    let keepers = [keep_in_touch(&s, "ada", on.clone()), keep_in_touch(&s, "bob", on.clone()), keep_in_touch(&s, "cyd", on.clone())];

    // an admin books the rig for cyd, 3 s from now, for 6 s, with the CLI; an operator may not book
    let fl = |args: &[&str], who: &str| fingerlab(args, &server, who).output().unwrap();
    let out = fl(&["book", "twin", "--for", "cyd", "--from", "3s", "--to", "6s"], "root");
    let said = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success() && said.contains("booked for cyd from"), "{said}{}", String::from_utf8_lossy(&out.stderr));
    let booked_at = Instant::now();
    let out = fl(&["book", "twin", "--for", "ada", "--from", "now", "--to", "1h"], "ada");
    assert_eq!(out.status.code(), Some(5), "{}", String::from_utf8_lossy(&out.stderr));
    // over HTTP too: an overlapping window is refused
    let overlap = serde_json::json!({"schema":1,"action":"add","for":"ada","from":humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),"to":humantime::format_rfc3339_seconds(std::time::SystemTime::now() + Duration::from_secs(3600)).to_string()});
    let r = h.cmd("book", overlap.to_string().as_bytes(), Some(token("root")));
    assert_eq!((r.status, r.json()["code"].as_str()), (409, Some("book.overlap")), "{}", r.text());
    let b = &status(&s)["bookings"][0];
    assert_eq!((b["for"].as_str(), b["active"].as_bool(), b["by"].as_str().map(|s| s.starts_with("root"))), (Some("cyd"), Some(false), Some(true)), "{b}");

    // the booking begins: ada gives way (and the rig is reset), bob stays in line and may not write
    wait_event(&events, "lease.booking_began", "cyd", Duration::from_secs(8));
    let began = booked_at.elapsed().as_secs_f64();
    assert!((2.0..=5.0).contains(&began), "the booking began {began:.1} s after it was made, for 3 s");
    wait_event(&events, "lease.turn_ended", "gave way to the booking for cyd", Duration::from_secs(3));
    assert!(wait_for(Duration::from_secs(3), || status(&s)["gains"] == defaults), "reset after ada's turn");
    assert!(status(&s)["bookings"][0]["active"] == true);
    let r = send(&s, "bob", "gains", r#"{"schema":1,"kp":-0.6}"#);
    assert_eq!(r["code"], "lease.reserved", "{r}");
    assert!(r["message"].as_str().unwrap().contains("booked for cyd until"), "{r}");
    assert!(status(&s)["lease"].is_null(), "nobody holds the lease until cyd takes it: {}", status(&s)["lease"]);
    // cyd takes it; their holding lasts to the booking's end
    assert_eq!(send(&s, "cyd", "gains", r#"{"schema":1,"kp":-0.6}"#)["ok"], true);
    let left = status(&s)["lease"]["turn_left_s"].as_f64().unwrap();
    assert!(left <= 6.0, "cyd's holding ends with the booking, not after a turn of 60 s: {left}");
    // the booking ends: so does cyd's holding, and the line resumes with bob
    wait_event(&events, "lease.booking_ended", "cyd", Duration::from_secs(10));
    wait_event(&events, "lease.granted", "bob", Duration::from_secs(3));
    let st = status(&s);
    assert_eq!((st["lease"]["holder"].as_str(), st["bookings"].as_array().map(Vec::len)), (Some("bob"), Some(0)));
    assert!(wait_for(Duration::from_secs(3), || status(&s)["gains"] == defaults), "reset after cyd's turn");
    on.store(false, Ordering::Relaxed);
    for k in keepers {
        k.join().unwrap();
    }
    // a cancelled booking is gone; a second cancel is refused
    let out = fl(&["book", "twin", "--for", "ada", "--from", "1h", "--to", "1h"], "root");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let id = status(&s)["bookings"][0]["id"].as_u64().unwrap();
    assert!(id >= 2, "booking numbers never repeat: {id}");
    assert!(fl(&["book", "twin", "--cancel", &id.to_string()], "root").status.success());
    let again = fl(&["book", "twin", "--cancel", &id.to_string()], "root");
    assert!(String::from_utf8_lossy(&again.stderr).contains("error[book.not_found]"), "{}", String::from_utf8_lossy(&again.stderr));
    assert!(status(&s)["bookings"].as_array().unwrap().is_empty());
}

/// `fingerlab ARGS` as `who` (their token) against `server` over zenoh.
fn fingerlab(args: &[&str], server: &ServerProc, who: &str) -> std::process::Command {
    let mut c = std::process::Command::new(binary("fingerlab"));
    c.args(args).args(["--connect", &server.endpoint()]).env("FINGERLAB_TOKEN", token(who));
    c
}

/// [`fingerlab`] running, its lines read as they come, its stderr in `dir/<who>.log`.
fn cli(args: &[&str], server: &ServerProc, who: &str, dir: &std::path::Path) -> HostProc {
    HostProc::start(fingerlab(args, server, who), &dir.join(format!("{who}.log")))
}

/// A [`cli`]'s exit code, the lines [`HostProc::wait_line`] did not take, and
/// its stderr, once it exits (killed after 10 s).
fn finish(mut p: HostProc, who: &str, dir: &std::path::Path) -> (Option<i32>, Vec<String>, String) {
    let lines = p.finish(Duration::from_secs(10));
    let code = p.child.try_wait().ok().flatten().and_then(|st| st.code());
    (code, lines, std::fs::read_to_string(dir.join(format!("{who}.log"))).unwrap_or_default())
}

#[test]
fn the_cli_waits_in_line_saying_each_move_and_an_admin_lengthens_and_ends_the_turn() {
    let server = ServerProc::start(20.0, &format!("{}[lease]\ntimeout_s = 3.0\nturn_s = 30.0\nwarn_s = [5.0, 2.0]\n", tokens_toml(&TOKENS)));
    let logs = tempfile::tempdir().unwrap();
    let s = session(&server.endpoint());
    let (events, _ev) = collect(&s, "fingerlab/twin/events");
    let (ada_on, cyd_on) = (Arc::new(AtomicBool::new(true)), Arc::new(AtomicBool::new(true)));
    // ada holds control; cyd waits first in line (both kept in touch over zenoh)
    assert_eq!(send(&s, "ada", "gains", r#"{"schema":1,"kp":-0.55}"#)["ok"], true);
    assert_eq!(lease(&s, "cyd", "queue")["data"]["position"], 1);
    let (ada, cyd) = (keep_in_touch(&s, "ada", ada_on.clone()), keep_in_touch(&s, "cyd", cyd_on.clone()));

    // bob waits with the CLI: number 2, then 1 when cyd leaves, then the lease when ada releases
    let bob = cli(&["lease", "twin", "queue", "--wait", "--every", "0.3"], &server, "bob", logs.path());
    let said = bob.wait_line(Duration::from_secs(10), |_| true).expect("bob's place said");
    assert!(said.starts_with("twin: number 2 in line (2 waiting), expected wait "), "{said}");
    let wait: f64 = said.rsplit("expected wait ").next().unwrap().trim_end_matches(" s").parse().unwrap_or_else(|_| panic!("{said}"));
    assert!(wait > 30.0 && wait <= 60.0, "bob waits what is left of ada's turn and one of cyd's: {said}");
    // while his place stays the same, the CLI says nothing more (the expected
    // wait counts down unsaid): six more of its `queue`s (every 0.3 s, each in
    // the audit log, each a reply it could have printed) and not a line
    let bobs = || {
        let log = std::fs::read_to_string(server.data_dir.join("audit.jsonl")).unwrap_or_default();
        log.lines().filter_map(|l| serde_json::from_str::<Value>(l).ok()).filter(|l| l["command"] == "lease" && l["caller"] == "bob").count()
    };
    let asked = bobs();
    assert!(wait_for(Duration::from_secs(10), || bobs() >= asked + 6), "bob's CLI stopped asking ({} queues)", bobs());
    assert_eq!(bob.drain(), Vec::<String>::new(), "nothing said while bob's place stayed the same");
    // (cyd's keeper stopped first, so that it cannot put her back in line after she leaves)
    cyd_on.store(false, Ordering::Relaxed);
    cyd.join().unwrap();
    assert_eq!(lease(&s, "cyd", "leave")["ok"], true);
    let moved = bob.wait_line(Duration::from_secs(5), |_| true).expect("bob's move said");
    assert!(moved.starts_with("twin: number 1 in line (1 waiting), expected wait "), "{moved}");
    ada_on.store(false, Ordering::Relaxed);
    ada.join().unwrap();
    assert_eq!(lease(&s, "ada", "release")["ok"], true);
    let (code, lines, err) = finish(bob, "bob", logs.path());
    assert_eq!(code, Some(0), "{lines:?} {err}");
    // a line for each move, none as the expected wait counts down
    assert_eq!(lines.len(), 2, "{lines:?}");
    assert_eq!(lines[0], "twin: the lease is yours", "{lines:?}");
    assert!(
        lines[1].starts_with("twin: you hold control for ") && lines[1].contains(" without a command from you"),
        "bob is told how long his turn lasts and how it is kept: {lines:?}"
    );
    wait_event(&events, "lease.granted", "bob", Duration::from_secs(3));
    let st = status(&s);
    assert_eq!((st["lease"]["holder"].as_str(), queue_names(&st).len()), (Some("bob"), 0), "{st}");
    // bob keeps his turn alive (3 s without news would end it) until an admin ends it
    let bob_on = Arc::new(AtomicBool::new(true));
    let bob_keeper = keep_in_touch(&s, "bob", bob_on.clone());
    // bob's run trips on a backend he made stall (fault injection): the next turn must not inherit it
    let r = send(&s, "bob", "run", r#"{"schema":1,"action":"start","duration_s":20}"#);
    assert_eq!(r["ok"], true, "{r}");
    assert_eq!(send(&s, "bob", "fault", r#"{"schema":1,"fault":"stall_backend"}"#)["ok"], true);
    wait_event(&events, "safety.backend_silent", "", Duration::from_secs(5));
    let left = status(&s)["lease"]["turn_left_s"].as_f64().unwrap();

    // an admin lengthens bob's turn and ends it; bob may do neither
    let fl = |args: &[&str], who: &str| {
        let out = fingerlab(args, &server, who).output().unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (code, _, err) = fl(&["lease", "twin", "extend", "--seconds", "60"], "bob");
    assert_eq!(code, Some(5), "{err}");
    assert!(err.contains("error[auth.forbidden]"), "{err}");
    let (code, out, err) = fl(&["lease", "twin", "extend", "--seconds", "60"], "root");
    assert_eq!(code, Some(0), "{err}");
    assert!(out.starts_with("twin: lease extend: held by bob"), "{out}");
    let longer = status(&s)["lease"]["turn_left_s"].as_f64().unwrap();
    assert!(longer > left + 55.0 && longer <= left + 60.0, "60 s more: {left} -> {longer}");
    assert!(out.contains(" left of the turn"), "{out}");
    let (code, out, err) = fl(&["lease", "twin", "end"], "root");
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains("nobody holds control now"), "{out}");
    wait_event(&events, "lease.turn_ended", "had the turn ended by root", Duration::from_secs(3));
    bob_on.store(false, Ordering::Relaxed);
    bob_keeper.join().unwrap();
    let reset = wait_event(&events, "lease.reset", "after the turn of bob", Duration::from_secs(3));
    assert!(reset["message"].as_str().unwrap().ends_with("the backend answering again"), "{reset}");
    // the rig answers again after the reset: a run of 1 s completes
    let r = send(&s, "root", "run", r#"{"schema":1,"action":"start","duration_s":1}"#);
    assert_eq!(r["ok"], true, "{r}");
    let m = closed_manifest(&s, r["data"]["run_id"].as_str().unwrap(), Duration::from_secs(10));
    assert_eq!(m["status"], "completed", "a run after the reset trips on the last turn's stalled backend: {m}");
    assert_eq!(lease(&s, "root", "release")["ok"], true);
    // the wrong flags are refused before anything is sent
    let (code, _, err) = fl(&["lease", "twin", "acquire", "--wait"], "bob");
    assert_eq!(code, Some(4), "{err}");
    assert!(err.contains("error[lease.wait_needs_queue]"), "{err}");

    // a wait with --max-wait gives up with its code while someone holds the rig, and leaves nothing held
    assert_eq!(send(&s, "ada", "gains", r#"{"schema":1,"kp":-0.5}"#)["ok"], true);
    let ada_on = Arc::new(AtomicBool::new(true));
    let ada = keep_in_touch(&s, "ada", ada_on.clone());
    let cyd = cli(&["lease", "twin", "queue", "--wait", "--every", "0.3", "--max-wait", "1"], &server, "cyd", logs.path());
    let (code, lines, err) = finish(cyd, "cyd", logs.path());
    assert_eq!(code, Some(4), "{lines:?} {err}");
    assert!(err.contains("error[lease.wait_timed_out]: twin: still in line after ") && err.contains(" s (--max-wait); left the line"), "{err}");
    assert!(lines.len() == 1 && lines[0].starts_with("twin: number 1 in line (1 waiting), expected wait "), "{lines:?} {err}");
    let st = status(&s);
    assert_eq!((st["lease"]["holder"].as_str(), queue_names(&st).len()), (Some("ada"), 0), "cyd gave up and left the line: {st}");
    ada_on.store(false, Ordering::Relaxed);
    ada.join().unwrap();
}
