//! The loop through real images, as scenarios the end-to-end tests
//! (`tests/tests/e2e/camera_loop.rs`, at the paper's 10 Hz) and the camera bench
//! (`benches/camera_loop.rs`, at the main job's 30 Hz) both run: the server
//! measures on frames a separate camera process renders from the twin's
//! truth and hands over through iceoryx2 shared memory. Each scenario takes
//! the loop rate and asserts the same things at every rate; it returns
//! [`Stalled`] where the machine tripped the loop's deadline watchdog.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fingerlab_control::sim::simulate;
use fingerlab_control::{ControllerConfig, Method, Trajectory, TwinParams};
use serde_json::Value;

use crate::{Collected, ServerProc, Stalled, binary, check_stalled, closed_manifest, collect, query, recording, session, status, wait_for};

fn rmse(errors: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = errors.collect();
    (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt()
}

/// A link prefix no other test shares.
pub fn prefix(tag: &str) -> String {
    format!("fingerlab-test/{tag}-{}-{}", std::process::id(), crate::free_port())
}

/// A camera process started by the test (killed when dropped).
pub struct CameraProc(Child);

impl CameraProc {
    /// Starts `fingerlab-server camera --prefix PREFIX EXTRA..`.
    pub fn start(prefix: &str, extra: &[&str]) -> Self {
        let child = Command::new(binary("fingerlab-server"))
            .args(["camera", "--prefix", prefix])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start the camera process");
        Self(child)
    }

    /// Kills it and waits.
    pub fn kill(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Drop for CameraProc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The events with `code`.
pub fn events_with(events: &Collected, code: &str) -> Vec<Value> {
    events.lock().unwrap().iter().filter(|e| e["code"] == code).cloned().collect()
}

/// The angle stream's samples of run number `run`.
fn run_samples(angles: &Collected, run: u64) -> Vec<Value> {
    angles.lock().unwrap().iter().filter(|v| v["run"] == run).cloned().collect()
}

/// Trailing rows of a recording measured on a held angle (the loop holds the
/// last angle while no new frame comes): the same `angle_rad` as the row before.
fn trailing_held(rows: &[Vec<String>]) -> usize {
    rows.windows(2).rev().take_while(|w| w[0][2] == w[1][2]).count()
}

/// The paper's staircase (`proposed`, seed 9; all 60 s, or its first
/// `duration_s`) measured through images at `rate`, against the no-camera
/// twin with one frame of delay on the same seed: RMSE within 25 %, every
/// sample streamed and recorded, no frame lost or refused, safety ok.
pub fn staircase_through_images(rate: f64, duration_s: Option<f64>) -> Result<(), Stalled> {
    let p = prefix(&format!("loop{rate}"));
    // annotated frames into the run's MCAP at 2 per second (recorder.camera_frames_hz)
    let server = ServerProc::start(rate, &format!("measurement = \"camera\"\n[recorder]\ncamera_frames_hz = 2.0\n[camera]\nprefix = \"{p}\"\n"));
    assert!(server.banner.iter().any(|l| l.starts_with("camera: frames over iceoryx2")), "{:?}", server.banner);
    let s = session(&server.endpoint());
    assert!(wait_for(Duration::from_secs(15), || status(&s)["camera"]["calibrated"] == true), "the camera never calibrated: {}", status(&s));
    let st = status(&s);
    let cam = &st["camera"];
    assert_eq!(cam["spawned"], true);
    assert!(cam["red_pixels"].as_u64().unwrap() > 1000 && cam["blue_pixels"].as_u64().unwrap() > 1000, "{cam}");
    assert!(cam["base_dir_rad"].as_f64().unwrap().abs() < 0.01, "the rendered finger points along +x: {cam}");

    // the dashboard's camera view: the newest frame with the markers drawn, as a JPEG
    let h = crate::http::Http::new(&server.http_url());
    let jpeg = h.get("/api/v1/camera.jpg", None);
    assert_eq!((jpeg.status, jpeg.content_type.as_str()), (200, "image/jpeg"), "{}", jpeg.text());
    let img = image::load_from_memory(&jpeg.body).expect("a JPEG");
    assert_eq!((img.width(), img.height()), (640, 480));

    let (angles, _sub) = collect(&s, "fingerlab/twin/angle");
    let (events, _ev) = collect(&s, "fingerlab/twin/events");
    let received_before = status(&s)["camera"]["frames_received"].as_u64().unwrap();
    let start = match duration_s {
        Some(d) => format!(r#"{{"schema":1,"action":"start","label":"through-images","seed":9,"duration_s":{d}}}"#),
        None => r#"{"schema":1,"action":"start","label":"through-images","seed":9}"#.to_string(),
    };
    let r = query(&s, "fingerlab/twin/cmd/run", Some(start.as_bytes()), None);
    assert_eq!(r["ok"], true, "{r}");
    let (run, run_id) = (r["data"]["run"].as_u64().unwrap(), r["data"]["run_id"].as_str().unwrap().to_string());
    let planned = r["data"]["planned_samples"].as_u64().unwrap();
    assert_eq!(planned as f64, duration_s.unwrap_or(60.0) * rate, "the staircase preset lasts 60 s");
    // 60 s in real time; the deadline only bounds a hang
    let ended = wait_for(Duration::from_secs_f64(planned as f64 / rate * 2.0 + 30.0), || status(&s)["run"]["active"] == false);
    assert!(ended, "the run did not end");
    check_stalled(&events)?;
    let st = status(&s);
    assert_eq!(st["safety"]["state"], "ok", "{st}");
    let m = closed_manifest(&s, &run_id, Duration::from_secs(10));
    assert_eq!((m["status"].as_str(), m["samples"].as_u64()), (Some("completed"), Some(planned)), "{m}");
    // every sample of the run is streamed; they come in order, so wait for all of them
    assert!(
        wait_for(Duration::from_secs(10), || run_samples(&angles, run).len() as u64 >= planned),
        "streamed {} of {planned}",
        run_samples(&angles, run).len()
    );
    assert_eq!(run_samples(&angles, run).len() as u64, planned);
    // the server's own record of the run: the errors scored
    let (header, rows) = recording(&s, &run_id);
    assert_eq!((header[2].as_str(), header[4].as_str()), ("angle_rad", "error_rad"));
    assert_eq!(rows.len() as u64, planned);
    let camera_rmse = rmse(rows.iter().map(|r| r[4].parse::<f64>().unwrap()));
    let held = rows.windows(2).filter(|w| w[0][2] == w[1][2]).count();

    // the no-camera twin, same seed, one sample (= one frame) of delay
    let tr = Trajectory::preset("staircase").unwrap();
    let mut cfg = ControllerConfig::paper(Method::Proposed);
    cfg.dt_s = 1.0 / rate;
    let twin = TwinParams::default();
    assert_eq!(twin.delay_samples, 1);
    let offline = simulate(&cfg, &twin, &tr, planned as f64 / rate, 9).unwrap();
    let twin_rmse = rmse(offline.iter().map(|s| s.error_rad));
    let cam = &st["camera"];
    // a live frame of the twin carries the true angle it was rendered at,
    // and the vision measures that frame within its 0.01 rad (docs/RESULTS.md),
    // plus as much again for the base direction calibrated on a noisy frame
    let truth = cam["truth_angle_rad"].as_f64().unwrap_or_else(|| panic!("a live frame carries the twin's true angle: {cam}"));
    let seen = cam["angle_rad"].as_f64().unwrap();
    assert!((truth - seen).abs() <= 0.02, "frame rendered at {truth} rad, measured {seen} rad: {cam}");
    let received = cam["frames_received"].as_u64().unwrap() - received_before;
    println!(
        "{rate} Hz: RMSE through images {camera_rmse:.4} rad, no-camera twin {twin_rmse:.4} rad (ratio {:.3}); {planned} samples, \
         frames received during the run {received}, lost {}, refused {} (since start); samples on a held angle {held}; vision {} us",
        camera_rmse / twin_rmse,
        cam["frames_lost"],
        cam["frames_refused"],
        cam["vision_us"]
    );
    assert!((camera_rmse - twin_rmse).abs() <= 0.25 * twin_rmse, "through images {camera_rmse} vs twin {twin_rmse}");
    // a new frame for (almost) every step: one frame per loop period, the
    // angle held on at most 1 % of the steps (a frame that came late)
    assert!(received + planned / 100 >= planned, "{received} frames received during a run of {planned} steps");
    assert!(held as u64 <= planned / 100, "{held} of {planned} samples measured on a held angle: frames missing");
    assert_eq!(cam["frames_lost"], 0, "frames the camera sent and the server never saw: {cam}");
    assert_eq!(cam["frames_refused"], 0, "frames the vision refused: {cam}");
    // the MCAP holds the annotated frames at 2 per second, as foxglove.CompressedImage JPEGs
    let mcap_path = server.data_dir.join("runs").join(&run_id).join("run.mcap");
    let mcap = fingerlab_proto::run_mcap::read(&std::fs::read(&mcap_path).unwrap()).unwrap();
    let expected = (planned as f64 / rate * 2.0).floor() as u64;
    println!("the run's MCAP: {} samples, {} camera frames", mcap.rows.len(), mcap.frames);
    assert_eq!(mcap.rows.len() as u64, planned);
    assert!(mcap.frames.abs_diff(expected) <= 1, "{} frames in the MCAP, {expected} expected at 2 per second", mcap.frames);
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("python/check_mcap.py");
    let out = Command::new("python3").arg(script).arg(mcap_path.parent().unwrap()).arg("complete").output().unwrap();
    assert!(out.status.success(), "check_mcap.py: {}", String::from_utf8_lossy(&out.stderr));
    let found: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(found["topics"].as_array().unwrap().iter().any(|t| t == "/fingerlab/twin/camera"), "{found}");
    Ok(())
}

/// The trip snapshot of the camera_stale trip at step `trip_seq`: listed over
/// zenoh and HTTP, its samples the 10 s of steps before the trip, the run's
/// recorded ones (`run_rows`) among them unchanged.
fn trip_snapshot(s: &zenoh::Session, server: &ServerProc, rate: f64, trip_seq: u64, run_rows: &[Vec<String>]) {
    let mut listed = Value::Null;
    let found = wait_for(Duration::from_secs(10), || {
        listed = query(s, "fingerlab/twin/snapshots", None, None)["data"].clone();
        listed.as_array().is_some_and(|l| l.iter().any(|m| m["stop_code"] == "safety.camera_stale" && m["status"] == "snapshot"))
    });
    assert!(found, "no camera_stale snapshot listed: {listed}");
    let m = listed.as_array().unwrap().iter().rev().find(|m| m["stop_code"] == "safety.camera_stale").cloned().unwrap();
    let id = m["run_id"].as_str().unwrap();
    let over_http = crate::http::Http::new(&server.http_url()).get(&format!("/api/v1/snapshots/{id}"), None).json();
    assert_eq!(over_http, m, "HTTP and zenoh list the same snapshot");
    let dir = server.data_dir.join("snapshots").join(id);
    let text = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    let table = fingerlab_proto::run_csv::Table::parse(&text).unwrap();
    let seq = table.column("seq").unwrap();
    let t = table.column("t_s").unwrap();
    let steps = (10.0 * rate).round() as usize;
    let last = *seq.last().unwrap() as u64;
    println!("trip snapshot {id}: {} steps, {} to {last}, {:.3} s; the trip at step {trip_seq}", seq.len(), seq[0], t.last().unwrap());
    assert_eq!(seq.len(), steps, "10 s of steps at {rate} Hz");
    assert!(last + 1 >= trip_seq && last <= trip_seq, "the snapshot ends at step {last}, the trip was at {trip_seq}");
    assert!(seq.windows(2).all(|w| w[1] == w[0] + 1.0), "the snapshot's steps are consecutive");
    assert!((t.last().unwrap() - t[0] - (steps as f64 - 1.0) / rate).abs() < 1e-6);
    // the run's last recorded samples are in it with the same values
    let angle = table.column("angle_rad").unwrap();
    let angle_at = |q: u64| seq.iter().position(|x| *x as u64 == q).map(|k| angle[k]);
    let ang_col = 2; // run CSV: t_s, reference_rad, angle_rad, ...
    for (k, row) in run_rows.iter().enumerate().rev().take(5) {
        let q = trip_seq - (run_rows.len() - k) as u64;
        assert_eq!(angle_at(q), Some(row[ang_col].parse::<f64>().unwrap()), "step {q}");
    }
    let events = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    let trip: Value = serde_json::from_str(events.lines().next().unwrap()).unwrap();
    assert_eq!((trip["code"].as_str(), trip["seq"].as_u64()), (Some("safety.camera_stale"), Some(trip_seq)), "{trip}");
    let mcap = fingerlab_proto::run_mcap::read(&std::fs::read(dir.join("run.mcap")).unwrap()).unwrap();
    assert_eq!(mcap.rows, fingerlab_proto::run_csv::Row::all(&table).unwrap(), "the snapshot's MCAP holds its CSV's samples");
}

/// A camera killed mid-run at loop rate `rate`: `safety.camera_stale` within 3
/// periods of the last frame (from the server's recording), the command 0 kPa
/// from the trip on; a camera whose frames the vision refuses trips
/// `safety.vision_refused` with the reason; a restarted camera takes a new
/// run without a server restart.
pub fn killed_camera(rate: f64) -> Result<(), Stalled> {
    let p = prefix(&format!("kill{rate}"));
    let server = ServerProc::start(rate, &format!("measurement = \"camera\"\n[camera]\nspawn = false\nprefix = \"{p}\"\n"));
    let s = session(&server.endpoint());
    let (events, _ev) = collect(&s, "fingerlab/twin/events");
    let (pressure, _pr) = collect(&s, "fingerlab/twin/pressure");

    // no camera yet: a run is refused with a reason, and nothing changes
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start"}"#), None);
    assert_eq!(r["code"], "run.no_measurement", "{r}");
    assert_eq!(status(&s)["run"]["active"], false);

    let mut camera = CameraProc::start(&p, &[]);
    assert!(wait_for(Duration::from_secs(15), || status(&s)["camera"]["calibrated"] == true), "{}", status(&s));
    // calibration on demand, at 0 kPa; it takes only a fresh frame (3 periods),
    // which a camera process descheduled on a loaded machine may not have sent
    // yet: that refusal, and only that one, is asked again until a deadline
    let mut r = Value::Null;
    let answered = wait_for(Duration::from_secs(10), || {
        r = query(&s, "fingerlab/twin/cmd/calibrate", Some(b"{}"), None);
        r["code"] != "camera.no_frame"
    });
    assert!(answered, "no fresh frame to calibrate from in 10 s: {r}");
    assert_eq!(r["ok"], true, "{r}");
    assert!(r["data"]["base_dir_rad"].as_f64().unwrap().abs() < 0.01, "{r}");
    assert!(server.data_dir.join("camera-calibration.json").exists());

    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":60}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    let run_id = r["data"]["run_id"].as_str().unwrap().to_string();
    // the step the run began at, as the server reports it
    assert!(wait_for(Duration::from_secs(10), || events.lock().unwrap().iter().any(|e| e["kind"] == "run_start")), "no run_start event");
    let start_seq = events.lock().unwrap().iter().find(|e| e["kind"] == "run_start").and_then(|e| e["seq"].as_u64()).unwrap();
    // calibration is refused during a run
    let r = query(&s, "fingerlab/twin/cmd/calibrate", Some(b"{}"), None);
    assert_eq!(r["code"], "calibrate.busy", "{r}");
    // the run goes on for 20 steps with the finger pressurised before the kill, so that "0 kPa after the trip" means something
    let pressurised = wait_for(Duration::from_secs(20), || {
        pressure.lock().unwrap().iter().filter(|p| p["seq"].as_u64() >= Some(start_seq) && p["command_kpa"].as_f64().is_some_and(|u| u > 1.0)).count() >= 20
    });
    check_stalled(&events)?;
    assert!(pressurised, "the run never pressurised the finger");
    // a trip snapshot holds the 10 s before the trip (recorder.trip_snapshot_s): the server has been up that long first
    assert!(wait_for(Duration::from_secs(20), || status(&s)["uptime_s"].as_f64().is_some_and(|u| u >= 10.5)), "the server is not up for 10 s");
    camera.kill();
    // (the loop also trips while idle, e.g. before the first camera: only trips of this run count)
    let stale = |e: &Value| e["kind"] == "safety_trip" && e["code"] == "safety.camera_stale" && e["seq"].as_u64().is_some_and(|q| q >= start_seq);
    let tripped = wait_for(Duration::from_secs(10), || events.lock().unwrap().iter().any(|e| stale(e) || e["code"] == "safety.deadline_missed"));
    check_stalled(&events)?;
    assert!(tripped, "no camera_stale trip");
    let trip = events.lock().unwrap().iter().find(|e| stale(e)).cloned().unwrap();
    let trip_seq = trip["seq"].as_u64().unwrap();
    assert!(trip["message"].as_str().unwrap().contains("camera"), "{trip}");

    // the bound from the server's own record: the run's recording ends with the
    // samples it ran on a held angle after the last frame; the trip step itself is not recorded
    let m = closed_manifest(&s, &run_id, Duration::from_secs(10));
    assert_eq!((m["status"].as_str(), m["stop_code"].as_str()), (Some("tripped"), Some("safety.camera_stale")), "{m}");
    let (_, rows) = recording(&s, &run_id);
    assert_eq!(rows.len() as u64, m["samples"].as_u64().unwrap());
    assert_eq!(start_seq + rows.len() as u64, trip_seq, "the trip is the step after the last recorded sample");
    let held = trailing_held(&rows) as u64;
    let last_frame_step = trip_seq - 1 - held;
    println!(
        "{rate} Hz: last step measured on a new frame {last_frame_step}, then {held} on the held angle, camera_stale at step {trip_seq}: {}",
        trip["message"]
    );
    assert!(trip_seq - last_frame_step <= 3, "tripped {} periods after the last frame", trip_seq - last_frame_step);
    trip_snapshot(&s, &server, rate, trip_seq, &rows);

    // the command is 0 kPa from the trip step on (the pressure stream carries it)
    assert!(
        wait_for(Duration::from_secs(5), || pressure.lock().unwrap().iter().filter(|p| p["seq"].as_u64().unwrap() >= trip_seq).count() >= 3),
        "no samples after the trip"
    );
    let after: Vec<f64> =
        pressure.lock().unwrap().iter().filter(|p| p["seq"].as_u64().unwrap() >= trip_seq).map(|p| p["command_kpa"].as_f64().unwrap()).collect();
    assert!(after.iter().all(|u| *u == 0.0), "the command after the trip: {after:?}");
    let before_trip = pressure.lock().unwrap().iter().find(|p| p["seq"].as_u64() == Some(trip_seq - 1)).map(|p| p["command_kpa"].as_f64().unwrap());
    assert!(before_trip.is_some_and(|u| u > 0.0), "the step before the trip commanded {before_trip:?} kPa");
    let st = status(&s);
    assert_eq!((st["run"]["active"].as_bool(), st["safety"]["code"].as_str()), (Some(false), Some("safety.camera_stale")), "{st}");
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start"}"#), None);
    assert_eq!(r["code"], "run.no_measurement", "{r}");

    // a camera whose blue marker is hidden: frames arrive, the vision refuses them
    let mut occluded = CameraProc::start(&p, &["--occlude", "300,0,640,480"]);
    assert!(wait_for(Duration::from_secs(10), || status(&s)["camera"]["refusal"] == "vision.marker_missing"), "{}", status(&s));
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":60}"#), None);
    assert_eq!(r["ok"], true, "frames arrive and the camera is calibrated: {r}");
    let refused = |e: &Value| e["kind"] == "safety_trip" && e["code"] == "safety.vision_refused";
    assert!(wait_for(Duration::from_secs(5), || events.lock().unwrap().iter().any(refused)), "no vision_refused trip");
    assert!(events.lock().unwrap().iter().any(|e| e["code"] == "vision.marker_missing"), "the refusal reason is published");
    occluded.kill();

    // the camera restarted: a new run, no server restart
    let _camera = CameraProc::start(&p, &[]);
    let started = Instant::now();
    assert!(wait_for(Duration::from_secs(10), || {
        let st = status(&s);
        st["camera"]["frames_arriving"] == true && st["camera"]["refusal"].is_null()
    }));
    println!("frames back {:?} after the restart", started.elapsed());
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":2}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    let last_id = r["data"]["run_id"].as_str().unwrap().to_string();
    let m = closed_manifest(&s, &last_id, Duration::from_secs(30));
    check_stalled(&events)?;
    assert_eq!((m["status"].as_str(), m["samples"].as_f64()), (Some("completed"), Some(2.0 * rate)), "{m}");
    let st = status(&s);
    assert_eq!(st["safety"]["state"], "ok", "{st}");
    let others: Vec<Value> = events
        .lock()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "safety_trip" && e["seq"].as_u64() > Some(trip_seq) && e["code"] != "safety.vision_refused")
        .cloned()
        .collect();
    assert!(others.is_empty(), "other trips: {others:?}");
    assert!(st["camera"]["camera_restarts"].as_u64().unwrap() >= 2, "{}", st["camera"]);
    Ok(())
}

/// The `safety_trip` events among `events`.
pub fn trips(events: &Collected) -> Vec<Value> {
    events.lock().unwrap_or_else(|p| p.into_inner()).iter().filter(|e| e["kind"] == "safety_trip").cloned().collect()
}

/// SIGCONT for a stopped process when dropped, also when a test panics.
struct Resume(u32);

impl Drop for Resume {
    fn drop(&mut self) {
        let _ = Command::new("kill").args(["-CONT", &self.0.to_string()]).status();
    }
}

/// SIGSTOPs the camera process `pid` during the commanding run `run_id` and
/// checks that safety still trips for it (issue 25, item 3): a
/// `safety.camera_stale` trip within 3 periods of the last frame, the run
/// stopped with that code, and 0 kPa on `pressure` from the trip on. The
/// camera is resumed (SIGCONT) before this returns, or panics. Returns the
/// trip event.
pub fn stopped_camera_trips(s: &zenoh::Session, run_id: &str, pid: u32, events: &Collected, pressure: &Collected) -> Value {
    let resume = Resume(pid);
    assert!(Command::new("kill").args(["-STOP", &pid.to_string()]).status().unwrap().success());
    assert!(wait_for(Duration::from_secs(10), || !trips(events).is_empty()), "a stopped camera did not trip");
    drop(resume);
    let trip = trips(events).remove(0);
    assert_eq!(trip["code"], "safety.camera_stale", "{trip}");
    let trip_seq = trip["seq"].as_u64().unwrap();
    let m = closed_manifest(s, run_id, Duration::from_secs(10));
    assert_eq!(m["stop_code"], "safety.camera_stale", "{m}");
    let (_, rows) = recording(s, run_id);
    // the recording ends with the samples run on the held angle after the last frame
    let held = trailing_held(&rows) as u64;
    let last_frame_step = trip_seq - 1 - held;
    assert!(trip_seq - last_frame_step <= 3, "tripped {} periods after the last frame", trip_seq - last_frame_step);
    let from_trip = || -> Vec<f64> {
        pressure.lock().unwrap().iter().filter(|m| m["seq"].as_u64().unwrap() >= trip_seq).map(|m| m["command_kpa"].as_f64().unwrap()).collect()
    };
    assert!(wait_for(Duration::from_secs(5), || from_trip().len() >= 3));
    let after = from_trip();
    assert!(after.iter().all(|u| *u == 0.0), "the command after the trip: {after:?}");
    trip
}
