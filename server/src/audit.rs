//! The audit log (docs/ARCHITECTURE.md, Audit log): every command to the
//! rig, accepted or refused, one JSON line in `data/audit.jsonl` — who
//! (the token's configured name, or the name the caller gave), through which
//! interface, from where, when, and the result code. Never a payload, never a
//! token: a line holds the payload's size only, and the caller's name is the
//! one configured for the token, not the token.
//!
//! The file is rotated by size: before a line would take it past
//! `audit.max_bytes`, `audit.jsonl` becomes `audit.1.jsonl` (the older ones
//! move up by one; beyond `audit.keep` they are removed) and a new file is
//! begun. Lines are written whole and flushed one by one, so a crash loses
//! no accepted command's line (at most a torn last line, which a read skips).
//!
//! A write of the log never refuses a command: a full disk is reported once
//! as an event by the handler and the command goes on (the rig must stay
//! controllable, and an emergency stop must never wait on a file).

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{SystemTime, UNIX_EPOCH};

use fingerlab_proto::{AuditEntry, ErrorCode, ProtoError};
use serde::Deserialize;

use crate::config::AuditConfig;

/// The current file's name in the data folder.
pub const FILE: &str = "audit.jsonl";

/// At most this many lines in one answer.
pub const MAX_LIMIT: usize = 100_000;

/// The log of one rig.
pub struct AuditLog {
    dir: PathBuf,
    config: AuditConfig,
    file: Mutex<Option<(File, u64)>>,
}

/// What a read asks for: lines no older than `since_s` seconds, the newest `limit`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AuditQuery {
    /// Seconds back from now (`None`: the whole log).
    pub since_s: Option<f64>,
    /// At most this many lines, the newest.
    pub limit: usize,
}

impl Default for AuditQuery {
    fn default() -> Self {
        Self { since_s: None, limit: 10_000 }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct QueryJson {
    schema: Option<u32>,
    since_s: Option<f64>,
    limit: Option<usize>,
}

impl AuditQuery {
    /// `{"schema":1,"since_s":3600,"limit":100}` (every field optional; an empty payload is the defaults).
    pub fn parse(payload: &[u8]) -> Result<Self, ProtoError> {
        if payload.iter().all(u8::is_ascii_whitespace) {
            return Ok(Self::default());
        }
        let q: QueryJson = serde_json::from_slice(payload).map_err(|e| {
            ProtoError::new(ErrorCode::AuditBadQuery, format!("an audit query is {{\"schema\":1,\"since_s\":S,\"limit\":N}} (each optional): {e}"))
        })?;
        if q.schema.is_some_and(|s| s != fingerlab_proto::SCHEMA) {
            return Err(ProtoError::new(ErrorCode::AuditBadQuery, "schema must be 1").field("schema"));
        }
        Self::new(q.since_s, q.limit)
    }

    /// A query from its two values, checked.
    pub fn new(since_s: Option<f64>, limit: Option<usize>) -> Result<Self, ProtoError> {
        if let Some(s) = since_s
            && !(s.is_finite() && s >= 0.0)
        {
            return Err(ProtoError::new(ErrorCode::AuditBadQuery, format!("since_s must be a number of seconds >= 0, not {s}")).field("since_s"));
        }
        let limit = limit.unwrap_or(Self::default().limit);
        if !(1..=MAX_LIMIT).contains(&limit) {
            return Err(ProtoError::new(ErrorCode::AuditBadQuery, format!("limit must be in 1..={MAX_LIMIT}, not {limit}")).field("limit"));
        }
        Ok(Self { since_s, limit })
    }
}

fn ends_with_newline(f: &mut File) -> std::io::Result<bool> {
    use std::io::{Read, Seek, SeekFrom};
    f.seek(SeekFrom::End(-1))?;
    let mut last = [0u8];
    f.read_exact(&mut last)?;
    Ok(last[0] == b'\n')
}

/// Milliseconds since the Unix epoch of `t`.
pub fn unix_ms(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

impl AuditLog {
    /// The log in `dir` (created on the first line).
    pub fn new(dir: &Path, config: AuditConfig) -> Self {
        Self { dir: dir.to_path_buf(), config, file: Mutex::new(None) }
    }

    fn path(&self, k: u32) -> PathBuf {
        if k == 0 { self.dir.join(FILE) } else { self.dir.join(format!("audit.{k}.jsonl")) }
    }

    /// Appends one line; the error is for the handler to report (the command goes on).
    pub fn append(&self, entry: &AuditEntry) -> std::io::Result<()> {
        let mut line = serde_json::to_vec(entry).map_err(std::io::Error::other)?;
        line.push(b'\n');
        let mut guard = self.file.lock().unwrap_or_else(|p| p.into_inner());
        if guard.is_none() {
            std::fs::create_dir_all(&self.dir)?;
            let mut f = OpenOptions::new().create(true).read(true).append(true).open(self.path(0))?;
            let mut len = f.metadata()?.len();
            // a line torn by a crash is ended, so that the next one stands alone
            if len > 0 && !ends_with_newline(&mut f)? {
                f.write_all(b"\n")?;
                len += 1;
            }
            *guard = Some((f, len));
        }
        if let Some((_, len)) = guard.as_ref()
            && *len > 0
            && len + line.len() as u64 > self.config.max_bytes
        {
            *guard = None;
            self.rotate()?;
            let f = OpenOptions::new().create(true).append(true).open(self.path(0))?;
            *guard = Some((f, 0));
        }
        let Some((f, len)) = guard.as_mut() else { return Ok(()) };
        f.write_all(&line)?;
        f.flush()?;
        *len += line.len() as u64;
        Ok(())
    }

    /// `audit.jsonl` -> `audit.1.jsonl` -> ... ; the one beyond `keep` is removed.
    fn rotate(&self) -> std::io::Result<()> {
        let keep = self.config.keep;
        let _ = std::fs::remove_file(self.path(keep.max(1)));
        if keep == 0 {
            return std::fs::remove_file(self.path(0));
        }
        for k in (0..keep).rev() {
            let from = self.path(k);
            if from.exists() {
                std::fs::rename(from, self.path(k + 1))?;
            }
        }
        Ok(())
    }

    /// The lines `q` asks for, oldest first, read from the rotated files and
    /// the current one (a line that does not parse, such as a torn last
    /// line after a crash, is skipped).
    pub fn read(&self, q: &AuditQuery, now: SystemTime) -> Result<Vec<AuditEntry>, ProtoError> {
        let since_ms = q.since_s.map(|s| unix_ms(now).saturating_sub((s * 1e3) as u64));
        let mut out = Vec::new();
        // hold the writer's lock: no rotation in the middle of a read
        let _guard = self.file.lock().unwrap_or_else(|p| p.into_inner());
        for k in (0..=self.config.keep).rev() {
            let path = self.path(k);
            let f = match File::open(&path) {
                Ok(f) => f,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(e) => return Err(ProtoError::new(ErrorCode::AuditIo, format!("cannot read {}: {e}", path.display()))),
            };
            for line in BufReader::new(f).split(b'\n') {
                let line = line.map_err(|e| ProtoError::new(ErrorCode::AuditIo, format!("cannot read {}: {e}", path.display())))?;
                let Ok(entry) = serde_json::from_slice::<AuditEntry>(&line) else { continue };
                if since_ms.is_none_or(|s| entry.unix_ms >= s) {
                    out.push(entry);
                }
            }
        }
        let skip = out.len().saturating_sub(q.limit);
        out.drain(..skip);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fingerlab_proto::Interface;
    use std::time::Duration;

    fn entry(n: u64, at: SystemTime) -> AuditEntry {
        AuditEntry {
            schema: 1,
            time: humantime::format_rfc3339_millis(at).to_string(),
            unix_ms: unix_ms(at),
            rig: "twin".into(),
            command: "gains".into(),
            caller: format!("user{n}"),
            client: None,
            authenticated: true,
            role: Some("operator".into()),
            interface: Interface::Http,
            host: Some("127.0.0.1".into()),
            ok: n % 2 == 0,
            code: if n % 2 == 0 { "ok".into() } else { "lease.held".into() },
            message: None,
            payload_bytes: 20,
        }
    }

    #[test]
    fn lines_are_read_back_in_order_across_rotations_and_the_oldest_beyond_keep_go() {
        let dir = tempfile::tempdir().unwrap();
        let log = AuditLog::new(dir.path(), AuditConfig { max_bytes: 4096, keep: 2 });
        let t0 = SystemTime::now();
        let line_len = serde_json::to_vec(&entry(0, t0)).unwrap().len() as u64 + 1;
        let n = 200;
        for k in 0..n {
            log.append(&entry(k, t0)).unwrap();
        }
        // no file past the limit; exactly `keep` rotated files
        for k in 0..=2 {
            let len = std::fs::metadata(log.path(k)).unwrap().len();
            assert!(len <= 4096, "{k}: {len}");
        }
        assert!(!log.path(3).exists());
        let all = log.read(&AuditQuery { since_s: None, limit: MAX_LIMIT }, t0).unwrap();
        let per_file = 4096 / line_len;
        assert!(all.len() as u64 > 2 * per_file && (all.len() as u64) <= 3 * per_file, "{} lines, {per_file} per file", all.len());
        // the newest lines, consecutive, oldest first
        let first = n - all.len() as u64;
        assert_eq!(all.iter().map(|e| e.caller.clone()).collect::<Vec<_>>(), (first..n).map(|k| format!("user{k}")).collect::<Vec<_>>());
        // limit keeps the newest
        let last3 = log.read(&AuditQuery { since_s: None, limit: 3 }, t0).unwrap();
        assert_eq!(last3.iter().map(|e| e.caller.as_str()).collect::<Vec<_>>(), ["user197", "user198", "user199"]);
    }

    #[test]
    fn since_picks_the_recent_lines_and_a_torn_line_is_skipped() {
        let dir = tempfile::tempdir().unwrap();
        let log = AuditLog::new(dir.path(), AuditConfig::default());
        let now = SystemTime::now();
        log.append(&entry(1, now - Duration::from_secs(7200))).unwrap();
        log.append(&entry(2, now - Duration::from_secs(60))).unwrap();
        // a crash in the middle of a line
        std::fs::OpenOptions::new().append(true).open(log.path(0)).unwrap().write_all(b"{\"schema\":1,\"ti").unwrap();
        let log = AuditLog::new(dir.path(), AuditConfig::default());
        let recent = log.read(&AuditQuery::new(Some(3600.0), None).unwrap(), now).unwrap();
        assert_eq!(recent.iter().map(|e| e.caller.as_str()).collect::<Vec<_>>(), ["user2"]);
        assert_eq!(log.read(&AuditQuery::default(), now).unwrap().len(), 2);
        // and a new line after the torn one is a line of its own
        log.append(&entry(3, now)).unwrap();
        let all = log.read(&AuditQuery::default(), now).unwrap();
        assert_eq!(all.iter().map(|e| e.caller.as_str()).collect::<Vec<_>>(), ["user1", "user2", "user3"]);
    }

    #[test]
    fn bad_queries_are_refused_with_their_code() {
        for bad in [&br#"{"since_s":-1}"#[..], br#"{"since_s":"1h"}"#, br#"{"limit":0}"#, br#"{"limit":1000000}"#, br#"{"what":1}"#, b"[1]", br#"{"schema":2}"#]
        {
            let e = AuditQuery::parse(bad).unwrap_err();
            assert_eq!(e.code, ErrorCode::AuditBadQuery, "{}", String::from_utf8_lossy(bad));
        }
        assert_eq!(AuditQuery::parse(b"").unwrap(), AuditQuery::default());
        assert_eq!(AuditQuery::parse(br#"{"schema":1,"since_s":3600,"limit":5}"#).unwrap(), AuditQuery { since_s: Some(3600.0), limit: 5 });
    }
}
