//! Reading recorded runs back: the list, one manifest, one run's samples.
//! A run cut short by a crash is still readable: its samples up to the last
//! complete line, and a manifest marked `interrupted` at the next start.

use fingerlab_proto::ErrorCode;
use std::path::{Path, PathBuf};

use fingerlab_proto::ProtoError;

use crate::recorder::{RunManifest, write_json_atomic};

/// The run archive of one data folder.
#[derive(Debug, Clone)]
pub struct Runs {
    dir: PathBuf,
}

fn check_id(id: &str) -> Result<(), ProtoError> {
    let ok = !id.is_empty() && id.len() <= 128 && id.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if ok { Ok(()) } else { Err(ProtoError::new(ErrorCode::RunsBadId, format!("'{id}' is not a run id")).field("run_id")) }
}

impl Runs {
    /// Runs under `<data_dir>/runs`.
    pub fn new(data_dir: &Path) -> Self {
        Self { dir: data_dir.join("runs") }
    }

    /// Trip snapshots under `<data_dir>/snapshots` (the same files as a run; `crate::snapshots`).
    pub fn snapshots(data_dir: &Path) -> Self {
        Self { dir: data_dir.join("snapshots") }
    }

    /// Every run's manifest, oldest first.
    pub fn list(&self) -> Vec<RunManifest> {
        let Ok(entries) = std::fs::read_dir(&self.dir) else { return vec![] };
        let mut out: Vec<RunManifest> =
            entries.flatten().filter_map(|e| std::fs::read(e.path().join("manifest.json")).ok()).filter_map(|b| serde_json::from_slice(&b).ok()).collect();
        out.sort_by(|a, b| a.run_id.cmp(&b.run_id));
        out
    }

    /// One run's manifest.
    pub fn manifest(&self, id: &str) -> Result<RunManifest, ProtoError> {
        check_id(id)?;
        let bytes = std::fs::read(self.dir.join(id).join("manifest.json"))
            .map_err(|_| ProtoError::new(ErrorCode::RunsNotFound, format!("no run '{id}'")).field("run_id"))?;
        serde_json::from_slice(&bytes).map_err(|e| ProtoError::new(ErrorCode::RunsCorrupt, format!("run '{id}': manifest unreadable: {e}")))
    }

    /// One run's samples as CSV text, up to the last complete line.
    pub fn samples(&self, id: &str) -> Result<String, ProtoError> {
        self.manifest(id)?;
        let mut text = std::fs::read_to_string(self.dir.join(id).join("samples.csv"))
            .map_err(|e| ProtoError::new(ErrorCode::RunsCorrupt, format!("run '{id}': samples unreadable: {e}")))?;
        if let Some(end) = text.rfind('\n') {
            text.truncate(end + 1);
        }
        Ok(text)
    }

    /// One of a run's recorded files (`manifest.json`, `samples.csv`, `events.jsonl`, `run.mcap`) and its content type.
    pub fn file(&self, id: &str, name: &str) -> Result<(Vec<u8>, &'static str), ProtoError> {
        self.manifest(id)?;
        let content_type = match name {
            "manifest.json" => "application/json",
            "samples.csv" => "text/csv",
            "events.jsonl" => "application/jsonl",
            fingerlab_proto::run_mcap::FILE_NAME => "application/octet-stream",
            _ => {
                return Err(ProtoError::new(
                    ErrorCode::RunsNotFound,
                    format!("a run has manifest.json, samples.csv, events.jsonl and {}, not '{name}'", fingerlab_proto::run_mcap::FILE_NAME),
                )
                .field("name"));
            }
        };
        let bytes =
            std::fs::read(self.dir.join(id).join(name)).map_err(|e| ProtoError::new(ErrorCode::RunsCorrupt, format!("run '{id}': {name} unreadable: {e}")))?;
        Ok((bytes, content_type))
    }

    /// Marks runs left `running` by a crashed server as `interrupted`, with the
    /// samples actually on disk. Returns their ids.
    pub fn recover_interrupted(&self) -> Vec<String> {
        let mut fixed = vec![];
        for mut m in self.list().into_iter().filter(|m| m.status == "running") {
            let lines = self.samples(&m.run_id).map(|t| t.lines().count().saturating_sub(1) as u64).unwrap_or(0);
            m.samples = lines;
            m.status = "interrupted".into();
            m.stop_code = Some("run.interrupted".into());
            if write_json_atomic(&self.dir.join(&m.run_id).join("manifest.json"), &m).is_ok() {
                fixed.push(m.run_id);
            }
        }
        fixed
    }
}
