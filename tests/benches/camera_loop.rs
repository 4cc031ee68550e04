//! The loop through images at the main job's 30 Hz (`bash scripts/serve.sh`
//! runs the server at the camera's 30 frames/s), side by side with the
//! paper's 10 Hz in one run: the same scenarios as `tests/tests/e2e/camera_loop.rs`
//! (`fingerlab_tests::camera`), with the same assertions.
//!
//!     cargo build --release -p fingerlab-server && cargo bench -p fingerlab-tests --bench benches -- camera_loop
//!
//! A bench, not a test: a stale frame trips the safe state after 3 periods,
//! 100 ms at 30 Hz, and a camera process (debug build) on a machine loaded
//! by other builds misses 100 ms without any fault; the tests run at 10 Hz
//! (300 ms). Each 30 Hz scenario stalled by the deadline watchdog is run once
//! more, as in the tests; any other failure fails the bench. Under
//! `cargo test` it runs 5 s of the staircase at 10 Hz.

use fingerlab_tests::camera::{killed_camera, staircase_through_images};
use fingerlab_tests::rerun_once_if_stalled;

pub fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        rerun_once_if_stalled("staircase through images, 5 s at 10 Hz", || staircase_through_images(10.0, Some(5.0)));
        return;
    }
    for rate in [30.0, 10.0] {
        rerun_once_if_stalled(&format!("staircase through images at {rate} Hz"), || staircase_through_images(rate, None));
        rerun_once_if_stalled(&format!("killed camera at {rate} Hz"), || killed_camera(rate));
    }
}
