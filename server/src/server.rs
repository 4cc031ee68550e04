//! Wiring: builds the loop, the recorder, the handler and the zenoh adapter
//! from a configuration, and takes them down in order (vent first).

use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context;
use crossbeam_channel::RecvTimeoutError;
use fingerlab_control::{ControllerConfig, Finger, PiParams, Trajectory};
use fingerlab_proto::{Keys, RigId};

use crate::backend::BackendAngle;
use crate::backend::{Backend, TwinBackend};
use crate::camera::{CameraAngle, CameraProcess, CameraShared, FrameReader, LastCommand, Notify};
use crate::config::{BackendKind, MeasurementKind, ServerConfig};
use crate::handler::Handler;
use crate::http::HttpAdapter;
use crate::recorder::{Recorder, RecorderMsg, RecorderOptions};
use crate::rt_loop::{self, LoopOutputs, LoopParts, LoopShared};
use crate::runs::Runs;
use crate::serial::{LinkCounters, SerialBackend};
use crate::snapshots::Snapshots;
use crate::supervisor::Supervisor;
use crate::telemetry::{Steps, TelemetryHub};
use crate::zenoh_adapter::ZenohAdapter;

/// The camera side of a server.
struct Camera {
    shared: Arc<CameraShared>,
    reader: FrameReader,
    process: Option<CameraProcess>,
    banner: String,
}

impl Camera {
    fn snapshot(&self) -> crate::http::CameraSnapshot {
        let s = self.shared.clone();
        Arc::new(move || s.snapshot_jpeg())
    }

    fn stop(self) {
        if let Some(p) = self.process {
            p.stop();
        }
        self.reader.stop();
    }
}

/// `fifo`: the SCHED_FIFO level of the camera process and the vision thread, if the loop runs real-time.
fn start_camera(cfg: &ServerConfig, handler: &Arc<Handler>, loop_shared: &Arc<LoopShared>, fifo: Option<i32>) -> anyhow::Result<Camera> {
    let c = &cfg.camera;
    let shared = Arc::new(CameraShared::new(&cfg.data_dir, c.base_dir_rad, c.spawn));
    let h = handler.clone();
    let notify: Notify = Arc::new(move |code, message| h.notice("camera", code, message));
    let l = loop_shared.clone();
    let last_command: LastCommand = Arc::new(move || f64::from_bits(l.last_command_bits.load(std::sync::atomic::Ordering::Relaxed)));
    let stale = Duration::from_secs_f64(cfg.safety.backend_silent_periods as f64 / cfg.rate_hz);
    let link_cfg = c.link(&cfg.rig);
    let prefix = link_cfg.prefix.clone();
    let reader = FrameReader::start(link_cfg, c, stale, shared.clone(), last_command, notify.clone(), fifo)?;
    let process = if c.spawn { Some(CameraProcess::spawn(c.command_line(&cfg.rig, cfg.twin.seed), shared.clone(), notify, fifo)?) } else { None };
    handler.set_camera(shared.clone());
    let banner = format!(
        "camera: frames over iceoryx2 on {prefix}/camera/frames, {}; {}{}",
        if c.spawn {
            "the server runs the camera process (restarted if it dies)"
        } else {
            "expecting a camera process started separately (camera.spawn = false)"
        },
        match shared.base_dir() {
            Some(b) => format!("calibrated base direction {b:.5} rad"),
            None if c.auto_calibrate => "calibrating on the first frame at 0 kPa".into(),
            None => "not calibrated: send cmd/calibrate at 0 kPa".into(),
        },
        match fifo {
            Some(p) if c.spawn => format!("; camera process and vision thread at real-time (FIFO) priority {p}, below the loop"),
            Some(p) => format!("; vision thread at real-time (FIFO) priority {p}, below the loop"),
            None => String::new(),
        }
    );
    Ok(Camera { shared, reader, process, banner })
}

/// A backend, and the serial link's counters when it is `serial`.
type Configured = (Box<dyn Backend>, Option<Arc<LinkCounters>>);

/// The configured backend for a loop of period `dt_s`, and the serial link's
/// counters when it is `serial` (it waits up to 1 s for the board at start).
fn backend_from_config(cfg: &ServerConfig, dt_s: f64) -> anyhow::Result<Configured> {
    if cfg.backend == BackendKind::Serial {
        let b = SerialBackend::start(&cfg.serial, dt_s, Duration::from_secs(1))
            .map_err(|e| anyhow::anyhow!("serial backend on {}: {e}", cfg.serial.device.display()))?;
        let c = b.counters();
        return Ok((Box::new(b), Some(c)));
    }
    let t = &cfg.twin;
    let b = TwinBackend::new(&t.plant, dt_s, t.seed, t.reset_on_run).map_err(|e| anyhow::anyhow!("twin: {e}"))?;
    Ok((Box::new(b), None))
}

/// A running server.
pub struct Server {
    camera: Option<Camera>,
    /// The command handler (for adapters and tests in-process).
    pub handler: Arc<Handler>,
    /// Counters shared with the loop.
    pub shared: Arc<LoopShared>,
    loop_thread: Option<JoinHandle<()>>,
    events_thread: Option<JoinHandle<()>>,
    recorder_thread: Option<JoinHandle<()>>,
    snapshots_thread: Option<JoinHandle<()>>,
    recorder: crossbeam_channel::Sender<RecorderMsg>,
    zenoh: Option<ZenohAdapter>,
    http: Option<HttpAdapter>,
    /// What the server printed at start.
    pub banner: Vec<String>,
}

/// The reference installed at start: a preset or a file.
fn start_reference(cfg: &ServerConfig, limit: f64) -> anyhow::Result<Trajectory> {
    if let Some(t) = Trajectory::preset(&cfg.reference) {
        return Ok(t);
    }
    let text = std::fs::read_to_string(&cfg.reference).with_context(|| format!("reference '{}' is neither a preset nor a readable file", cfg.reference))?;
    fingerlab_proto::trajectory::parse(&text, limit).map_err(|e| anyhow::anyhow!("{}: {e}", cfg.reference))
}

impl Server {
    /// Starts everything.
    pub fn start(cfg: ServerConfig) -> anyhow::Result<Self> {
        cfg.check()?;
        let cfg = Arc::new(cfg);
        let rig = RigId::new(&cfg.rig).map_err(|e| anyhow::anyhow!(e.message))?;
        let keys = Keys::new(&rig);
        let gains = cfg.start_gains()?;
        let reference = start_reference(&cfg, gains.reference_limit())?;
        let dt = 1.0 / cfg.rate_hz;
        std::fs::create_dir_all(&cfg.data_dir).with_context(|| format!("cannot create data dir {}", cfg.data_dir.display()))?;
        let mut banner = vec![];
        let recovered = Runs::new(&cfg.data_dir).recover_interrupted();
        if !recovered.is_empty() {
            banner.push(format!("marked {} run(s) cut short by a crash as interrupted: {}", recovered.len(), recovered.join(", ")));
        }

        let (cmd_tx, cmd_rx) = crossbeam_channel::bounded(64);
        let (ev_tx, ev_rx) = crossbeam_channel::bounded(4096);
        let (recctl_tx, recctl_rx) = crossbeam_channel::bounded(4096);
        let shared = Arc::new(LoopShared::default());
        // every step leaves the loop once, to each subscriber's queue
        let mut telemetry = TelemetryHub::new();
        let zenoh_rx = telemetry.subscribe(Steps::All, 16_384, shared.telemetry_dropped.clone());
        let record_rx = telemetry.subscribe(Steps::InRun, 1 << 17, shared.recorder_dropped.clone());
        let snapshot_rx = (cfg.recorder.trip_snapshot_s > 0.0).then(|| {
            telemetry.subscribe(Steps::All, ((cfg.recorder.trip_snapshot_s * cfg.rate_hz) as usize).max(1024), Arc::new(std::sync::atomic::AtomicU64::new(0)))
        });
        let http_rx = cfg.http.enabled.then(|| telemetry.subscribe(Steps::All, 16_384, shared.telemetry_dropped.clone()));

        let (backend, link) = backend_from_config(&cfg, dt)?;
        let controller = fingerlab_control::Controller::new(&ControllerConfig {
            finger: Finger::default(),
            gains,
            method: cfg.method,
            dt_s: dt,
            u_max_pa: cfg.safety.u_max_kpa * 1e3,
            model: PiParams::paper(gains.k_s(), 64),
        })
        .map_err(|e| anyhow::anyhow!("controller: {e}"))?;
        let s = &cfg.safety;
        let supervisor = Supervisor::new(s.u_max_kpa * 1e3, s.slew_kpa_per_s * 1e3, dt, s.backend_silent_periods, 3).with_max_stale(s.max_stale_command());
        if let Some(w) = s.deprecation_warning() {
            tracing::warn!("{w}");
            banner.push(w);
        }

        let handler = Arc::new(Handler::new(cfg.clone(), backend.name(), gains, &reference, cmd_tx, recctl_tx.clone(), shared.clone()));
        if let Some(c) = &link {
            let up = if c.configured.load(std::sync::atomic::Ordering::Acquire) { "board answering" } else { "no board yet, retrying" };
            banner.push(format!("serial link on {} at {} baud: {up}", cfg.serial.device.display(), cfg.serial.baud));
            handler.set_link(c.clone(), cfg.serial.device.display().to_string());
        }

        // the camera: its process, the frame link and the vision (measurement = "camera")
        let camera = if cfg.measurement == MeasurementKind::Camera {
            // below the loop, which is started after the camera (its source reads the camera)
            let fifo = crate::rt::would_grant(cfg.realtime.priority).map(|p| (p - crate::rt::HELPER_BELOW_LOOP).max(1));
            Some(start_camera(&cfg, &handler, &shared, fifo)?)
        } else {
            None
        };
        if let Some(c) = &camera {
            banner.push(c.banner.clone());
        }

        let options =
            RecorderOptions { mcap: cfg.recorder.mcap, camera_frames_hz: cfg.recorder.camera_frames_hz, frames: camera.as_ref().map(Camera::snapshot) };
        let recorder = Recorder::new(&cfg.data_dir, Duration::from_secs_f64(cfg.recorder.flush_interval_s), options)
            .with_context(|| format!("cannot record under {}", cfg.data_dir.display()))?;
        let recorder_thread = std::thread::Builder::new().name("recorder".into()).spawn(move || recorder.run(record_rx, recctl_rx))?;
        // the seconds before a trip (snapshot_ctl ends with the handler, and the thread with it)
        let snapshots_thread = match snapshot_rx {
            Some(rx) => {
                let (tx, ctl) = crossbeam_channel::bounded(16);
                handler.set_snapshots(tx);
                let ring = Snapshots::new(&cfg.data_dir, cfg.recorder.trip_snapshot_s, dt, cfg.recorder.mcap).keeping(cfg.recorder.keep_snapshots);
                Some(std::thread::Builder::new().name("snapshots".into()).spawn(move || ring.run(rx, ctl))?)
            }
            None => None,
        };

        let http = match http_rx {
            Some(rx) => Some(HttpAdapter::start(cfg.clone(), handler.clone(), shared.clone(), camera.as_ref().map(Camera::snapshot), rx)?),
            None => None,
        };
        let zenoh = ZenohAdapter::start(&cfg.zenoh, keys.clone(), handler.clone(), zenoh_rx, shared.telemetry_dropped.clone())?;

        let h = handler.clone();
        let events_thread = std::thread::Builder::new().name("events".into()).spawn(move || {
            let mut last_tick = Instant::now();
            loop {
                match ev_rx.recv_timeout(Duration::from_millis(250)) {
                    Ok(ev) => h.on_loop_event(ev),
                    Err(RecvTimeoutError::Timeout) => {}
                    Err(RecvTimeoutError::Disconnected) => break,
                }
                if last_tick.elapsed() >= Duration::from_secs(1) {
                    h.tick();
                    last_tick = Instant::now();
                }
            }
        })?;

        let parts = LoopParts {
            backend,
            source: match &camera {
                Some(c) => Box::new(CameraAngle::new(c.shared.clone())),
                None => Box::new(BackendAngle),
            },
            controller,
            trajectory: Box::new(reference),
            supervisor,
            period: Duration::from_secs_f64(dt),
            spin: Duration::from_micros(cfg.realtime.spin_us),
            commands: cmd_rx,
            outputs: LoopOutputs { telemetry, events: ev_tx },
            shared: shared.clone(),
        };
        let loop_thread = rt_loop::spawn(parts, cfg.realtime.priority, cfg.realtime.cpu)?;

        banner.push(format!("fingerlab-server {}: rig '{}' on the {} backend, loop at {} Hz", env!("CARGO_PKG_VERSION"), cfg.rig, cfg.backend, cfg.rate_hz));
        banner.push(format!(
            "zenoh {} listening on {}{}",
            cfg.zenoh.mode,
            if cfg.zenoh.listen.is_empty() { "(nothing)".to_string() } else { cfg.zenoh.listen.join(", ") },
            if cfg.zenoh.connect.is_empty() { String::new() } else { format!(", connecting to {}", cfg.zenoh.connect.join(", ")) }
        ));
        if cfg.zenoh.insecure {
            banner.push("WARNING: zenoh.insecure = true: zenoh endpoints beyond loopback may be plain TCP; anyone who reaches them reads the streams and can publish on them".into());
        }
        if let Some(h) = &http {
            banner.extend(crate::http::tls::banner_lines(&cfg.http, h.local_addr));
        }
        if let Some(w) = cfg.http.insecure_warning() {
            tracing::warn!("{w}");
        }
        banner.push(format!("keys under fingerlab/{}/ ; recording runs in {}", cfg.rig, cfg.data_dir.join("runs").display()));
        if handler.tokens_required() {
            banner.push(format!("{} access token(s) configured: writes need an operator token in the query attachment", cfg.tokens.len()));
        } else {
            banner.push("no tokens configured: bound to loopback only, local writes accepted".into());
        }
        // the loop reports its scheduling at once
        let wait = Instant::now();
        while handler.scheduling().is_none() && wait.elapsed() < Duration::from_millis(500) {
            std::thread::sleep(Duration::from_millis(5));
        }
        if let Some(s) = handler.scheduling() {
            banner.push(s);
        }
        if let Some(w) = handler.scheduling_warning() {
            banner.push(w);
        }
        Ok(Self {
            handler,
            shared,
            loop_thread: Some(loop_thread),
            events_thread: Some(events_thread),
            recorder_thread: Some(recorder_thread),
            snapshots_thread,
            recorder: recctl_tx,
            zenoh: Some(zenoh),
            http,
            camera,
            banner,
        })
    }

    /// What the frame reader, the loop and the handler share about the
    /// camera (`measurement = "camera"`), e.g. for a bench's latencies.
    pub fn camera(&self) -> Option<Arc<CameraShared>> {
        self.camera.as_ref().map(|c| c.shared.clone())
    }

    /// Vents to 0 kPa, stops the run, closes the recording and the session.
    pub fn shutdown(mut self) {
        self.handler.shutdown();
        if let Some(t) = self.loop_thread.take() {
            let _ = t.join();
        }
        if let Some(t) = self.events_thread.take() {
            let _ = t.join();
        }
        // the loop's end dropped the hub: the ring's queue is closed
        if let Some(t) = self.snapshots_thread.take() {
            let _ = t.join();
        }
        let _ = self.recorder.send(RecorderMsg::Close);
        if let Some(t) = self.recorder_thread.take() {
            let _ = t.join();
        }
        if let Some(z) = self.zenoh.take() {
            z.close();
        }
        if let Some(h) = self.http.take() {
            h.close();
        }
        if let Some(c) = self.camera.take() {
            c.stop();
        }
    }
}
