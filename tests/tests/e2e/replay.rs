//! `fingerlab replay` and `fingerlab export` on a run the real server
//! recorded: played on real zenoh through a live rig, every sample arrives
//! with the recorded values at the recorded pace; rerun on the twin it is
//! `fingerlab sim` bit for bit; `--from/--to` pick their samples; the MCAP
//! export of the run gives its CSV back byte for byte; bad input fails with
//! its code.
//!
//! One run is recorded for the whole file (a server started and killed in
//! [`recording`]); the tests then take turns ([`one_at_a_time`]) so that the
//! pace test does not share two cores with the others.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

use fingerlab_proto::RunManifest;
use fingerlab_proto::run_csv::{Row, Table};
use fingerlab_tests::{ServerProc, binary, closed_manifest, collect, query, session, status, wait_for};
use serde_json::Value;
use zenoh::Wait;

/// 3 s of steps and ramps at the server's 100 Hz: 300 samples.
const REFERENCE: &str = "t_s,angle_rad\n0,0.4\n0.99,0.4\n1,0.9\n1.7,1.2\n2,0.6\n3,0.6\n";
const RATE_HZ: f64 = 100.0;
const SEED: u64 = 7;

/// The recorded run every test replays.
struct Recording {
    /// A copy of the run's folder.
    dir: PathBuf,
    /// The reference file the run was given.
    reference: PathBuf,
    manifest: RunManifest,
    rows: Vec<Row>,
    csv: String,
}

fn one_at_a_time() -> MutexGuard<'static, ()> {
    static TURN: Mutex<()> = Mutex::new(());
    TURN.lock().unwrap_or_else(|p| p.into_inner())
}

/// Records the run once: a server on the twin, the reference, a run with a
/// seed, its folder copied out before the server is killed (on drop, also
/// when this panics).
fn recording() -> &'static Recording {
    static ONCE: OnceLock<Recording> = OnceLock::new();
    ONCE.get_or_init(|| {
        let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("replay");
        let _ = std::fs::remove_dir_all(&root);
        let root = root.join(std::process::id().to_string());
        std::fs::create_dir_all(&root).unwrap();
        let reference = root.join("reference.csv");
        std::fs::write(&reference, REFERENCE).unwrap();
        let server = ServerProc::start(RATE_HZ, "");
        let s = session(&server.endpoint());
        let r = query(&s, "fingerlab/twin/cmd/reference", Some(REFERENCE.as_bytes()), None);
        assert_eq!(r["ok"], true, "{r}");
        let r = query(&s, "fingerlab/twin/cmd/run", Some(format!(r#"{{"schema":1,"action":"start","label":"replayed","seed":{SEED}}}"#).as_bytes()), None);
        assert_eq!(r["ok"], true, "{r}");
        let run_id = r["data"]["run_id"].as_str().unwrap().to_string();
        assert!(wait_for(Duration::from_secs(20), || status(&s)["run"]["active"] == false), "the run did not end");
        let m = closed_manifest(&s, &run_id, Duration::from_secs(10));
        assert_eq!((m["status"].as_str(), m["samples"].as_u64()), (Some("completed"), Some(300)), "{m}");
        let from = server.data_dir.join("runs").join(&run_id);
        let dir = root.join(&run_id);
        std::fs::create_dir_all(&dir).unwrap();
        for f in std::fs::read_dir(&from).unwrap().flatten().filter(|f| f.path().is_file()) {
            std::fs::copy(f.path(), dir.join(f.file_name())).unwrap();
        }
        drop(s);
        drop(server);
        let csv = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
        let rows = Row::all(&Table::parse(&csv).unwrap()).unwrap();
        let manifest: RunManifest = serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
        Recording { dir, reference, manifest, rows, csv }
    })
}

/// A child process, killed when dropped (when the test failed before it ended).
struct Proc(Option<Child>);

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Proc {
    /// Waits for it to end (killing it after `timeout`) and returns its output.
    fn finish(mut self, timeout: Duration) -> Output {
        let mut child = self.0.take().expect("a child");
        fn drain(r: Option<impl std::io::Read + Send + 'static>) -> std::thread::JoinHandle<Vec<u8>> {
            std::thread::spawn(move || {
                let mut buf = vec![];
                if let Some(mut r) = r {
                    let _ = r.read_to_end(&mut buf);
                }
                buf
            })
        }
        let (stdout, stderr) = (drain(child.stdout.take()), drain(child.stderr.take()));
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline && matches!(child.try_wait(), Ok(None)) {
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = child.kill();
        let status = child.wait().expect("wait");
        Output { status, stdout: stdout.join().unwrap_or_default(), stderr: stderr.join().unwrap_or_default() }
    }
}

fn fingerlab(args: &[&str]) -> Command {
    let mut c = Command::new(binary("fingerlab"));
    c.args(args).env_remove("FINGERLAB_CONNECT").env_remove("FINGERLAB_TOKEN");
    c
}

fn spawn(args: &[&str]) -> Proc {
    Proc(Some(fingerlab(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("start fingerlab")))
}

fn ok(args: &[&str]) -> String {
    let out = spawn(args).finish(Duration::from_secs(30));
    assert!(out.status.success(), "{args:?}: {}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

fn fails(args: &[&str], exit: i32, code: &str) {
    let out = spawn(args).finish(Duration::from_secs(30));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(exit), "{args:?}: {err}");
    assert!(err.contains(&format!("error[{code}]")), "{args:?}: {err}");
}

/// Every JSON message on `key` with its arrival time.
type Timed = Arc<Mutex<Vec<(Instant, Value)>>>;

fn collect_timed(s: &zenoh::Session, key: &str) -> (Timed, zenoh::pubsub::Subscriber<()>) {
    let v: Timed = Default::default();
    let sink = v.clone();
    let sub = s
        .declare_subscriber(key.to_string())
        .callback(move |sample| {
            let at = Instant::now();
            if let Ok(m) = serde_json::from_slice(&sample.payload().to_bytes()) {
                sink.lock().unwrap_or_else(|p| p.into_inner()).push((at, m));
            }
        })
        .wait()
        .expect("subscribe");
    (v, sub)
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{v} is not a number"))
}

/// The angle and pressure messages are exactly the rows': seq, times, values.
fn assert_messages_are_rows(angles: &[(Instant, Value)], pressures: &[(Instant, Value)], rows: &[&Row], m: &RunManifest) {
    let seqs = |v: &[(Instant, Value)]| v.iter().map(|(_, a)| a["seq"].as_u64().unwrap()).collect::<Vec<_>>();
    let want: Vec<u64> = rows.iter().map(|r| r.seq).collect();
    assert_eq!(seqs(angles), want, "every sample's angle, once, in order");
    assert_eq!(seqs(pressures), want, "every sample's pressure, once, in order");
    for ((r, (_, a)), (_, p)) in rows.iter().zip(angles).zip(pressures) {
        assert_eq!((a["schema"].as_u64(), a["run"].as_u64()), (Some(1), Some(m.run_number)), "{a}");
        let got = [&a["t_s"], &a["run_t_s"], &a["reference_rad"], &a["angle_rad"], &a["nominal_rad"], &a["error_rad"], &a["true_angle_rad"]].map(f);
        let want = [r.t_s, r.t_s, r.reference_rad, r.angle_rad, r.nominal_rad, r.error_rad, r.true_angle_rad];
        assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits), "sample {}: {a}", r.seq);
        let got = [&p["t_s"], &p["command_kpa"], &p["pressure_kpa"]].map(f);
        assert_eq!(got.map(f64::to_bits), [r.t_s, r.command_kpa, r.pressure_kpa].map(f64::to_bits), "sample {}: {p}", r.seq);
    }
}

#[test]
fn a_replay_sends_every_sample_with_its_recorded_values_at_the_recorded_pace() {
    let rec = recording();
    let _turn = one_at_a_time();
    // a live rig on the network: the replay's router, and `rigs` lists both
    let rig = ServerProc::start(20.0, "");
    let s = session(&rig.endpoint());
    let dir = rec.dir.to_str().unwrap();
    let span = rec.rows.last().unwrap().t_s - rec.rows[0].t_s;
    let recorded_events: Vec<Value> = std::fs::read_to_string(rec.dir.join("events.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("run_t_s");
            v
        })
        .collect();
    assert!(recorded_events.iter().any(|e| e["kind"] == "run_stop"), "{recorded_events:?}");
    for speed in [1.0, 4.0] {
        let (angles, _a) = collect_timed(&s, "fingerlab/twin-replay/angle");
        let (pressures, _p) = collect_timed(&s, "fingerlab/twin-replay/pressure");
        let (events, _e) = collect(&s, "fingerlab/twin-replay/events");
        let (states, _st) = collect(&s, "fingerlab/twin-replay/state");
        let started = Instant::now();
        let replay = spawn(&["replay", dir, "--speed", &speed.to_string(), "--json", "--connect", &rig.endpoint()]);
        if speed == 1.0 {
            // while it plays it is a rig: alive, with a status
            assert!(wait_for(Duration::from_secs(10), || !angles.lock().unwrap().is_empty()), "no sample arrived");
            let rigs = ok(&["rigs", "--connect", &rig.endpoint()]);
            assert!(rigs.contains(&format!("twin-replay: twin backend, running {}, method proposed", rec.manifest.run_id)), "{rigs}");
            assert!(rigs.contains("twin: twin backend, idle"), "{rigs}");
        }
        let out = replay.finish(Duration::from_secs(20));
        let wall = started.elapsed();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!((summary["samples"].as_u64(), summary["rig"].as_str()), (Some(300), Some("twin-replay")), "{summary}");
        // every sample arrives (the last ones may still be on their way through the rig)
        let all_in = || angles.lock().unwrap().len() >= 300 && pressures.lock().unwrap().len() >= 300;
        assert!(wait_for(Duration::from_secs(5), all_in), "{} angles, {} pressures", angles.lock().unwrap().len(), pressures.lock().unwrap().len());
        let (angles, pressures) = (angles.lock().unwrap().clone(), pressures.lock().unwrap().clone());
        assert_messages_are_rows(&angles, &pressures, &rec.rows.iter().collect::<Vec<_>>(), &rec.manifest);
        let arrived = angles.last().unwrap().0.duration_since(angles[0].0).as_secs_f64();
        let paced = span / speed;
        println!(
            "speed {speed}: {:.4} s between the first and last arrival for {paced:.4} s of run at {speed}x; {:.2} s in all; {summary}",
            arrived,
            wall.as_secs_f64()
        );
        assert!((arrived - paced).abs() <= 0.05 * paced, "speed {speed}: {arrived} s against {paced} s");
        // the recorded events, as they went out live; a state each second and a last one that says it ended
        assert!(wait_for(Duration::from_secs(2), || events.lock().unwrap().len() >= recorded_events.len()));
        assert_eq!(*events.lock().unwrap(), recorded_events);
        let states = states.lock().unwrap().clone();
        assert!(states.len() as f64 >= (paced + 1.0).floor(), "{} states in {paced} s", states.len());
        let last = states.last().unwrap();
        assert_eq!((last["rig"].as_str(), last["run"]["active"].as_bool(), last["timing"]["steps"].as_u64()), (Some("twin-replay"), Some(false), Some(300)));
        assert_eq!(
            (&last["method"], &last["gains"]),
            (&serde_json::to_value(rec.manifest.method).unwrap(), &serde_json::to_value(rec.manifest.gains).unwrap())
        );
        assert!(states.iter().any(|s| s["run"]["active"] == true && s["run"]["run_id"] == rec.manifest.run_id.as_str()));
    }
}

#[test]
fn the_twin_rerun_is_fingerlab_sim_bit_for_bit_and_so_is_the_recorded_run() {
    let rec = recording();
    let _turn = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("rerun");
    let printed = ok(&["replay", rec.dir.to_str().unwrap(), "--twin", "--out", out.to_str().unwrap()]);
    assert!(printed.contains("| `recorded` |") && printed.contains("| `twin` |"), "{printed}");
    let m = &rec.manifest;
    assert_eq!(
        serde_json::to_value(&m.twin).unwrap(),
        serde_json::to_value(fingerlab_control::TwinParams::default()).unwrap(),
        "the server's twin is sim's default"
    );
    // `fingerlab sim` with the run's settings: method, seed, dt, gains, the reference file, the run's length
    let sim = tmp.path().join("sim.csv");
    let g = m.gains;
    let duration = (m.samples as f64 * m.dt_s).to_string();
    let (dt, k, lambda, kp, kd, ks, seed) =
        (m.dt_s.to_string(), g.k.to_string(), g.lambda.to_string(), g.kp.to_string(), g.kd.to_string(), g.k_s.to_string(), m.seed.to_string());
    #[rustfmt::skip]
    let args = ["sim", "--method", m.method.id(), "--seed", &seed, "--dt", &dt, "--k", &k, "--lambda", &lambda, "--kp", &kp, "--kd", &kd, "--ks", &ks,
                "--reference", rec.reference.to_str().unwrap(), "--duration", &duration, "--out", sim.to_str().unwrap()];
    ok(&args);
    let twin = std::fs::read_to_string(out.join("twin.csv")).unwrap();
    let sim = std::fs::read_to_string(&sim).unwrap();
    assert_eq!(twin.lines().count(), 301);
    assert!(twin == sim, "the twin rerun differs from `fingerlab sim` (first at line {:?})", first_difference(&twin, &sim));
    assert!(twin == rec.csv, "the twin rerun differs from the recording (first at line {:?})", first_difference(&twin, &rec.csv));
    // scored like compare, drawn together
    let summary: Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let rmse = |i: usize| summary["methods"][i]["metrics"]["rmse_rad"]["mean"].clone();
    assert_eq!((summary["methods"][0]["method"].as_str(), summary["methods"][1]["method"].as_str()), (Some("recorded"), Some("twin")));
    assert!(rmse(0).is_number() && rmse(0) == rmse(1), "{summary}");
    assert!(out.join("figures/recorded_vs_twin.png").is_file() && out.join("figures/recorded_vs_twin.svg").is_file());
}

fn first_difference(a: &str, b: &str) -> Option<usize> {
    a.lines().zip(b.lines()).position(|(x, y)| x != y).map(|i| i + 1)
}

#[test]
fn from_and_to_pick_their_samples_the_mcap_plays_the_same_and_bad_runs_fail_with_their_codes() {
    let rec = recording();
    let _turn = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let dir = rec.dir.to_str().unwrap();
    // the run as an MCAP and back: the same samples.csv, byte for byte, and an equal manifest
    let mcap_dir = tmp.path().join("mcap");
    ok(&["export", dir, "--to", "mcap", "--out", mcap_dir.to_str().unwrap()]);
    let mcap = mcap_dir.join("run.mcap");
    let back = tmp.path().join("back");
    ok(&["export", mcap.to_str().unwrap(), "--to", "csv", "--out", back.to_str().unwrap()]);
    assert!(std::fs::read_to_string(back.join("samples.csv")).unwrap() == rec.csv, "samples.csv back from the MCAP differs");
    let manifest: RunManifest = serde_json::from_slice(&std::fs::read(back.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest, rec.manifest);
    fails(&["export", dir, "--to", "mcap", "--out", mcap_dir.to_str().unwrap()], 4, "export.exists");
    // the recorder's own run.mcap, where it writes one, reads back to the same CSV too
    let rig_mcap = rec.dir.join("run.mcap");
    if rig_mcap.is_file() {
        let back = tmp.path().join("back-from-rig");
        ok(&["export", rig_mcap.to_str().unwrap(), "--to", "csv", "--out", back.to_str().unwrap()]);
        assert!(std::fs::read_to_string(back.join("samples.csv")).unwrap() == rec.csv, "samples.csv from the recorder's run.mcap differs");
    }

    let rig = ServerProc::start(20.0, "");
    let s = session(&rig.endpoint());
    let want: Vec<&Row> = rec.rows.iter().filter(|r| (1.0..=2.0).contains(&r.t_s)).collect();
    assert_eq!((want[0].seq, want.len()), (100, 101));
    let mut sources = vec![(dir.to_string(), "part"), (mcap.display().to_string(), "part-mcap")];
    if rig_mcap.is_file() {
        sources.push((rig_mcap.display().to_string(), "part-rig-mcap"));
    }
    for (source, id) in &sources {
        let (angles, _a) = collect_timed(&s, &format!("fingerlab/{id}/angle"));
        let (pressures, _p) = collect_timed(&s, &format!("fingerlab/{id}/pressure"));
        let out = ok(&["replay", source, "--from", "1", "--to", "2", "--speed", "10", "--rig", id, "--json", "--connect", &rig.endpoint()]);
        assert!(out.contains(&format!("\"rig\": \"{id}\"")), "{out}");
        let summary: Value = serde_json::from_str(&out).unwrap();
        let all_in = || angles.lock().unwrap().len() >= want.len() && pressures.lock().unwrap().len() >= want.len();
        assert!(wait_for(Duration::from_secs(5), all_in), "{} angles, {} pressures", angles.lock().unwrap().len(), pressures.lock().unwrap().len());
        assert_eq!((summary["first_t_s"].as_f64(), summary["last_t_s"].as_f64()), (Some(1.0), Some(2.0)), "{summary}");
        assert_messages_are_rows(&angles.lock().unwrap(), &pressures.lock().unwrap(), &want, &rec.manifest);
    }

    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let ep = rig.endpoint();
    fails(&["replay", tmp.path().join("nope").to_str().unwrap(), "--connect", &ep], 3, "run.not_found");
    fails(&["replay", empty.to_str().unwrap(), "--connect", &ep], 3, "run.no_samples");
    fails(&["replay", empty.to_str().unwrap(), "--twin"], 3, "run.no_samples");
    fails(&["export", empty.to_str().unwrap(), "--to", "csv"], 3, "export.no_mcap");
    fails(&["replay", dir, "--from", "2", "--to", "1", "--connect", &ep], 4, "replay.bad_range");
    fails(&["replay", dir, "--from", "100", "--connect", &ep], 4, "replay.empty_range");
    fails(&["replay", dir, "--speed", "0", "--connect", &ep], 4, "replay.bad_speed");
    fails(&["replay", dir, "--rig", "Bad/Rig", "--connect", &ep], 4, "rig.invalid_id");
    // a rig that is alive is never played over
    fails(&["replay", dir, "--rig", "twin", "--connect", &ep], 4, "replay.rig_alive");
}
