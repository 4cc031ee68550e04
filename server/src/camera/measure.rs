//! The loop's [`MeasurementSource`] on camera frames: reads the seqlock,
//! no lock, no allocation, no I/O. A step without a new frame is
//! `safety.camera_stale` to the supervisor; a refused frame is
//! `safety.vision_refused`.

use std::sync::Arc;

use super::seqlock::Outcome;
use super::shared::CameraShared;
use crate::backend::{MeasurementSource, Reading};
use crate::trip::Trip;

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

    fn delivered(&self) -> bool {
        self.last.0 != u64::MAX
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Measurement;

    const NO_TRUTH: Reading = Reading { angle_rad: None, pressure_pa: None, truth: None };

    fn frame(frame: u64, epoch: u64, outcome: Outcome) -> Measurement {
        Measurement { frame, epoch, angle_rad: if outcome == Outcome::Ok { 0.5 } else { f64::NAN }, outcome }
    }

    #[test]
    fn each_frame_is_measured_once_and_a_missing_one_names_its_cause() {
        let dir = tempfile::tempdir().unwrap();
        let shared = Arc::new(CameraShared::new(dir.path(), Some(0.0), false));
        let mut a = CameraAngle::new(shared.clone());
        assert_eq!(a.angle(&NO_TRUTH), None);
        assert_eq!(a.missing_trip(), Trip::CameraStale);
        assert!(!a.delivered(), "no frame yet: the watchdog is not armed");
        shared.post_measurement(frame(0, 0, Outcome::Ok));
        assert_eq!(a.angle(&NO_TRUTH), Some(0.5));
        assert!(a.delivered());
        // the same frame again: no news
        assert_eq!(a.angle(&NO_TRUTH), None);
        assert_eq!(a.missing_trip(), Trip::CameraStale);
        shared.post_measurement(frame(1, 0, Outcome::MarkerMissing));
        assert_eq!(a.angle(&NO_TRUTH), None);
        assert_eq!(a.missing_trip(), Trip::VisionRefused);
        // a restarted camera counts from 0 again: a new epoch is a new frame
        shared.post_measurement(frame(0, 1, Outcome::Ok));
        assert_eq!(a.angle(&NO_TRUTH), Some(0.5));
    }
}
