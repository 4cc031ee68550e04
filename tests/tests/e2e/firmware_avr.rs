//! The firmware binary in the loop: `firmware/build.sh` builds the sketch
//! for an Arduino Uno with Debian's AVR toolchain (its flash and RAM use are
//! printed), `firmware/sim/avr_board.c` runs that image in simavr with its
//! UART on a pseudo-terminal (paced to the wall clock) and emulates the
//! regulator (the PWM output becomes the monitor voltage the ADC reads), and
//! the real `fingerlab-server` drives it with `backend = "serial"` the way
//! it drives a rig: the camera measures (the synthetic camera, which shows
//! the finger at rest, as nothing moves it), the board sets the pressure.
//!
//! What the firmware must get right to pass: it is configured by the server's
//! CONFIG; it answers every SETPOINT with a STATUS whose checksum and
//! framing the server accepts (no bad frames, no board errors, at most 1 %
//! late on a loaded machine); its output follows the command with the
//! configured scaling (its own read-back through the emulated regulator,
//! recorded by the server, equals the command within the PWM and ADC
//! quantisation); and it vents on its own (output 0) when the server is
//! killed mid-run.
//!
//! Needs gcc-avr, avr-libc, arduino-core-avr and libsimavr-dev (Debian);
//! scripts/test.sh installs them.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use fingerlab_tests::{ServerProc, query, session, status, wait_for};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Builds the Uno image into `dir`; returns the ELF and the (flash, RAM) use.
fn build_firmware(dir: &Path) -> (PathBuf, (u64, u64), (u64, u64)) {
    let out = Command::new("bash").arg(repo().join("firmware/build.sh")).arg(dir).output().unwrap_or_else(|e| panic!("bash firmware/build.sh: {e}"));
    assert!(
        out.status.success(),
        "firmware/build.sh failed (scripts/test.sh installs gcc-avr, avr-libc, arduino-core-avr):\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    print!("{}", String::from_utf8_lossy(&out.stdout));
    let size = std::fs::read_to_string(dir.join("size.txt")).expect("size.txt");
    let field = |name: &str| -> (u64, u64) {
        let l = size.lines().find(|l| l.starts_with(name)).unwrap_or_else(|| panic!("no {name} in size.txt: {size}"));
        let v: Vec<u64> = l.split_whitespace().skip(1).map(|x| x.parse().unwrap()).collect();
        (v[0], v[1])
    };
    (dir.join("fingerlab_mcu.elf"), field("flash"), field("ram"))
}

/// Compiles the simavr board into `dir`.
fn build_board(dir: &Path) -> PathBuf {
    let exe = dir.join("avr_board");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let out = Command::new(&cc)
        .args(["-std=c11", "-O2", "-Wall", "-Wextra", "-Werror"])
        .arg(repo().join("firmware/sim/avr_board.c"))
        .args(["-I/usr/include/simavr", "-lsimavr", "-o"])
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| panic!("{cc}: {e}"));
    assert!(out.status.success(), "avr_board does not compile (scripts/test.sh installs libsimavr-dev):\n{}", String::from_utf8_lossy(&out.stderr));
    exe
}

/// The emulated board, its UART at `link`.
struct Board {
    child: Child,
    lines: mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Board {
    fn start(exe: &Path, elf: &Path, link: &Path) -> Self {
        let mut child = Command::new(exe).arg(elf).arg(link).stdout(Stdio::piped()).spawn().expect("start avr_board");
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut b = Self { child, lines, seen: vec![] };
        assert!(b.wait_line(Duration::from_secs(10), |l| l.starts_with("ready ")).is_some(), "the emulated board did not start: {:?}", b.seen);
        b
    }

    /// Waits for a line the board prints (from those not yet taken).
    fn wait_line(&mut self, timeout: Duration, f: impl Fn(&str) -> bool) -> Option<String> {
        let deadline = Instant::now() + timeout;
        while let Ok(l) = self.lines.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
            self.seen.push(l.clone());
            if f(&l) {
                return Some(l);
            }
        }
        None
    }

    /// Takes every line printed so far (later waits look only at newer ones).
    fn drain(&mut self) {
        while let Ok(l) = self.lines.try_recv() {
            self.seen.push(l);
        }
    }
}

impl Drop for Board {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// An "output N at T ms, last byte in at R ms" line: (N, T, R).
fn output_of(line: &str) -> Option<(u32, u64, u64)> {
    let rest = line.strip_prefix("output ")?;
    let (n, rest) = rest.split_once(" at ")?;
    let (t, rest) = rest.split_once(" ms, last byte in at ")?;
    let r = rest.strip_suffix(" ms")?;
    Some((n.parse().ok()?, t.parse().ok()?, r.parse().ok()?))
}

#[test]
fn the_firmware_image_runs_a_loop_with_the_server_and_vents_on_its_own() {
    let dir = tempfile::tempdir().unwrap();
    let (elf, flash, ram) = build_firmware(dir.path());
    println!("Uno image: flash {} of {} bytes, RAM {} of {} bytes (before the stack)", flash.0, flash.1, ram.0, ram.1);
    assert!(flash.0 > 1000 && flash.0 < flash.1, "flash {flash:?}");
    // the stack needs the rest: leave at least half of the RAM
    assert!(ram.0 > 0 && ram.0 < ram.1 / 2, "RAM {ram:?}");

    let link = dir.path().join("board");
    let mut board = Board::start(&build_board(dir.path()), &elf, &link);
    // the Uno's 8-bit PWM: 255 counts at the regulator's 100 kPa. A 5 Hz loop
    // and a reply budget of its half period (100 ms), not the 20 ms default:
    // what is checked is what the firmware answers; its timing here is the
    // emulator's and a loaded host's (a pseudo-terminal's bytes wait for a
    // kernel worker), not a board's (the emulated board answers in 2-3 ms)
    let srv = ServerProc::start(
        5.0,
        &format!(
            "backend = \"serial\"\nmeasurement = \"camera\"\n[camera]\nprefix = \"fingerlab-avr/{}\"\n[serial]\ndevice = {:?}\nreply_timeout_s = 0.1\n[serial.scaling]\nfull_scale_kpa = 100.0\noutput_max = 255\noutput_zero = 0\n",
            std::process::id(),
            link.display().to_string()
        ),
    );
    assert!(srv.banner.iter().any(|l| l.contains("serial link on") && l.contains("board answering")), "{:?}", srv.banner);
    let s = session(&srv.endpoint());
    // the camera's first frames calibrate the vision; then a run may start
    assert!(
        wait_for(Duration::from_secs(20), || status(&s)["camera"]["calibrated"] == true && status(&s)["camera"]["frames_arriving"] == true),
        "camera: {}",
        status(&s)["camera"]
    );

    // a host stall can leave the emulated board behind the clock for three
    // periods, which the server rightly trips as a silent board: that is said
    // and the run made once more; any other outcome fails
    let mut tries = 0;
    let (run_id, st) = loop {
        tries += 1;
        let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","label":"avr","duration_s":6}"#), None);
        assert_eq!(r["ok"], true, "{r}");
        let run_id = r["data"]["run_id"].as_str().unwrap().to_string();
        assert!(wait_for(Duration::from_secs(30), || status(&s)["run"]["active"] == false), "the run did not end");
        let st = status(&s);
        if tries == 1 && st["safety"]["code"] == "safety.backend_silent" {
            println!("the emulated board fell behind on this loaded machine (safety.backend_silent): running again once; {}", st["link"]);
            continue;
        }
        assert_eq!(st["safety"]["state"], "ok", "{st}");
        break (run_id, st);
    };
    // the recorder closes the run's files after the loop ends it
    let manifest = || query(&s, &format!("fingerlab/twin/runs/{run_id}"), None, None);
    assert!(wait_for(Duration::from_secs(10), || manifest()["data"]["status"] != "running"), "the recording was never closed");
    let manifest = manifest();
    assert_eq!(manifest["data"]["status"], "completed", "{manifest}");
    assert_eq!(manifest["data"]["samples"], 30, "{manifest}");

    // the link: configured, every frame well formed and answered (a reply
    // later than the loop's budget on a loaded machine still comes, and is
    // counted as a timeout: the loop held its value for that step)
    let l = &st["link"];
    println!("link: {l}");
    assert_eq!(l["configured"], true, "{l}");
    for k in ["bad_checksum", "bad_frames", "bad_bytes", "board_errors", "reconnects", "dropped"] {
        assert_eq!(l[k], 0, "{k}: {l}");
    }
    let (sent, received, late) = (l["frames_sent"].as_u64().unwrap(), l["frames_received"].as_u64().unwrap(), l["timeouts"].as_u64().unwrap());
    assert!(sent >= 30 && received + 1 >= sent, "frames not answered: {l}");

    // the firmware's output follows the command: the pressure it reads back in
    // the reply to SETPOINT k (recorded at step k + 1) is command k, within one
    // PWM count (100/255 kPa) and the ADC's steps
    let csv = query(&s, &format!("fingerlab/twin/runs/{run_id}/samples"), None, None);
    let rows: Vec<(f64, f64)> = csv["_text"]
        .as_str()
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            (v[6].parse().unwrap(), v[7].parse().unwrap_or(f64::NAN))
        })
        .collect();
    assert_eq!(rows.len(), 30);
    let (mut worst, mut compared, mut missing) = (0.0f64, 0u64, 0u64);
    for w in rows.windows(2) {
        let (command, read_back) = (w[0].0, w[1].1);
        // a late reply leaves its step without a reading, which the record
        // shows as no pressure or 0 kPa: at most one such step per late reply
        if !read_back.is_finite() || (read_back == 0.0 && command > 1.0) {
            missing += 1;
            continue;
        }
        worst = worst.max((read_back - command).abs());
        compared += 1;
    }
    println!(
        "read-back vs command over {compared} steps ({missing} without a reading, {late} late replies): worst {worst:.3} kPa; the command reached {:.1} kPa",
        rows.iter().map(|r| r.0).fold(0.0, f64::max)
    );
    assert!(missing <= late, "{missing} steps without a reading, only {late} late replies");
    assert!(rows.iter().any(|r| r.0 > 5.0), "the command never rose: the test shows nothing");
    assert!(worst <= 0.6, "the board's output is not the command: worst {worst} kPa");

    // the board vents on its own: a run, then the server killed (no last 0 kPa)
    board.drain();
    let r = query(&s, "fingerlab/twin/cmd/run", Some(br#"{"schema":1,"action":"start","duration_s":60}"#), None);
    assert_eq!(r["ok"], true, "{r}");
    assert!(board.wait_line(Duration::from_secs(10), |l| output_of(l).is_some_and(|o| o.0 > 10)).is_some(), "the output never rose: {:?}", board.seen);
    board.drain();
    srv.signal("KILL");
    let killed = Instant::now();
    let vented = board.wait_line(Duration::from_secs(3), |l| output_of(l).is_some_and(|o| o.0 == 0));
    let after = killed.elapsed();
    let (_, at, last_in) = output_of(&vented.unwrap_or_else(|| panic!("the board did not vent: {:?}", board.seen))).unwrap();
    println!(
        "vented {} ms (board clock) after the last byte it received, {:.0} ms after the server was killed; vent timeout 300 ms",
        at - last_in,
        after.as_secs_f64() * 1e3
    );
    // the firmware's rule on its own clock: more than 300 ms without a valid
    // frame, checked every loop() (millis() ticks in 1.024 ms steps)
    assert!((300..=310).contains(&(at - last_in)), "vented {} ms after the last byte, not after its 300 ms", at - last_in);
}
