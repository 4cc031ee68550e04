//! `fingerlab audit`: a rig's audit log (`fingerlab/<rig>/audit`, proven like
//! a command; `GET /api/v1/audit` over `--http`), for an admin: every
//! command, accepted or refused, with who, how, from where and the result.

use fingerlab_proto::AuditEntry;
use serde_json::json;

use crate::cli::AuditArgs;
use crate::commands::print_json;
use crate::failure::{Exit, Failure};
use crate::remote::{Remote, rig};

/// `--since 1h` as seconds.
pub fn since_s(span: &str) -> Result<f64, Failure> {
    humantime::parse_duration(span.trim())
        .map(|d| d.as_secs_f64())
        .map_err(|e| Failure::refused("audit.bad_query", format!("--since '{span}' is not a span of time such as 90s, 30m, 1h or 2days: {e}")))
}

/// One line as a person reads it.
pub fn line(e: &AuditEntry) -> String {
    let who = match (&e.client, e.authenticated) {
        (Some(c), true) => format!("{} ({c})", e.caller),
        (None, true) => e.caller.clone(),
        (_, false) => format!("{} (no token)", e.caller),
    };
    let from = e.host.as_deref().map(|h| format!(" from {h}")).unwrap_or_default();
    let result = if e.ok { "ok".to_string() } else { format!("REFUSED {}: {}", e.code, e.message.as_deref().unwrap_or("")) };
    format!("{}  {:<10} {who} via {}{from}  {result}", e.time, e.command, e.interface.as_str())
}

/// `fingerlab audit RIG [--since SPAN] [--limit N] [--json]`.
pub fn run(args: &AuditArgs) -> Result<(), Failure> {
    let since = args.since.as_deref().map(since_s).transpose()?;
    let keys = rig(&args.rig)?;
    let remote = Remote::connect(&args.remote)?;
    let mut q = json!({"schema": 1, "limit": args.limit});
    if let Some(s) = since {
        q["since_s"] = json!(s);
    }
    let data = remote.query(&keys.audit(), Some(q.to_string().into_bytes()), true)?;
    if args.json {
        print_json(&data);
        return Ok(());
    }
    let lines: Vec<AuditEntry> = serde_json::from_value(data)
        .map_err(|e| Failure::new(Exit::Internal, "rig.bad_reply", format!("the audit log's lines are not what this CLI reads: {e}")))?;
    if lines.is_empty() {
        println!("{}: no commands in the audit log{}", args.rig, args.since.as_deref().map(|s| format!(" in the last {s}")).unwrap_or_default());
    }
    for e in &lines {
        println!("{}", line(e));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spans_read_as_seconds_and_a_bad_one_is_refused() {
        assert_eq!(since_s("1h").unwrap(), 3600.0);
        assert_eq!(since_s("90s").unwrap(), 90.0);
        assert_eq!(since_s(" 30m ").unwrap(), 1800.0);
        assert_eq!(since_s("an hour").unwrap_err().code, "audit.bad_query");
    }
}
