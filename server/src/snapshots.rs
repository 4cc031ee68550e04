//! Trip snapshots (docs/RECORDING.md): the last `recorder.trip_snapshot_s`
//! seconds of steps (10 s by default), kept in a ring on a thread of their
//! own, in a run or not; a safety trip writes them as a recording of their
//! own, `<data_dir>/snapshots/<time>-<code>/`, with the same files as a run
//! (`samples.csv`, `events.jsonl`, `manifest.json`, `run.mcap`), listed and
//! served like runs (zenoh `snapshots/**`, HTTP `/api/v1/snapshots`).
//!
//! The loop only hands each step to this thread's queue (the telemetry hub:
//! a `try_send`, no allocation); the ring is allocated once, here.
//!
//! In a snapshot, `seq` is the loop's step counter since the server started
//! and `t_s` the time since the snapshot's first step; the trip event's
//! `run_t_s` is on that same clock. The manifest's status is `snapshot` and
//! its `stop_code` the trip's code.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use crossbeam_channel::{Receiver, select};
use fingerlab_proto::run_csv::{self, Row};
use fingerlab_proto::run_mcap::{self, RecordedEvent, RunWriter};
use fingerlab_proto::{EventMsg, RunManifest};

use crate::recorder::write_json_atomic;
use crate::telemetry::Telemetry;

/// Messages to the snapshot thread.
#[derive(Debug)]
pub enum SnapshotMsg {
    /// A trip: write the ring. `manifest` holds the rig's settings at the trip
    /// (its samples, times and id are filled in here).
    Trip {
        /// The settings.
        manifest: Box<RunManifest>,
        /// The trip event.
        event: EventMsg,
    },
    /// End the thread.
    Close,
}

/// The snapshot thread's state.
pub struct Snapshots {
    dir: PathBuf,
    ring: VecDeque<Telemetry>,
    keep: usize,
    mcap: bool,
    /// How many snapshots are kept on disk (0: all).
    retain: usize,
    /// Snapshots written since start (their folders).
    pub written: Vec<PathBuf>,
}

impl Snapshots {
    /// A ring of `seconds` at the loop period `dt_s`, written under `<data_dir>/snapshots`.
    pub fn new(data_dir: &Path, seconds: f64, dt_s: f64, mcap: bool) -> Self {
        let keep = ((seconds / dt_s).round() as usize).max(1);
        Self { dir: data_dir.join("snapshots"), ring: VecDeque::with_capacity(keep), keep, mcap, retain: 0, written: vec![] }
    }

    /// Keeps at most `n` snapshots on disk (`recorder.keep_snapshots`; 0: all).
    pub fn keeping(mut self, n: usize) -> Self {
        self.retain = n;
        self
    }

    /// Removes the oldest snapshots beyond `retain`. Only folders this
    /// thread names are touched (`<stamp>-<code>`, whose time stamp sorts
    /// oldest first, and that hold a manifest); anything else under
    /// `snapshots/` is left alone.
    fn prune(&self) -> std::io::Result<Vec<PathBuf>> {
        if self.retain == 0 {
            return Ok(vec![]);
        }
        let mut ours: Vec<(String, PathBuf)> = std::fs::read_dir(&self.dir)?
            .flatten()
            .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
            .filter_map(|e| Some((e.file_name().into_string().ok()?, e.path())))
            .filter(|(name, path)| is_snapshot_name(name) && path.join("manifest.json").is_file())
            .collect();
        if ours.len() <= self.retain {
            return Ok(vec![]);
        }
        ours.sort_by(|a, b| snapshot_order(&a.0).cmp(&snapshot_order(&b.0)));
        let gone: Vec<PathBuf> = ours.drain(..ours.len() - self.retain).map(|(_, p)| p).collect();
        for p in &gone {
            std::fs::remove_dir_all(p)?;
        }
        Ok(gone)
    }

    fn push(&mut self, t: Telemetry) {
        if self.ring.len() == self.keep {
            self.ring.pop_front();
        }
        self.ring.push_back(t);
    }

    /// Runs until told to close or the hub goes away.
    pub fn run(mut self, steps: Receiver<Telemetry>, control: Receiver<SnapshotMsg>) {
        loop {
            select! {
                recv(steps) -> t => match t {
                    Ok(t) => self.push(t),
                    Err(_) => return,
                },
                recv(control) -> msg => match msg {
                    Ok(SnapshotMsg::Trip { manifest, event }) => {
                        // every step up to the trip was queued before the loop reported it
                        while let Ok(t) = steps.try_recv() {
                            self.push(t);
                        }
                        match self.write(*manifest, event) {
                            Ok(dir) => {
                                tracing::warn!("safety trip: the last {} steps are in {}", self.ring.len(), dir.display());
                                self.written.push(dir);
                                match self.prune() {
                                    Ok(gone) if !gone.is_empty() => tracing::info!("removed {} old trip snapshots (recorder.keep_snapshots = {})", gone.len(), self.retain),
                                    Ok(_) => {}
                                    Err(e) => tracing::error!("cannot remove old trip snapshots: {e}"),
                                }
                            }
                            Err(e) => tracing::error!("cannot write the trip snapshot: {e}"),
                        }
                    }
                    Ok(SnapshotMsg::Close) | Err(_) => return,
                },
            }
        }
    }

    /// Writes the ring as a recording; returns its folder.
    fn write(&self, mut manifest: RunManifest, event: EventMsg) -> std::io::Result<PathBuf> {
        let Some(first) = self.ring.front().copied() else { return Err(std::io::Error::other("no steps yet")) };
        let rows: Vec<Row> = self.ring.iter().map(|t| Row { t_s: t.t_s - first.t_s, seq: t.seq, ..Row::of(&t.sample) }).collect();
        let span = rows.last().map_or(0.0, |r| r.t_s);
        let trip_at = (event.t_s - first.t_s).max(0.0);
        let now = SystemTime::now();
        let started = now.checked_sub(std::time::Duration::from_secs_f64(trip_at.max(span))).unwrap_or(now);
        let stamp: String = humantime::format_rfc3339_seconds(now).to_string().chars().filter(|c| c.is_ascii_alphanumeric()).collect();
        let code = event.code.clone().unwrap_or_else(|| "safety.trip".into());
        let base = format!("{stamp}-{}", code.replace(|c: char| !c.is_ascii_alphanumeric(), "_"));
        let mut id = base.clone();
        let mut n = 1;
        while self.dir.join(&id).exists() {
            n += 1;
            id = format!("{base}-{n}");
        }
        let dir = self.dir.join(&id);
        std::fs::create_dir_all(&dir)?;
        manifest.run_id = id;
        manifest.status = "snapshot".into();
        manifest.stop_code = Some(code);
        manifest.samples = rows.len() as u64;
        manifest.planned_samples = rows.len() as u64;
        manifest.started_at = humantime::format_rfc3339_millis(started).to_string();
        manifest.stopped_at = Some(humantime::format_rfc3339_millis(now).to_string());
        manifest.columns = run_csv::COLUMNS.iter().map(|c| c.to_string()).collect();
        let recorded = RecordedEvent { event, run_t_s: trip_at };
        std::fs::write(dir.join("samples.csv"), run_csv::rows_to_csv(&rows))?;
        let mut line = serde_json::to_string(&recorded).map_err(std::io::Error::other)?;
        line.push('\n');
        std::fs::write(dir.join("events.jsonl"), line)?;
        if self.mcap {
            let file = BufWriter::new(File::create(dir.join(run_mcap::FILE_NAME))?);
            let write = || -> Result<BufWriter<File>, run_mcap::RunMcapError> {
                let mut w = RunWriter::new(file, &manifest, false)?;
                for r in &rows {
                    w.row(r)?;
                }
                w.event(&recorded)?;
                w.finish(&manifest)
            };
            let mut file = write().map_err(std::io::Error::other)?;
            file.flush()?;
        }
        write_json_atomic(&dir.join("manifest.json"), &manifest)?;
        Ok(dir)
    }
}

/// Whether `name` is a folder name [`Snapshots::write`] gives: a UTC time
/// stamp `YYYYMMDDTHHMMSSZ`, `-`, the trip's code (and `-<n>` when taken).
fn is_snapshot_name(name: &str) -> bool {
    let b = name.as_bytes();
    b.len() > 17
        && b[..8].iter().all(u8::is_ascii_digit)
        && b[8] == b'T'
        && b[9..15].iter().all(u8::is_ascii_digit)
        && b[15] == b'Z'
        && b[16] == b'-'
        && b[17..].iter().all(|c| c.is_ascii_alphanumeric() || *c == b'_' || *c == b'-')
}

/// A snapshot folder's place in time: its stamp, then the `-<n>` a second
/// trip in the same second was given (codes never hold a `-`).
fn snapshot_order(name: &str) -> (&str, u64) {
    let n = name.rsplit_once('-').filter(|(head, _)| head.len() > 16).and_then(|(_, n)| n.parse().ok()).unwrap_or(1);
    (&name[..16], n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use fingerlab_control::sim::Sample;

    #[test]
    fn the_ring_keeps_the_last_seconds_and_a_trip_writes_them() {
        let data = tempfile::tempdir().unwrap();
        let (tx, rx) = crossbeam_channel::bounded(10_000);
        let (ctl_tx, ctl_rx) = crossbeam_channel::bounded(4);
        let snaps = Snapshots::new(data.path(), 1.0, 0.01, true);
        for k in 0..350u64 {
            let sample = Sample { seq: k, t_s: k as f64 * 0.01, angle_rad: k as f64, ..Sample::default() };
            tx.send(Telemetry { seq: 1000 + k, t_s: 5.0 + k as f64 * 0.01, run: None, sample, has_pressure: true, has_truth: true }).unwrap();
        }
        let manifest: RunManifest = serde_json::from_value(serde_json::json!({
            "schema": 1, "run_id": "", "run_number": 0, "rig": "twin", "label": null, "started_by": "safety",
            "method": "proposed", "gains": {"k": 1.0, "lambda": 1.0, "kp": 1.0, "kd": 0.0, "k_s": 1.0},
            "reference": {"points": 3, "duration_s": 1.0, "max_angle_rad": 0.5}, "dt_s": 0.01, "seed": 7,
            "backend": "twin", "twin": null, "version": "0", "started_at": "", "stopped_at": null,
            "status": "", "stop_code": null, "samples": 0, "planned_samples": 0, "dropped_samples": 0, "columns": []
        }))
        .unwrap();
        let event = EventMsg {
            schema: 1,
            t_s: 8.49,
            time: String::new(),
            kind: "safety_trip".into(),
            code: Some("safety.camera_lost".into()),
            message: "lost".into(),
            seq: Some(1349),
        };
        ctl_tx.send(SnapshotMsg::Trip { manifest: Box::new(manifest), event }).unwrap();
        ctl_tx.send(SnapshotMsg::Close).unwrap();
        snaps.run(rx, ctl_rx);
        let folders: Vec<_> = std::fs::read_dir(data.path().join("snapshots")).unwrap().flatten().collect();
        assert_eq!(folders.len(), 1);
        let dir = folders[0].path();
        assert!(dir.file_name().unwrap().to_str().unwrap().ends_with("-safety_camera_lost"));
        let table = run_csv::Table::parse(&std::fs::read_to_string(dir.join("samples.csv")).unwrap()).unwrap();
        let seq = table.column("seq").unwrap();
        assert_eq!((seq.len(), seq[0], seq[99]), (100, 1250.0, 1349.0));
        assert_eq!(table.column("angle_rad").unwrap()[99], 349.0);
        let m: RunManifest = serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
        assert_eq!((m.status.as_str(), m.stop_code.as_deref(), m.samples), ("snapshot", Some("safety.camera_lost"), 100));
        let mcap = run_mcap::read(&std::fs::read(dir.join("run.mcap")).unwrap()).unwrap();
        assert_eq!(mcap.rows, Row::all(&table).unwrap());
        assert!((mcap.events[0].run_t_s - 0.99).abs() < 1e-9);
    }

    #[test]
    fn only_the_newest_snapshots_are_kept_and_nothing_else_is_touched() {
        let data = tempfile::tempdir().unwrap();
        let dir = data.path().join("snapshots");
        let ours = [
            "20261218T100000Z-safety_camera_lost",
            "20261218T100000Z-safety_camera_lost-2",
            "20261218T100000Z-safety_camera_lost-10",
            "20261217T235959Z-safety_deadline_missed",
            "20261218T100001Z-safety_backend_silent",
        ];
        for name in ours {
            std::fs::create_dir_all(dir.join(name)).unwrap();
            std::fs::write(dir.join(name).join("manifest.json"), "{}").unwrap();
        }
        // not the thread's: a folder of another name, one without a manifest, a file
        std::fs::create_dir_all(dir.join("notes")).unwrap();
        std::fs::write(dir.join("notes").join("manifest.json"), "{}").unwrap();
        std::fs::create_dir_all(dir.join("20261201T000000Z-half_written")).unwrap();
        std::fs::write(dir.join("20261201T000000Z-file"), "x").unwrap();
        let snaps = Snapshots::new(data.path(), 1.0, 0.01, false).keeping(2);
        let mut gone: Vec<String> = snaps.prune().unwrap().iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        gone.sort();
        assert_eq!(gone, [ours[3], ours[0], ours[1]].iter().map(|s| s.to_string()).collect::<Vec<_>>());
        let mut left: Vec<String> = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
        left.sort();
        assert_eq!(left, ["20261201T000000Z-file", "20261201T000000Z-half_written", ours[2], ours[4], "notes"]);
        // within the limit nothing goes; 0 keeps all
        assert!(snaps.prune().unwrap().is_empty());
        assert!(Snapshots::new(data.path(), 1.0, 0.01, false).keeping(0).prune().unwrap().is_empty());
        assert!(!is_snapshot_name("20261218T100000Z") && !is_snapshot_name("2026121xT100000Z-a") && is_snapshot_name(ours[2]));
    }
}
