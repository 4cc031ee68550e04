//! Safety that trips for faults, not for a busy machine (issue 25, item 3;
//! docs/ARCHITECTURE.md, Safety): a start without a camera does not trip and
//! is named `camera.not_started` after `camera.start_timeout_s`; an idle
//! rig whose camera goes away is degraded, with no trip and no snapshot; a
//! camera stopped (SIGSTOP) during a run still trips within 3 periods with
//! the command at 0 kPa; the deadline watchdog counts time, so a 1 kHz run
//! on a shared VM completes; `status` says which scheduling the loop got.

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use fingerlab_tests::camera::{prefix, stopped_camera_trips, trips};
use fingerlab_tests::{ServerProc, binary, closed_manifest, collect, query, session, status, wait_for};

/// A camera process on `prefix` (killed when dropped), whose pid the test signals.
struct CameraProc(Child);

impl CameraProc {
    fn start(prefix: &str) -> Self {
        let child = Command::new(binary("fingerlab-server"))
            .args(["camera", "--prefix", prefix])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start the camera process");
        Self(child)
    }

    fn kill(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Drop for CameraProc {
    fn drop(&mut self) {
        let _ = Command::new("kill").args(["-CONT", &self.0.id().to_string()]).status();
        self.kill();
    }
}

fn snapshots(s: &zenoh::Session) -> usize {
    query(s, "fingerlab/twin/snapshots", None, None)["data"].as_array().map_or(0, Vec::len)
}

#[test]
fn a_start_without_a_camera_and_an_idle_hiccup_degrade_and_a_stopped_camera_mid_run_trips() {
    let p = prefix("faults");
    let server = ServerProc::start(10.0, &format!("measurement = \"camera\"\n[camera]\nspawn = false\nstart_timeout_s = 2.0\nprefix = \"{p}\"\n"));
    let s = session(&server.endpoint());
    let (events, _ev) = collect(&s, "fingerlab/twin/events");
    let (pressure, _pr) = collect(&s, "fingerlab/twin/pressure");

    // no camera: no trip (the watchdog is not armed), and after 2 s it is named
    assert!(
        wait_for(Duration::from_secs(10), || status(&s)["safety"]["code"] == "camera.not_started"),
        "never reported as not started: {}",
        status(&s)["safety"]
    );
    let st = status(&s);
    assert_eq!((st["safety"]["state"].as_str(), st["safety"]["trips"].as_u64()), (Some("degraded"), Some(0)), "{}", st["safety"]);
    assert!(st["safety"]["reason"].as_str().unwrap().contains("camera.start_timeout_s"), "{}", st["safety"]);
    assert!(events.lock().unwrap().iter().any(|e| e["code"] == "camera.not_started"), "no camera.not_started event");
    assert!(trips(&events).is_empty(), "a start without a camera tripped: {:?}", trips(&events));
    assert_eq!(snapshots(&s), 0);

    // the camera comes: ok, no trip
    let mut camera = CameraProc::start(&p);
    assert!(wait_for(Duration::from_secs(15), || status(&s)["camera"]["calibrated"] == true), "{}", status(&s));
    assert!(wait_for(Duration::from_secs(5), || status(&s)["safety"]["state"] == "ok"), "{}", status(&s)["safety"]);

    // idle, the camera goes away: degraded, not tripped, no snapshot
    camera.kill();
    assert!(wait_for(Duration::from_secs(5), || status(&s)["safety"]["state"] == "degraded"), "an idle camera loss is not shown: {}", status(&s)["safety"]);
    let st = status(&s);
    assert_eq!((st["safety"]["code"].as_str(), st["safety"]["trips"].as_u64()), (Some("safety.camera_stale"), Some(0)), "{}", st["safety"]);
    assert!(events.lock().unwrap().iter().any(|e| e["kind"] == "safety_degraded" && e["code"] == "safety.camera_stale"));
    std::thread::sleep(Duration::from_millis(500));
    assert!(trips(&events).is_empty(), "an idle camera loss tripped: {:?}", trips(&events));
    assert_eq!(snapshots(&s), 0, "an idle camera loss wrote a trip snapshot");

    // back: ok again
    let camera = CameraProc::start(&p);
    assert!(wait_for(Duration::from_secs(15), || status(&s)["safety"]["state"] == "ok"), "{}", status(&s)["safety"]);
    assert!(events.lock().unwrap().iter().any(|e| e["kind"] == "safety_recovered"));

    // during a run a stopped camera trips within 3 periods, the command 0 kPa from the trip on
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":60}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    let run_id = r["data"]["run_id"].as_str().unwrap().to_string();
    assert!(wait_for(Duration::from_secs(10), || events.lock().unwrap().iter().any(|e| e["kind"] == "run_start")));
    let start_seq = events.lock().unwrap().iter().find(|e| e["kind"] == "run_start").and_then(|e| e["seq"].as_u64()).unwrap();
    assert!(wait_for(Duration::from_secs(20), || {
        pressure.lock().unwrap().iter().filter(|m| m["seq"].as_u64() >= Some(start_seq) && m["command_kpa"].as_f64().is_some_and(|u| u > 1.0)).count() >= 10
    }));
    stopped_camera_trips(&s, &run_id, camera.0.id(), &events, &pressure);
    let st = status(&s);
    assert_eq!((st["safety"]["state"].as_str(), st["safety"]["trips"].as_u64()), (Some("tripped"), Some(1)), "{}", st["safety"]);
    assert!(wait_for(Duration::from_secs(10), || snapshots(&s) == 1), "the trip during the run wrote no snapshot");
}

#[test]
fn a_1_khz_twin_run_completes_and_status_names_the_scheduling() {
    // before: 3 missed periods in a row (3 ms) tripped safety.deadline_missed within a second here
    let server = ServerProc::start(1000.0, "");
    let s = session(&server.endpoint());
    let st = status(&s);
    let sched = &st["scheduling"];
    assert_eq!(sched["configured"], "auto", "{st}");
    assert_eq!(sched["realtime"].as_bool(), Some(sched["priority"].is_i64()), "{sched}");
    assert!(server.scheduling().contains("SCHED_FIFO") || server.scheduling().contains("default scheduler"), "{:?}", server.banner);
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":10}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    let m = closed_manifest(&s, r["data"]["run_id"].as_str().unwrap(), Duration::from_secs(40));
    let st = status(&s);
    println!(
        "1 kHz, {}: {} deadline misses, lateness p99 {} us, max {} us",
        sched["message"], st["timing"]["deadline_misses"], st["timing"]["lateness_p99_us"], st["timing"]["lateness_max_us"]
    );
    assert_eq!((m["status"].as_str(), m["samples"].as_u64()), (Some("completed"), Some(10_000)), "{m}\n{}", st["timing"]);
}
