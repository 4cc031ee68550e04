//! The loop through real images (issue: camera process and zero-copy frame
//! link): the server measures on frames a separate camera process renders
//! from the twin's truth and hands over through iceoryx2 shared memory.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fingerlab_control::sim::simulate;
use fingerlab_control::{ControllerConfig, Method, Trajectory, TwinParams};
use fingerlab_tests::{ServerProc, binary, collect, query, session, status, wait_for};
use serde_json::Value;

fn rmse(errors: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = errors.collect();
    (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt()
}

/// A link prefix no other test shares.
fn prefix(tag: &str) -> String {
    format!("fingerlab-test/{tag}-{}-{}", std::process::id(), fingerlab_tests::free_port())
}

/// A camera process started by the test (killed when dropped).
struct CameraProc(Child);

impl CameraProc {
    fn start(prefix: &str, extra: &[&str]) -> Self {
        let child = Command::new(binary("fingerlab-server"))
            .args(["camera", "--prefix", prefix])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start the camera process");
        Self(child)
    }

    fn kill(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Drop for CameraProc {
    fn drop(&mut self) {
        self.kill();
    }
}

fn events_with(events: &fingerlab_tests::Collected, code: &str) -> Vec<Value> {
    events.lock().unwrap().iter().filter(|e| e["code"] == code).cloned().collect()
}

#[test]
fn the_staircase_through_images_tracks_like_the_twin_with_one_frame_of_delay() {
    // the paper's rate: 3 periods without a frame (the stale trip) is 300 ms,
    // which a loaded test machine does not reach by accident
    let rate = 10.0;
    let p = prefix("loop");
    let server = ServerProc::start(rate, &format!("measurement = \"camera\"\n[camera]\nprefix = \"{p}\"\n"));
    assert!(server.banner.iter().any(|l| l.starts_with("camera: frames over iceoryx2")), "{:?}", server.banner);
    let s = session(&server.endpoint());
    assert!(wait_for(Duration::from_secs(15), || status(&s)["camera"]["calibrated"] == true), "the camera never calibrated: {}", status(&s));
    let st = status(&s);
    let cam = &st["camera"];
    assert_eq!(cam["spawned"], true);
    assert!(cam["red_pixels"].as_u64().unwrap() > 1000 && cam["blue_pixels"].as_u64().unwrap() > 1000, "{cam}");
    assert!(cam["base_dir_rad"].as_f64().unwrap().abs() < 0.01, "the rendered finger points along +x: {cam}");

    // the dashboard's camera view: the newest frame with the markers drawn, as a JPEG
    let h = fingerlab_tests::http::Http::new(&server.http_url());
    let jpeg = h.get("/api/v1/camera.jpg", None);
    assert_eq!((jpeg.status, jpeg.content_type.as_str()), (200, "image/jpeg"), "{}", jpeg.text());
    let img = image::load_from_memory(&jpeg.body).expect("a JPEG");
    assert_eq!((img.width(), img.height()), (640, 480));

    let (angles, _sub) = collect(&s, "fingerlab/twin/angle");
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","label":"through-images","seed":9}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    let planned = r["data"]["planned_samples"].as_u64().unwrap();
    assert!(wait_for(Duration::from_secs(120), || status(&s)["run"]["active"] == false), "the run did not end");
    std::thread::sleep(Duration::from_millis(300));
    let st = status(&s);
    assert_eq!(st["safety"]["state"], "ok", "{st}");
    let run: Vec<Value> = angles.lock().unwrap().iter().filter(|v| v["run"] == 1).cloned().collect();
    assert_eq!(run.len() as u64, planned);
    let camera_rmse = rmse(run.iter().map(|v| v["error_rad"].as_f64().unwrap()));

    // the no-camera twin, same seed, one sample (= one frame) of delay
    let tr = Trajectory::preset("staircase").unwrap();
    let mut cfg = ControllerConfig::paper(Method::Proposed);
    cfg.dt_s = 1.0 / rate;
    let twin = TwinParams::default();
    assert_eq!(twin.delay_samples, 1);
    let offline = simulate(&cfg, &twin, &tr, planned as f64 / rate, 9).unwrap();
    let twin_rmse = rmse(offline.iter().map(|s| s.error_rad));
    let cam = &st["camera"];
    println!(
        "RMSE through images {camera_rmse:.4} rad, no-camera twin {twin_rmse:.4} rad (ratio {:.3}); frames received {}, lost {}, refused {}, vision {} us",
        camera_rmse / twin_rmse,
        cam["frames_received"],
        cam["frames_lost"],
        cam["frames_refused"],
        cam["vision_us"]
    );
    assert!((camera_rmse - twin_rmse).abs() <= 0.25 * twin_rmse, "through images {camera_rmse} vs twin {twin_rmse}");
    assert_eq!(cam["frames_refused"], 0, "{cam}");
}

#[test]
fn a_killed_camera_trips_within_three_periods_and_a_restarted_one_runs_again() {
    let rate = 10.0;
    let p = prefix("kill");
    let server = ServerProc::start(rate, &format!("measurement = \"camera\"\n[camera]\nspawn = false\nprefix = \"{p}\"\n"));
    let s = session(&server.endpoint());
    let (events, _ev) = collect(&s, "fingerlab/twin/events");
    let (angles, _an) = collect(&s, "fingerlab/twin/angle");

    // no camera yet: a run is refused with a reason, and nothing changes
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start"}"#), None);
    assert_eq!(r["code"], "run.no_measurement", "{r}");
    assert_eq!(status(&s)["run"]["active"], false);

    let mut camera = CameraProc::start(&p, &[]);
    assert!(wait_for(Duration::from_secs(15), || status(&s)["camera"]["calibrated"] == true), "{}", status(&s));
    // calibration on demand, at 0 kPa
    let r = query(&s, "fingerlab/twin/cmd/calibrate", Some(b"{}"), None);
    assert_eq!(r["ok"], true, "{r}");
    assert!(r["data"]["base_dir_rad"].as_f64().unwrap().abs() < 0.01, "{r}");
    assert!(server.data_dir.join("camera-calibration.json").exists());

    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":60}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    // calibration is refused during a run
    let r = query(&s, "fingerlab/twin/cmd/calibrate", Some(b"{}"), None);
    assert_eq!(r["code"], "calibrate.busy", "{r}");
    std::thread::sleep(Duration::from_secs(2));
    let seq_at = |a: &fingerlab_tests::Collected| a.lock().unwrap().last().and_then(|v| v["seq"].as_u64()).unwrap();
    let killed_at = seq_at(&angles);
    camera.kill();
    assert!(wait_for(Duration::from_secs(5), || !events_with(&events, "safety.camera_stale").is_empty()), "no camera_stale trip");
    let trip = events_with(&events, "safety.camera_stale").remove(0);
    let trip_seq = trip["seq"].as_u64().unwrap();
    println!("camera killed at step {killed_at}, tripped at step {trip_seq}: {}", trip["message"]);
    // the kill lands somewhere in step `killed_at`'s period: at most 3 periods without a frame, plus that one
    assert!(trip_seq <= killed_at + 4, "tripped {} steps after the kill", trip_seq - killed_at);
    assert!(trip["message"].as_str().unwrap().contains("camera"), "{trip}");
    assert!(wait_for(Duration::from_secs(3), || {
        let st = status(&s);
        st["run"]["active"] == false && st["safety"]["code"] == "safety.camera_stale"
    }));
    let after: Vec<f64> = angles.lock().unwrap().iter().filter(|v| v["seq"].as_u64().unwrap() > trip_seq).map(|v| v["command_kpa"].as_f64().unwrap_or(0.0)).collect();
    assert!(after.iter().all(|u| *u == 0.0), "the command is 0 kPa after the trip");
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start"}"#), None);
    assert_eq!(r["code"], "run.no_measurement", "{r}");

    // a camera whose blue marker is hidden: frames arrive, the vision refuses them
    let mut occluded = CameraProc::start(&p, &["--occlude", "300,0,640,480"]);
    assert!(wait_for(Duration::from_secs(10), || status(&s)["camera"]["refusal"] == "vision.marker_missing"), "{}", status(&s));
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":60}"#), None);
    assert_eq!(r["ok"], true, "frames arrive and the camera is calibrated: {r}");
    assert!(wait_for(Duration::from_secs(5), || !events_with(&events, "safety.vision_refused").is_empty()), "no vision_refused trip");
    assert!(!events_with(&events, "vision.marker_missing").is_empty(), "the refusal reason is published");
    occluded.kill();

    // the camera restarted: a new run, no server restart
    let _camera = CameraProc::start(&p, &[]);
    let started = Instant::now();
    assert!(wait_for(Duration::from_secs(10), || status(&s)["camera"]["frames_arriving"] == true && status(&s)["camera"]["refusal"].is_null()));
    println!("frames back {:?} after the restart", started.elapsed());
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":2}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    assert!(wait_for(Duration::from_secs(10), || status(&s)["run"]["active"] == false));
    let st = status(&s);
    assert_eq!(st["safety"]["state"], "ok", "{st}");
    assert!(!events.lock().unwrap().iter().any(|e| e["kind"] == "safety_trip" && e["seq"].as_u64() > Some(trip_seq) && e["code"] != "safety.vision_refused"), "no other trip");
    assert!(st["camera"]["camera_restarts"].as_u64().unwrap() >= 2, "{}", st["camera"]);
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
