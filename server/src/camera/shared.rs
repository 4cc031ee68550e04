//! What the frame reader, the loop and the handler share about the camera:
//! the newest measurement (a seqlock, [`super::seqlock`]), the twin's truth
//! for the camera process, counters, the calibrated base direction, and
//! the details `status` and the dashboard's snapshot show.

use std::sync::Mutex;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use fingerlab_camera::frames::{self, TruthMsg};
use fingerlab_proto::messages::CameraStatus;
use fingerlab_proto::{ErrorCode, ProtoError};

use super::calibration::CalibrationStore;
use super::seqlock::{Measurement, MeasurementCell, Outcome};
use crate::histogram::LatencyHistogram;
use crate::vision::{self, Detection};

/// What the frame reader, the loop and the handler share. The measurement
/// is a seqlock: the frame reader writes it, the loop reads it without
/// waiting (a torn read is retried).
#[derive(Debug)]
pub struct CameraShared {
    started: Instant,
    // truth: loop -> frame reader
    truth_seq: AtomicU64,
    truth_angle: AtomicU64,
    /// When the loop posted the newest truth (ns since `started`).
    truth_posted_ns: AtomicU64,
    // measurement: frame reader -> loop
    measurement: MeasurementCell,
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
    /// From a frame's capture (its pixels complete: the header's time, taken
    /// by the camera process just before it sends) to its angle posted for
    /// the loop (us): the frame link and the vision.
    pub capture_to_angle: LatencyHistogram,
    /// From the loop posting the truth a frame was rendered from to that
    /// frame's angle posted for the loop (us): the whole camera path of the
    /// twin, the camera process's wake-up and render included. The loop
    /// takes the angle at its next step, one period after the truth.
    pub truth_to_angle: LatencyHistogram,
    /// When the last frame arrived (ns since `started`; 0: never).
    last_frame_ns: AtomicU64,
    /// The camera process id, when the server started it (0: none).
    pub pid: AtomicU32,
    detail: Mutex<Detail>,
    calibration: CalibrationStore,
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

/// One frame as the frame reader judged it, for [`CameraShared::record_frame`].
pub(super) struct FrameRecord<'a> {
    pub(super) measurement: Measurement,
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) truth_angle_rad: f64,
    pub(super) detection: Option<Detection>,
    pub(super) refusal: Option<String>,
    pub(super) vision_ns: u64,
    /// The header's capture time (ns since the Unix epoch; 0: none).
    pub(super) capture_unix_ns: u64,
    /// When the loop posted the truth this frame was rendered from (ns since
    /// [`CameraShared`] started), if the reader still knew it.
    pub(super) truth_posted_ns: Option<u64>,
    /// The subscriber's counters after this frame.
    pub(super) received: u64,
    pub(super) lost: u64,
    /// The frame's RGB pixels (copied only while snapshots are asked for).
    pub(super) pixels: &'a [u8],
}

impl CameraShared {
    /// Shared state for a camera whose calibration lives in `data_dir`.
    /// `base_dir_rad` from the configuration wins over the stored one.
    pub fn new(data_dir: &std::path::Path, base_dir_rad: Option<f64>, spawned: bool) -> Self {
        let calibration = CalibrationStore::in_dir(data_dir);
        let base = base_dir_rad.or_else(|| calibration.load()).filter(|b| b.is_finite()).unwrap_or(f64::NAN);
        Self {
            started: Instant::now(),
            truth_seq: AtomicU64::new(u64::MAX),
            truth_angle: AtomicU64::new(0f64.to_bits()),
            truth_posted_ns: AtomicU64::new(0),
            measurement: MeasurementCell::new(),
            base_dir: AtomicU64::new(base.to_bits()),
            received: AtomicU64::new(0),
            lost: AtomicU64::new(0),
            refused: AtomicU64::new(0),
            camera_restarts: AtomicU64::new(0),
            vision_ns: AtomicU64::new(0),
            capture_to_angle: LatencyHistogram::default(),
            truth_to_angle: LatencyHistogram::default(),
            last_frame_ns: AtomicU64::new(0),
            pid: AtomicU32::new(0),
            detail: Mutex::new(Detail::default()),
            calibration,
            spawned,
        }
    }

    fn detail(&self) -> std::sync::MutexGuard<'_, Detail> {
        self.detail.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Posts the truth of loop step `seq` for the camera (loop thread; atomics only).
    pub fn post_truth(&self, seq: u64, angle_rad: f64) {
        self.truth_angle.store(angle_rad.to_bits(), Ordering::Relaxed);
        self.truth_posted_ns.store(self.elapsed_ns(), Ordering::Relaxed);
        self.truth_seq.store(seq, Ordering::Release);
    }

    fn elapsed_ns(&self) -> u64 {
        self.started.elapsed().as_nanos() as u64
    }

    /// The newest truth, unless it is step `last` (already sent) or there is
    /// none yet, and when the loop posted it (ns since this started).
    pub(super) fn take_truth(&self, last: u64) -> Option<(TruthMsg, u64)> {
        let seq = self.truth_seq.load(Ordering::Acquire);
        (seq != u64::MAX && seq != last).then(|| {
            let truth = TruthMsg { seq, angle_rad: f64::from_bits(self.truth_angle.load(Ordering::Relaxed)), unix_ns: frames::unix_ns() };
            (truth, self.truth_posted_ns.load(Ordering::Relaxed))
        })
    }

    /// The newest frame's result (never blocks; retries a read torn by a write).
    pub fn measurement(&self) -> Measurement {
        self.measurement.read()
    }

    /// Posts a measurement as the frame reader would (tests of its readers).
    #[cfg(test)]
    pub(super) fn post_measurement(&self, m: Measurement) {
        self.measurement.write(m);
    }

    /// Posts a judged frame: the measurement for the loop first, then the
    /// counters and the details for `status` and snapshots.
    pub(super) fn record_frame(&self, f: FrameRecord<'_>) {
        let outcome = f.measurement.outcome;
        self.vision_ns.store(f.vision_ns, Ordering::Relaxed);
        self.measurement.write(f.measurement);
        let posted = self.elapsed_ns();
        if f.capture_unix_ns != 0 {
            self.capture_to_angle.record(frames::unix_ns().saturating_sub(f.capture_unix_ns) / 1000);
        }
        if let Some(t) = f.truth_posted_ns {
            self.truth_to_angle.record(posted.saturating_sub(t) / 1000);
        }
        self.last_frame_ns.store(posted.max(1), Ordering::Relaxed);
        self.received.store(f.received, Ordering::Relaxed);
        self.lost.store(f.lost, Ordering::Relaxed);
        if outcome != Outcome::Ok {
            self.refused.fetch_add(1, Ordering::Relaxed);
        }
        let mut d = self.detail();
        d.width = f.width;
        d.height = f.height;
        d.detection = f.detection;
        d.truth_angle_rad = Some(f.truth_angle_rad).filter(|a| a.is_finite());
        d.refusal = f.refusal.map(|m| (outcome, m));
        let now = Instant::now();
        let wanted = d.snapshot_wanted_until.is_some_and(|u| now < u);
        let due = d.snapshot_at.is_none_or(|at| now.duration_since(at) >= Duration::from_millis(200));
        if wanted && due {
            let n = (f.width as usize * f.height as usize * 3).min(f.pixels.len());
            d.snapshot.clear();
            d.snapshot.extend_from_slice(&f.pixels[..n]);
            d.snapshot_detection = d.detection;
            d.snapshot_at = Some(now);
        } else if !wanted && d.snapshot_at.is_some() {
            d.snapshot_at = None;
        }
    }

    /// The calibrated base direction (rad), if any.
    pub fn base_dir(&self) -> Option<f64> {
        Some(f64::from_bits(self.base_dir.load(Ordering::Relaxed))).filter(|b| b.is_finite())
    }

    /// Uses `base` from now on and stores it.
    pub(super) fn set_base_dir(&self, base: f64) -> std::io::Result<()> {
        self.base_dir.store(base.to_bits(), Ordering::Relaxed);
        self.calibration.save(base)
    }

    /// Time since the last frame arrived, if one ever did.
    pub fn frame_age(&self) -> Option<Duration> {
        let at = self.last_frame_ns.load(Ordering::Relaxed);
        (at > 0).then(|| self.started.elapsed().saturating_sub(Duration::from_nanos(at)))
    }

    /// Calibrates from the newest frame (docs/ARCHITECTURE.md: the base direction from a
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
            .map_err(|e| ProtoError::new(ErrorCode::CalibrateIo, format!("cannot store the calibration in {}: {e}", self.calibration.path().display())))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stored_calibration_is_used_unless_the_configuration_gives_one() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(CameraShared::new(dir.path(), None, false).base_dir(), None);
        CalibrationStore::in_dir(dir.path()).save(0.25).unwrap();
        assert_eq!(CameraShared::new(dir.path(), None, false).base_dir(), Some(0.25));
        assert_eq!(CameraShared::new(dir.path(), Some(-0.5), false).base_dir(), Some(-0.5));
    }

    #[test]
    fn a_bad_calibration_file_leaves_the_camera_uncalibrated() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("camera-calibration.json"), "{ truncated").unwrap();
        let s = CameraShared::new(dir.path(), None, false);
        assert_eq!(s.base_dir(), None);
        assert!(!s.status(Duration::from_secs(1)).calibrated);
    }

    #[test]
    fn without_frames_calibration_is_refused_and_nothing_is_stored() {
        let dir = tempfile::tempdir().unwrap();
        let s = CameraShared::new(dir.path(), None, false);
        let e = s.calibrate_from_latest(Duration::from_secs(1)).unwrap_err();
        assert_eq!(e.code, ErrorCode::CameraNoFrame);
        assert!(!dir.path().join("camera-calibration.json").exists());
    }

    #[test]
    fn truth_is_taken_once_per_step() {
        let dir = tempfile::tempdir().unwrap();
        let s = CameraShared::new(dir.path(), None, false);
        assert!(s.take_truth(u64::MAX).is_none());
        s.post_truth(7, 0.3);
        let (t, posted) = s.take_truth(u64::MAX).unwrap();
        assert_eq!((t.seq, t.angle_rad), (7, 0.3));
        assert!(posted > 0 && posted <= s.elapsed_ns());
        assert!(s.take_truth(7).is_none());
    }
}
