//! The serial backend over a real pseudo-terminal (issue 7): the real
//! `fingerlab-mcu-sim` board and the real `fingerlab-server`, link protocol
//! v1 in between (firmware/PROTOCOL.md). A run on the simulated
//! board matches the twin run; every link fault trips the safe state within
//! 3 periods (R3) with its own code; an unplugged board plugged back in
//! takes a new run without a server restart; the board vents on its own
//! when the server goes quiet.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use fingerlab_control::sim::simulate;
use fingerlab_control::{ControllerConfig, Method, Trajectory, TwinParams};
use fingerlab_tests::{Collected, ServerProc, Stalled, binary, check_stalled, collect, query, rerun_once_if_stalled, session, status, wait_for};
use serde_json::Value;

/// A simulated board on a pseudo-terminal, reachable at `link`.
struct Board {
    child: Child,
    stdin: ChildStdin,
    lines: mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Board {
    fn start(link: &Path, rate_hz: f64) -> Self {
        let mut child = Command::new(binary("fingerlab-mcu-sim"))
            .arg("--link")
            .arg(link)
            .arg("--rate-hz")
            .arg(rate_hz.to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("start fingerlab-mcu-sim");
        let stdin = child.stdin.take().unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut b = Self { child, stdin, lines, seen: vec![] };
        assert!(b.wait_line(Duration::from_secs(10), |l| l == "ready").is_some(), "the board did not start: {:?}", b.seen);
        b
    }

    /// Waits for a line the board prints.
    fn wait_line(&mut self, timeout: Duration, f: impl Fn(&str) -> bool) -> Option<String> {
        if let Some(l) = self.seen.iter().find(|l| f(l)) {
            return Some(l.clone());
        }
        let deadline = std::time::Instant::now() + timeout;
        while let Ok(l) = self.lines.recv_timeout(deadline.saturating_duration_since(std::time::Instant::now())) {
            self.seen.push(l.clone());
            if f(&l) {
                return Some(l);
            }
        }
        None
    }

    /// A fault switch, acknowledged.
    fn fault(&mut self, cmd: &str) {
        writeln!(self.stdin, "{cmd}").unwrap();
        let ack = format!("ok {cmd}");
        assert!(self.wait_line(Duration::from_secs(5), |l| l == ack).is_some(), "no ack for '{cmd}': {:?}", self.seen);
        self.seen.retain(|l| *l != ack);
    }

    /// Unplugs: the process ends, the device goes away.
    fn unplug(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Board {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// One board and server pair at a time: each test's timing is its own, not its neighbours' load.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

/// A server on the serial backend at `link`.
fn server(rate_hz: f64, link: &Path) -> ServerProc {
    ServerProc::start(rate_hz, &format!("backend = \"serial\"\n[serial]\ndevice = {:?}\n", link.display().to_string()))
}

struct Watch {
    angle: Collected,
    pressure: Collected,
    events: Collected,
    _subs: [zenoh::pubsub::Subscriber<()>; 3],
}

fn watch(s: &zenoh::Session) -> Watch {
    let (angle, a) = collect(s, "fingerlab/twin/angle");
    let (pressure, b) = collect(s, "fingerlab/twin/pressure");
    let (events, c) = collect(s, "fingerlab/twin/events");
    Watch { angle, pressure, events, _subs: [a, b, c] }
}

impl Watch {
    fn event(&self, kind: &str, code: &str) -> Option<Value> {
        self.events.lock().unwrap().iter().find(|e| e["kind"] == kind && e["code"] == code).cloned()
    }

    /// The last step before `step` that the board answered (its pressure read-back came;
    /// the loop holds the last angle over a missing reply, so the angle stream does not tell).
    fn last_answered(&self, step: u64) -> u64 {
        let p = self.pressure.lock().unwrap();
        p.iter().filter(|m| !m["pressure_kpa"].is_null()).filter_map(|m| m["seq"].as_u64()).filter(|s| *s < step).max().unwrap_or(0)
    }
}

fn start_run(s: &zenoh::Session, body: &str) -> u64 {
    let r = query(s, "fingerlab/twin/cmd/run", Some(body.as_bytes()), None);
    assert_eq!(r["ok"], true, "{r}");
    r["data"]["run"].as_u64().unwrap()
}

fn tmp_link() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("board");
    (dir, link)
}

#[test]
fn a_staircase_on_the_simulated_board_matches_the_twin_run_and_the_link_is_counted() {
    let _one = one_at_a_time();
    rerun_once_if_stalled("the staircase on the simulated board", staircase_on_the_board);
}

fn staircase_on_the_board() -> Result<(), Stalled> {
    // the paper's staircase (the server's default reference, 60 s) at the paper's 10 Hz
    let rate = 10.0;
    let (_dir, link) = tmp_link();
    let _board = Board::start(&link, rate);
    let srv = server(rate, &link);
    assert!(srv.banner.iter().any(|l| l.contains("serial link on") && l.contains("board answering")), "{:?}", srv.banner);
    let s = session(&srv.endpoint());
    let w = watch(&s);
    assert_eq!(status(&s)["reference"]["duration_s"], 60.0, "the staircase preset is installed at start");
    let run = start_run(&s, r#"{"schema":1,"action":"start","label":"serial","seed":11}"#);
    assert!(wait_for(Duration::from_secs(150), || status(&s)["run"]["active"] == false), "run did not end");
    check_stalled(&w.events)?;
    let st = status(&s);
    assert_eq!(st["backend"], "serial");
    assert_eq!(st["safety"]["state"], "ok", "{st}");
    // the server's record of the run's last step; samples arrive in order, so
    // once a later step has come every sample of the run has
    assert!(wait_for(Duration::from_secs(5), || w.event("run_stop", "run.completed").is_some()), "no run_stop event");
    let last = w.event("run_stop", "run.completed").unwrap()["seq"].as_u64().unwrap();
    assert!(wait_for(Duration::from_secs(10), || w.angle.lock().unwrap().iter().any(|m| m["seq"].as_u64().is_some_and(|q| q > last))));
    let samples: Vec<Value> = w.angle.lock().unwrap().iter().filter(|m| m["run"] == run).cloned().collect();
    assert_eq!(samples.len(), 600, "every sample of the run");
    assert_eq!(samples.last().and_then(|m| m["seq"].as_u64()), Some(last));
    let rmse = |e: &[f64]| (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
    let board: Vec<f64> = samples.iter().map(|m| m["error_rad"].as_f64().unwrap()).collect();
    let tr = Trajectory::preset("staircase").unwrap();
    let mut cfg = ControllerConfig::paper(Method::Proposed);
    cfg.dt_s = 1.0 / rate;
    let twin: Vec<f64> = simulate(&cfg, &TwinParams::default(), &tr, 60.0, 11).unwrap().iter().map(|s| s.error_rad).collect();
    let (rb, rt) = (rmse(&board), rmse(&twin));
    println!("RMSE on the simulated board {rb:.5} rad, twin run {rt:.5} rad ({:+.2} %)", 100.0 * (rb - rt) / rt);
    assert!((rb - rt).abs() <= 0.1 * rt, "board {rb} vs twin {rt}");
    // pressure read-back travels too
    assert!(w.pressure.lock().unwrap().iter().any(|m| m["pressure_kpa"].as_f64().is_some_and(|p| p > 1.0)));

    // the link counters are in status
    let l = &st["link"];
    assert_eq!(l["device"], link.display().to_string());
    assert_eq!(l["connected"], true);
    assert_eq!(l["configured"], true);
    assert!(l["frames_sent"].as_u64().unwrap() >= 600, "{l}");
    assert!(l["frames_received"].as_u64().unwrap() >= 600, "{l}");
    println!("link: {l}");
    for k in ["bad_checksum", "bad_frames", "bad_bytes", "board_errors", "reconnects"] {
        assert_eq!(l[k], 0, "{k}: {l}");
    }
    // a reply later than the budget on a loaded machine is a timeout, not a fault (at most 1 %)
    assert!(l["timeouts"].as_u64().unwrap() * 100 <= l["frames_sent"].as_u64().unwrap(), "{l}");
    // and in /metrics
    let m = fingerlab_tests::http::Http::new(&srv.http_url()).get("/metrics", None).text();
    let sent = m.lines().find_map(|l| l.strip_prefix("fingerlab_link_frames_sent_total ")).and_then(|v| v.parse::<u64>().ok());
    assert!(sent.is_some_and(|n| n >= 200), "no link counters in /metrics: {m}");
    assert!(m.contains("fingerlab_link_bad_checksum_total 0") && m.contains("fingerlab_link_connected 1"), "{m}");
    Ok(())
}

#[test]
fn each_link_fault_trips_the_safe_state_within_three_periods() {
    let _one = one_at_a_time();
    rerun_once_if_stalled("link faults", each_link_fault_trips);
}

/// Waits until run `run` has `n` samples on the angle stream.
fn run_has_samples(w: &Watch, run: u64, n: usize) -> bool {
    wait_for(Duration::from_secs(10), || w.angle.lock().unwrap().iter().filter(|m| m["run"] == run).count() >= n)
}

fn each_link_fault_trips() -> Result<(), Stalled> {
    let (_dir, link) = tmp_link();
    let mut board = Board::start(&link, 20.0);
    let srv = server(20.0, &link);
    let s = session(&srv.endpoint());
    let w = watch(&s);
    let cases = [
        ("garbage on", "safety.backend_garbage", "bad_bytes"),
        ("checksum on", "safety.backend_bad_checksum", "bad_checksum"),
        ("drop 1", "safety.backend_silent", "timeouts"),
        ("silent on", "safety.backend_silent", "timeouts"),
    ];
    for (fault, code, counter) in cases {
        w.events.lock().unwrap().clear();
        let before = status(&s)["link"][counter].as_u64().unwrap();
        let run = start_run(&s, r#"{"schema":1,"action":"start","duration_s":60}"#);
        // the run is under way, the board answering, before the fault
        assert!(run_has_samples(&w, run, 6), "run {run} has no samples");
        board.fault(fault);
        let tripped = wait_for(Duration::from_secs(5), || w.event("safety_trip", code).is_some() || w.event("safety_trip", "safety.deadline_missed").is_some());
        check_stalled(&w.events)?;
        assert!(tripped, "{fault}: no {code} trip");
        let trip = w.event("safety_trip", code).unwrap()["seq"].as_u64().unwrap();
        let last = w.last_answered(trip);
        assert!(trip - last <= 3, "{fault}: last answered step {last}, safe state at step {trip}");
        assert!(wait_for(Duration::from_secs(2), || w.event("run_stop", code).is_some()), "{fault}: the run did not stop");
        let st = status(&s);
        assert_eq!(st["run"]["active"], false);
        assert_eq!(st["safety"]["code"], code);
        assert!(st["link"][counter].as_u64().unwrap() > before, "{fault}: {counter} not counted: {}", st["link"]);
        let after =
            |w: &Watch| w.pressure.lock().unwrap().iter().filter(|m| m["seq"].as_u64().unwrap() >= trip).map(|m| m["command_kpa"].clone()).collect::<Vec<_>>();
        assert!(wait_for(Duration::from_secs(5), || after(&w).len() >= 3), "{fault}: no samples after the trip");
        assert!(after(&w).iter().all(|u| *u == 0.0), "{fault}: a command above 0 kPa after the trip: {:?}", after(&w));
        println!("{fault}: last answered step {last}, {code} at step {trip}");
        board.fault("normal");
    }
    // the board is back to normal: a run goes on
    let run = start_run(&s, r#"{"schema":1,"action":"start","duration_s":60}"#);
    assert!(run_has_samples(&w, run, 16), "run {run} does not go on");
    check_stalled(&w.events)?;
    assert_eq!(status(&s)["run"]["active"], true);
    Ok(())
}

#[test]
fn line_noise_single_lost_replies_and_a_board_restart_are_survived() {
    let _one = one_at_a_time();
    let (_dir, link) = tmp_link();
    let mut board = Board::start(&link, 20.0);
    let srv = server(20.0, &link);
    let s = session(&srv.endpoint());
    start_run(&s, r#"{"schema":1,"action":"start","duration_s":60}"#);
    board.fault("noise on");
    board.fault("drop 4");
    // until both have happened (and been survived)
    let counted = |st: &Value| st["link"]["bad_frames"].as_u64().unwrap() > 0 && st["link"]["timeouts"].as_u64().unwrap() > 0;
    assert!(wait_for(Duration::from_secs(20), || counted(&status(&s))), "no noise or loss counted: {}", status(&s)["link"]);
    let st = status(&s);
    assert_eq!(st["run"]["active"], true, "the link survives noise and single losses: {st}");
    assert_eq!(st["safety"]["state"], "ok");
    // the board restarts (configuration lost): the server configures it again and the run goes on
    board.fault("normal");
    board.fault("reboot");
    assert!(board.wait_line(Duration::from_secs(2), |l| l == "configured").is_some(), "not configured again: {:?}", board.seen);
    // the server counted the board's NOT_CONFIGURED and configured it again, and then steps go on
    let steps = status(&s)["link"]["frames_received"].as_u64().unwrap();
    let again = wait_for(Duration::from_secs(10), || {
        let st = status(&s);
        st["link"]["board_errors"].as_u64().unwrap() > 0 && st["link"]["configured"] == true && st["link"]["frames_received"].as_u64().unwrap() >= steps + 10
    });
    assert!(again, "{}", status(&s)["link"]);
    let st = status(&s);
    assert_eq!(st["run"]["active"], true, "{st}");
}

#[test]
fn an_unplugged_board_trips_and_plugged_back_in_takes_a_new_run() {
    let _one = one_at_a_time();
    let (_dir, link) = tmp_link();
    let board = Board::start(&link, 20.0);
    let srv = server(20.0, &link);
    let s = session(&srv.endpoint());
    let w = watch(&s);
    let run = start_run(&s, r#"{"schema":1,"action":"start","duration_s":60}"#);
    assert!(run_has_samples(&w, run, 6), "run {run} has no samples");
    board.unplug();
    let code = "safety.backend_disconnected";
    assert!(wait_for(Duration::from_secs(5), || w.event("safety_trip", code).is_some()), "no {code} trip");
    let trip = w.event("safety_trip", code).unwrap()["seq"].as_u64().unwrap();
    let last = w.last_answered(trip);
    assert!(trip - last <= 3, "last answered step {last}, safe state at step {trip}");
    println!("unplugged: last answered step {last}, {code} at step {trip}");
    assert!(wait_for(Duration::from_secs(2), || status(&s)["link"]["connected"] == false));
    assert!(wait_for(Duration::from_secs(2), || w.event("link", "link.down").is_some()), "no link.down event");
    // a run cannot go on without the board
    let r = start_run(&s, r#"{"schema":1,"action":"start","duration_s":60}"#);
    assert!(wait_for(Duration::from_secs(3), || status(&s)["run"]["active"] == false), "run {r} went on without a board");

    // plug it back in (a new board process on the same path): no server restart
    let _board = Board::start(&link, 20.0);
    assert!(wait_for(Duration::from_secs(5), || status(&s)["link"]["configured"] == true), "the server did not reconnect");
    let st = status(&s);
    assert!(st["link"]["reconnects"].as_u64().unwrap() >= 1, "{}", st["link"]);
    assert!(wait_for(Duration::from_secs(2), || w.event("link", "link.up").is_some()), "no link.up event");
    let run = start_run(&s, r#"{"schema":1,"action":"start","duration_s":60}"#);
    assert!(run_has_samples(&w, run, 16), "the new run does not measure");
    let st = status(&s);
    assert_eq!(st["run"]["active"], true, "{st}");
    assert_eq!(st["safety"]["state"], "ok");
}

#[test]
fn heartbeats_keep_a_slow_loop_alive_and_the_board_vents_when_the_server_goes_quiet() {
    let _one = one_at_a_time();
    let (_dir, link) = tmp_link();
    let mut board = Board::start(&link, 2.0);
    // set-points every 0.5 s, the board vents after 0.3 s without a frame: heartbeats fill the gaps
    let srv = server(2.0, &link);
    let s = session(&srv.endpoint());
    let w = watch(&s);
    start_run(&s, r#"{"schema":1,"action":"start","duration_s":60}"#);
    assert!(wait_for(Duration::from_secs(5), || w.pressure.lock().unwrap().last().is_some_and(|p| p["command_kpa"].as_f64().unwrap() > 1.0)));
    // four more set-points (2 s at 2 Hz), each gap longer than the board's 0.3 s vent timeout
    let n = w.pressure.lock().unwrap().len();
    assert!(wait_for(Duration::from_secs(10), || w.pressure.lock().unwrap().len() >= n + 4));
    assert!(board.wait_line(Duration::ZERO, |l| l.starts_with("vented")).is_none(), "vented between set-points: {:?}", board.seen);
    assert_eq!(status(&s)["safety"]["state"], "ok");
    let l = status(&s)["link"].clone();
    assert!(l["frames_sent"].as_u64().unwrap() > 3 * l["timeouts"].as_u64().unwrap() + 10, "{l}");
    // SIGKILL: no last 0 kPa from the server; only the board's own rule is left
    srv.signal("KILL");
    let vented = board.wait_line(Duration::from_secs(3), |l| l.starts_with("vented"));
    assert!(vented.is_some(), "the board did not vent: {:?}", board.seen);
}
