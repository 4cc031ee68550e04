//! The loop through real images (issue: camera process and zero-copy frame
//! link) at the paper's 10 Hz: the server measures on frames a separate
//! camera process renders from the twin's truth and hands over through
//! iceoryx2 shared memory. The scenarios live in `fingerlab_tests::camera`;
//! the same run at the main job's 30 Hz is a bench (`benches/camera_loop.rs`:
//! a stale frame trips after 3 periods, 100 ms at 30 Hz, which a machine
//! loaded by other builds reaches without any fault).

use std::process::Command;
use std::time::Duration;

use fingerlab_tests::camera::{CameraProc, events_with, killed_camera, prefix, staircase_through_images};
use fingerlab_tests::{ServerProc, collect, query, rerun_once_if_stalled, session, status, wait_for};

#[test]
fn the_staircase_through_images_at_10_hz_tracks_like_the_twin_with_one_frame_of_delay() {
    rerun_once_if_stalled("staircase through images at 10 Hz", || staircase_through_images(10.0, None));
}

#[test]
fn a_killed_camera_trips_within_three_periods_at_10_hz_and_a_restarted_one_runs_again() {
    rerun_once_if_stalled("killed camera at 10 Hz", || killed_camera(10.0));
}

#[test]
fn the_server_restarts_the_camera_process_it_started() {
    let p = prefix("respawn");
    let server = ServerProc::start(10.0, &format!("measurement = \"camera\"\n[camera]\nprefix = \"{p}\"\n"));
    let s = session(&server.endpoint());
    let (events, _ev) = collect(&s, "fingerlab/twin/events");
    assert!(wait_for(Duration::from_secs(15), || status(&s)["camera"]["frames_arriving"] == true));
    let pid = status(&s)["camera"]["process_id"].as_u64().expect("the server reports its camera's pid");
    Command::new("kill").args(["-KILL", &pid.to_string()]).status().unwrap();
    assert!(wait_for(Duration::from_secs(5), || !events_with(&events, "camera.exited").is_empty()), "no camera.exited event");
    assert!(wait_for(Duration::from_secs(10), || {
        let st = status(&s);
        st["camera"]["frames_arriving"] == true && st["camera"]["process_id"].as_u64().is_some_and(|p| p != pid)
    }));
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":1}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    // and the server's own shutdown takes its camera down
    let pid = status(&s)["camera"]["process_id"].as_u64().unwrap();
    drop(server);
    assert!(wait_for(Duration::from_secs(5), || !std::path::Path::new(&format!("/proc/{pid}")).exists()), "camera {pid} outlived the server");
}

#[test]
fn replayed_frames_are_measured_like_live_ones() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = fingerlab_camera::render::RenderConfig::default();
    let (w, h) = (cfg.width as u32, cfg.height as u32);
    let mut r = fingerlab_camera::render::Renderer::new(cfg, 4);
    image::RgbImage::from_raw(w, h, r.frame(0.8)).unwrap().save(dir.path().join("f0.png")).unwrap();
    let p = prefix("replay");
    // the rendered finger's base direction is known (+x): no calibration needed
    let server = ServerProc::start(10.0, &format!("measurement = \"camera\"\n[camera]\nspawn = false\nbase_dir_rad = 0.0\nprefix = \"{p}\"\n"));
    let s = session(&server.endpoint());
    let dir_arg = dir.path().display().to_string();
    let _camera = CameraProc::start(&p, &["--source", "replay", "--replay-dir", &dir_arg, "--fps", "20", "--loop"]);
    assert!(wait_for(Duration::from_secs(10), || status(&s)["camera"]["angle_rad"].is_f64()), "{}", status(&s));
    let cam = status(&s)["camera"].clone();
    let a = cam["angle_rad"].as_f64().unwrap();
    assert!((a - 0.8).abs() < 0.01, "replayed 0.8 rad, measured {a}: {cam}");
    assert!(cam["truth_angle_rad"].is_null(), "a replay carries no truth: {cam}");
    // the replay loops: frames keep arriving
    let n = cam["frames_received"].as_u64().unwrap();
    assert!(wait_for(Duration::from_secs(5), || status(&s)["camera"]["frames_received"].as_u64().unwrap() >= n + 10));
}
