//! Why the safe state was entered (docs/ARCHITECTURE.md, Safety): one code per cause.
//! A leaf: the loop, the supervisor, the backends and the measurement
//! sources all name trips, and none of them needs the others for it.

/// Why the safe state was entered. Each has a stable code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trip {
    /// The backend stopped answering.
    BackendSilent,
    /// The backend's device went away (unplugged).
    BackendDisconnected,
    /// The backend's replies kept failing their checksum.
    BackendBadChecksum,
    /// The backend kept sending garbage instead of replies.
    BackendGarbage,
    /// The board kept refusing commands.
    BackendRefused,
    /// The measurement source gave no angle.
    MeasurementMissing,
    /// No new camera frame for the limit of periods.
    CameraStale,
    /// The vision refused the camera's frames (a marker missing or too small, not calibrated).
    VisionRefused,
    /// The loop missed its deadlines.
    DeadlineMissed,
    /// An operator's emergency stop.
    Estop,
}

impl Trip {
    /// Stable code.
    pub fn code(self) -> &'static str {
        match self {
            Self::BackendSilent => "safety.backend_silent",
            Self::BackendDisconnected => "safety.backend_disconnected",
            Self::BackendBadChecksum => "safety.backend_bad_checksum",
            Self::BackendGarbage => "safety.backend_garbage",
            Self::BackendRefused => "safety.backend_refused",
            Self::MeasurementMissing => "safety.measurement_missing",
            Self::CameraStale => "safety.camera_stale",
            Self::VisionRefused => "safety.vision_refused",
            Self::DeadlineMissed => "safety.deadline_missed",
            Self::Estop => "safety.estop",
        }
    }

    /// A sentence.
    pub fn message(self) -> &'static str {
        match self {
            Self::BackendSilent => "the backend stopped answering; command set to 0 kPa and the run stopped",
            Self::BackendDisconnected => "the backend's device is not connected (unplugged?); command set to 0 kPa and the run stopped",
            Self::BackendBadChecksum => "the backend's replies fail their checksum; command set to 0 kPa and the run stopped",
            Self::BackendGarbage => "the backend sends garbage instead of replies; command set to 0 kPa and the run stopped",
            Self::BackendRefused => "the board refuses the commands; command set to 0 kPa and the run stopped",
            Self::MeasurementMissing => "no angle measurement; command set to 0 kPa and the run stopped",
            Self::CameraStale => "no new camera frame for 3 periods (is the camera process running?); command set to 0 kPa and the run stopped",
            Self::VisionRefused => {
                "the vision refused the camera frames (a marker missing or too small; see status.camera.refusal); command set to 0 kPa and the run stopped"
            }
            Self::DeadlineMissed => "the control loop missed its deadlines; command set to 0 kPa and the run stopped",
            Self::Estop => "emergency stop; command set to 0 kPa and the run stopped",
        }
    }

    /// A sentence for the same cause while idle at 0 kPa (the rig degraded, not tripped).
    pub fn degraded_message(self) -> &'static str {
        match self {
            Self::CameraStale => {
                "no new camera frame for 3 periods (is the camera process running?); idle at 0 kPa, so no trip: a run can start once frames arrive"
            }
            Self::VisionRefused => "the vision refuses the camera frames (a marker missing or too small; see status.camera.refusal); idle at 0 kPa, so no trip",
            Self::MeasurementMissing => "no angle measurement; idle at 0 kPa, so no trip",
            other => other.message(),
        }
    }
}
