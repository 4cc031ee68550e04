//! A recorded run on disk, in either of its two forms: the run folder the
//! server writes and `fingerlab fetch` downloads (`samples.csv`,
//! `manifest.json`, `events.jsonl`), or its MCAP (`run.mcap` in that folder,
//! or any `.mcap` file; `fingerlab_proto::run_mcap`). `export` turns one into
//! the other; `compare --runs` and `replay` read both and get the same thing:
//! the run CSV's rows, the manifest and the events.
//!
//! What this module is not: it neither scores nor plays; it reads and writes
//! files, naming the file and a stable code in whatever goes wrong.

use std::io::BufWriter;
use std::path::{Path, PathBuf};

use fingerlab_proto::RunManifest;
use fingerlab_proto::run_csv::{Row, Table};
use fingerlab_proto::run_mcap::{self, RecordedEvent, RunWriter};

use crate::failure::{Exit, Failure, read_text};

/// The samples of a run folder.
pub const SAMPLES: &str = "samples.csv";
/// The manifest of a run folder.
pub const MANIFEST: &str = "manifest.json";
/// The events of a run folder.
pub const EVENTS: &str = "events.jsonl";
/// The run MCAP in a run folder.
pub const MCAP: &str = run_mcap::FILE_NAME;

/// The first bytes of every MCAP file (the MCAP specification's magic).
const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// Most run time a chunk of a written MCAP spans (s): a file cut short loses at most this much.
pub const CHUNK_S: f64 = 1.0;

/// Which form a run was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Form {
    /// `samples.csv` (with `manifest.json` and `events.jsonl` beside it, when there).
    Csv,
    /// A run MCAP.
    Mcap,
}

/// A recorded run as read from disk.
#[derive(Debug, Clone, PartialEq)]
pub struct RunFiles {
    /// The file the samples came from (`samples.csv` or the `.mcap`).
    pub path: PathBuf,
    /// Its form.
    pub form: Form,
    /// The manifest, when there is one.
    pub manifest: Option<RunManifest>,
    /// Every sample, in step order.
    pub rows: Vec<Row>,
    /// Every event, in the order recorded.
    pub events: Vec<RecordedEvent>,
    /// False for an MCAP cut short (read up to its last complete chunk).
    pub complete: bool,
    /// Camera frames in an MCAP (the CSV form has none).
    pub frames: u64,
}

impl RunFiles {
    /// The manifest, or a bad-file failure saying that `what` needs it.
    pub fn manifest_for(&self, what: &str) -> Result<&RunManifest, Failure> {
        self.manifest.as_ref().ok_or_else(|| {
            let place = match self.form {
                Form::Csv => format!("no {MANIFEST} beside it"),
                Form::Mcap => format!("no {} metadata record in it", run_mcap::MANIFEST_METADATA),
            };
            Failure::bad_file(&self.path, "run.no_manifest", format!("{place}; {what} needs the run's manifest (rig, method, gains, dt, seed)"))
        })
    }

    /// The folder the run lives in (where `export` writes by default).
    pub fn folder(&self) -> PathBuf {
        self.path.parent().filter(|p| !p.as_os_str().is_empty()).map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."))
    }

    /// A short name of the run: its id, or the file's stem.
    pub fn name(&self) -> String {
        match &self.manifest {
            Some(m) => m.run_id.clone(),
            None => self.path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into()),
        }
    }
}

fn not_found(path: &Path) -> Failure {
    Failure::bad_file(
        path,
        "run.not_found",
        format!(
            "no such run folder or file; give a run folder ({SAMPLES} + {MANIFEST} + {EVENTS}, or {MCAP}: <data_dir>/runs/<run_id>/ or `fingerlab fetch`'s) or a .mcap file"
        ),
    )
}

/// Whether `path` is an MCAP file by its name.
pub fn is_mcap_file(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// Where the samples of `path` are and in which form: a folder's
/// `samples.csv` (preferred, the primary form) or else its `run.mcap`; a
/// `.mcap` file; any other file is taken as a run CSV.
pub fn locate(path: &Path) -> Result<(Form, PathBuf), Failure> {
    if path.is_dir() {
        let (csv, mcap) = (path.join(SAMPLES), path.join(MCAP));
        return if csv.is_file() {
            Ok((Form::Csv, csv))
        } else if mcap.is_file() {
            Ok((Form::Mcap, mcap))
        } else {
            Err(Failure::bad_file(path, "run.no_samples", format!("neither {SAMPLES} nor {MCAP} in this folder: it is not a run folder")))
        };
    }
    if !path.is_file() {
        return Err(not_found(path));
    }
    Ok((if is_mcap_file(path) { Form::Mcap } else { Form::Csv }, path.to_path_buf()))
}

/// Reads a run in whichever form `path` holds ([`locate`]).
pub fn read(path: &Path) -> Result<RunFiles, Failure> {
    match locate(path)? {
        (Form::Csv, csv) => read_csv(&csv),
        (Form::Mcap, file) => read_mcap(&file),
    }
}

/// Reads a run CSV and, when they are beside it, its manifest and events.
pub fn read_csv(csv: &Path) -> Result<RunFiles, Failure> {
    let text = read_text(csv)?;
    let rows = parse_rows(csv, &text)?;
    let dir = csv.parent().unwrap_or(Path::new("."));
    let (manifest_path, events_path) = (dir.join(MANIFEST), dir.join(EVENTS));
    let manifest = if manifest_path.is_file() { Some(read_manifest(&manifest_path)?) } else { None };
    let events = if events_path.is_file() { read_events(&events_path, manifest.as_ref())? } else { vec![] };
    Ok(RunFiles { path: csv.to_path_buf(), form: Form::Csv, manifest, rows, events, complete: true, frames: 0 })
}

/// The rows of a run CSV's text (every one of the [`fingerlab_proto::run_csv::COLUMNS`] needed).
pub fn parse_rows(csv: &Path, text: &str) -> Result<Vec<Row>, Failure> {
    let table = Table::parse(text).map_err(|e| Failure::bad_file(csv, e.code, e.message))?;
    Row::all(&table).map_err(|e| Failure::bad_file(csv, e.code, e.message))
}

/// Reads `manifest.json`.
pub fn read_manifest(path: &Path) -> Result<RunManifest, Failure> {
    serde_json::from_str(&read_text(path)?).map_err(|e| Failure::bad_file(path, "run.bad_manifest", format!("line {}, column {}: {e}", e.line(), e.column())))
}

/// Reads `events.jsonl`: one event a line. An event of an older run, written
/// before events carried `run_t_s`, gets its run time from its loop step and
/// the `run_start` event's (steps of `dt_s`), or else from its server time.
pub fn read_events(path: &Path, manifest: Option<&RunManifest>) -> Result<Vec<RecordedEvent>, Failure> {
    let text = read_text(path)?;
    let mut events = vec![];
    let mut timed = vec![];
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let bad = |e: serde_json::Error| Failure::bad_file(path, "run.bad_event", format!("line {}: {e}", n + 1));
        let v: serde_json::Value = serde_json::from_str(line).map_err(bad)?;
        timed.push(v.get("run_t_s").is_some());
        events.push(serde_json::from_value::<RecordedEvent>(v).map_err(bad)?);
    }
    if timed.iter().all(|&t| t) {
        return Ok(events);
    }
    let start = events.iter().find(|e| e.event.kind == "run_start").map(|e| (e.event.seq, e.event.t_s));
    let dt = manifest.map(|m| m.dt_s).filter(|dt| dt.is_finite() && *dt > 0.0);
    for (e, _) in events.iter_mut().zip(&timed).filter(|(_, t)| !**t) {
        e.run_t_s = match (start, e.event.seq, dt) {
            (Some((Some(s0), _)), Some(s), Some(dt)) => s.saturating_sub(s0) as f64 * dt,
            (Some((_, t0)), _, _) => (e.event.t_s - t0).max(0.0),
            (None, _, _) => 0.0,
        };
    }
    Ok(events)
}

/// Reads a run MCAP (also one cut short by a crash: up to its last complete chunk).
pub fn read_mcap(path: &Path) -> Result<RunFiles, Failure> {
    let bytes = std::fs::read(path).map_err(|e| Failure::io(path, "read", e))?;
    // a file cut short reads (up to its last complete chunk), but one that never began as an MCAP is no run
    if !bytes.starts_with(MCAP_MAGIC) {
        return Err(Failure::bad_file(path, "mcap.unreadable", "not an MCAP file (it does not begin with the MCAP magic bytes)"));
    }
    let run = run_mcap::read(&bytes).map_err(|e| Failure::bad_file(path, e.code, e.message))?;
    Ok(RunFiles {
        path: path.to_path_buf(),
        form: Form::Mcap,
        manifest: run.manifest,
        rows: run.rows,
        events: run.events,
        complete: run.complete,
        frames: run.frames,
    })
}

/// Writes `path` through a temporary file beside it (`write` fills that), so
/// that a failed write never leaves half a file under the final name.
fn write_atomic(path: &Path, write: impl FnOnce(&Path) -> Result<(), Failure>) -> Result<(), Failure> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| Failure::io(parent, "create folder", e))?;
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(|e| Failure::io(path, "write", e))
}

fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), Failure> {
    write_atomic(path, |tmp| std::fs::write(tmp, bytes).map_err(|e| Failure::io(tmp, "write", e)))
}

/// Writes a run MCAP: the manifest, every row and every event, events among
/// the rows at their run times (in their recorded order), a chunk ended at
/// least every [`CHUNK_S`] of run time. Returns the number of chunks ended.
pub fn write_mcap(path: &Path, manifest: &RunManifest, rows: &[Row], events: &[RecordedEvent]) -> Result<u64, Failure> {
    let mcap_failure = |e: run_mcap::RunMcapError| Failure::new(Exit::Internal, e.code, format!("{}: {}", path.display(), e.message));
    let mut chunks = 0;
    write_atomic(path, |tmp| {
        let file = std::fs::File::create(tmp).map_err(|e| Failure::io(tmp, "create", e))?;
        let mut w = RunWriter::new(BufWriter::new(file), manifest, false).map_err(mcap_failure)?;
        let mut next_event = events.iter().peekable();
        let mut chunk_start = rows.first().map_or(0.0, |r| r.t_s);
        for r in rows {
            while let Some(e) = next_event.next_if(|e| e.run_t_s <= r.t_s) {
                w.event(e).map_err(mcap_failure)?;
            }
            if r.t_s - chunk_start >= CHUNK_S {
                w.flush().map_err(mcap_failure)?;
                chunks += 1;
                chunk_start = r.t_s;
            }
            w.row(r).map_err(mcap_failure)?;
        }
        for e in next_event {
            w.event(e).map_err(mcap_failure)?;
        }
        let out = w.finish(manifest).map_err(mcap_failure)?;
        let file = out.into_inner().map_err(|e| Failure::io(tmp, "write", e.into_error()))?;
        file.sync_all().map_err(|e| Failure::io(tmp, "write", e))?;
        chunks += 1;
        Ok(())
    })?;
    Ok(chunks)
}

/// The three files of a run folder, as the server writes them: `samples.csv`
/// (the run CSV), `manifest.json` (pretty JSON), `events.jsonl` (one event a line).
pub fn folder_files(manifest: &RunManifest, rows: &[Row], events: &[RecordedEvent]) -> Result<[(&'static str, Vec<u8>); 3], Failure> {
    let json_failure = |e: serde_json::Error| Failure::new(Exit::Internal, "io.json", format!("cannot write JSON: {e}"));
    let mut jsonl = String::new();
    for e in events {
        jsonl.push_str(&serde_json::to_string(e).map_err(json_failure)?);
        jsonl.push('\n');
    }
    Ok([
        (SAMPLES, fingerlab_proto::run_csv::rows_to_csv(rows).into_bytes()),
        (MANIFEST, serde_json::to_vec_pretty(manifest).map_err(json_failure)?),
        (EVENTS, jsonl.into_bytes()),
    ])
}

/// Writes the files of [`folder_files`] into `dir`.
pub fn write_folder(dir: &Path, files: &[(&'static str, Vec<u8>)]) -> Result<(), Failure> {
    for (name, bytes) in files {
        write_bytes(&dir.join(name), bytes)?;
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use fingerlab_control::sim::simulate;
    use fingerlab_control::{ControllerConfig, Method, Trajectory, TwinParams};
    use fingerlab_proto::EventMsg;

    /// A manifest of a twin run of `samples` samples at `dt_s`.
    pub(crate) fn manifest(samples: u64, dt_s: f64) -> RunManifest {
        serde_json::from_value(serde_json::json!({
            "schema": 1, "run_id": "20261218T100000Z-3", "run_number": 3, "rig": "twin", "label": "trial", "started_by": "ada",
            "method": "proposed", "gains": {"k": 1.25, "lambda": 4.1, "kp": -0.63, "kd": 1.0e-4, "k_s": 0.75},
            "reference": {"points": 7, "duration_s": 60.0, "max_angle_rad": 1.5}, "dt_s": dt_s, "seed": 4,
            "backend": "twin", "twin": TwinParams::default(), "version": "0.1.0", "started_at": "2026-12-18T10:00:00Z",
            "stopped_at": "2026-12-18T10:00:03Z", "status": "completed", "stop_code": "run.completed", "samples": samples,
            "planned_samples": samples, "dropped_samples": 0, "columns": fingerlab_proto::run_csv::COLUMNS
        }))
        .unwrap()
    }

    /// A run folder in `dir`: a simulated run as the server records it.
    pub(crate) fn run_folder(dir: &Path, duration_s: f64) -> (RunManifest, String) {
        let mut cfg = ControllerConfig::paper(Method::Proposed);
        cfg.dt_s = 0.01;
        let samples = simulate(&cfg, &TwinParams::default(), &Trajectory::staircase(), duration_s, 4).unwrap();
        let m = manifest(samples.len() as u64, cfg.dt_s);
        let csv = fingerlab_proto::run_csv::to_csv(&samples);
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(dir.join(SAMPLES), &csv).unwrap();
        std::fs::write(dir.join(MANIFEST), serde_json::to_vec_pretty(&m).unwrap()).unwrap();
        let event = |t_s: f64, kind: &str, seq: u64, run_t_s: f64| RecordedEvent {
            event: EventMsg {
                schema: 1,
                t_s,
                time: "2026-12-18T10:00:00.5Z".into(),
                kind: kind.into(),
                code: None,
                message: format!("{kind}!"),
                seq: Some(seq),
            },
            run_t_s,
        };
        let last = samples.len() as f64 * cfg.dt_s;
        let lines: Vec<String> =
            [event(12.0, "run_start", 1200, 0.0), event(12.5, "gains_changed", 1250, 0.5), event(12.0 + last, "run_stop", 1200 + samples.len() as u64, last)]
                .iter()
                .map(|e| serde_json::to_string(e).unwrap())
                .collect();
        std::fs::write(dir.join(EVENTS), lines.join("\n") + "\n").unwrap();
        (m, csv)
    }

    #[test]
    fn a_folder_and_its_mcap_read_the_same_and_a_cut_mcap_keeps_its_whole_chunks() {
        let tmp = tempfile::tempdir().unwrap();
        let (m, _) = run_folder(tmp.path(), 5.0);
        let from_csv = read(tmp.path()).unwrap();
        assert_eq!((from_csv.form, from_csv.rows.len(), from_csv.events.len()), (Form::Csv, 500, 3));
        let file = tmp.path().join("copy.mcap");
        let chunks = write_mcap(&file, &m, &from_csv.rows, &from_csv.events).unwrap();
        assert_eq!(chunks, 5, "one chunk per second of run time");
        let from_mcap = read(&file).unwrap();
        assert_eq!((from_mcap.form, from_mcap.complete), (Form::Mcap, true));
        assert_eq!((&from_mcap.manifest, &from_mcap.rows, &from_mcap.events), (&from_csv.manifest, &from_csv.rows, &from_csv.events));
        // cut at half its length, it still holds every sample of its complete chunks: about 2 s of 5
        let bytes = std::fs::read(&file).unwrap();
        let cut = run_mcap::read(&bytes[..bytes.len() / 2]).unwrap();
        assert!(!cut.complete);
        assert!(cut.rows.len() >= 100, "{} rows survive the cut", cut.rows.len());
        assert_eq!(cut.rows[..], from_csv.rows[..cut.rows.len()]);
    }

    #[test]
    fn old_events_get_their_run_time_from_their_step_and_bad_paths_say_what_they_are() {
        let tmp = tempfile::tempdir().unwrap();
        let m = manifest(10, 0.01);
        let old = "{\"schema\":1,\"t_s\":5.0,\"time\":\"x\",\"kind\":\"run_start\",\"code\":null,\"message\":\"m\",\"seq\":500}\n\
                   {\"schema\":1,\"t_s\":5.3,\"time\":\"x\",\"kind\":\"method_switch\",\"code\":null,\"message\":\"m\",\"seq\":525}\n\
                   {\"schema\":1,\"t_s\":5.5,\"time\":\"x\",\"kind\":\"lease\",\"code\":null,\"message\":\"m\",\"seq\":null}\n";
        let path = tmp.path().join(EVENTS);
        std::fs::write(&path, old).unwrap();
        let times: Vec<f64> = read_events(&path, Some(&m)).unwrap().iter().map(|e| e.run_t_s).collect();
        assert_eq!(times, vec![0.0, 25.0 * 0.01, 5.5 - 5.0]);
        std::fs::write(&path, "{\"schema\":1}\n").unwrap();
        assert_eq!(read_events(&path, None).unwrap_err().code, "run.bad_event");
        assert_eq!(read(&tmp.path().join("nope")).unwrap_err().code, "run.not_found");
        assert_eq!(read(&tmp.path().join("nope")).unwrap_err().exit, Exit::BadFile);
        let empty = tmp.path().join("empty");
        std::fs::create_dir(&empty).unwrap();
        assert_eq!(read(&empty).unwrap_err().code, "run.no_samples");
        std::fs::write(empty.join(MCAP), b"not an mcap").unwrap();
        assert_eq!(read(&empty).unwrap_err().code, "mcap.unreadable");
    }
}
