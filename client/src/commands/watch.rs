//! `fingerlab watch`: a rig's streams, live.

use crate::cli::WatchArgs;
use crate::failure::{Exit, Failure};
use crate::remote::{Remote, rig};
use serde_json::{Value, json};
use std::io::{IsTerminal, Write};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// `fingerlab watch`: one line per sample (angle joined with pressure by `seq`).
pub fn watch(args: &WatchArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let keys = rig(&args.rig)?;
    let (tx, rx) = mpsc::channel::<(bool, Value)>();
    let angle_key = keys.angle();
    let session = remote
        .session
        .as_ref()
        .ok_or_else(|| Failure::refused("watch.needs_zenoh", "watch streams over zenoh (--connect); over HTTP open ws://HOST/api/v1/stream (docs/HTTP.md)"))?;
    let sub = session
        .declare_subscriber(format!("{}/*", keys.angle().trim_end_matches("/angle")))
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            let is_angle = key == angle_key;
            if is_angle || key.ends_with("/pressure") {
                if let Ok(v) = serde_json::from_slice::<Value>(&sample.payload().to_bytes()) {
                    let _ = tx.send((is_angle, v));
                }
            }
        })
        .wait()
        .map_err(|e| Failure::new(Exit::Unreachable, "rig.unreachable", e.to_string()))?;
    let tty = std::io::stdout().is_terminal() && !args.json;
    let end = args.duration.map(|d| Instant::now() + Duration::from_secs_f64(d.max(0.0)));
    let mut pending: Option<Value> = None;
    let mut stdout = std::io::stdout().lock();
    let mut last_draw = Instant::now() - Duration::from_secs(1);
    loop {
        let left = end.map(|e| e.saturating_duration_since(Instant::now())).unwrap_or(Duration::from_secs(3600));
        if left.is_zero() {
            break;
        }
        let Ok((is_angle, v)) = rx.recv_timeout(left.min(Duration::from_secs(5))) else {
            if end.is_some_and(|e| Instant::now() >= e) {
                break;
            }
            continue;
        };
        if is_angle {
            pending = Some(v);
            continue;
        }
        let Some(a) = pending.take().filter(|a| a["seq"] == v["seq"]) else { continue };
        let line = if args.json {
            json!({"seq": a["seq"], "t_s": a["t_s"], "run": a["run"], "reference_rad": a["reference_rad"], "angle_rad": a["angle_rad"],
                   "error_rad": a["error_rad"], "command_kpa": v["command_kpa"], "pressure_kpa": v["pressure_kpa"]})
            .to_string()
        } else {
            let f = |x: &Value| x.as_f64().map(|x| format!("{x:8.4}")).unwrap_or_else(|| "       -".into());
            format!(
                "seq {} t {:9.3} s  r {} rad  y {} rad  e {} rad  u {} kPa  p {} kPa",
                a["seq"],
                a["t_s"].as_f64().unwrap_or(0.0),
                f(&a["reference_rad"]),
                f(&a["angle_rad"]),
                f(&a["error_rad"]),
                f(&v["command_kpa"]),
                f(&v["pressure_kpa"])
            )
        };
        if tty {
            // a compact updating view: one line redrawn at most 20 times a second
            if last_draw.elapsed() >= Duration::from_millis(50) {
                let _ = write!(stdout, "\r\x1b[2K{line}");
                let _ = stdout.flush();
                last_draw = Instant::now();
            }
        } else if writeln!(stdout, "{line}").is_err() {
            break;
        }
    }
    if tty {
        let _ = writeln!(stdout);
    }
    drop(sub);
    Ok(())
}
