//! The reference firmware mirrors the protocol: the sketch
//! firmware/fingerlab_mcu/fingerlab_mcu.ino, compiled for the host
//! against a stand-in Arduino core (tests/sketch/), answers the same frames
//! with the same bytes and drives the same output counts as the board rules
//! of `fingerlab_link::board`, over a scenario that touches every rule and
//! error (and its power-up self-test passes the document's test vectors).

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use fingerlab_link::board::{Answer, Board};
use fingerlab_link::frame::Packet;
use fingerlab_link::msg::{BoardConfig, HostMsg};
use fingerlab_link::{BoardMsg, Decoder};

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!(" {x:02X}")).collect()
}

/// (time in ms, bytes arriving then).
fn scenario() -> Vec<(u64, Vec<u8>)> {
    let cfg = BoardConfig { vent_timeout_ms: 300, full_scale_centi_kpa: 10_000, output_max: 4095, output_zero: 100 };
    let f = |m: HostMsg, seq: u16| m.encode(seq).as_bytes().to_vec();
    let mut bad_version = HostMsg::Heartbeat.packet(9);
    bad_version.version = 2;
    let mut garbage_then_beat = vec![0x11, 0x22, 0x33, 0x00, 0x45];
    garbage_then_beat.extend(f(HostMsg::Heartbeat, 10));
    let mut two = f(HostMsg::Setpoint { centi_kpa: 3000 }, 16);
    two.extend(f(HostMsg::Heartbeat, 17));
    vec![
        (0, f(HostMsg::Setpoint { centi_kpa: 2500 }, 1)),
        (5, f(HostMsg::Config(BoardConfig { output_max: 0, ..cfg }), 2)),
        (10, f(HostMsg::Config(cfg), 3)),
        (20, f(HostMsg::Setpoint { centi_kpa: 2500 }, 4)),
        (30, f(HostMsg::Setpoint { centi_kpa: 10_001 }, 5)),
        (40, f(HostMsg::Heartbeat, 6)),
        (50, Packet::new(0x7F, 7, &[]).encode().as_bytes().to_vec()),
        (60, Packet::new(0x02, 8, &[1]).encode().as_bytes().to_vec()),
        (70, bad_version.encode().as_bytes().to_vec()),
        (80, garbage_then_beat),
        (90, HostMsg::Heartbeat.packet(11).encode_bad_crc().as_bytes().to_vec()),
        (100, f(HostMsg::Begin { seed: 42 }, 12)),
        (300, vec![]),
        (401, vec![]),
        (500, f(HostMsg::Heartbeat, 13)),
        (510, f(HostMsg::Setpoint { centi_kpa: 1000 }, 14)),
        (520, f(HostMsg::Setpoint { centi_kpa: 10_000 }, 15)),
        (530, two),
    ]
}

/// What the board rules answer: the line the harness prints.
fn expected(steps: &[(u64, Vec<u8>)]) -> Vec<String> {
    let mut board = Board::new();
    let mut dec = Decoder::new();
    let mut out = 0u16;
    steps
        .iter()
        .map(|(ms, bytes)| {
            let mut wrote = vec![];
            dec.feed(bytes, |r| {
                let Ok(p) = r else { return board.bad_frame() };
                let msg = match board.handle(*ms, &p) {
                    Answer::Error(e) => e,
                    Answer::Status(_) => {
                        out = board.output();
                        // the sketch's sensors: pressure 0 kPa read back, no angle
                        BoardMsg::Status(board.status(Some(0.0), None))
                    }
                };
                wrote.extend_from_slice(msg.encode(p.seq).as_bytes());
            });
            if board.tick(*ms) {
                out = board.output();
            }
            format!("{out}{}", hex(&wrote))
        })
        .collect()
}

#[test]
fn the_sketch_answers_like_the_board_rules() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let sketch = dir.join("../firmware/fingerlab_mcu/fingerlab_mcu.ino").canonicalize().unwrap();
    let exe = std::env::temp_dir().join(format!("fingerlab-sketch-{}", std::process::id()));
    let cxx = std::env::var("CXX").unwrap_or_else(|_| "c++".into());
    let built = Command::new(&cxx)
        .args(["-std=c++17", "-Wall", "-Werror", "-Wno-unused-function", "-x", "c++"])
        .arg(format!("-DFINGERLAB_SKETCH=\"{}\"", sketch.display()))
        .arg("-I")
        .arg(dir.join("tests/sketch"))
        .arg(dir.join("tests/sketch/harness.cpp"))
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| panic!("{cxx} (a C++ compiler; scripts/test.sh installs g++): {e}"));
    assert!(built.status.success(), "the sketch does not compile:\n{}", String::from_utf8_lossy(&built.stderr));

    let steps = scenario();
    let input: String = steps.iter().map(|(ms, b)| format!("{ms}{}\n", hex(b))).collect();
    let mut child = Command::new(&exe).stdin(Stdio::piped()).stdout(Stdio::piped()).spawn().unwrap();
    child.stdin.take().unwrap().write_all(input.as_bytes()).unwrap();
    let got = child.wait_with_output().unwrap();
    let _ = std::fs::remove_file(&exe);
    assert!(got.status.success(), "the sketch's self-test or harness failed: {:?}", got.status);
    let got: Vec<String> = String::from_utf8(got.stdout).unwrap().lines().map(str::to_string).collect();
    let want = expected(&steps);
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_eq!(g, w, "step {i} at {} ms", steps[i].0);
    }
    // the scenario reached the rules it is for
    assert!(want[3].starts_with("1099 "), "25 kPa on 100..4095 counts is 100 + 998.75: {}", want[3]);
    assert!(want[13].starts_with("100"), "vented to output_zero: {}", want[13]);
}
