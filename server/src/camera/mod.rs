//! The camera in the server (docs/ARCHITECTURE.md, Processes: camera process, vision).
//!
//! Three pieces, one per thread that touches them:
//! - the **frame reader** ([`FrameReader`], `reader.rs`) owns the iceoryx2
//!   node: it sends the twin's truth to the camera process, takes the newest
//!   frame from shared memory, runs the vision on the pixels where they lie,
//!   and posts the result to [`CameraShared`] (`shared.rs`), whose
//!   measurement is a seqlock of atomics (`seqlock.rs`);
//! - the **loop** reads that result through [`CameraAngle`] (`measure.rs`), a
//!   [`MeasurementSource`](crate::backend::MeasurementSource): no lock, no
//!   allocation, no I/O. No new frame for the supervisor's limit of periods
//!   (3) trips `safety.camera_stale`; refused frames trip `safety.vision_refused`;
//! - the **camera process** ([`CameraProcess`], `process.rs`) is started by
//!   the server (`camera.spawn = true`, the default: `fingerlab-server camera
//!   ...`), watched, and started again if it dies ([`crate::child`]); or it is
//!   started by someone else (`spawn = false`) and merely expected.
//!
//! Calibration (docs/ARCHITECTURE.md: "a calibrated base direction") is the chord
//! between the marker centroids on a frame of the straight finger at 0 kPa;
//! it is stored in `<data_dir>/camera-calibration.json` (`calibration.rs`).

mod calibration;
mod measure;
mod process;
mod reader;
mod seqlock;
mod shared;

use std::sync::Arc;

pub use measure::CameraAngle;
pub use process::CameraProcess;
pub use reader::{FrameReader, LastCommand};
pub use seqlock::{Measurement, Outcome};
pub use shared::CameraShared;

/// What the camera tells the rest (events for the `events` stream): a code and a message.
pub type Notify = Arc<dyn Fn(&str, String) + Send + Sync>;
