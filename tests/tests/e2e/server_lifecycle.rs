//! Shutdown and crash: SIGTERM vents and closes the recording; SIGKILL loses
//! at most a second of samples and the restarted server is healthy.

use std::time::Duration;

use fingerlab_tests::{ServerProc, collect, free_port, query, session, status, wait_for};
use serde_json::Value;

fn manifest_of(data: &std::path::Path) -> (std::path::PathBuf, Value) {
    let dir = std::fs::read_dir(data.join("runs")).unwrap().flatten().next().expect("a run folder").path();
    let m: Value = serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    (dir, m)
}

#[test]
fn sigterm_vents_and_closes_the_recording() {
    let mut server = ServerProc::start(50.0, "");
    let s = session(&server.endpoint());
    let (pressure, _sub) = collect(&s, "fingerlab/twin/pressure");
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":60}"#), None);
    assert_eq!(r["ok"], true);
    assert!(wait_for(Duration::from_secs(10), || pressure.lock().unwrap().last().is_some_and(|p| p["command_kpa"].as_f64().unwrap() > 1.0)));
    std::thread::sleep(Duration::from_millis(500));
    server.signal("TERM");
    let exit = server.wait_exit(Duration::from_secs(10)).expect("server exits on SIGTERM");
    assert!(exit.success(), "{exit:?}");
    // the last command it published is 0 kPa (vented)
    let last = pressure.lock().unwrap().last().cloned().unwrap();
    assert_eq!(last["command_kpa"], 0.0, "{last}");
    let (dir, m) = manifest_of(&server.data_dir);
    assert_eq!(m["status"], "shutdown", "{m}");
    assert_eq!(m["stop_code"], "run.shutdown");
    let csv = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    assert!(csv.ends_with('\n'));
    assert_eq!(csv.lines().count() as u64 - 1, m["samples"].as_u64().unwrap());
    assert!(m["samples"].as_u64().unwrap() > 10);
}

#[test]
fn sigkill_loses_at_most_a_second_and_the_restart_is_healthy() {
    let rate = 50.0;
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let port = free_port();
    let mut server = ServerProc::start_in(&data, tmp.path(), rate, "", port);
    let s = session(&server.endpoint());
    let (angles, sub) = collect(&s, "fingerlab/twin/angle");
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":60}"#), None);
    assert_eq!(r["ok"], true);
    // 2.5 s of the run published (its recorder flushed at least twice), then the kill
    let run_samples = || angles.lock().unwrap().iter().filter(|a| a["run"] == 1).count();
    assert!(wait_for(Duration::from_secs(20), || run_samples() as f64 >= 2.5 * rate), "{} samples of the run", run_samples());
    let published_before_kill = run_samples();
    server.signal("KILL");
    server.wait_exit(Duration::from_secs(5)).expect("killed");
    drop(sub);
    drop(s);
    let (dir, m) = manifest_of(&data);
    assert_eq!(m["status"], "running", "a killed server could not close its manifest");
    let csv = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    let complete = csv.lines().count() - 1 - usize::from(!csv.ends_with('\n'));
    println!("{published_before_kill} samples published before the kill, {complete} on disk");
    assert!(complete + rate as usize >= published_before_kill, "{complete} on disk, {published_before_kill} published: lost more than 1 s");
    // every line on disk is a whole sample, in order
    for (k, line) in csv.lines().skip(1).take(complete).enumerate() {
        assert_eq!(line.split(',').nth(11).unwrap(), k.to_string());
    }
    // restart on the same data: healthy, and the cut run is marked interrupted
    let server = ServerProc::start_in(&data, tmp.path(), rate, "", free_port());
    assert!(server.banner.iter().any(|l| l.contains("interrupted")), "{:?}", server.banner);
    let s = session(&server.endpoint());
    let st = status(&s);
    assert_eq!(st["safety"]["state"], "ok");
    let run_id = m["run_id"].as_str().unwrap();
    let r = query(&s, &format!("fingerlab/twin/runs/{run_id}"), None, None);
    assert_eq!(r["data"]["status"], "interrupted");
    assert_eq!(r["data"]["samples"].as_u64().unwrap() as usize, complete);
    let r = query(&s, &format!("fingerlab/twin/runs/{run_id}/samples"), None, None);
    assert_eq!(r["_text"].as_str().unwrap().lines().count(), complete + 1);
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":1}"#), None);
    assert_eq!(r["ok"], true, "the restarted server runs");
}
