//! The camera in the server (system.md, Processes: camera process, vision).
//!
//! Three pieces, one per thread that touches them:
//! - the **link thread** ([`CameraLink`]) owns the iceoryx2 node: it sends the
//!   twin's truth to the camera process, takes the newest frame from shared
//!   memory, runs the vision on the pixels where they lie, and posts the
//!   result to a seqlock of atomics ([`CameraShared`]);
//! - the **loop** reads that result through [`CameraAngle`], a
//!   [`MeasurementSource`]: no lock, no allocation, no I/O. No new frame for
//!   the supervisor's limit of periods (3) trips `safety.camera_stale`;
//!   refused frames trip `safety.vision_refused`;
//! - the **camera process** ([`CameraProcess`]) is started by the server
//!   (`camera.spawn = true`, the default: `fingerlab-server camera ...`),
//!   watched, and started again if it dies; or it is started by someone else
//!   (`spawn = false`) and merely expected.
//!
//! Calibration (system.md: "a calibrated base direction") is the chord
//! between the marker centroids on a frame of the straight finger at 0 kPa;
//! it is stored in `<data_dir>/camera-calibration.json`.

use fingerlab_proto::ErrorCode;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering, fence};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use fingerlab_camera::frames::{self, FRAMES_VERSION, FrameSubscriber, FramesConfig, PIXEL_RGB8, TruthMsg, TruthPublisher};
use fingerlab_proto::ProtoError;
use fingerlab_proto::messages::CameraStatus;
use serde::{Deserialize, Serialize};

use crate::backend::{MeasurementSource, Reading};
use crate::config::CameraConfig;
use crate::supervisor::Trip;
use crate::vision::{self, Detection, VisionConfig, VisionError};

/// How the link thread judged the newest frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Outcome {
    /// Both markers found and the angle measured.
    Ok = 0,
    /// A marker has no pixels.
    MarkerMissing = 1,
    /// A marker has fewer pixels than `vision.min_pixels`.
    MarkerTooSmall = 2,
    /// The frame is not what its header says, or not RGB.
    BadFrame = 3,
    /// No base direction yet: calibrate at 0 kPa.
    Uncalibrated = 4,
}

impl Outcome {
    fn from_u32(v: u32) -> Self {
        match v {
            0 => Self::Ok,
            1 => Self::MarkerMissing,
            2 => Self::MarkerTooSmall,
            3 => Self::BadFrame,
            _ => Self::Uncalibrated,
        }
    }

    /// Stable code.
    pub fn code(self) -> &'static str {
        match self {
            Self::Ok => "vision.ok",
            Self::MarkerMissing => "vision.marker_missing",
            Self::MarkerTooSmall => "vision.marker_too_small",
            Self::BadFrame => "vision.bad_frame",
            Self::Uncalibrated => "vision.uncalibrated",
        }
    }

    fn of(e: &VisionError) -> Self {
        match e {
            VisionError::Marker { pixels: 0, .. } => Self::MarkerMissing,
            VisionError::Marker { .. } => Self::MarkerTooSmall,
            VisionError::BadFrame { .. } => Self::BadFrame,
        }
    }
}

/// One frame's result as the loop reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// The frame's sequence number (`u64::MAX`: no frame yet).
    pub frame: u64,
    /// The camera process's start count when it was taken (a restart starts `frame` again).
    pub epoch: u64,
    /// The angle (rad), NaN unless `outcome` is `Ok`.
    pub angle_rad: f64,
    /// The verdict.
    pub outcome: Outcome,
}

/// What the link thread, the loop and the handler share. The measurement
/// is a seqlock: the link thread writes it, the loop reads it without
/// waiting (a torn read is retried).
#[derive(Debug)]
pub struct CameraShared {
    started: Instant,
    // truth: loop -> link thread
    truth_seq: AtomicU64,
    truth_angle: AtomicU64,
    // measurement: link thread -> loop
    version: AtomicU64,
    m_frame: AtomicU64,
    m_epoch: AtomicU64,
    m_angle: AtomicU64,
    m_outcome: AtomicU32,
    base_dir: AtomicU64,
    /// Frames received by the server.
    pub received: AtomicU64,
    /// Frames the camera sent that the server never saw.
    pub lost: AtomicU64,
    /// Frames the vision refused.
    pub refused: AtomicU64,
    /// Times the camera's frame sequence started again (a new camera process).
    pub camera_restarts: AtomicU64,
    /// Vision time of the last frame (ns).
    pub vision_ns: AtomicU64,
    /// When the last frame arrived (ns since `started`; 0: never).
    last_frame_ns: AtomicU64,
    /// The camera process id, when the server started it (0: none).
    pub pid: AtomicU32,
    detail: Mutex<Detail>,
    calibration_file: PathBuf,
    spawned: bool,
}

#[derive(Debug, Default)]
struct Detail {
    width: u32,
    height: u32,
    detection: Option<Detection>,
    truth_angle_rad: Option<f64>,
    refusal: Option<(Outcome, String)>,
    /// A copy of the newest frame for snapshots (only while someone asks).
    snapshot: Vec<u8>,
    snapshot_detection: Option<Detection>,
    snapshot_at: Option<Instant>,
    snapshot_wanted_until: Option<Instant>,
}

/// The stored calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Calibration {
    base_dir_rad: f64,
}

impl CameraShared {
    /// Shared state for a camera whose calibration lives in `data_dir`.
    /// `base_dir_rad` from the configuration wins over the stored one.
    pub fn new(data_dir: &std::path::Path, base_dir_rad: Option<f64>, spawned: bool) -> Self {
        let calibration_file = data_dir.join("camera-calibration.json");
        let stored = std::fs::read_to_string(&calibration_file).ok().and_then(|t| serde_json::from_str::<Calibration>(&t).ok()).map(|c| c.base_dir_rad);
        let base = base_dir_rad.or(stored).filter(|b| b.is_finite()).unwrap_or(f64::NAN);
        Self {
            started: Instant::now(),
            truth_seq: AtomicU64::new(u64::MAX),
            truth_angle: AtomicU64::new(0f64.to_bits()),
            version: AtomicU64::new(0),
            m_frame: AtomicU64::new(u64::MAX),
            m_epoch: AtomicU64::new(0),
            m_angle: AtomicU64::new(f64::NAN.to_bits()),
            m_outcome: AtomicU32::new(Outcome::Uncalibrated as u32),
            base_dir: AtomicU64::new(base.to_bits()),
            received: AtomicU64::new(0),
            lost: AtomicU64::new(0),
            refused: AtomicU64::new(0),
            camera_restarts: AtomicU64::new(0),
            vision_ns: AtomicU64::new(0),
            last_frame_ns: AtomicU64::new(0),
            pid: AtomicU32::new(0),
            detail: Mutex::new(Detail::default()),
            calibration_file,
            spawned,
        }
    }

    fn detail(&self) -> std::sync::MutexGuard<'_, Detail> {
        self.detail.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Posts the truth of loop step `seq` for the camera (loop thread; atomics only).
    pub fn post_truth(&self, seq: u64, angle_rad: f64) {
        self.truth_angle.store(angle_rad.to_bits(), Ordering::Relaxed);
        self.truth_seq.store(seq, Ordering::Release);
    }

    fn take_truth(&self, last: u64) -> Option<TruthMsg> {
        let seq = self.truth_seq.load(Ordering::Acquire);
        (seq != u64::MAX && seq != last).then(|| TruthMsg {
            seq,
            angle_rad: f64::from_bits(self.truth_angle.load(Ordering::Relaxed)),
            unix_ns: frames::unix_ns(),
        })
    }

    fn write_measurement(&self, m: Measurement) {
        let v = self.version.load(Ordering::Relaxed);
        self.version.store(v + 1, Ordering::Relaxed);
        fence(Ordering::Release);
        self.m_frame.store(m.frame, Ordering::Relaxed);
        self.m_epoch.store(m.epoch, Ordering::Relaxed);
        self.m_angle.store(m.angle_rad.to_bits(), Ordering::Relaxed);
        self.m_outcome.store(m.outcome as u32, Ordering::Relaxed);
        self.version.store(v + 2, Ordering::Release);
    }

    /// The newest frame's result (never blocks; retries a read torn by a write).
    pub fn measurement(&self) -> Measurement {
        loop {
            let v1 = self.version.load(Ordering::Acquire);
            let m = Measurement {
                frame: self.m_frame.load(Ordering::Relaxed),
                epoch: self.m_epoch.load(Ordering::Relaxed),
                angle_rad: f64::from_bits(self.m_angle.load(Ordering::Relaxed)),
                outcome: Outcome::from_u32(self.m_outcome.load(Ordering::Relaxed)),
            };
            fence(Ordering::Acquire);
            if v1 % 2 == 0 && self.version.load(Ordering::Relaxed) == v1 {
                return m;
            }
            std::hint::spin_loop();
        }
    }

    /// The calibrated base direction (rad), if any.
    pub fn base_dir(&self) -> Option<f64> {
        Some(f64::from_bits(self.base_dir.load(Ordering::Relaxed))).filter(|b| b.is_finite())
    }

    fn set_base_dir(&self, base: f64) -> std::io::Result<()> {
        self.base_dir.store(base.to_bits(), Ordering::Relaxed);
        let text = serde_json::to_string_pretty(&Calibration { base_dir_rad: base }).unwrap_or_default();
        std::fs::write(&self.calibration_file, text + "\n")
    }

    /// Time since the last frame arrived, if one ever did.
    pub fn frame_age(&self) -> Option<Duration> {
        let at = self.last_frame_ns.load(Ordering::Relaxed);
        (at > 0).then(|| self.started.elapsed().saturating_sub(Duration::from_nanos(at)))
    }

    /// Calibrates from the newest frame (system.md: the base direction from a
    /// frame at 0 kPa; the caller checks the pressure). A frame older than
    /// `max_age`, or one the vision refused, is refused.
    pub fn calibrate_from_latest(&self, max_age: Duration) -> Result<f64, ProtoError> {
        if self.frame_age().is_none_or(|a| a > max_age) {
            return Err(ProtoError::new(ErrorCode::CameraNoFrame, "no fresh camera frame to calibrate from: is the camera process running?"));
        }
        let (detection, refusal) = {
            let d = self.detail();
            (d.detection, d.refusal.clone())
        };
        let Some(det) = detection.filter(|_| refusal.as_ref().is_none_or(|(o, _)| *o == Outcome::Uncalibrated)) else {
            let (o, why) = refusal.unwrap_or((Outcome::BadFrame, "no detection".into()));
            return Err(ProtoError::new(ErrorCode::Invalid(o.code()), format!("the newest frame cannot calibrate: {why}")));
        };
        let base = vision::calibrate(&det);
        self.set_base_dir(base)
            .map_err(|e| ProtoError::new(ErrorCode::CalibrateIo, format!("cannot store the calibration in {}: {e}", self.calibration_file.display())))?;
        Ok(base)
    }

    /// The newest frame as a JPEG with the detected markers drawn on it (for
    /// the dashboard). Copies a frame out of shared memory only while
    /// snapshots are asked for (at most 5 per second). Waits up to 250 ms
    /// for the first copy.
    pub fn snapshot_jpeg(&self) -> Option<Vec<u8>> {
        let asked = Instant::now();
        self.detail().snapshot_wanted_until = Some(asked + Duration::from_secs(2));
        loop {
            {
                let d = self.detail();
                if d.snapshot_at.is_some() && !d.snapshot.is_empty() {
                    return vision::annotated_jpeg(&d.snapshot, d.width as usize, d.height as usize, d.snapshot_detection.as_ref(), 80).ok();
                }
            }
            if asked.elapsed() > Duration::from_millis(250) {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// The status object for `status`.
    pub fn status(&self, stale_after: Duration) -> CameraStatus {
        let d = self.detail();
        let m = self.measurement();
        let age = self.frame_age();
        CameraStatus {
            frames_arriving: age.is_some_and(|a| a <= stale_after),
            last_frame_age_ms: age.map(|a| a.as_secs_f64() * 1e3),
            width: d.width,
            height: d.height,
            frames_received: self.received.load(Ordering::Relaxed),
            frames_lost: self.lost.load(Ordering::Relaxed),
            frames_refused: self.refused.load(Ordering::Relaxed),
            camera_restarts: self.camera_restarts.load(Ordering::Relaxed),
            red_pixels: d.detection.map(|x| x.red.pixels),
            blue_pixels: d.detection.map(|x| x.blue.pixels),
            refusal: d.refusal.as_ref().map(|(o, _)| o.code().to_string()),
            refusal_message: d.refusal.as_ref().map(|(_, m)| m.clone()),
            calibrated: self.base_dir().is_some(),
            base_dir_rad: self.base_dir(),
            angle_rad: Some(m.angle_rad).filter(|a| a.is_finite()),
            truth_angle_rad: d.truth_angle_rad,
            vision_us: self.vision_ns.load(Ordering::Relaxed) as f64 / 1e3,
            process_id: Some(self.pid.load(Ordering::Relaxed)).filter(|p| *p != 0),
            spawned: self.spawned,
        }
    }
}

/// The loop's measurement source on camera frames.
#[derive(Debug)]
pub struct CameraAngle {
    shared: Arc<CameraShared>,
    step: u64,
    last: (u64, u64),
    cause: Trip,
}

impl CameraAngle {
    /// Reads `shared`.
    pub fn new(shared: Arc<CameraShared>) -> Self {
        Self { shared, step: 0, last: (u64::MAX, u64::MAX), cause: Trip::CameraStale }
    }
}

impl MeasurementSource for CameraAngle {
    fn angle(&mut self, reading: &Reading) -> Option<f64> {
        // the twin's truth goes to the synthetic camera: the angle it would see
        if let Some(t) = reading.truth {
            self.shared.post_truth(self.step, t.theta_rad + t.disturbance_rad);
        }
        self.step += 1;
        let m = self.shared.measurement();
        if m.frame == u64::MAX || (m.frame, m.epoch) == self.last {
            self.cause = Trip::CameraStale;
            return None;
        }
        self.last = (m.frame, m.epoch);
        if m.outcome == Outcome::Ok {
            Some(m.angle_rad)
        } else {
            self.cause = Trip::VisionRefused;
            None
        }
    }

    fn missing_trip(&self) -> Trip {
        self.cause
    }
}

/// What the link thread tells the rest (events for the `events` stream).
pub type Notify = Arc<dyn Fn(&str, String) + Send + Sync>;

/// The link thread.
pub struct CameraLink {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

/// The link thread's view of the frames, for events on changes only.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LinkState {
    Waiting,
    Measuring,
    Refusing(Outcome),
    Stale,
}

impl CameraLink {
    /// Starts the link thread on `link_cfg`. `last_command` reads the loop's
    /// last applied command (Pa), for automatic calibration at 0 kPa.
    pub fn start(
        link_cfg: FramesConfig,
        cfg: &CameraConfig,
        stale_after: Duration,
        shared: Arc<CameraShared>,
        last_command: Arc<dyn Fn() -> f64 + Send + Sync>,
        notify: Notify,
    ) -> anyhow::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = crossbeam_channel::bounded(1);
        let (vision_cfg, auto) = (cfg.vision.clone(), cfg.auto_calibrate);
        let s = stop.clone();
        let thread = std::thread::Builder::new().name("camera-link".into()).spawn(move || {
            let opened = (|| -> anyhow::Result<_> {
                let node = frames::node(&format!("fingerlab-server-{}", std::process::id()))?;
                let frames = FrameSubscriber::new(&node, &link_cfg)?;
                let truth = TruthPublisher::new(&node, &link_cfg)?;
                Ok((node, frames, truth))
            })();
            match opened {
                Ok((_node, frames, truth)) => {
                    let _ = ready_tx.send(Ok(()));
                    link_loop(frames, truth, &vision_cfg, auto, stale_after, &shared, &*last_command, &notify, &s);
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                }
            }
        })?;
        ready_rx.recv().map_err(|_| anyhow::anyhow!("camera link thread ended"))??;
        Ok(Self { stop, thread: Some(thread) })
    }

    /// Stops the link thread.
    pub fn stop(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn link_loop(
    mut frames: FrameSubscriber,
    truth: TruthPublisher,
    vision_cfg: &VisionConfig,
    auto_calibrate: bool,
    stale_after: Duration,
    shared: &CameraShared,
    last_command: &(dyn Fn() -> f64 + Send + Sync),
    notify: &Notify,
    stop: &AtomicBool,
) {
    let mut last_truth = u64::MAX;
    let mut state = LinkState::Waiting;
    let mut epoch = 0u64;
    let mut last_restarts = 0u64;
    while !stop.load(Ordering::Relaxed) {
        if let Some(t) = shared.take_truth(last_truth) {
            last_truth = t.seq;
            let _ = truth.publish(t);
        }
        let frame = match frames.latest() {
            Ok(f) => f,
            Err(e) => {
                notify("camera.link_error", format!("reading the frame link failed: {e}"));
                std::thread::sleep(Duration::from_millis(100));
                None
            }
        };
        let Some(frame) = frame else {
            if matches!(state, LinkState::Measuring | LinkState::Refusing(_)) && shared.frame_age().is_some_and(|a| a > stale_after) {
                state = LinkState::Stale;
                notify("camera.stale", format!("no new camera frame for {:.0} ms: is the camera process running?", stale_after.as_secs_f64() * 1e3));
            }
            std::thread::sleep(Duration::from_micros(200));
            continue;
        };
        if frames.restarts != last_restarts {
            last_restarts = frames.restarts;
            epoch += 1;
            shared.camera_restarts.fetch_add(1, Ordering::Relaxed);
        }
        let h = *frame.user_header();
        let t0 = Instant::now();
        let (w, hgt) = (h.width as usize, h.height as usize);
        let detected = if h.pixel_format != PIXEL_RGB8 || h.version != FRAMES_VERSION {
            Err((Outcome::BadFrame, format!("pixel format {} / frame layout version {} is not RGB8 / {FRAMES_VERSION}", h.pixel_format, h.version)))
        } else {
            vision::detect(frame.payload(), w, hgt, vision_cfg).map_err(|e| (Outcome::of(&e), e.to_string()))
        };
        if let (Ok(det), None, true) = (&detected, shared.base_dir(), auto_calibrate) {
            if last_command() == 0.0 {
                let base = vision::calibrate(det);
                match shared.set_base_dir(base) {
                    Ok(()) => notify("camera.calibrated", format!("calibrated automatically on the first frame at 0 kPa: base direction {base:.5} rad")),
                    Err(e) => notify("camera.calibrated", format!("calibrated at {base:.5} rad but could not store it: {e}")),
                }
            }
        }
        let (outcome, angle, why) = match (&detected, shared.base_dir()) {
            (Ok(det), Some(base)) => (Outcome::Ok, vision::angle(det, base), None),
            (Ok(_), None) => (Outcome::Uncalibrated, f64::NAN, Some("no base direction: calibrate on a frame at 0 kPa (cmd/calibrate)".to_string())),
            (Err((o, why)), _) => (*o, f64::NAN, Some(why.clone())),
        };
        shared.vision_ns.store(t0.elapsed().as_nanos() as u64, Ordering::Relaxed);
        shared.write_measurement(Measurement { frame: h.seq, epoch, angle_rad: angle, outcome });
        shared.last_frame_ns.store(shared.started.elapsed().as_nanos().max(1) as u64, Ordering::Relaxed);
        shared.received.store(frames.received, Ordering::Relaxed);
        shared.lost.store(frames.lost, Ordering::Relaxed);
        if outcome != Outcome::Ok {
            shared.refused.fetch_add(1, Ordering::Relaxed);
        }
        {
            let mut d = shared.detail();
            d.width = h.width;
            d.height = h.height;
            d.detection = detected.as_ref().ok().copied();
            d.truth_angle_rad = Some(h.truth_angle_rad).filter(|a| a.is_finite());
            d.refusal = why.clone().map(|m| (outcome, m));
            let now = Instant::now();
            let wanted = d.snapshot_wanted_until.is_some_and(|u| now < u);
            let due = d.snapshot_at.is_none_or(|at| now.duration_since(at) >= Duration::from_millis(200));
            if wanted && due {
                d.snapshot.clear();
                d.snapshot.extend_from_slice(&frame.payload()[..(w * hgt * 3).min(frame.payload().len())]);
                d.snapshot_detection = d.detection;
                d.snapshot_at = Some(now);
            } else if !wanted && d.snapshot_at.is_some() {
                d.snapshot_at = None;
            }
        }
        drop(frame);
        let next = if outcome == Outcome::Ok { LinkState::Measuring } else { LinkState::Refusing(outcome) };
        if next != state {
            match next {
                LinkState::Measuring => notify("camera.measuring", format!("measuring on {}x{} frames", h.width, h.height)),
                LinkState::Refusing(o) => notify(o.code(), format!("the vision refuses the camera frames: {}", why.unwrap_or_default())),
                _ => {}
            }
            state = next;
        }
    }
}

/// The camera process the server started, watched and restarted.
pub struct CameraProcess {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl CameraProcess {
    /// Starts `command` (program and arguments) and starts it again, after a
    /// pause, whenever it ends, until [`CameraProcess::stop`].
    pub fn spawn(command: Vec<String>, shared: Arc<CameraShared>, notify: Notify) -> anyhow::Result<Self> {
        anyhow::ensure!(!command.is_empty(), "camera.command is empty");
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        // the child is started from the watcher thread, which lives as long
        // as the camera does: PR_SET_PDEATHSIG follows the spawning thread,
        // so the camera gets SIGTERM if the server dies
        let thread = std::thread::Builder::new().name("camera-process".into()).spawn(move || {
            let mut backoff = Duration::from_millis(0);
            while !s.load(Ordering::Relaxed) {
                let mut c = match start_child(&command) {
                    Ok(c) => c,
                    Err(e) => {
                        notify("camera.spawn_failed", format!("cannot start the camera process {:?}: {e}", command[0]));
                        sleep_unless(&s, Duration::from_secs(2));
                        continue;
                    }
                };
                shared.pid.store(c.id(), Ordering::Relaxed);
                let started = Instant::now();
                let status = loop {
                    if s.load(Ordering::Relaxed) {
                        terminate(&mut c);
                        return;
                    }
                    if let Ok(Some(st)) = c.try_wait() {
                        break st;
                    }
                    std::thread::sleep(Duration::from_millis(50));
                };
                shared.pid.store(0, Ordering::Relaxed);
                backoff = if started.elapsed() > Duration::from_secs(10) {
                    Duration::from_millis(500)
                } else {
                    (backoff * 2).clamp(Duration::from_millis(500), Duration::from_secs(8))
                };
                notify("camera.exited", format!("the camera process ended ({status}); starting it again in {:.1} s", backoff.as_secs_f64()));
                sleep_unless(&s, backoff);
            }
        })?;
        Ok(Self { stop, thread: Some(thread) })
    }

    /// Stops the camera process.
    pub fn stop(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn sleep_unless(stop: &AtomicBool, d: Duration) {
    let until = Instant::now() + d;
    while !stop.load(Ordering::Relaxed) && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn start_child(command: &[String]) -> std::io::Result<Child> {
    use std::os::unix::process::CommandExt;
    let mut cmd = Command::new(&command[0]);
    cmd.args(&command[1..]).stdin(Stdio::null());
    // SAFETY: prctl is async-signal-safe; it only asks the kernel to send
    // SIGTERM to the child when the thread that spawned it ends.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    cmd.spawn()
}

fn terminate(c: &mut Child) {
    // SAFETY: sends SIGTERM to our own child.
    unsafe {
        libc::kill(c.id() as i32, libc::SIGTERM);
    }
    let until = Instant::now() + Duration::from_secs(2);
    while Instant::now() < until {
        if let Ok(Some(_)) = c.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = c.kill();
    let _ = c.wait();
}
