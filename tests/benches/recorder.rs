//! The recorder's cost (issue 15, docs/BENCHMARKS.md "Recording"):
//!
//! 1. per sample, CSV only against CSV + MCAP: the recorder (the server's own
//!    `Recorder`, in this process) drains a queue of `N` steps of a 1 kHz run
//!    into a fresh run folder; the time from its start to the run's closed
//!    files, divided by `N`, side by side, alternating, medians of the rounds;
//! 2. the loop with it, on the real server binary at 1 kHz: a run of
//!    `BENCH_SECONDS` (default 20) with `recorder.mcap = false` and one with
//!    the default (MCAP on), alternating, each row the server's own lateness
//!    histogram and miss counter, plus the files' sizes.
//!
//!     cargo bench -p fingerlab-tests --bench benches -- recorder
//!
//! Under `cargo test` (no `--bench` argument) it runs a small smoke version.

use std::path::Path;
use std::time::{Duration, Instant};

use fingerlab_control::sim::Sample;
use fingerlab_proto::RunManifest;
use fingerlab_server::recorder::{Recorder, RecorderMsg, RecorderOptions};
use fingerlab_server::telemetry::Telemetry;
use fingerlab_tests::{ServerProc, closed_manifest, query, session, status};
use serde_json::Value;

fn manifest(run_id: &str) -> RunManifest {
    serde_json::from_value(serde_json::json!({
        "schema": 1, "run_id": run_id, "run_number": 1, "rig": "twin", "label": null, "started_by": "bench",
        "method": "proposed", "gains": {"k": 1.0, "lambda": 1.0, "kp": 1.0, "kd": 0.0, "k_s": 1.0},
        "reference": {"points": 3, "duration_s": 60.0, "max_angle_rad": 1.5}, "dt_s": 0.001, "seed": 7,
        "backend": "twin", "twin": null, "version": "0", "started_at": "2026-12-18T10:00:00.000Z", "stopped_at": null,
        "status": "running", "stop_code": null, "samples": 0, "planned_samples": 0, "dropped_samples": 0, "columns": []
    }))
    .unwrap()
}

/// A step with every field a full-precision number, as a real run's are.
fn step(k: u64) -> Telemetry {
    let t = k as f64 * 1e-3;
    let x = (t * 0.7).sin() + 1.0 / 3.0;
    let sample = Sample {
        seq: k,
        t_s: t,
        reference_rad: x,
        angle_rad: x * 0.98,
        nominal_rad: x * 0.99,
        error_rad: x * 0.02,
        f_rad: x * 1e-3,
        r_a_rad: x * 1.01,
        command_pa: 1e5 * x,
        pressure_pa: 0.99e5 * x,
        true_angle_rad: x * 0.981,
        disturbance_rad: 0.01 * (t * 3.0).cos(),
    };
    Telemetry { seq: 1000 + k, t_s: 1.0 + t, run: Some(1), sample, has_pressure: true, has_truth: true }
}

/// Seconds per sample for `n` queued steps, and the files' sizes.
fn drain(dir: &Path, n: u64, mcap: bool) -> (f64, u64, u64) {
    let _ = std::fs::remove_dir_all(dir);
    let recorder = Recorder::new(dir, Duration::from_millis(500), RecorderOptions { mcap, ..Default::default() }).unwrap();
    let (tx, rx) = crossbeam_channel::bounded(n as usize + 1);
    let (ctl_tx, ctl_rx) = crossbeam_channel::bounded(8);
    ctl_tx.send(RecorderMsg::Start(Box::new(manifest("bench")), None)).unwrap();
    for k in 0..n {
        tx.send(step(k)).unwrap();
    }
    ctl_tx.send(RecorderMsg::Stop { run: 1, status: "completed", code: "run.completed", dropped: 0 }).unwrap();
    ctl_tx.send(RecorderMsg::Close).unwrap();
    let started = Instant::now();
    let t = std::thread::spawn(move || recorder.run(rx, ctl_rx));
    t.join().unwrap();
    let per = started.elapsed().as_secs_f64() / n as f64;
    drop(tx);
    let size = |f: &str| std::fs::metadata(dir.join("runs/bench").join(f)).map_or(0, |m| m.len());
    (per, size("samples.csv"), size("run.mcap"))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// One run of `seconds` at 1 kHz on a fresh server, with or without the
/// MCAP, on the default scheduler or with `realtime` = (priority, cpu).
fn loop_phase(seconds: f64, mcap: bool, realtime: Option<(i32, usize)>) -> Value {
    let rt = realtime.map(|(priority, cpu)| format!("[realtime]\npriority = {priority}\ncpu = {cpu}\n")).unwrap_or_default();
    let server = ServerProc::start(1000.0, &format!("{rt}[recorder]\nmcap = {mcap}\n"));
    let s = session(&server.endpoint());
    let before = status(&s)["timing"].clone();
    let r = query(&s, "fingerlab/twin/cmd/run", Some(format!(r#"{{"schema":1,"action":"start","duration_s":{seconds}}}"#).as_bytes()), None);
    assert_eq!(r["ok"], true, "{r}");
    let run_id = r["data"]["run_id"].as_str().unwrap().to_string();
    let m = closed_manifest(&s, &run_id, Duration::from_secs_f64(seconds + 30.0));
    let t = status(&s)["timing"].clone();
    let dir = server.data_dir.join("runs").join(&run_id);
    let size = |f: &str| std::fs::metadata(dir.join(f)).map_or(0, |m| m.len());
    serde_json::json!({
        "mcap": mcap, "status": m["status"], "stop_code": m["stop_code"], "samples": m["samples"], "dropped": m["dropped_samples"],
        "deadline_misses": t["deadline_misses"].as_u64().unwrap_or(0) - before["deadline_misses"].as_u64().unwrap_or(0),
        "lateness_p50_us": t["lateness_p50_us"], "lateness_p99_us": t["lateness_p99_us"], "lateness_max_us": t["lateness_max_us"],
        "csv_bytes": size("samples.csv"), "mcap_bytes": size("run.mcap"), "scheduling": server.scheduling(),
    })
}

pub fn main() {
    let bench = std::env::args().any(|a| a == "--bench");
    let (n, rounds, seconds) =
        if bench { (60_000, 7, std::env::var("BENCH_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(20.0)) } else { (2_000, 1, 1.0) };
    let tmp = tempfile::tempdir().unwrap();
    let (mut csv, mut both) = (vec![], vec![]);
    let mut sizes = (0, 0);
    for _ in 0..rounds {
        csv.push(drain(&tmp.path().join("csv"), n, false).0);
        let (per, c, m) = drain(&tmp.path().join("mcap"), n, true);
        both.push(per);
        sizes = (c, m);
    }
    let (c, b) = (median(csv), median(both));
    println!(
        "recorder per sample ({n} steps of a 1 kHz run, median of {rounds} rounds): CSV only {:.2} us, CSV + MCAP {:.2} us (ratio {:.2})",
        c * 1e6,
        b * 1e6,
        b / c
    );
    println!(
        "  at 1 kHz that is {:.2} % and {:.2} % of one core; files: samples.csv {} bytes, run.mcap {} bytes ({:.0} and {:.0} bytes per sample)",
        c * 1e3 * 100.0,
        b * 1e3 * 100.0,
        sizes.0,
        sizes.1,
        sizes.0 as f64 / n as f64,
        sizes.1 as f64 / n as f64
    );
    println!("| scheduling | recording | run | status | samples | dropped | deadline misses | lateness p50 | p99 | max | samples.csv | run.mcap |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    // real-time rows: the loop at priority 50 on CPU 1, where the server may raise it (root)
    let schedules: &[Option<(i32, usize)>] = if bench { &[None, Some((50, 1))] } else { &[None] };
    for &realtime in schedules {
        for round in 0..if bench { 2 } else { 1 } {
            for mcap in [false, true] {
                let p = loop_phase(seconds, mcap, realtime);
                let us = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
                // a trip (3 missed deadlines in a row on a busy machine) ends
                // the run early: reported as such, not hidden
                let status = match p["status"].as_str() {
                    Some("completed") => "completed".to_string(),
                    other => format!("{} ({})", other.unwrap_or("?"), p["stop_code"].as_str().unwrap_or("?")),
                };
                println!(
                    "| {} | {} | {} | {} | {} | {} | {} | {:.0} us | {:.0} us | {:.1} ms | {:.1} MB | {:.1} MB |",
                    p["scheduling"].as_str().unwrap_or("?"),
                    if mcap { "CSV + MCAP" } else { "CSV only" },
                    round + 1,
                    status,
                    p["samples"],
                    p["dropped"],
                    p["deadline_misses"],
                    us(&p["lateness_p50_us"]),
                    us(&p["lateness_p99_us"]),
                    us(&p["lateness_max_us"]) / 1e3,
                    p["csv_bytes"].as_f64().unwrap_or(0.0) / 1e6,
                    p["mcap_bytes"].as_f64().unwrap_or(0.0) / 1e6,
                );
                if !bench {
                    assert_eq!(p["status"], "completed", "{p}");
                }
                assert_eq!(p["dropped"], 0, "the recorder lost samples: {p}");
            }
        }
    }
}
