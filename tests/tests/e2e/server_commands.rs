//! Commands on the real server: the hostile corpus, tokens and roles, the
//! control lease, emergency stop and the watchdogs.

use std::time::Duration;

use fingerlab_tests::corpus::hostile;
use fingerlab_tests::{Collected, ServerProc, Stalled, check_stalled, collect, query, rerun_once_if_stalled, session, settable, status, wait_for};
use serde_json::Value;
use zenoh::Wait;

fn cmd(s: &zenoh::Session, name: &str, payload: &[u8], attachment: Option<&str>) -> Value {
    query(s, &format!("fingerlab/twin/cmd/{name}"), Some(payload), attachment)
}

/// A write signed with `token` (a command proof: the token is never sent).
fn signed(s: &zenoh::Session, name: &str, payload: &[u8], token: &str, client: &str) -> Value {
    let key = format!("fingerlab/twin/cmd/{name}");
    query(s, &key, Some(payload), Some(&fingerlab_tests::proof(token, client, &key, payload)))
}

#[test]
fn every_hostile_input_is_refused_with_its_code_and_changes_nothing() {
    let server = ServerProc::start(20.0, "");
    let s = session(&server.endpoint());
    let (events, _sub) = collect(&s, "fingerlab/twin/events");
    let before = settable(&status(&s));
    let corpus = hostile();
    assert!(corpus.len() >= 50, "{} inputs", corpus.len());
    for (name, payload, code) in &corpus {
        let r = cmd(&s, name, payload, None);
        assert_eq!(r["ok"], false, "cmd/{name} {:?} was accepted", String::from_utf8_lossy(&payload[..payload.len().min(60)]));
        assert_eq!(r["code"], *code, "cmd/{name}: {r}");
        assert!(r["message"].as_str().is_some_and(|m| m.len() > 10), "a sentence: {r}");
        assert_eq!(settable(&status(&s)), before, "cmd/{name} {code} changed the state");
    }
    // rejections are published as events
    assert!(wait_for(Duration::from_secs(5), || events.lock().unwrap().iter().filter(|e| e["kind"] == "rejected").count() >= corpus.len()));
    // and a good command still works
    let r = cmd(&s, "gains", br#"{"schema":1,"kp":-0.5}"#, None);
    assert_eq!(r["ok"], true, "{r}");
    assert_eq!(status(&s)["gains"]["kp"], -0.5);
}

fn hash(token: &str) -> String {
    let out = std::process::Command::new(fingerlab_tests::binary("fingerlab-server")).args(["hash-token", token]).output().unwrap();
    String::from_utf8(out.stdout).unwrap().trim().to_string()
}

#[test]
fn writes_need_an_operator_token_and_the_lease() {
    let tokens = format!(
        "[[tokens]]\nname = \"ada\"\nrole = \"operator\"\nsha256 = \"{}\"\n[[tokens]]\nname = \"bob\"\nrole = \"operator\"\nsha256 = \"{}\"\n\
         [[tokens]]\nname = \"vic\"\nrole = \"viewer\"\nsha256 = \"{}\"\n[[tokens]]\nname = \"root\"\nrole = \"admin\"\nsha256 = \"{}\"\n",
        hash("ada-token"),
        hash("bob-token"),
        hash("vic-token"),
        hash("root-token")
    );
    let server = ServerProc::start(20.0, &tokens);
    assert!(server.banner.iter().any(|l| l.contains("4 access token(s)")), "{:?}", server.banner);
    let s = session(&server.endpoint());
    let before = settable(&status(&s));
    let gains = br#"{"schema":1,"kp":-0.5}"#;
    for (token, code) in [(None, "auth.missing_token"), (Some("wrong"), "auth.bad_token"), (Some("vic-token"), "auth.forbidden")] {
        for name in ["gains", "method", "reference", "run", "estop", "lease"] {
            let payload: &[u8] = match name {
                "method" => br#"{"schema":1,"method":"rcf"}"#,
                "reference" => b"t_s,angle_rad\n0,0.1\n",
                "run" => br#"{"schema":1,"action":"start"}"#,
                "lease" => br#"{"schema":1,"action":"acquire"}"#,
                "estop" => b"",
                _ => gains,
            };
            let r = match token {
                Some(t) => signed(&s, name, payload, t, "tester"),
                None => cmd(&s, name, payload, None),
            };
            assert_eq!(r["code"], code, "cmd/{name} with {token:?}: {r}");
        }
        assert_eq!(settable(&status(&s)), before);
    }
    // ada writes and so holds the lease; bob is refused, except for an emergency stop
    let ada = |name: &str, payload: &[u8]| signed(&s, name, payload, "ada-token", "ada-laptop");
    assert_eq!(ada("gains", gains)["ok"], true);
    // the token names the holder; the client name says through what
    assert_eq!(status(&s)["lease"]["holder"], "ada");
    assert_eq!(status(&s)["lease"]["description"], "ada (ada-laptop) via zenoh");
    let r = signed(&s, "method", br#"{"schema":1,"method":"rcf"}"#, "bob-token", "bob");
    assert_eq!(r["code"], "lease.held", "{r}");
    assert!(r["message"].as_str().unwrap().contains("ada (ada-laptop) via zenoh"), "{r}");
    assert_eq!(signed(&s, "lease", br#"{"schema":1,"action":"take"}"#, "bob-token", "bob")["code"], "auth.forbidden");
    assert_eq!(signed(&s, "estop", b"", "bob-token", "bob")["ok"], true, "estop is always honoured");
    assert_eq!(status(&s)["lease"]["holder"], "ada", "estop does not take the lease");
    // an admin takes over
    assert_eq!(signed(&s, "lease", br#"{"schema":1,"action":"take"}"#, "root-token", "root")["ok"], true);
    assert_eq!(status(&s)["lease"]["holder"], "root");
    assert_eq!(ada("gains", gains)["code"], "lease.held");
    assert_eq!(signed(&s, "lease", br#"{"schema":1,"action":"release"}"#, "root-token", "root")["ok"], true);
    assert_eq!(ada("gains", gains)["ok"], true);
    // R5: no token text in anything the server printed
    drop(s);
    let mut printed = server.banner.join("\n") + &server.log();
    while let Ok(line) = server.stdout.try_recv() {
        printed.push_str(&line);
    }
    assert!(!printed.is_empty());
    for t in ["ada-token", "bob-token", "vic-token", "root-token", "wrong"] {
        assert!(!printed.contains(t), "token {t} appears in the server's output");
    }
}

#[test]
fn lease_expires_when_its_holder_goes_silent() {
    let server = ServerProc::start(20.0, "[lease]\ntimeout_s = 1.0\n");
    let s = session(&server.endpoint());
    let a = r#"{"client":"alice"}"#;
    let b = r#"{"client":"bruno"}"#;
    assert_eq!(cmd(&s, "lease", br#"{"schema":1,"action":"acquire"}"#, Some(a))["ok"], true);
    assert_eq!(cmd(&s, "method", br#"{"schema":1,"method":"rcf"}"#, Some(b))["code"], "lease.held");
    assert!(wait_for(Duration::from_secs(10), || status(&s)["lease"].is_null()), "expired lease still shown: {}", status(&s)["lease"]);
    assert_eq!(cmd(&s, "method", br#"{"schema":1,"method":"rcf"}"#, Some(b))["ok"], true);
    assert_eq!(status(&s)["lease"]["holder"], "bruno");
}

/// Collects `pressure` and `events` messages.
struct Watch {
    pressure: Collected,
    events: Collected,
    _subs: [zenoh::pubsub::Subscriber<()>; 2],
}

fn watch(s: &zenoh::Session) -> Watch {
    let (pressure, a) = collect(s, "fingerlab/twin/pressure");
    let (events, b) = collect(s, "fingerlab/twin/events");
    Watch { pressure, events, _subs: [a, b] }
}

fn event(w: &Watch, kind: &str, code: Option<&str>) -> Option<Value> {
    w.events.lock().unwrap().iter().find(|e| e["kind"] == kind && code.is_none_or(|c| e["code"] == c)).cloned()
}

fn start_long_run(s: &zenoh::Session) {
    let r = cmd(s, "run", br#"{"schema":1,"action":"start","duration_s":60}"#, None);
    assert_eq!(r["ok"], true, "{r}");
}

#[test]
fn emergency_stop_zeroes_the_next_command() {
    rerun_once_if_stalled("emergency stop", emergency_stop);
}

fn emergency_stop() -> Result<(), Stalled> {
    let server = ServerProc::start(20.0, "");
    let s = session(&server.endpoint());
    let w = watch(&s);
    start_long_run(&s);
    // wait until the finger is pressurised
    assert!(wait_for(Duration::from_secs(10), || w.pressure.lock().unwrap().last().is_some_and(|p| p["command_kpa"].as_f64().unwrap() > 1.0)));
    assert_eq!(cmd(&s, "estop", b"", None)["ok"], true);
    let tripped = wait_for(Duration::from_secs(5), || event(&w, "safety_trip", None).is_some());
    check_stalled(&w.events)?;
    assert!(tripped, "no trip");
    let trip_seq = event(&w, "safety_trip", Some("safety.estop")).expect("an estop trip")["seq"].as_u64().unwrap();
    // the server's own record: the loop step the handler saw when it queued the estop
    let taken = event(&w, "estop", Some("safety.estop")).expect("the estop event")["seq"].as_u64().unwrap();
    println!("estop queued at step {taken}, safe state at step {trip_seq}");
    // honoured within one sample period of its arrival: the loop took it at its next step
    assert!((taken..=taken + 1).contains(&trip_seq), "estop queued at step {taken}, taken at step {trip_seq}");
    assert!(wait_for(Duration::from_secs(5), || w.pressure.lock().unwrap().iter().any(|p| p["seq"].as_u64().unwrap() > trip_seq + 2)));
    let p = w.pressure.lock().unwrap();
    let at_trip = p.iter().find(|m| m["seq"] == trip_seq).expect("the trip step was published");
    assert_eq!(at_trip["command_kpa"], 0.0, "the command of the step that took the estop is 0 kPa");
    let before = p.iter().find(|m| m["seq"].as_u64() == Some(trip_seq - 1)).expect("the step before the trip was published");
    assert!(before["command_kpa"].as_f64().unwrap() > 0.0, "the finger was pressurised until the estop: {before}");
    assert!(p.iter().filter(|m| m["seq"].as_u64().unwrap() >= trip_seq).all(|m| m["command_kpa"] == 0.0));
    drop(p);
    let st = status(&s);
    assert_eq!(st["safety"]["state"], "tripped");
    assert_eq!(st["safety"]["code"], "safety.estop");
    assert_eq!(st["run"]["active"], false);
    assert!(wait_for(Duration::from_secs(5), || event(&w, "run_stop", Some("safety.estop")).is_some()));
    // a new run clears the safe state
    start_long_run(&s);
    assert_eq!(status(&s)["safety"]["state"], "ok");
    Ok(())
}

/// Waits until `n` samples after step `after` have been published.
fn steps_after(w: &Watch, after: u64, n: usize) -> bool {
    wait_for(Duration::from_secs(10), || w.pressure.lock().unwrap().iter().filter(|m| m["seq"].as_u64().is_some_and(|q| q > after)).count() >= n)
}

#[test]
fn watchdogs_trip_within_three_periods_and_the_server_serves_on() {
    rerun_once_if_stalled("watchdogs", watchdogs);
}

fn watchdogs() -> Result<(), Stalled> {
    let server = ServerProc::start(20.0, "");
    let s = session(&server.endpoint());
    let w = watch(&s);
    // backend goes silent
    start_long_run(&s);
    assert!(wait_for(Duration::from_secs(10), || event(&w, "run_start", None).is_some()));
    let started = event(&w, "run_start", None).unwrap()["seq"].as_u64().unwrap();
    assert!(steps_after(&w, started, 5), "the run does not go on");
    let r = cmd(&s, "fault", br#"{"schema":1,"fault":"stall_backend"}"#, None);
    assert_eq!(r["ok"], true, "{r}");
    let tripped = wait_for(Duration::from_secs(5), || event(&w, "safety_trip", None).is_some());
    check_stalled(&w.events)?;
    assert!(tripped, "no trip");
    let injected = event(&w, "fault_injected", None).unwrap()["seq"].as_u64().unwrap();
    let tripped = event(&w, "safety_trip", Some("safety.backend_silent")).expect("a backend_silent trip")["seq"].as_u64().unwrap();
    println!("stall queued at step {injected}, backend_silent at step {tripped}");
    // taken at step `injected` or the next, then 3 silent periods
    assert!(tripped - injected <= 3, "fault queued at step {injected}, trip at step {tripped}");
    assert!(wait_for(Duration::from_secs(5), || status(&s)["run"]["active"] == false));
    assert!(steps_after(&w, tripped, 3), "no samples after the trip");
    assert!(w.pressure.lock().unwrap().iter().filter(|m| m["seq"].as_u64().unwrap() >= tripped).all(|m| m["command_kpa"] == 0.0));
    // the backend comes back: a new run starts without restarting the server
    assert_eq!(cmd(&s, "fault", br#"{"schema":1,"fault":"resume_backend"}"#, None)["ok"], true);
    w.events.lock().unwrap().clear();
    start_long_run(&s);
    assert!(wait_for(Duration::from_secs(10), || event(&w, "run_start", None).is_some()));
    let started = event(&w, "run_start", None).unwrap()["seq"].as_u64().unwrap();
    assert!(steps_after(&w, started, 5), "the new run does not go on");
    check_stalled(&w.events)?;
    assert_eq!(status(&s)["run"]["active"], true);
    // the loop overruns its deadlines
    assert_eq!(cmd(&s, "fault", br#"{"schema":1,"fault":"overrun","samples":6}"#, None)["ok"], true);
    assert!(wait_for(Duration::from_secs(5), || event(&w, "safety_trip", Some("safety.deadline_missed")).is_some()));
    let st = status(&s);
    assert_eq!(st["run"]["active"], false);
    assert!(st["timing"]["deadline_misses"].as_u64().unwrap() >= 3);
    Ok(())
}

#[test]
fn method_switch_and_gain_change_mid_run_are_events() {
    let server = ServerProc::start(20.0, "");
    let s = session(&server.endpoint());
    let w = watch(&s);
    start_long_run(&s);
    assert!(wait_for(Duration::from_secs(10), || event(&w, "run_start", None).is_some()), "no run_start");
    let started = event(&w, "run_start", None).unwrap()["seq"].as_u64().unwrap();
    assert_eq!(cmd(&s, "method", br#"{"schema":1,"method":"c-rcf"}"#, None)["ok"], true);
    assert!(wait_for(Duration::from_secs(5), || event(&w, "method_switch", None).is_some()));
    assert_eq!(status(&s)["method"], "c-rcf");
    // a gains change mid-run: its event, at a step of the run, and the gains in force
    let r = cmd(&s, "gains", br#"{"schema":1,"kp":-0.3,"lambda":2.5}"#, None);
    assert_eq!(r["ok"], true, "{r}");
    assert!(wait_for(Duration::from_secs(5), || event(&w, "gains_changed", None).is_some()), "no gains_changed event");
    let changed = event(&w, "gains_changed", None).unwrap();
    assert!(changed["seq"].as_u64().is_some_and(|q| q >= started), "gains_changed outside the run: {changed}");
    assert!(changed["message"].as_str().is_some_and(|m| m.starts_with("gains set by")), "{changed}");
    let g = status(&s)["gains"].clone();
    assert_eq!((g["kp"].as_f64(), g["lambda"].as_f64()), (Some(-0.3), Some(2.5)), "{g}");
    assert_eq!(status(&s)["run"]["active"], true, "the run went on through both changes");
    assert_eq!(cmd(&s, "run", br#"{"schema":1,"action":"stop"}"#, None)["ok"], true);
    assert!(wait_for(Duration::from_secs(5), || event(&w, "run_stop", Some("run.stopped")).is_some()));
    // liveliness: the rig is discoverable
    let replies = s.liveliness().get("fingerlab/*/alive").timeout(Duration::from_secs(5)).wait().unwrap();
    let reply = replies.recv_timeout(Duration::from_secs(5)).unwrap().expect("a live rig");
    assert_eq!(reply.result().unwrap().key_expr().as_str(), "fingerlab/twin/alive");
}
