//! `fingerlab book`: book a rig for one person and a time window
//! (`cmd/book`, admins), or cancel a booking. Times are RFC 3339, UTC times
//! of day (`--from 15:00Z`: the next 15:00 UTC), `now`, or spans (`--from
//! 10m`: ten minutes from now; `--to 30m`: thirty minutes after the start).

use std::time::{Duration, SystemTime};

use fingerlab_proto::Command;
use serde_json::json;

use crate::cli::BookArgs;
use crate::failure::Failure;
use crate::remote::{Remote, rig};

fn bad(what: &str, text: &str) -> Failure {
    Failure::refused(
        "book.bad_time",
        format!("--{what} '{text}' is not an RFC 3339 time (2026-12-18T15:00:00Z), a UTC time of day (15:00Z), `now`, or a span such as 30m"),
    )
}

/// A UTC time of day, `HH:MM` or `HH:MM:SS` with a `Z`: the first such
/// instant at or after `base` (strictly after it when `after`).
fn time_of_day(text: &str, base: SystemTime, after: bool) -> Option<SystemTime> {
    let clock = text.strip_suffix('Z').or_else(|| text.strip_suffix('z'))?;
    let parts: Vec<&str> = clock.split(':').collect();
    if !(2..=3).contains(&parts.len()) || parts.iter().any(|p| p.len() != 2 || !p.bytes().all(|b| b.is_ascii_digit())) {
        return None;
    }
    let n = |k: usize| parts.get(k).map_or(Some(0), |p| p.parse::<u64>().ok());
    let (h, m, s) = (n(0)?, n(1)?, n(2)?);
    if h > 23 || m > 59 || s > 59 {
        return None;
    }
    let since = base.duration_since(SystemTime::UNIX_EPOCH).ok()?;
    let day = since.as_secs() - since.as_secs() % 86_400;
    let at = SystemTime::UNIX_EPOCH + Duration::from_secs(day + h * 3600 + m * 60 + s);
    Some(if at < base || (after && at == base) { at + Duration::from_secs(86_400) } else { at })
}

/// `--from`/`--to` as a time: RFC 3339, a UTC time of day (the next one at
/// or after `base`; for `--to`, after it), `now`, or a span after `base`.
pub fn when(what: &str, text: &str, base: SystemTime) -> Result<SystemTime, Failure> {
    let t = text.trim();
    if t == "now" {
        return Ok(base);
    }
    if let Ok(at) = humantime::parse_rfc3339_weak(t) {
        return Ok(at);
    }
    // an end is after its start: `--from 15:00Z --to 15:00Z` is a whole day
    if let Some(at) = time_of_day(t, base, what == "to") {
        return Ok(at);
    }
    humantime::parse_duration(t).map(|d| base + d).map_err(|_| bad(what, text))
}

/// `fingerlab book RIG --for NAME --from T --to T` or `--cancel ID`.
pub fn run(args: &BookArgs) -> Result<(), Failure> {
    let keys = rig(&args.rig)?;
    let payload = match (args.cancel, &args.for_name) {
        (Some(id), _) => json!({"schema": 1, "action": "cancel", "id": id}),
        (None, Some(name)) => {
            let now = SystemTime::now();
            let from = when("from", args.from.as_deref().unwrap_or("now"), now)?;
            let to = match args.to.as_deref() {
                Some(t) => when("to", t, from)?,
                None => return Err(Failure::refused("book.missing_field", "give --to: when the booking ends (a time, or a span such as 30m)")),
            };
            let stamp = |t: SystemTime| humantime::format_rfc3339_seconds(t).to_string();
            json!({"schema": 1, "action": "add", "for": name, "from": stamp(from), "to": stamp(to)})
        }
        (None, None) => return Err(Failure::refused("book.missing_field", "give --for NAME (with --from and --to), or --cancel ID")),
    };
    let remote = Remote::connect(&args.remote)?;
    let reply = remote.command(&keys, Command::Book, payload.to_string().into_bytes())?;
    match args.cancel {
        Some(id) => println!("{}: booking {id} cancelled", args.rig),
        None => println!(
            "{}: booked for {} from {} to {} (booking {})",
            args.rig,
            payload["for"].as_str().unwrap_or("?"),
            payload["from"].as_str().unwrap_or("?"),
            payload["to"].as_str().unwrap_or("?"),
            reply["id"]
        ),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_read_as_rfc_3339_now_or_a_span() {
        let base = humantime::parse_rfc3339("2026-12-18T15:00:00Z").unwrap();
        assert_eq!(when("from", "now", base).unwrap(), base);
        assert_eq!(when("to", "30m", base).unwrap(), base + Duration::from_secs(1800));
        assert_eq!(when("to", "2026-12-18T16:00:00Z", base).unwrap(), base + Duration::from_secs(3600));
        assert_eq!(when("to", "tomorrow", base).unwrap_err().code, "book.bad_time");
        // a UTC time of day: the next one at or after the base
        assert_eq!(when("from", "15:00Z", base).unwrap(), base);
        assert_eq!(when("from", "16:30Z", base).unwrap(), base + Duration::from_secs(5400));
        assert_eq!(when("from", "14:59:30Z", base).unwrap(), base + Duration::from_secs(86_370), "past today: tomorrow");
        assert_eq!(when("to", "00:00Z", base + Duration::from_millis(1)).unwrap(), base + Duration::from_secs(9 * 3600));
        assert_eq!(when("to", "15:00Z", base).unwrap(), base + Duration::from_secs(86_400), "an end is after its start");
        for bad in ["15:00", "24:00Z", "23:59:60Z", "25:00Z", "15:60Z", "1:00Z", "15:00:00:00Z", "15-00Z", "15:0aZ"] {
            assert_eq!(when("from", bad, base).unwrap_err().code, "book.bad_time", "{bad}");
        }
    }
}
