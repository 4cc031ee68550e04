//! `fingerlab rigs` and `fingerlab status`: the rigs alive on the network and one rig's state.

use crate::cli::{RigArgs, RigsArgs};
use crate::failure::Failure;
use crate::remote::{Remote, rig};
use serde_json::{Value, json};

use super::print_json;

fn one_line_status(rig: &str, s: &Value) -> String {
    let run = if s["run"]["active"] == true { format!("running {}", s["run"]["run_id"].as_str().unwrap_or("?")) } else { "idle".to_string() };
    let lease = s["lease"]["description"].as_str().map(|h| format!(", control: {h}")).unwrap_or_default();
    let safety = match s["safety"]["state"].as_str() {
        Some("ok") => "safe: ok".to_string(),
        _ => format!("safety TRIPPED ({})", s["safety"]["code"].as_str().unwrap_or("?")),
    };
    format!("{rig}: {} backend, {run}, method {}, {safety}{lease}", s["backend"].as_str().unwrap_or("?"), s["method"].as_str().unwrap_or("?"))
}

/// `fingerlab rigs`.
pub fn rigs(args: &RigsArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let mut out = vec![];
    for id in remote.rigs()? {
        let status = remote.status(&rig(&id)?).ok();
        out.push((id, status));
    }
    if args.json {
        print_json(&Value::Array(out.iter().map(|(id, s)| json!({"rig": id, "status": s})).collect()));
    } else if out.is_empty() {
        println!("no rigs alive via {}", args.remote.connect);
    } else {
        for (id, s) in &out {
            println!("{}", s.as_ref().map(|s| one_line_status(id, s)).unwrap_or_else(|| format!("{id}: alive, no status reply")));
        }
    }
    Ok(())
}

/// `fingerlab status`.
pub fn status(args: &RigArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let s = remote.status(&rig(&args.rig)?)?;
    if args.json {
        print_json(&s);
        return Ok(());
    }
    println!("{}", one_line_status(&args.rig, &s));
    let g = &s["gains"];
    println!("gains: K {} lambda {} Kp {} Kd {} K_s {}", g["k"], g["lambda"], g["kp"], g["kd"], g["k_s"]);
    println!("reference: {} points, {} s, up to {} rad", s["reference"]["points"], s["reference"]["duration_s"], s["reference"]["max_angle_rad"]);
    if let Some(reason) = s["safety"]["reason"].as_str() {
        println!("safety: {reason}");
    }
    let t = &s["timing"];
    println!(
        "loop: {} Hz, {} steps, {} deadline misses, lateness p99 {} us, dropped {} telemetry / {} recorder",
        t["rate_hz"], t["steps"], t["deadline_misses"], t["lateness_p99_us"], t["telemetry_dropped"], t["recorder_dropped"]
    );
    println!("server {} up {:.0} s", s["version"].as_str().unwrap_or("?"), s["uptime_s"].as_f64().unwrap_or(0.0));
    Ok(())
}
