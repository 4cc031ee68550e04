//! The run MCAP (docs/RECORDING.md): a recorded run as the robotics tools
//! open it — Foxglove, Lichtblick, and the MCAP readers in Python, C++, Rust
//! and TypeScript. The server's recorder writes `run.mcap` beside
//! `samples.csv`; `fingerlab export` turns either into the other.
//!
//! One channel per stream, JSON messages with a JSON Schema each, so a viewer
//! plots every numeric field without a plugin:
//!
//! | topic | schema | fields |
//! |---|---|---|
//! | `/fingerlab/<rig>/angle` | `fingerlab.Angle` | `seq`, `t_s`, `reference_rad`, `angle_rad`, `error_rad`, `true_angle_rad`, `disturbance_rad` |
//! | `/fingerlab/<rig>/pressure` | `fingerlab.Pressure` | `seq`, `t_s`, `command_kpa`, `pressure_kpa` |
//! | `/fingerlab/<rig>/state` | `fingerlab.ControllerState` | `seq`, `t_s`, `nominal_rad`, `f_rad`, `r_a_rad` |
//! | `/fingerlab/<rig>/events` | `fingerlab.Event` | the live event (`EventMsg`) and `run_t_s` |
//! | `/fingerlab/<rig>/log` | `foxglove.Log` | the same events as a log (Foxglove's Log panel) |
//! | `/fingerlab/<rig>/camera` | `foxglove.CompressedImage` | annotated JPEG frames, when enabled |
//!
//! The three sample channels together hold exactly the run CSV's twelve
//! columns (`run_csv::Row`), as the same `f64`s: JSON numbers are written in
//! the shortest form that reads back to the same value, and read with
//! serde_json's `float_roundtrip`. A message's log time is the run's start
//! (`started_at` of the manifest) plus the sample's `t_s`. The manifest is the
//! metadata record `fingerlab.manifest` (key `json`), written when the run
//! starts and again, complete, when it ends; readers take the last one.
//!
//! Chunks are ended by the writer's owner at least every second
//! ([`RunWriter::flush`]), so a file cut by a crash reads up to its last
//! complete chunk ([`read`] says `complete: false`).

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use serde::{Deserialize, Serialize};

use crate::run_csv::Row;
use crate::{EventMsg, RunManifest};

/// The file name of a run's MCAP in its folder.
pub const FILE_NAME: &str = "run.mcap";
/// The metadata record that holds the manifest.
pub const MANIFEST_METADATA: &str = "fingerlab.manifest";

/// The streams of a run MCAP.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Reference, angle, error, truth.
    Angle,
    /// Command and pressure.
    Pressure,
    /// The controller's inner signals.
    State,
    /// Events.
    Events,
    /// The events as `foxglove.Log` lines.
    Log,
    /// Annotated camera frames.
    Camera,
}

impl Stream {
    /// Every stream, in channel order.
    pub const ALL: [Stream; 6] = [Stream::Angle, Stream::Pressure, Stream::State, Stream::Events, Stream::Log, Stream::Camera];

    /// The last part of the topic.
    pub fn name(self) -> &'static str {
        match self {
            Stream::Angle => "angle",
            Stream::Pressure => "pressure",
            Stream::State => "state",
            Stream::Events => "events",
            Stream::Log => "log",
            Stream::Camera => "camera",
        }
    }

    /// The topic of this stream for rig `rig`.
    pub fn topic(self, rig: &str) -> String {
        format!("/fingerlab/{rig}/{}", self.name())
    }

    /// The schema's name.
    pub fn schema_name(self) -> &'static str {
        match self {
            Stream::Angle => "fingerlab.Angle",
            Stream::Pressure => "fingerlab.Pressure",
            Stream::State => "fingerlab.ControllerState",
            Stream::Events => "fingerlab.Event",
            Stream::Log => "foxglove.Log",
            Stream::Camera => "foxglove.CompressedImage",
        }
    }

    /// The JSON Schema of the stream's messages.
    pub fn schema(self) -> &'static str {
        match self {
            Stream::Angle => ANGLE_SCHEMA,
            Stream::Pressure => PRESSURE_SCHEMA,
            Stream::State => STATE_SCHEMA,
            Stream::Events => EVENT_SCHEMA,
            Stream::Log => LOG_SCHEMA,
            Stream::Camera => IMAGE_SCHEMA,
        }
    }

    fn of_topic(topic: &str) -> Option<Stream> {
        let last = topic.rsplit('/').next()?;
        Stream::ALL.into_iter().find(|s| s.name() == last)
    }
}

const ANGLE_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "fingerlab.Angle",
  "description": "One control step: reference, measured angle and error (rad); true angle and disturbance are the twin's truth (0 on hardware).",
  "type": "object",
  "properties": {
    "seq": {"type": "integer", "minimum": 0, "description": "step of the run"},
    "t_s": {"type": "number", "description": "time since the run started (s)"},
    "reference_rad": {"type": "number"},
    "angle_rad": {"type": "number"},
    "error_rad": {"type": "number"},
    "true_angle_rad": {"type": "number"},
    "disturbance_rad": {"type": "number"}
  },
  "required": ["seq", "t_s", "reference_rad", "angle_rad", "error_rad", "true_angle_rad", "disturbance_rad"],
  "additionalProperties": false
}"#;

const PRESSURE_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "fingerlab.Pressure",
  "description": "One control step: the applied command and the measured pressure (kPa).",
  "type": "object",
  "properties": {
    "seq": {"type": "integer", "minimum": 0},
    "t_s": {"type": "number"},
    "command_kpa": {"type": "number"},
    "pressure_kpa": {"type": "number"}
  },
  "required": ["seq", "t_s", "command_kpa", "pressure_kpa"],
  "additionalProperties": false
}"#;

const STATE_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "fingerlab.ControllerState",
  "description": "One control step: the controller's inner signals (rad): nominal output y_a, F and r_a (control.md, eqs. 16-22).",
  "type": "object",
  "properties": {
    "seq": {"type": "integer", "minimum": 0},
    "t_s": {"type": "number"},
    "nominal_rad": {"type": "number"},
    "f_rad": {"type": "number"},
    "r_a_rad": {"type": "number"}
  },
  "required": ["seq", "t_s", "nominal_rad", "f_rad", "r_a_rad"],
  "additionalProperties": false
}"#;

const EVENT_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "fingerlab.Event",
  "description": "An event of the run, as the rig publishes it on fingerlab/<rig>/events, with its time in the run.",
  "type": "object",
  "properties": {
    "schema": {"type": "integer"},
    "t_s": {"type": "number", "description": "time since the server started (s)"},
    "time": {"type": "string", "description": "wall clock (RFC 3339)"},
    "kind": {"type": "string"},
    "code": {"type": ["string", "null"]},
    "message": {"type": "string"},
    "seq": {"type": ["integer", "null"]},
    "run_t_s": {"type": "number", "description": "time since the run started (s)"}
  },
  "required": ["schema", "t_s", "time", "kind", "code", "message", "seq", "run_t_s"],
  "additionalProperties": false
}"#;

const LOG_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "foxglove.Log",
  "description": "A log message",
  "type": "object",
  "properties": {
    "timestamp": {
      "type": "object",
      "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
      "required": ["sec", "nsec"]
    },
    "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5], "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
    "message": {"type": "string"},
    "name": {"type": "string"},
    "file": {"type": "string"},
    "line": {"type": "integer", "minimum": 0}
  },
  "required": ["timestamp", "level", "message", "name", "file", "line"]
}"#;

const IMAGE_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "foxglove.CompressedImage",
  "description": "A compressed image",
  "type": "object",
  "properties": {
    "timestamp": {
      "type": "object",
      "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
      "required": ["sec", "nsec"]
    },
    "frame_id": {"type": "string"},
    "data": {"type": "string", "contentEncoding": "base64"},
    "format": {"type": "string"}
  },
  "required": ["timestamp", "frame_id", "data", "format"]
}"#;

/// `/fingerlab/<rig>/angle`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AngleRecord {
    /// Step of the run.
    pub seq: u64,
    /// Time since the run started (s).
    pub t_s: f64,
    /// r (rad).
    pub reference_rad: f64,
    /// y (rad).
    pub angle_rad: f64,
    /// r - y (rad).
    pub error_rad: f64,
    /// Twin truth (rad).
    pub true_angle_rad: f64,
    /// Twin truth (rad).
    pub disturbance_rad: f64,
}

/// `/fingerlab/<rig>/pressure`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PressureRecord {
    /// Step of the run.
    pub seq: u64,
    /// Time since the run started (s).
    pub t_s: f64,
    /// u (kPa).
    pub command_kpa: f64,
    /// Pressure (kPa).
    pub pressure_kpa: f64,
}

/// `/fingerlab/<rig>/state`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateRecord {
    /// Step of the run.
    pub seq: u64,
    /// Time since the run started (s).
    pub t_s: f64,
    /// y_a (rad).
    pub nominal_rad: f64,
    /// F (rad).
    pub f_rad: f64,
    /// r_a (rad).
    pub r_a_rad: f64,
}

/// An event as recorded (`events.jsonl`, `/fingerlab/<rig>/events`): the
/// live event and its time in the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedEvent {
    /// The event as it went out live.
    #[serde(flatten)]
    pub event: EventMsg,
    /// Time since the run started (s); 0 for events before its first step.
    #[serde(default)]
    pub run_t_s: f64,
}

/// The three sample records of one row.
pub fn split(r: &Row) -> (AngleRecord, PressureRecord, StateRecord) {
    (
        AngleRecord {
            seq: r.seq,
            t_s: r.t_s,
            reference_rad: r.reference_rad,
            angle_rad: r.angle_rad,
            error_rad: r.error_rad,
            true_angle_rad: r.true_angle_rad,
            disturbance_rad: r.disturbance_rad,
        },
        PressureRecord { seq: r.seq, t_s: r.t_s, command_kpa: r.command_kpa, pressure_kpa: r.pressure_kpa },
        StateRecord { seq: r.seq, t_s: r.t_s, nominal_rad: r.nominal_rad, f_rad: r.f_rad, r_a_rad: r.r_a_rad },
    )
}

/// The row the three records make.
pub fn join(a: &AngleRecord, p: &PressureRecord, s: &StateRecord) -> Row {
    Row {
        t_s: a.t_s,
        reference_rad: a.reference_rad,
        angle_rad: a.angle_rad,
        nominal_rad: s.nominal_rad,
        error_rad: a.error_rad,
        f_rad: s.f_rad,
        command_kpa: p.command_kpa,
        pressure_kpa: p.pressure_kpa,
        true_angle_rad: a.true_angle_rad,
        disturbance_rad: a.disturbance_rad,
        r_a_rad: s.r_a_rad,
        seq: a.seq,
    }
}

/// A run MCAP that cannot be written or read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct RunMcapError {
    /// Stable code: `mcap.write_failed`, `mcap.unreadable`, `mcap.bad_message`, `mcap.no_manifest`.
    pub code: &'static str,
    /// What is wrong.
    pub message: String,
}

fn write_failed(e: impl std::fmt::Display) -> RunMcapError {
    RunMcapError { code: "mcap.write_failed", message: format!("cannot write the MCAP: {e}") }
}

/// The run's start as nanoseconds since the Unix epoch (0 if `started_at` is not RFC 3339).
pub fn start_ns(manifest: &RunManifest) -> u64 {
    humantime::parse_rfc3339_weak(&manifest.started_at)
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Writes a run MCAP.
pub struct RunWriter<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    channels: [Option<u16>; 6],
    base_ns: u64,
    sequence: u32,
    json: Vec<u8>,
}

impl<W: Write + Seek> std::fmt::Debug for RunWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunWriter").field("base_ns", &self.base_ns).field("sequence", &self.sequence).finish()
    }
}

impl<W: Write + Seek> RunWriter<W> {
    /// Starts a run MCAP on `w`: header, schemas, channels and the manifest
    /// as it is at the start. `camera` adds the camera channel.
    pub fn new(w: W, manifest: &RunManifest, camera: bool) -> Result<Self, RunMcapError> {
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(4 << 20))
            .profile("")
            .library(format!("fingerlab {}", env!("CARGO_PKG_VERSION")));
        let mut mcap = options.create(w).map_err(write_failed)?;
        let mut channels = [None; 6];
        for (k, stream) in Stream::ALL.into_iter().enumerate() {
            if stream == Stream::Camera && !camera {
                continue;
            }
            let schema = mcap.add_schema(stream.schema_name(), "jsonschema", stream.schema().as_bytes()).map_err(write_failed)?;
            channels[k] = Some(mcap.add_channel(schema, &stream.topic(&manifest.rig), "json", &BTreeMap::new()).map_err(write_failed)?);
        }
        let mut this = Self { mcap, channels, base_ns: start_ns(manifest), sequence: 0, json: Vec::with_capacity(512) };
        this.manifest(manifest)?;
        Ok(this)
    }

    fn log_time(&self, t_s: f64) -> u64 {
        self.base_ns.saturating_add((t_s.max(0.0) * 1e9).round() as u64)
    }

    fn put(&mut self, stream: Stream, t_s: f64, value: &impl Serialize) -> Result<(), RunMcapError> {
        self.json.clear();
        serde_json::to_writer(&mut self.json, value).map_err(write_failed)?;
        let Some(channel_id) = self.channels[stream as usize] else {
            return Err(RunMcapError { code: "mcap.write_failed", message: format!("this MCAP was opened without the {} channel", stream.name()) });
        };
        let time = self.log_time(t_s);
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader { channel_id, sequence: self.sequence, log_time: time, publish_time: time };
        self.mcap.write_to_known_channel(&header, &self.json).map_err(write_failed)
    }

    /// One sample, as its three records.
    pub fn row(&mut self, r: &Row) -> Result<(), RunMcapError> {
        let (a, p, s) = split(r);
        self.put(Stream::Angle, r.t_s, &a)?;
        self.put(Stream::Pressure, r.t_s, &p)?;
        self.put(Stream::State, r.t_s, &s)
    }

    /// One event, and its log line.
    pub fn event(&mut self, e: &RecordedEvent) -> Result<(), RunMcapError> {
        self.put(Stream::Events, e.run_t_s, e)?;
        let time = self.log_time(e.run_t_s);
        let level = match e.event.kind.as_str() {
            "safety_trip" | "estop" => 4,
            "rejected" | "fault_injected" => 3,
            _ => 2,
        };
        let code = e.event.code.as_deref().map(|c| format!(" [{c}]")).unwrap_or_default();
        let line = serde_json::json!({
            "timestamp": {"sec": time / 1_000_000_000, "nsec": time % 1_000_000_000},
            "level": level,
            "message": format!("{}{code}", e.event.message),
            "name": e.event.kind,
            "file": "",
            "line": 0,
        });
        self.put(Stream::Log, e.run_t_s, &line)
    }

    /// One annotated camera frame (JPEG) at run time `t_s`; needs the camera channel.
    pub fn jpeg(&mut self, t_s: f64, jpeg: &[u8], frame_id: &str) -> Result<(), RunMcapError> {
        use base64::Engine as _;
        let time = self.log_time(t_s);
        let image = serde_json::json!({
            "timestamp": {"sec": time / 1_000_000_000, "nsec": time % 1_000_000_000},
            "frame_id": frame_id,
            "data": base64::engine::general_purpose::STANDARD.encode(jpeg),
            "format": "jpeg",
        });
        self.put(Stream::Camera, t_s, &image)
    }

    /// The manifest as it is now, as a metadata record (readers take the last).
    pub fn manifest(&mut self, m: &RunManifest) -> Result<(), RunMcapError> {
        let json = serde_json::to_string(m).map_err(write_failed)?;
        self.mcap
            .write_metadata(&mcap::records::Metadata { name: MANIFEST_METADATA.into(), metadata: BTreeMap::from([("json".to_string(), json)]) })
            .map_err(write_failed)
    }

    /// Ends the current chunk and flushes it to `W`: a crash after this keeps everything written so far.
    pub fn flush(&mut self) -> Result<(), RunMcapError> {
        self.mcap.flush().map_err(write_failed)
    }

    /// Writes the final manifest and the summary; returns `W`.
    pub fn finish(mut self, m: &RunManifest) -> Result<W, RunMcapError> {
        self.manifest(m)?;
        self.mcap.finish().map_err(write_failed)?;
        Ok(self.mcap.into_inner())
    }
}

/// What a run MCAP holds.
#[derive(Debug, Clone, PartialEq)]
pub struct RunMcap {
    /// The last manifest in the file.
    pub manifest: Option<RunManifest>,
    /// Every complete sample, in step order.
    pub rows: Vec<Row>,
    /// Every event, in file order.
    pub events: Vec<RecordedEvent>,
    /// Camera frames.
    pub frames: u64,
    /// Whether the file ends properly (false: cut short, read up to its last complete chunk).
    pub complete: bool,
}

/// The three records of one step as they are found.
type Parts = (Option<AngleRecord>, Option<PressureRecord>, Option<StateRecord>);

/// Reads a run MCAP, also one cut short by a crash (up to its last complete chunk).
pub fn read(bytes: &[u8]) -> Result<RunMcap, RunMcapError> {
    let unreadable = |e: mcap::McapError| RunMcapError { code: "mcap.unreadable", message: format!("not a readable MCAP: {e}") };
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(RunMcapError { code: "mcap.unreadable", message: "not an MCAP file (no MCAP magic at its start)".into() });
    }
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let complete = mcap::read::footer(bytes).is_ok();
    let mut manifest = None;
    let bad = |what: &str, e: serde_json::Error| RunMcapError { code: "mcap.bad_message", message: format!("{what}: {e}") };
    for record in mcap::read::LinearReader::new_with_options(bytes, options).map_err(unreadable)? {
        match record {
            Ok(mcap::records::Record::Metadata(m)) if m.name == MANIFEST_METADATA => {
                if let Some(json) = m.metadata.get("json") {
                    manifest = Some(serde_json::from_str::<RunManifest>(json).map_err(|e| bad("the manifest metadata", e))?);
                }
            }
            Ok(_) => {}
            Err(_) => break, // cut short: what came before stands
        }
    }
    let mut parts: BTreeMap<u64, Parts> = BTreeMap::new();
    let mut events = vec![];
    let mut frames = 0;
    for message in mcap::MessageStream::new_with_options(bytes, options).map_err(unreadable)? {
        let Ok(message) = message else { break };
        let data: &[u8] = &message.data;
        match Stream::of_topic(&message.channel.topic) {
            Some(Stream::Angle) => {
                let a: AngleRecord = serde_json::from_slice(data).map_err(|e| bad("an angle message", e))?;
                parts.entry(a.seq).or_default().0 = Some(a);
            }
            Some(Stream::Pressure) => {
                let p: PressureRecord = serde_json::from_slice(data).map_err(|e| bad("a pressure message", e))?;
                parts.entry(p.seq).or_default().1 = Some(p);
            }
            Some(Stream::State) => {
                let s: StateRecord = serde_json::from_slice(data).map_err(|e| bad("a state message", e))?;
                parts.entry(s.seq).or_default().2 = Some(s);
            }
            Some(Stream::Events) => events.push(serde_json::from_slice(data).map_err(|e| bad("an event message", e))?),
            Some(Stream::Camera) => frames += 1,
            Some(Stream::Log) | None => {}
        }
    }
    let rows = parts.values().filter_map(|(a, p, s)| Some(join(a.as_ref()?, p.as_ref()?, s.as_ref()?))).collect();
    Ok(RunMcap { manifest, rows, events, frames, complete })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest() -> RunManifest {
        serde_json::from_value(serde_json::json!({
            "schema": 1, "run_id": "r1", "run_number": 1, "rig": "twin", "label": null, "started_by": "ada",
            "method": "proposed", "gains": {"k": 1.0, "lambda": 1.0, "kp": 1.0, "kd": 0.0, "k_s": 1.0},
            "reference": {"points": 3, "duration_s": 1.0, "max_angle_rad": 0.5}, "dt_s": 0.02, "seed": 7,
            "backend": "twin", "twin": null, "version": "0", "started_at": "2026-12-18T10:00:00Z", "stopped_at": null,
            "status": "running", "stop_code": null, "samples": 0, "planned_samples": 50, "dropped_samples": 0,
            "columns": []
        }))
        .unwrap()
    }

    fn row(k: u64) -> Row {
        let x = k as f64 * 0.1 + 1.0 / 3.0;
        Row {
            t_s: k as f64 * 0.02,
            reference_rad: x,
            angle_rad: x.sin(),
            nominal_rad: x.cos(),
            error_rad: x - x.sin(),
            f_rad: 1e-17 * x,
            command_kpa: 123.456_789_012_345_67 * x,
            pressure_kpa: x.exp(),
            true_angle_rad: -x,
            disturbance_rad: x.sqrt(),
            r_a_rad: x / 7.0,
            seq: k,
        }
    }

    #[test]
    fn rows_events_and_manifest_read_back_bit_for_bit() {
        let m = manifest();
        let mut w = RunWriter::new(std::io::Cursor::new(Vec::new()), &m, true).unwrap();
        let rows: Vec<Row> = (0..300).map(row).collect();
        for (k, r) in rows.iter().enumerate() {
            w.row(r).unwrap();
            if k % 50 == 0 {
                w.flush().unwrap();
            }
        }
        let event = RecordedEvent {
            event: EventMsg {
                schema: 1,
                t_s: 12.5,
                time: "2026-12-18T10:00:01.000Z".into(),
                kind: "run_stop".into(),
                code: None,
                message: "done".into(),
                seq: Some(3),
            },
            run_t_s: 5.98,
        };
        w.event(&event).unwrap();
        w.jpeg(1.0, &[0xff, 0xd8, 0xff, 0xd9], "camera").unwrap();
        let mut end = m.clone();
        end.status = "completed".into();
        end.samples = 300;
        let bytes = w.finish(&end).unwrap().into_inner();
        let run = read(&bytes).unwrap();
        assert!(run.complete);
        assert_eq!(run.rows, rows);
        assert_eq!(run.events, vec![event]);
        assert_eq!(run.frames, 1);
        assert_eq!(run.manifest, Some(end));
    }

    /// A cursor that tells how far it has been written.
    struct Tracked(std::io::Cursor<Vec<u8>>, std::rc::Rc<std::cell::Cell<u64>>);
    impl Write for Tracked {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            let n = self.0.write(b)?;
            self.1.set(self.1.get().max(self.0.position()));
            Ok(n)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    impl Seek for Tracked {
        fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
            self.0.seek(to)
        }
    }

    #[test]
    fn a_file_cut_anywhere_reads_up_to_its_last_complete_chunk() {
        let m = manifest();
        let written = std::rc::Rc::new(std::cell::Cell::new(0u64));
        let mut w = RunWriter::new(Tracked(std::io::Cursor::new(Vec::new()), written.clone()), &m, false).unwrap();
        let mut ends = vec![];
        for k in 0..200 {
            w.row(&row(k)).unwrap();
            if k % 40 == 39 {
                w.flush().unwrap();
                ends.push((written.get(), k + 1));
            }
        }
        let bytes = w.finish(&m).unwrap().0.into_inner();
        for cut in (0..bytes.len()).step_by(97) {
            let Ok(run) = read(&bytes[..cut]) else { continue };
            let whole = ends.iter().filter(|(at, _)| *at <= cut as u64).map(|(_, n)| *n).max().unwrap_or(0);
            assert!(run.rows.len() as u64 >= whole, "cut at {cut}: {} rows, {whole} were flushed", run.rows.len());
            assert_eq!(run.rows, (0..run.rows.len() as u64).map(row).collect::<Vec<_>>());
            assert!(!run.complete || cut == bytes.len());
        }
    }

    #[test]
    fn what_is_not_an_mcap_is_refused() {
        for bytes in [&b""[..], b"t_s,angle_rad\n0,1\n", b"\x89MCA"] {
            assert_eq!(read(bytes).unwrap_err().code, "mcap.unreadable");
        }
    }

    #[test]
    fn each_record_has_exactly_its_schema_properties() {
        let props = |s: Stream| -> Vec<String> {
            let v: serde_json::Value = serde_json::from_str(s.schema()).unwrap();
            let mut keys: Vec<String> = v["properties"].as_object().unwrap().keys().cloned().collect();
            keys.sort();
            keys
        };
        let keys = |v: serde_json::Value| -> Vec<String> {
            let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
            k.sort();
            k
        };
        let (a, p, s) = split(&row(1));
        assert_eq!(keys(serde_json::to_value(a).unwrap()), props(Stream::Angle));
        assert_eq!(keys(serde_json::to_value(p).unwrap()), props(Stream::Pressure));
        assert_eq!(keys(serde_json::to_value(s).unwrap()), props(Stream::State));
        let e = RecordedEvent {
            event: EventMsg { schema: 1, t_s: 0.0, time: String::new(), kind: String::new(), code: None, message: String::new(), seq: None },
            run_t_s: 0.0,
        };
        assert_eq!(keys(serde_json::to_value(e).unwrap()), props(Stream::Events));
        for stream in Stream::ALL {
            let v: serde_json::Value = serde_json::from_str(stream.schema()).unwrap();
            assert_eq!(v["title"], stream.schema_name());
        }
    }
}
