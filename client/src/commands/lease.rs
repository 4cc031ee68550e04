//! `fingerlab lease`: acquire, renew, release or take over a rig's control
//! lease (`cmd/lease`); wait in line for it (`queue`, `--wait`), leave the
//! line; extend or end the current turn (admins); and say who holds it
//! afterwards and who waits.

use std::time::{Duration, Instant};

use fingerlab_proto::Command;
use serde_json::{Value, json};

use crate::cli::LeaseArgs;
use crate::failure::{Exit, Failure};
use crate::remote::{Remote, rig};

/// A wait as a person reads it.
fn span(s: f64) -> String {
    if s >= 90.0 { format!("{:.0} min", s / 60.0) } else { format!("{s:.0} s") }
}

/// What a `queue` reply says.
fn place(rig: &str, reply: &Value) -> String {
    match reply["position"].as_u64() {
        Some(0) => format!("{rig}: the lease is yours"),
        Some(p) => {
            let wait = reply["expected_wait_s"].as_f64().map(|w| format!(", expected wait {}", span(w))).unwrap_or_default();
            format!("{rig}: number {p} in line ({} waiting){wait}", reply["waiting"])
        }
        None => format!("{rig}: not in line"),
    }
}

/// What a holder is told once the line gave them the lease (`queue --wait`):
/// what is left of the turn, and how soon it lapses without news.
/// `me` is how the rig describes this caller (its `session` read), to tell
/// whether the lease is still theirs.
fn held(rig: &str, status: &Value, me: Option<&str>) -> String {
    let l = &status["lease"];
    if l.is_null() {
        return format!("{rig}: the lease was given to you, but nobody holds it now; join the line again (`fingerlab lease {rig} queue --wait`)");
    }
    if let (Some(me), Some(holder)) = (me, l["description"].as_str())
        && me != holder
    {
        return format!("{rig}: the lease was given to you, but {holder} holds it now");
    }
    let turn = l["turn_left_s"].as_f64().map(|t| format!(" for {} more", span(t))).unwrap_or_default();
    let lapse = l["expires_in_s"]
        .as_f64()
        .map(|e| format!("; it lapses after {} without a command from you (`fingerlab lease {rig} renew` keeps it)", span(e)))
        .unwrap_or_default();
    format!("{rig}: you hold control{turn}{lapse}")
}

/// `fingerlab lease RIG ACTION`.
pub fn run(args: &LeaseArgs) -> Result<(), Failure> {
    let keys = rig(&args.rig)?;
    if args.seconds.is_some() != (args.action == "extend") {
        return Err(Failure::refused("lease.seconds_out_of_range", "--seconds goes with extend, and extend needs --seconds"));
    }
    if (args.wait || args.max_wait.is_some()) && args.action != "queue" {
        return Err(Failure::refused("lease.wait_needs_queue", "--wait and --max-wait go with queue"));
    }
    if !(args.every.is_finite() && args.every >= 0.1) {
        return Err(Failure::refused("lease.bad_every", "--every must be at least 0.1 s"));
    }
    let remote = Remote::connect(&args.remote)?;
    let mut payload = json!({"schema": 1, "action": args.action});
    if let Some(s) = args.seconds {
        payload["seconds"] = json!(s);
    }
    let send = || remote.command(&keys, Command::Lease, payload.to_string().into_bytes());
    let reply = send()?;
    if args.action == "queue" {
        // a new line when the place changes (not as the expected wait counts down)
        let spot = |r: &Value| (r["position"].as_u64(), r["waiting"].as_u64());
        println!("{}", place(&args.rig, &reply));
        let mut said = spot(&reply);
        if args.wait {
            let started = Instant::now();
            let mut reply = reply;
            while reply["position"].as_u64() != Some(0) {
                if args.max_wait.is_some_and(|m| started.elapsed().as_secs_f64() >= m) {
                    // a place nobody keeps would be given a turn nobody uses
                    let left = remote.command(&keys, Command::Lease, json!({"schema": 1, "action": "leave"}).to_string().into_bytes());
                    let left = if left.is_ok() { "; left the line" } else { "; the place lapses on its own" };
                    return Err(Failure::new(
                        Exit::Refused,
                        "lease.wait_timed_out",
                        format!("{}: still in line after {} (--max-wait){left}", args.rig, span(started.elapsed().as_secs_f64())),
                    ));
                }
                std::thread::sleep(Duration::from_secs_f64(args.every));
                reply = send()?;
                if spot(&reply) != said {
                    println!("{}", place(&args.rig, &reply));
                    said = spot(&reply);
                }
            }
            // the lease is this caller's now: say for how long, and how it is
            // kept (if the rig says; the lease is held whatever these reads do)
            if let Ok(status) = remote.status(&keys) {
                let me = remote.query(&keys.session(), None, true).ok();
                println!("{}", held(&args.rig, &status, me.as_ref().and_then(|m| m["description"].as_str())));
            }
        }
        return Ok(());
    }
    let status = remote.status(&keys)?;
    let queue = status["queue"].as_array().map(|q| q.iter().filter_map(|e| e["name"].as_str()).collect::<Vec<_>>().join(", ")).unwrap_or_default();
    let waiting = if queue.is_empty() { String::new() } else { format!("; waiting: {queue}") };
    let turn = status["lease"]["turn_left_s"].as_f64().map(|t| format!(", {} left of the turn", span(t))).unwrap_or_default();
    match status["lease"]["description"].as_str() {
        Some(holder) if args.action != "release" => println!("{}: lease {}: held by {holder}{turn}{waiting}", args.rig, args.action),
        Some(holder) => println!("{}: released; the lease is held by {holder}{turn}{waiting}", args.rig),
        None => println!("{}: lease {}: nobody holds control now{waiting}", args.rig, args.action),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_place_in_line_reads_as_a_sentence() {
        assert_eq!(place("twin", &json!({"position": 2, "waiting": 3, "expected_wait_s": 1200.0})), "twin: number 2 in line (3 waiting), expected wait 20 min");
        assert_eq!(place("twin", &json!({"position": 1, "waiting": 1, "expected_wait_s": null})), "twin: number 1 in line (1 waiting)");
        assert_eq!(place("twin", &json!({"position": 0})), "twin: the lease is yours");
        let me = Some("bob (lab-pc) via zenoh");
        assert_eq!(
            held("twin", &json!({"lease": {"turn_left_s": 899.6, "expires_in_s": 29.9, "description": "bob (lab-pc) via zenoh"}}), me),
            "twin: you hold control for 15 min more; it lapses after 30 s without a command from you (`fingerlab lease twin renew` keeps it)"
        );
        assert_eq!(
            held("twin", &json!({"lease": {"turn_left_s": null, "expires_in_s": 30.0}}), None),
            "twin: you hold control; it lapses after 30 s without a command from you (`fingerlab lease twin renew` keeps it)"
        );
        assert_eq!(
            held("twin", &json!({"lease": {"description": "root (console) via http"}}), me),
            "twin: the lease was given to you, but root (console) via http holds it now"
        );
        assert!(held("twin", &json!({"lease": null}), me).contains("nobody holds it now"));
    }
}
