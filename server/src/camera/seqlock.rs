//! One frame's result ([`Measurement`]) and the seqlock of atomics that hands
//! it from the frame reader to the loop: the reader writes, the loop reads
//! without waiting or allocating (a read torn by a write is retried).

use std::sync::atomic::{AtomicU32, AtomicU64, Ordering, fence};

use crate::vision::VisionError;

/// How the frame reader judged the newest frame.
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

    pub(super) fn of(e: &VisionError) -> Self {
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

/// The newest [`Measurement`], one writer and any number of readers.
/// `version` is odd while a write is under way.
#[derive(Debug)]
pub(super) struct MeasurementCell {
    version: AtomicU64,
    frame: AtomicU64,
    epoch: AtomicU64,
    angle: AtomicU64,
    outcome: AtomicU32,
}

impl MeasurementCell {
    /// No frame yet, not calibrated.
    pub(super) fn new() -> Self {
        Self {
            version: AtomicU64::new(0),
            frame: AtomicU64::new(u64::MAX),
            epoch: AtomicU64::new(0),
            angle: AtomicU64::new(f64::NAN.to_bits()),
            outcome: AtomicU32::new(Outcome::Uncalibrated as u32),
        }
    }

    /// Posts `m` (one writer only: the frame reader).
    pub(super) fn write(&self, m: Measurement) {
        let v = self.version.load(Ordering::Relaxed);
        self.version.store(v + 1, Ordering::Relaxed);
        fence(Ordering::Release);
        self.frame.store(m.frame, Ordering::Relaxed);
        self.epoch.store(m.epoch, Ordering::Relaxed);
        self.angle.store(m.angle_rad.to_bits(), Ordering::Relaxed);
        self.outcome.store(m.outcome as u32, Ordering::Relaxed);
        self.version.store(v + 2, Ordering::Release);
    }

    /// The newest result (never blocks; retries a read torn by a write).
    pub(super) fn read(&self) -> Measurement {
        loop {
            let v1 = self.version.load(Ordering::Acquire);
            let m = Measurement {
                frame: self.frame.load(Ordering::Relaxed),
                epoch: self.epoch.load(Ordering::Relaxed),
                angle_rad: f64::from_bits(self.angle.load(Ordering::Relaxed)),
                outcome: Outcome::from_u32(self.outcome.load(Ordering::Relaxed)),
            };
            fence(Ordering::Acquire);
            if v1 % 2 == 0 && self.version.load(Ordering::Relaxed) == v1 {
                return m;
            }
            std::hint::spin_loop();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::sync::atomic::AtomicBool;

    #[test]
    fn a_new_cell_holds_no_frame() {
        let m = MeasurementCell::new().read();
        assert_eq!((m.frame, m.epoch, m.outcome), (u64::MAX, 0, Outcome::Uncalibrated));
        assert!(m.angle_rad.is_nan());
    }

    #[test]
    fn the_last_write_is_read() {
        let c = MeasurementCell::new();
        c.write(Measurement { frame: 1, epoch: 0, angle_rad: 0.1, outcome: Outcome::Ok });
        c.write(Measurement { frame: 2, epoch: 3, angle_rad: f64::NAN, outcome: Outcome::MarkerTooSmall });
        let m = c.read();
        assert_eq!((m.frame, m.epoch, m.outcome), (2, 3, Outcome::MarkerTooSmall));
        assert!(m.angle_rad.is_nan());
    }

    #[test]
    fn outcomes_survive_their_encoding() {
        for o in [Outcome::Ok, Outcome::MarkerMissing, Outcome::MarkerTooSmall, Outcome::BadFrame, Outcome::Uncalibrated] {
            assert_eq!(Outcome::from_u32(o as u32), o);
        }
    }

    #[test]
    fn a_reader_never_sees_a_torn_write() {
        // every write keeps frame == epoch == angle, with an outcome from frame:
        // a read mixing two writes breaks that
        let cell = Arc::new(MeasurementCell::new());
        let done = Arc::new(AtomicBool::new(false));
        let (c, d) = (cell.clone(), done.clone());
        let writer = std::thread::spawn(move || {
            for i in 0..200_000u64 {
                let outcome = if i % 2 == 0 { Outcome::Ok } else { Outcome::BadFrame };
                c.write(Measurement { frame: i, epoch: i, angle_rad: i as f64, outcome });
            }
            d.store(true, Ordering::Relaxed);
        });
        let mut reads = 0u64;
        while !done.load(Ordering::Relaxed) || reads == 0 {
            let m = cell.read();
            reads += 1;
            if m.frame == u64::MAX {
                continue;
            }
            assert_eq!(m.epoch, m.frame, "torn: {m:?}");
            assert_eq!(m.angle_rad, m.frame as f64, "torn: {m:?}");
            assert_eq!(m.outcome, if m.frame % 2 == 0 { Outcome::Ok } else { Outcome::BadFrame }, "torn: {m:?}");
        }
        writer.join().unwrap();
        assert_eq!(cell.read().frame, 199_999);
    }
}
