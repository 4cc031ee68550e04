//! A run on the real server binary: upload, start, stream, record, compare with the offline loop.

use std::time::Duration;

use fingerlab_control::sim::simulate;
use fingerlab_control::{ControllerConfig, Method, TwinParams};
use fingerlab_tests::{Collected, ServerProc, Stalled, check_stalled, closed_manifest, collect, query, rerun_once_if_stalled, session, status, wait_for};
use serde_json::{Value, json};

/// The staircase of the paper, 1 s a step instead of 10 (so the test takes seconds).
const FAST_STAIRCASE: &str = "t_s,angle_rad\n0,0.5\n0.99,0.5\n1,1.0\n1.99,1.0\n2,1.5\n2.99,1.5\n3,1.0\n3.99,1.0\n4,0.5\n4.99,0.5\n5,0\n6,0\n";

fn rmse(errors: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = errors.collect();
    (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn run_streams_every_sample_records_it_and_matches_sim() {
    rerun_once_if_stalled("a run on the server", run_streams_every_sample);
}

fn run_streams_every_sample() -> Result<(), Stalled> {
    let server = ServerProc::start(100.0, "");
    let s = session(&server.endpoint());
    let (angles, _sub) = collect(&s, "fingerlab/twin/angle");
    let (events, _ev) = collect(&s, "fingerlab/twin/events");
    let r = query(&s, "fingerlab/twin/cmd/reference", Some(FAST_STAIRCASE.as_bytes()), None);
    assert_eq!(r["ok"], true, "{r}");
    assert_eq!(r["data"]["points"], 12);
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","label":"e2e","seed":5}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    let run_id = r["data"]["run_id"].as_str().unwrap().to_string();
    assert_eq!(r["data"]["planned_samples"], 600);
    // the run an accepted start names is readable at once over zenoh, as running (issue 24)
    let at_once = query(&s, &format!("fingerlab/twin/runs/{run_id}"), None, None);
    assert_eq!(at_once["data"]["status"], "running", "{at_once}");
    assert!(wait_for(Duration::from_secs(60), || status(&s)["run"]["active"] == false), "run did not end");
    check_stalled(&events)?;
    // the server's own record of where the run ended
    let stop = wait_for(Duration::from_secs(5), || events.lock().unwrap().iter().any(|e| e["kind"] == "run_stop"));
    assert!(stop, "no run_stop event");
    let stop = events.lock().unwrap().iter().find(|e| e["kind"] == "run_stop").cloned().unwrap();
    assert_eq!(stop["code"], "run.completed", "{stop}");
    let last = stop["seq"].as_u64().unwrap();
    // samples arrive in order: once a step after the run's last has come, every one before it has
    let past_the_end = |a: &Collected| a.lock().unwrap().iter().any(|v| v["seq"].as_u64().is_some_and(|q| q > last));
    assert!(wait_for(Duration::from_secs(10), || past_the_end(&angles)), "no sample after step {last} arrived");

    // every seq exactly once, in order (over the whole subscription)
    let got = angles.lock().unwrap().clone();
    let seqs: Vec<u64> = got.iter().map(|v| v["seq"].as_u64().unwrap()).collect();
    assert!(seqs.len() > 600, "{} samples", seqs.len());
    for w in seqs.windows(2) {
        assert_eq!(w[1], w[0] + 1, "gap or repeat in seq");
    }
    let run: Vec<&Value> = got.iter().filter(|v| v["run"] == 1).collect();
    assert_eq!(run.len(), 600, "every run sample is published");
    assert_eq!(run.last().and_then(|v| v["seq"].as_u64()), Some(last), "the run's last sample is the step of its run_stop");
    let streamed_rmse = rmse(run.iter().map(|v| v["error_rad"].as_f64().unwrap()));

    // the same loop offline: `fingerlab sim --dt 0.01 --seed 5` with this reference
    let tr = fingerlab_proto::trajectory::parse(FAST_STAIRCASE, std::f64::consts::PI).unwrap();
    let mut cfg = ControllerConfig::paper(Method::Proposed);
    cfg.dt_s = 0.01;
    let offline = simulate(&cfg, &TwinParams::default(), &tr, 6.0, 5).unwrap();
    let offline_rmse = rmse(offline.iter().map(|s| s.error_rad));
    println!("server RMSE {streamed_rmse} rad, offline {offline_rmse} rad");
    assert!((streamed_rmse - offline_rmse).abs() <= 0.1 * offline_rmse, "server {streamed_rmse} vs sim {offline_rmse}");

    // the recording: every sample, and a manifest naming method, gains and version
    // (closed by the recorder thread once the loop reports the run's end)
    let m = &closed_manifest(&s, &run_id, Duration::from_secs(10));
    assert_eq!(m["samples"], 600);
    assert_eq!(m["status"], "completed");
    assert_eq!(m["method"], "proposed");
    assert_eq!(m["gains"]["kp"], -0.63);
    assert_eq!(m["version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(m["dropped_samples"], 0);
    let csv = query(&s, &format!("fingerlab/twin/runs/{run_id}/samples"), None, None);
    let text = csv["_text"].as_str().unwrap();
    assert_eq!(text.lines().count(), 601);
    assert!(text.starts_with("t_s,reference_rad,angle_rad,nominal_rad,error_rad,f_rad,command_kpa,pressure_kpa,true_angle_rad,disturbance_rad"));
    // same loop, same numbers: the recorded errors are the offline ones
    let recorded: Vec<f64> = text.lines().skip(1).map(|l| l.split(',').nth(4).unwrap().parse().unwrap()).collect();
    let same = recorded.iter().zip(&offline).filter(|(a, b)| (**a - b.error_rad).abs() < 1e-9).count();
    assert_eq!(same, 600, "recorded samples equal to the offline run");
    let list = query(&s, "fingerlab/twin/runs", None, None);
    assert!(list["data"].as_array().unwrap().iter().any(|r| r["run_id"] == json!(run_id)));
    assert!(server.banner.iter().any(|l| l.contains("loopback only")), "{:?}", server.banner);
    Ok(())
}
