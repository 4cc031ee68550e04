//! The frame reader: the thread that owns the iceoryx2 node on the server's
//! side. It sends the twin's truth to the camera process, takes the newest
//! frame from shared memory, runs the vision on the pixels where they lie,
//! calibrates on the first frame at 0 kPa when asked to, and posts the
//! result to [`CameraShared`]. It tells the rest about changes only
//! (measuring, refusing, stale), not about every frame.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use fingerlab_camera::frames::{self, FRAMES_VERSION, Frame, FrameSubscriber, FramesConfig, PIXEL_RGB8, TruthPublisher};

use super::Notify;
use super::seqlock::{Measurement, Outcome};
use super::shared::{CameraShared, FrameRecord};
use crate::config::CameraConfig;
use crate::vision::{self, Detection, VisionConfig};

/// Reads the loop's last applied command (Pa).
pub type LastCommand = Arc<dyn Fn() -> f64 + Send + Sync>;

/// The frame reader thread.
pub struct FrameReader {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

/// Truths remembered for the truth to angle time (a frame is rendered from one of the last few).
const SENT_TRUTH: usize = 8;

/// The reader's view of the frames, for events on changes only.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ReaderState {
    Waiting,
    Measuring,
    Refusing(Outcome),
    Stale,
}

impl FrameReader {
    /// Starts the reader thread on the frame service `frames_cfg`.
    /// `last_command` reads the loop's last applied command (Pa), for
    /// automatic calibration at 0 kPa. `fifo`: the thread's SCHED_FIFO level
    /// (below the loop's), if the loop runs real-time. Returns once the service is open.
    pub fn start(
        frames_cfg: FramesConfig,
        cfg: &CameraConfig,
        stale_after: Duration,
        shared: Arc<CameraShared>,
        last_command: LastCommand,
        notify: Notify,
        fifo: Option<i32>,
    ) -> anyhow::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = crossbeam_channel::bounded(1);
        let (vision, auto_calibrate) = (cfg.vision.clone(), cfg.auto_calibrate);
        let s = stop.clone();
        let thread = std::thread::Builder::new().name("camera-link".into()).spawn(move || {
            // the vision: above ordinary work, below the loop
            if let Some(p) = fifo
                && let Err(e) = crate::rt::set_fifo(p)
            {
                tracing::warn!("the vision thread stays on the default scheduler: SCHED_FIFO {p} refused ({e})");
            }
            let opened = (|| -> anyhow::Result<_> {
                let node = frames::node(&format!("fingerlab-server-{}", std::process::id()))?;
                let frames = FrameSubscriber::new(&node, &frames_cfg)?;
                let truth = TruthPublisher::new(&node, &frames_cfg)?;
                Ok((node, frames, truth))
            })();
            match opened {
                // the node outlives the reader: its services live in it
                Ok((_node, frames, truth)) => {
                    let _ = ready_tx.send(Ok(()));
                    Reader {
                        frames,
                        truth,
                        vision,
                        auto_calibrate,
                        stale_after,
                        shared,
                        last_command,
                        notify,
                        stop: s,
                        last_truth: u64::MAX,
                        sent_truth: [(u64::MAX, 0); SENT_TRUTH],
                        state: ReaderState::Waiting,
                        epoch: 0,
                        last_restarts: 0,
                    }
                    .run();
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                }
            }
        })?;
        ready_rx.recv().map_err(|_| anyhow::anyhow!("camera link thread ended"))??;
        Ok(Self { stop, thread: Some(thread) })
    }

    /// Stops the reader thread.
    pub fn stop(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The reader thread's inputs, outputs and progress.
struct Reader {
    frames: FrameSubscriber,
    truth: TruthPublisher,
    vision: VisionConfig,
    auto_calibrate: bool,
    stale_after: Duration,
    shared: Arc<CameraShared>,
    last_command: LastCommand,
    notify: Notify,
    stop: Arc<AtomicBool>,
    /// The loop step whose truth was sent last.
    last_truth: u64,
    /// The last truths sent, (step, when the loop posted it), by step modulo
    /// the length: a frame's truth to angle time.
    sent_truth: [(u64, u64); SENT_TRUTH],
    state: ReaderState,
    /// Camera process starts seen (a restart starts the frame sequence again).
    epoch: u64,
    last_restarts: u64,
}

impl Reader {
    fn run(mut self) {
        while !self.stop.load(Ordering::Relaxed) {
            if let Some((t, posted)) = self.shared.take_truth(self.last_truth) {
                self.last_truth = t.seq;
                self.sent_truth[(t.seq % SENT_TRUTH as u64) as usize] = (t.seq, posted);
                let _ = self.truth.publish(t);
            }
            let frame = match self.frames.latest() {
                Ok(f) => f,
                Err(e) => {
                    (self.notify)("camera.link_error", format!("reading the frame link failed: {e}"));
                    std::thread::sleep(Duration::from_millis(100));
                    None
                }
            };
            match frame {
                Some(frame) => self.judge(frame),
                None => {
                    self.notice_stale();
                    std::thread::sleep(Duration::from_micros(200));
                }
            }
        }
    }

    /// No new frame: frames that were arriving and stopped are reported once.
    fn notice_stale(&mut self) {
        if matches!(self.state, ReaderState::Measuring | ReaderState::Refusing(_)) && self.shared.frame_age().is_some_and(|a| a > self.stale_after) {
            self.state = ReaderState::Stale;
            (self.notify)("camera.stale", format!("no new camera frame for {:.0} ms: is the camera process running?", self.stale_after.as_secs_f64() * 1e3));
        }
    }

    /// Measures on `frame` and posts the result.
    fn judge(&mut self, frame: Frame) {
        if self.frames.restarts != self.last_restarts {
            self.last_restarts = self.frames.restarts;
            self.epoch += 1;
            self.shared.camera_restarts.fetch_add(1, Ordering::Relaxed);
        }
        let h = *frame.user_header();
        let t0 = Instant::now();
        let detected = if h.pixel_format != PIXEL_RGB8 || h.version != FRAMES_VERSION {
            Err((Outcome::BadFrame, format!("pixel format {} / frame layout version {} is not RGB8 / {FRAMES_VERSION}", h.pixel_format, h.version)))
        } else {
            vision::detect(frame.payload(), h.width as usize, h.height as usize, &self.vision).map_err(|e| (Outcome::of(&e), e.to_string()))
        };
        if let Ok(det) = &detected {
            self.calibrate_if_due(det);
        }
        let (outcome, angle, why) = match (&detected, self.shared.base_dir()) {
            (Ok(det), Some(base)) => (Outcome::Ok, vision::angle(det, base), None),
            (Ok(_), None) => (Outcome::Uncalibrated, f64::NAN, Some("no base direction: calibrate on a frame at 0 kPa (cmd/calibrate)".to_string())),
            (Err((o, why)), _) => (*o, f64::NAN, Some(why.clone())),
        };
        self.shared.record_frame(FrameRecord {
            measurement: Measurement { frame: h.seq, epoch: self.epoch, angle_rad: angle, outcome },
            width: h.width,
            height: h.height,
            truth_angle_rad: h.truth_angle_rad,
            detection: detected.as_ref().ok().copied(),
            refusal: why.clone(),
            vision_ns: t0.elapsed().as_nanos() as u64,
            capture_unix_ns: h.capture_unix_ns,
            truth_posted_ns: self.sent_truth.iter().find(|(seq, _)| *seq == h.truth_seq && h.truth_seq != u64::MAX).map(|&(_, at)| at),
            received: self.frames.received,
            lost: self.frames.lost,
            pixels: frame.payload(),
        });
        drop(frame);
        let next = if outcome == Outcome::Ok { ReaderState::Measuring } else { ReaderState::Refusing(outcome) };
        if next != self.state {
            match next {
                ReaderState::Measuring => (self.notify)("camera.measuring", format!("measuring on {}x{} frames", h.width, h.height)),
                ReaderState::Refusing(o) => (self.notify)(o.code(), format!("the vision refuses the camera frames: {}", why.unwrap_or_default())),
                _ => {}
            }
            self.state = next;
        }
    }

    /// Automatic calibration: the first detection while uncalibrated and at 0 kPa sets the base direction.
    fn calibrate_if_due(&self, det: &Detection) {
        if self.shared.base_dir().is_some() || !self.auto_calibrate || (self.last_command)() != 0.0 {
            return;
        }
        let base = vision::calibrate(det);
        match self.shared.set_base_dir(base) {
            Ok(()) => (self.notify)("camera.calibrated", format!("calibrated automatically on the first frame at 0 kPa: base direction {base:.5} rad")),
            Err(e) => (self.notify)("camera.calibrated", format!("calibrated at {base:.5} rad but could not store it: {e}")),
        }
    }
}
