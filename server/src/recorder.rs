//! The recorder (docs/ARCHITECTURE.md, Recording): every run becomes a folder
//! `<data_dir>/runs/<run_id>/` with
//!
//! - `samples.csv`: every sample in the run CSV format of `fingerlab_proto::run_csv`
//!   (the same file `fingerlab sim` writes, so runs are scored and plotted alike);
//! - `events.jsonl`: every event during the run, one JSON object a line;
//! - `manifest.json`: rig, method, gains, reference, seed, twin, version,
//!   start and stop, status, sample count and dropped samples;
//! - `run.mcap` (unless `recorder.mcap = false`): the same samples, events
//!   and manifest as the robotics tools open them (`fingerlab_proto::run_mcap`),
//!   with annotated camera frames at `recorder.camera_frames_hz` (off by default).
//!
//! The CSV stays the project's own run format (the CLI reads and writes it;
//! a crash leaves every complete line readable with any tool); the MCAP is for
//! Foxglove, Lichtblick and the MCAP readers. `fingerlab export` converts
//! either into the other without loss.
//!
//! Writing happens on this thread, never on the loop's. Files are flushed to
//! the OS at least every `flush_interval` (0.5 s by default), and the MCAP's
//! chunk is ended then too, so a SIGKILL loses at most that much of either.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, select};
use fingerlab_control::sim::Sample;
use fingerlab_proto::EventMsg;

use crate::telemetry::Telemetry;
pub use fingerlab_proto::RunManifest;
use fingerlab_proto::run_csv::{self, Row};
use fingerlab_proto::run_mcap::{self, RecordedEvent, RunWriter};
use serde::Serialize;

/// A source of annotated camera frames (JPEG), when there is a camera.
pub type FrameSource = std::sync::Arc<dyn Fn() -> Option<Vec<u8>> + Send + Sync>;

/// What the recorder writes besides the CSV.
#[derive(Clone, Default)]
pub struct RecorderOptions {
    /// Write `run.mcap` beside `samples.csv`.
    pub mcap: bool,
    /// Camera frames into the MCAP per second (0: none).
    pub camera_frames_hz: f64,
    /// Where frames come from.
    pub frames: Option<FrameSource>,
}

impl std::fmt::Debug for RecorderOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecorderOptions").field("mcap", &self.mcap).field("camera_frames_hz", &self.camera_frames_hz).finish()
    }
}

/// Control messages to the recorder (samples come on their own channel).
#[derive(Debug)]
pub enum RecorderMsg {
    /// Open a run's files; then, if given, say so on the channel (the
    /// handler waits for it, so that the run id its reply names is readable
    /// at once: `runs`, `runs/<id>`, `fetch`).
    Start(Box<RunManifest>, Option<crossbeam_channel::Sender<()>>),
    /// An event during run `run`.
    Event {
        /// Run number.
        run: u64,
        /// The event.
        event: EventMsg,
    },
    /// Close run `run`.
    Stop {
        /// Run number.
        run: u64,
        /// Final status word.
        status: &'static str,
        /// Stop code.
        code: &'static str,
        /// Samples dropped on the way (loop counter delta).
        dropped: u64,
    },
    /// Close whatever is open and end the recorder thread.
    Close,
}

struct OpenRun {
    dir: PathBuf,
    manifest: RunManifest,
    samples: BufWriter<File>,
    events: BufWriter<File>,
    mcap: Option<RunWriter<BufWriter<File>>>,
    /// Loop step minus run step, known from the run's first step (events carry the loop's step).
    step_offset: Option<u64>,
    /// Run time of the last sample written.
    last_t_s: f64,
    /// Run time of the last camera frame written.
    last_frame_s: Option<f64>,
}

impl OpenRun {
    fn mcap_failed(&mut self, e: run_mcap::RunMcapError) {
        tracing::error!("recorder: {} of {}: {e}; the run goes on with the CSV only", e.code, self.manifest.run_id);
        self.mcap = None;
    }
}

/// Writes `value` to `path` atomically (temporary file, then rename).
pub fn write_json_atomic(path: &Path, value: &impl Serialize) -> std::io::Result<()> {
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, serde_json::to_vec_pretty(value).map_err(std::io::Error::other)?)?;
    std::fs::rename(&tmp, path)
}

/// The recorder thread's state.
pub struct Recorder {
    runs_dir: PathBuf,
    options: RecorderOptions,
    flush_every: Duration,
    open: HashMap<u64, OpenRun>,
    line: String,
    last_flush: Instant,
    /// Samples that arrived for no open run.
    pub orphans: u64,
}

impl Recorder {
    /// A recorder writing under `<data_dir>/runs`.
    pub fn new(data_dir: &Path, flush_every: Duration, options: RecorderOptions) -> std::io::Result<Self> {
        let runs_dir = data_dir.join("runs");
        std::fs::create_dir_all(&runs_dir)?;
        Ok(Self { runs_dir, options, flush_every, open: HashMap::new(), line: String::with_capacity(256), last_flush: Instant::now(), orphans: 0 })
    }

    /// Runs until both channels are closed.
    pub fn run(mut self, samples: Receiver<Telemetry>, control: Receiver<RecorderMsg>) {
        let tick = self.flush_every / 2;
        loop {
            select! {
                recv(samples) -> msg => match msg {
                    Ok(t) => self.telemetry(&t, &control),
                    Err(_) => { self.drain_control(&control); break; }
                },
                recv(control) -> msg => match msg {
                    Ok(RecorderMsg::Close) => {
                        while let Ok(t) = samples.try_recv() { self.telemetry(&t, &control); }
                        break;
                    }
                    Ok(m) => self.control(m, &samples, &control),
                    Err(_) => { while let Ok(t) = samples.try_recv() { self.telemetry(&t, &control); } break; }
                },
                default(tick) => {},
            }
            if self.last_flush.elapsed() >= self.flush_every {
                self.flush();
            }
        }
        // whatever is still open was cut short by shutdown
        let open: Vec<u64> = self.open.keys().copied().collect();
        for run in open {
            self.close(run, "interrupted", "run.interrupted", 0);
        }
    }

    fn drain_control(&mut self, control: &Receiver<RecorderMsg>) {
        loop {
            match control.recv_timeout(Duration::from_millis(10)) {
                Ok(m) => {
                    let (_, dead) = crossbeam_channel::bounded(0);
                    self.control(m, &dead, control)
                }
                Err(RecvTimeoutError::Timeout) | Err(RecvTimeoutError::Disconnected) => return,
            }
        }
    }

    /// A step from the hub: the recorder subscribes to the steps of runs only.
    fn telemetry(&mut self, t: &Telemetry, control: &Receiver<RecorderMsg>) {
        if let Some(run) = t.run {
            self.sample(run, t.sample, t.seq, control);
        }
    }

    fn sample(&mut self, run: u64, s: Sample, loop_seq: u64, control: &Receiver<RecorderMsg>) {
        if !self.open.contains_key(&run) {
            // its Start may still be queued behind: take control messages up to it
            while let Ok(m) = control.try_recv() {
                let (_, dead) = crossbeam_channel::bounded(0);
                self.control(m, &dead, control);
                if self.open.contains_key(&run) {
                    break;
                }
            }
        }
        let Some(open) = self.open.get_mut(&run) else {
            self.orphans += 1;
            return;
        };
        let row = Row::of(&s);
        self.line.clear();
        run_csv::push(&mut self.line, &row);
        if let Err(e) = open.samples.write_all(self.line.as_bytes()) {
            tracing::error!("recorder: cannot write {}: {e}", open.dir.display());
            return;
        }
        open.manifest.samples += 1;
        open.step_offset.get_or_insert(loop_seq.saturating_sub(s.seq));
        open.last_t_s = s.t_s;
        if let Some(w) = open.mcap.as_mut() {
            if let Err(e) = w.row(&row) {
                open.mcap_failed(e);
            }
        }
        self.frame(run, s.t_s);
    }

    /// A camera frame into the run's MCAP, when one is due.
    fn frame(&mut self, run: u64, t_s: f64) {
        let (hz, Some(frames)) = (self.options.camera_frames_hz, self.options.frames.as_ref()) else { return };
        let Some(open) = self.open.get_mut(&run) else { return };
        if hz <= 0.0 || open.mcap.is_none() || open.last_frame_s.is_some_and(|last| t_s - last < 1.0 / hz) {
            return;
        }
        open.last_frame_s = Some(t_s);
        let Some(jpeg) = frames() else { return };
        if let Some(w) = open.mcap.as_mut() {
            if let Err(e) = w.jpeg(t_s, &jpeg, "camera") {
                open.mcap_failed(e);
            }
        }
    }

    fn control(&mut self, msg: RecorderMsg, samples: &Receiver<Telemetry>, control: &Receiver<RecorderMsg>) {
        match msg {
            RecorderMsg::Start(manifest, opened) => {
                if let Err(e) = self.start(*manifest) {
                    tracing::error!("recorder: cannot open run: {e}");
                }
                if let Some(tx) = opened {
                    let _ = tx.send(());
                }
            }
            RecorderMsg::Event { run, event } => {
                if let Some(open) = self.open.get_mut(&run) {
                    // at its step of the run, when it came from the loop; else at the last sample so far
                    let run_t_s = match (event.seq, open.step_offset) {
                        (Some(q), Some(o)) if q >= o => (q - o) as f64 * open.manifest.dt_s,
                        _ => open.last_t_s,
                    };
                    let recorded = RecordedEvent { event, run_t_s };
                    let mut line = serde_json::to_string(&recorded).unwrap_or_default();
                    line.push('\n');
                    let _ = open.events.write_all(line.as_bytes());
                    if let Some(w) = open.mcap.as_mut() {
                        if let Err(e) = w.event(&recorded) {
                            open.mcap_failed(e);
                        }
                    }
                }
            }
            RecorderMsg::Stop { run, status, code, dropped } => {
                // every sample of the run was queued before the stop was sent
                while let Ok(t) = samples.try_recv() {
                    self.telemetry(&t, control);
                }
                self.close(run, status, code, dropped);
            }
            RecorderMsg::Close => {}
        }
    }

    fn start(&mut self, manifest: RunManifest) -> std::io::Result<()> {
        let dir = self.runs_dir.join(&manifest.run_id);
        std::fs::create_dir_all(&dir)?;
        let mut samples = BufWriter::with_capacity(1 << 16, File::create(dir.join("samples.csv"))?);
        samples.write_all(run_csv::header().as_bytes())?;
        samples.flush()?;
        let events = BufWriter::new(File::create(dir.join("events.jsonl"))?);
        write_json_atomic(&dir.join("manifest.json"), &manifest)?;
        let camera = self.options.camera_frames_hz > 0.0 && self.options.frames.is_some();
        let mcap = if self.options.mcap {
            let file = BufWriter::with_capacity(1 << 16, File::create(dir.join(run_mcap::FILE_NAME))?);
            match RunWriter::new(file, &manifest, camera).and_then(|mut w| w.flush().map(|_| w)) {
                Ok(w) => Some(w),
                Err(e) => {
                    tracing::error!("recorder: {} of {}: {e}; recording the CSV only", e.code, manifest.run_id);
                    None
                }
            }
        } else {
            None
        };
        self.open.insert(manifest.run_number, OpenRun { dir, manifest, samples, events, mcap, step_offset: None, last_t_s: 0.0, last_frame_s: None });
        Ok(())
    }

    fn close(&mut self, run: u64, status: &str, code: &str, dropped: u64) {
        let Some(mut open) = self.open.remove(&run) else { return };
        let _ = open.samples.flush();
        let _ = open.events.flush();
        let _ = open.samples.get_ref().sync_all();
        open.manifest.status = status.to_string();
        open.manifest.stop_code = Some(code.to_string());
        open.manifest.stopped_at = Some(humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string());
        open.manifest.dropped_samples = dropped;
        if let Some(w) = open.mcap.take() {
            match w.finish(&open.manifest).map(|file| file.into_inner().map(|f| f.sync_all())) {
                Ok(Ok(Ok(()))) => {}
                Ok(Ok(Err(e))) => tracing::error!("recorder: cannot sync the MCAP of {}: {e}", open.manifest.run_id),
                Ok(Err(e)) => tracing::error!("recorder: cannot flush the MCAP of {}: {e}", open.manifest.run_id),
                Err(e) => tracing::error!("recorder: {} of {}: {e}", e.code, open.manifest.run_id),
            }
        }
        if let Err(e) = write_json_atomic(&open.dir.join("manifest.json"), &open.manifest) {
            tracing::error!("recorder: cannot write manifest of {}: {e}", open.manifest.run_id);
        }
    }

    fn flush(&mut self) {
        for open in self.open.values_mut() {
            let _ = open.samples.flush();
            let _ = open.events.flush();
            // ends the MCAP's chunk: a crash from here on keeps every sample so far
            if let Some(Err(e)) = open.mcap.as_mut().map(RunWriter::flush) {
                open.mcap_failed(e);
            }
        }
        self.last_flush = Instant::now();
    }
}
