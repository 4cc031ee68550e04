//! `fingerlab run`: a recorded run started, waited for and judged.

use crate::cli::RunArgs;
use crate::failure::{Exit, Failure};
use crate::remote::{Remote, rig};
use fingerlab_proto::{Command, Keys};
use serde_json::{Value, json};
use std::time::{Duration, Instant};

/// Waits until the run `run_id` is no longer active; returns its manifest.
pub fn wait_for_run(remote: &Remote, keys: &Keys, run_id: &str, limit: Duration) -> Result<Value, Failure> {
    let deadline = Instant::now() + limit;
    loop {
        let s = remote.status(keys)?;
        let active_same = s["run"]["active"] == true && s["run"]["run_id"] == run_id;
        if !active_same {
            // the manifest is closed by the recorder just after the run ends
            for _ in 0..100 {
                let m = remote.query(&keys.run(run_id), None, false)?;
                if m["status"] != "running" {
                    return Ok(m);
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            return remote.query(&keys.run(run_id), None, false);
        }
        if Instant::now() > deadline {
            return Err(Failure::new(Exit::Internal, "run.wait_timeout", format!("run {run_id} still active after {} s", limit.as_secs())));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Starts a run; returns the reply data.
pub fn start_run(remote: &Remote, keys: &Keys, label: Option<&str>, seed: Option<u64>, duration: Option<f64>) -> Result<Value, Failure> {
    let mut p = json!({"schema": 1, "action": "start"});
    if let Some(l) = label {
        p["label"] = json!(l);
    }
    if let Some(s) = seed {
        p["seed"] = json!(s);
    }
    if let Some(d) = duration {
        p["duration_s"] = json!(d);
    }
    remote.command(keys, Command::Run, p.to_string().into_bytes())
}

/// Maps how a run ended to the command's result.
pub fn run_outcome(m: &Value) -> Result<(), Failure> {
    match m["status"].as_str() {
        Some("tripped") => Err(Failure::new(
            Exit::Tripped,
            m["stop_code"].as_str().unwrap_or("safety.trip"),
            format!("run {} ended by a safety trip after {} samples", m["run_id"].as_str().unwrap_or("?"), m["samples"]),
        )),
        _ => Ok(()),
    }
}

/// `fingerlab run`.
pub fn run(args: &RunArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let keys = rig(&args.rig)?;
    if args.action == "stop" {
        remote.command(&keys, Command::Run, br#"{"schema":1,"action":"stop"}"#.to_vec())?;
        println!("{}: run stopped", args.rig);
        return Ok(());
    }
    let d = start_run(&remote, &keys, args.label.as_deref(), args.seed, args.duration)?;
    let run_id = d["run_id"].as_str().unwrap_or_default().to_string();
    println!("{}: run {run_id} started ({} samples)", args.rig, d["planned_samples"]);
    if args.wait {
        let m = wait_for_run(&remote, &keys, &run_id, Duration::from_secs(86_400 + 60))?;
        println!("{}: run {run_id} {} with {} samples", args.rig, m["status"].as_str().unwrap_or("?"), m["samples"]);
        run_outcome(&m)?;
    }
    Ok(())
}
