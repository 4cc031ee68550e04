//! `fingerlab watch`: a rig's streams, live.

use crate::cli::WatchArgs;
use crate::failure::{Exit, Failure};
use crate::remote::{Remote, rig};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// How many steps an angle or a pressure waits for its other half.
const JOIN_WINDOW: u64 = 64;

/// Joins each step's `angle` with its `pressure` by `seq`. They are two key
/// expressions, which zenoh keeps in order each on its own, not one against
/// the other; so each half waits for the other (up to [`JOIN_WINDOW`] steps).
#[derive(Default)]
struct Join {
    angles: BTreeMap<u64, Value>,
    pressures: BTreeMap<u64, Value>,
}

impl Join {
    /// Adds one half; returns `(angle, pressure)` when it completes a step.
    fn add(&mut self, is_angle: bool, v: Value) -> Option<(Value, Value)> {
        let seq = v["seq"].as_u64()?;
        let (mine, other) = if is_angle { (&mut self.angles, &mut self.pressures) } else { (&mut self.pressures, &mut self.angles) };
        let pair = match other.remove(&seq) {
            Some(o) => Some(if is_angle { (v, o) } else { (o, v) }),
            None => {
                mine.insert(seq, v);
                None
            }
        };
        let oldest = seq.saturating_sub(JOIN_WINDOW);
        self.angles.retain(|&k, _| k >= oldest);
        self.pressures.retain(|&k, _| k >= oldest);
        pair
    }
}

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
    let mut join = Join::default();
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
        let Some((a, v)) = join.add(is_angle, v) else { continue };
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

#[cfg(test)]
mod tests {
    use super::*;

    fn half(seq: u64) -> Value {
        json!({ "seq": seq })
    }

    #[test]
    fn a_step_is_joined_whichever_half_comes_first_and_a_lone_half_is_forgotten() {
        let mut j = Join::default();
        assert!(j.add(true, half(1)).is_none());
        assert_eq!(j.add(false, half(1)).map(|(a, p)| (a["seq"].clone(), p["seq"].clone())), Some((json!(1), json!(1))));
        // the pressure of step 2 before its angle, and step 3 in between
        assert!(j.add(false, half(2)).is_none());
        assert!(j.add(true, half(3)).is_none());
        assert!(j.add(true, half(2)).is_some());
        assert!(j.add(false, half(3)).is_some());
        // a half whose other never comes is dropped once it is out of the window
        assert!(j.add(true, half(4)).is_none());
        assert!(j.add(true, half(4 + JOIN_WINDOW + 1)).is_none());
        assert!(j.add(false, half(4)).is_none(), "too old to join");
        assert!(j.angles.len() <= 2 && j.pressures.len() <= 1);
        // a half without a seq is ignored
        assert!(j.add(true, json!({})).is_none());
    }
}
