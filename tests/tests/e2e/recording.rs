//! Recordings the robotics tools open (issue 15): a real server run's
//! `run.mcap`, read by an independent reader (the `mcap` package from PyPI,
//! `tests/python/check_mcap.py`), equals its `samples.csv` sample for sample,
//! with messages that validate against their schemas; and R4 for the MCAP: a
//! server SIGKILLed 4 s into a run leaves an MCAP that opens and holds every
//! sample up to at most 1 s before the kill.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use fingerlab_proto::run_csv::{Row, Table};
use fingerlab_proto::run_mcap;
use fingerlab_tests::{ServerProc, Stalled, check_stalled, closed_manifest, collect, query, rerun_once_if_stalled, session, wait_for};
use serde_json::Value;

fn check_mcap(run_dir: &Path, mode: &str) -> Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/check_mcap.py");
    let out = Command::new("python3").arg(script).arg(run_dir).arg(mode).output().expect("python3");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "check_mcap.py {mode} failed: {stderr}{}", String::from_utf8_lossy(&out.stdout));
    print!("{stderr}");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("check_mcap.py printed no JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)))
}

fn csv_rows(run_dir: &Path) -> Vec<Row> {
    Row::all(&Table::parse(&std::fs::read_to_string(run_dir.join("samples.csv")).unwrap()).unwrap()).unwrap()
}

#[test]
fn a_server_run_s_mcap_reads_in_python_equal_to_its_csv_with_valid_schemas() {
    rerun_once_if_stalled("a 500 Hz run's MCAP", mcap_of_a_run);
}

/// A 3 s run at 500 Hz, its MCAP read in Python and in Rust; `Err(Stalled)`
/// when the machine stalled the loop into the deadline watchdog (the run
/// then ends `tripped`, which is not what this test is about).
fn mcap_of_a_run() -> Result<(), Stalled> {
    let server = ServerProc::start(500.0, "");
    let s = session(&server.endpoint());
    let (events, _ev) = collect(&s, "fingerlab/twin/events");
    // a gains change during the run: an event the MCAP carries at its run time
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","label":"mcap","duration_s":3}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    let run_id = r["data"]["run_id"].as_str().unwrap().to_string();
    assert!(wait_for(Duration::from_secs(10), || events.lock().unwrap().iter().any(|e| e["kind"] == "run_start")));
    let r = query(&s, "fingerlab/twin/cmd/gains", Some(br#"{"schema":1,"kp":-0.4}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    let m = closed_manifest(&s, &run_id, Duration::from_secs(30));
    if m["status"] != "completed" {
        check_stalled(&events)?;
    }
    assert_eq!(m["status"], "completed", "{m}");
    let dir = server.data_dir.join("runs").join(&run_id);
    let found = check_mcap(&dir, "complete");
    println!("python mcap reader: {found}");
    assert_eq!(found["samples"], m["samples"], "{found}");
    assert_eq!(found["samples"], 1500);
    assert_eq!(
        found["topics"],
        serde_json::json!(["/fingerlab/twin/angle", "/fingerlab/twin/events", "/fingerlab/twin/log", "/fingerlab/twin/pressure", "/fingerlab/twin/state"])
    );
    assert!(found["events"].as_u64().unwrap() >= 3, "run_start, gains_changed and run_stop: {found}");
    // and the Rust reader agrees, events with their time in the run
    let run = run_mcap::read(&std::fs::read(dir.join(run_mcap::FILE_NAME)).unwrap()).unwrap();
    assert!(run.complete);
    assert_eq!(run.rows, csv_rows(&dir));
    let stop = run.events.iter().find(|e| e.event.kind == "run_stop").expect("run_stop in the MCAP");
    assert!((stop.run_t_s - 3.0).abs() < 0.1, "run_stop at run time {}", stop.run_t_s);
    let gains = run.events.iter().find(|e| e.event.kind == "gains_changed").expect("gains_changed in the MCAP");
    assert!(gains.run_t_s > 0.0 && gains.run_t_s < 3.0, "gains_changed at run time {}", gains.run_t_s);
    // the MCAP is served like the run's other files
    let r = fingerlab_tests::http::Http::new(&server.http_url()).get(&format!("/api/v1/runs/{run_id}/files/run.mcap"), None);
    assert_eq!(r.header("content-type"), Some("application/octet-stream"));
    Ok(())
}

#[test]
fn r4_a_server_sigkilled_4_s_into_a_run_leaves_an_mcap_with_every_sample_up_to_1_s_before() {
    // 250 Hz: a loop stalled for 3 periods trips (and closes the run before the kill); on a
    // loaded 2-core machine running tests side by side 12 ms is a margin 3 ms is not
    let rate = 250.0;
    let server = ServerProc::start(rate, "");
    let s = session(&server.endpoint());
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":60}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    let started = Instant::now();
    let run_id = r["data"]["run_id"].as_str().unwrap().to_string();
    std::thread::sleep(Duration::from_secs(4).saturating_sub(started.elapsed()));
    server.signal("KILL");
    let in_run = started.elapsed().as_secs_f64();
    drop(s);
    let dir = server.data_dir.join("runs").join(&run_id);
    let bytes = std::fs::read(dir.join(run_mcap::FILE_NAME)).unwrap();
    let run = run_mcap::read(&bytes).unwrap();
    assert!(!run.complete, "the run was closed before the kill: {:?}", run.manifest.map(|m| (m.status, m.stop_code, m.samples)));
    let last = run.rows.last().map_or(0.0, |r| r.t_s);
    println!(
        "killed {in_run:.3} s after the run was started: the MCAP ({} bytes) holds {} samples, the last at {last:.3} s ({:.3} s before the kill); the CSV {}",
        bytes.len(),
        run.rows.len(),
        in_run - last,
        csv_rows(&dir).len()
    );
    // the bound: the run began at most `in_run` s before the kill, so a last sample at
    // `last` s into the run is at most in_run - last s before it
    assert!(in_run - last <= 1.0, "the MCAP's last sample is {:.3} s before the kill", in_run - last);
    let csv = csv_rows(&dir);
    assert_eq!(run.rows[..], csv[..run.rows.len().min(csv.len())], "the MCAP's samples are the CSV's");
    assert!(run.manifest.is_some_and(|m| m.run_id == run_id), "the manifest written at the start is in the file");
    // an independent reader streams it up to the cut
    let found = check_mcap(&dir, "cut");
    assert_eq!(found["samples"].as_u64(), Some(run.rows.len() as u64), "{found}");
}
