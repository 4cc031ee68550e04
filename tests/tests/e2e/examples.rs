//! The examples run against the real server: the Rust one and the Python one
//! (official `eclipse-zenoh` package, installed by scripts/test.sh).

use std::process::Command;

use fingerlab_tests::{ServerProc, binary};

#[test]
fn rust_example_uploads_runs_and_prints_angles() {
    let server = ServerProc::start(50.0, "");
    let out = Command::new(binary("upload_and_run")).args([server.endpoint().as_str(), "twin"]).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("done: 150 samples"), "{stdout}");
    assert_eq!(stdout.lines().filter(|l| l.starts_with("t ")).count(), 150);
}

#[test]
fn python_example_uploads_runs_and_fetches_the_recording() {
    let server = ServerProc::start(50.0, "");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/python/upload_and_run.py");
    let out = Command::new("python3").args([script, "--endpoint", server.endpoint().as_str(), "--rig", "twin"]).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(stdout.lines().filter(|l| l.starts_with("t ")).count(), 150, "{stdout}");
    assert!(stdout.contains("recorded 150 samples (completed), RMSE"), "{stdout}");
}
