//! Backends: what the loop commands and reads each sample. The digital twin
//! is the default; the serial backend (microcontroller and regulator,
//! [`crate::serial`]) and the camera's measurement source sit behind the
//! same traits. Which one runs is chosen where the server is wired
//! ([`crate::server`]); this module knows none of them but the twin.

use fingerlab_control::twin::TwinTruth;
use fingerlab_control::{Twin, TwinParams};

use crate::trip::Trip;

/// What a backend reports at the start of a sample.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Reading {
    /// The backend's own angle measurement (rad), if it has one (the twin's
    /// measurement model; a real rig measures through the camera instead).
    pub angle_rad: Option<f64>,
    /// Measured pressure (Pa), if the backend has a sensor.
    pub pressure_pa: Option<f64>,
    /// The twin's truth, when the backend is the twin.
    pub truth: Option<TwinTruth>,
}

/// Why a backend could not be read or commanded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum BackendError {
    /// No answer this sample.
    #[error("the backend did not answer")]
    Silent,
    /// The device is gone (unplugged) or not open yet.
    #[error("the backend's device is not connected")]
    Disconnected,
    /// Replies arrived with a wrong checksum.
    #[error("the backend's replies failed their checksum")]
    BadChecksum,
    /// Bytes arrived that were not frames.
    #[error("the backend sent garbage instead of replies")]
    Garbage,
    /// The board refused the frame (an ERROR reply with this code, firmware/PROTOCOL.md).
    #[error("the board refused the command (error code {0})")]
    Refused(u8),
}

/// The plant side of the loop. Called only from the loop thread; every call
/// returns within the sample (no blocking I/O in `read`/`apply`).
pub trait Backend: Send {
    /// A short name (`twin`, `serial`).
    fn name(&self) -> &'static str;
    /// Reads this sample.
    fn read(&mut self) -> Result<Reading, BackendError>;
    /// Holds command `u` (Pa) until the next sample.
    fn apply(&mut self, u_pa: f64) -> Result<(), BackendError>;
    /// A run begins (the twin may start afresh from `seed`).
    fn begin_run(&mut self, _seed: u64) {}
    /// Test hook: stop or resume answering (fault injection).
    fn set_stalled(&mut self, _stalled: bool) {}
}

/// Where the loop's angle comes from.
pub trait MeasurementSource: Send {
    /// The angle (rad) for this sample, given the backend's reading; `None`
    /// when there is none this sample (the loop holds the last one until the
    /// supervisor's limit).
    fn angle(&mut self, reading: &Reading) -> Option<f64>;
    /// Which trip a run of missing angles means (the cause of the last `None`).
    fn missing_trip(&self) -> Trip {
        Trip::MeasurementMissing
    }
    /// Whether the source has ever delivered (a camera: its first frame);
    /// the measurement watchdog arms only then, or when a run starts.
    fn delivered(&self) -> bool {
        true
    }
}

/// The backend's own measurement (the twin's measurement model).
#[derive(Debug, Default)]
pub struct BackendAngle;

impl MeasurementSource for BackendAngle {
    fn angle(&mut self, reading: &Reading) -> Option<f64> {
        reading.angle_rad
    }
}

/// The digital twin as a backend: one sample of docs/MODEL.md §7 per loop step.
#[derive(Debug)]
pub struct TwinBackend {
    twin: Twin,
    reset_on_run: bool,
    stalled: bool,
}

impl TwinBackend {
    /// A twin sampled every `dt_s`.
    pub fn new(params: &TwinParams, dt_s: f64, seed: u64, reset_on_run: bool) -> Result<Self, fingerlab_control::twin::TwinError> {
        Ok(Self { twin: Twin::new(params, dt_s, seed)?, reset_on_run, stalled: false })
    }
}

impl Backend for TwinBackend {
    fn name(&self) -> &'static str {
        "twin"
    }

    fn read(&mut self) -> Result<Reading, BackendError> {
        if self.stalled {
            return Err(BackendError::Silent);
        }
        let truth = self.twin.truth();
        let y = self.twin.measure();
        Ok(Reading { angle_rad: Some(y), pressure_pa: Some(truth.p_pa), truth: Some(truth) })
    }

    fn apply(&mut self, u_pa: f64) -> Result<(), BackendError> {
        if self.stalled {
            return Err(BackendError::Silent);
        }
        self.twin.apply(u_pa);
        Ok(())
    }

    fn begin_run(&mut self, seed: u64) {
        if self.reset_on_run {
            self.twin.reset(seed);
        }
    }

    fn set_stalled(&mut self, stalled: bool) {
        self.stalled = stalled;
    }
}
