//! The main job on a busy machine (issue 25, "Shown by"): the default
//! configuration (the twin with the camera process at 30 Hz, `[realtime]
//! priority = "auto"`) with six busy loops beside it, three times the
//! standard machine's two cores, as a compile or an analysis script beside
//! a lab PC's rig would be.
//!
//! It completes one default run (the 60 s staircase) and one 20 s run (the
//! same reference cut to its first 20 s: the shortest form that still holds
//! its first steps; two full runs would add a minute to the test command)
//! with no trip; and in the same server a camera SIGSTOP'd mid-run still
//! trips within 3 periods with the command at 0 kPa. Before issue 25 the
//! default completed 0 of 2 and 1 of 2 60 s runs under this load, every
//! failure `safety.camera_stale`.

use std::time::Duration;

use fingerlab_tests::camera::{prefix, stopped_camera_trips, trips};
use fingerlab_tests::load::BusyLoops;
use fingerlab_tests::{ServerProc, closed_manifest, collect, query, session, status, wait_for};
use serde_json::Value;

const BUSY_LOOPS: usize = 6;

/// Starts a run (`extra` is added to the start command) and returns its
/// closed manifest.
fn run(s: &zenoh::Session, extra: &str, timeout: Duration) -> Value {
    let body = format!(r#"{{"schema":1,"action":"start"{extra}}}"#);
    let r = query(s, "fingerlab/twin/cmd/run", Some(body.as_bytes()), None);
    assert_eq!(r["ok"], true, "{r}");
    closed_manifest(s, r["data"]["run_id"].as_str().unwrap(), timeout)
}

#[test]
fn the_main_job_under_six_busy_loops_completes_its_runs_and_a_stopped_camera_trips() {
    // the load first: the first start after a build, with a compile running, tripped too
    let mut busy = BusyLoops::start(BUSY_LOOPS);
    let p = prefix("busy");
    let server = ServerProc::start(30.0, &format!("measurement = \"camera\"\n[camera]\nprefix = \"{p}\"\n"));
    let s = session(&server.endpoint());
    let (events, _ev) = collect(&s, "fingerlab/twin/events");
    let (pressure, _pr) = collect(&s, "fingerlab/twin/pressure");
    assert!(
        wait_for(Duration::from_secs(30), || {
            let st = status(&s);
            st["camera"]["calibrated"] == true && st["safety"]["state"] == "ok"
        }),
        "the camera did not come up under load: {}",
        status(&s)
    );
    println!("scheduling: {}", status(&s)["scheduling"]);

    let m = run(&s, "", Duration::from_secs(120));
    let st = status(&s);
    println!("60 s run under {BUSY_LOOPS} busy loops: {m}\ntiming {}\ncamera {}", st["timing"], st["camera"]);
    assert_eq!(m["status"], "completed", "the default run under load did not complete: {m}\n{}", st["safety"]);
    let m2 = run(&s, r#","duration_s":20"#, Duration::from_secs(60));
    assert_eq!((m2["status"].as_str(), m2["samples"].as_u64()), (Some("completed"), Some(600)), "{m2}\n{}", status(&s)["safety"]);
    assert!(trips(&events).is_empty(), "a run under load tripped: {:?}", trips(&events));
    assert_eq!(status(&s)["safety"]["trips"], 0);

    // the same server, a third run: the camera SIGSTOP'd mid-run trips within 3 periods, then 0 kPa
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":60}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    let run_id = r["data"]["run_id"].as_str().unwrap().to_string();
    let start_seq = {
        assert!(wait_for(Duration::from_secs(10), || events.lock().unwrap().iter().filter(|e| e["kind"] == "run_start").count() == 3));
        events.lock().unwrap().iter().filter(|e| e["kind"] == "run_start").nth(2).and_then(|e| e["seq"].as_u64()).unwrap()
    };
    assert!(wait_for(Duration::from_secs(20), || {
        pressure.lock().unwrap().iter().filter(|m| m["seq"].as_u64() >= Some(start_seq) && m["command_kpa"].as_f64().is_some_and(|u| u > 1.0)).count() >= 10
    }));
    let pid = status(&s)["camera"]["process_id"].as_u64().expect("the server reports its camera's pid");
    stopped_camera_trips(&s, &run_id, pid as u32, &events, &pressure);
    // the load was what it claims to the end
    assert_eq!(busy.running(), BUSY_LOOPS, "a busy loop ended early: the load was lighter than claimed");
}
