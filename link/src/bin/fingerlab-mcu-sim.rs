//! `fingerlab-mcu-sim`: a simulated rig board on a pseudo-terminal. It speaks
//! link protocol v1 (firmware/PROTOCOL.md) with the board rules of
//! `fingerlab_link::board`, and drives the digital twin (docs/MODEL.md §7)
//! in lock-step: every set-point holds for one sample `1/rate_hz`, so a run
//! over the link reproduces the twin run with the same seed.
//!
//! It prints `pty <path>`, `link <path>` (with `--link`) and `ready`, then
//! one line per event. Faults are switched on standard input, one command a
//! line, each acknowledged with `ok <command>`:
//! `noise on|off` (garbage bytes before every reply, the link survives),
//! `garbage on|off` (garbage instead of replies), `checksum on|off` (replies
//! with a wrong CRC), `drop N` (lose every N-th reply; 0 = none, 1 = all),
//! `silent on|off` (a hung board: reads nothing, answers nothing, never
//! vents), `reboot` (the board restarts: configuration lost, 0 kPa),
//! `exit` (unplug: the device goes away). End of input exits too.

use std::io::{BufRead, Read, Write};
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Instant;

use anyhow::Context;
use clap::Parser;
use fingerlab_control::{Twin, TwinParams};
use fingerlab_link::board::{Action, Answer, Board};
use fingerlab_link::pty::{Pty, replace_symlink};
use fingerlab_link::{BoardMsg, Decoder};

/// A simulated fingerlab board on a pseudo-terminal.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Args {
    /// Also make this path a symlink to the pseudo-terminal (a stable device path across restarts).
    #[arg(long)]
    link: Option<PathBuf>,
    /// The server's loop rate (Hz): the twin's sample is 1/rate.
    #[arg(long, default_value_t = 10.0)]
    rate_hz: f64,
    /// Seed of the twin until the first BEGIN.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Report no pressure read-back.
    #[arg(long)]
    no_pressure: bool,
    /// Report no angle (a real board has none: the camera measures it).
    #[arg(long)]
    no_angle: bool,
}

#[derive(Debug, Default)]
struct Faults {
    noise: bool,
    garbage: bool,
    checksum: bool,
    drop_every: u64,
    silent: bool,
    reboot: bool,
}

impl Faults {
    /// Applies one stdin command; `Err` for an unknown one, `Ok(false)` for exit.
    fn command(&mut self, line: &str) -> Result<bool, String> {
        let w: Vec<&str> = line.split_whitespace().collect();
        let on = |v: &str| match v {
            "on" => Ok(true),
            "off" => Ok(false),
            _ => Err(format!("expected on or off, got '{v}'")),
        };
        match w.as_slice() {
            ["noise", v] => self.noise = on(v)?,
            ["garbage", v] => self.garbage = on(v)?,
            ["checksum", v] => self.checksum = on(v)?,
            ["silent", v] => self.silent = on(v)?,
            ["drop", n] => self.drop_every = n.parse().map_err(|_| format!("drop N: '{n}' is not a number"))?,
            ["normal"] => *self = Self::default(),
            ["reboot"] => self.reboot = true,
            ["exit"] => return Ok(false),
            _ => return Err(format!("unknown command '{line}'")),
        }
        Ok(true)
    }
}

/// The twin behind the board, and its last readings.
struct Plant {
    twin: Twin,
    pressure: bool,
    angle: bool,
    last: (f64, f64),
}

impl Plant {
    fn read(&mut self) {
        let p = self.twin.truth().p_pa;
        let y = self.twin.measure();
        self.last = (p, y);
    }

    fn act(&mut self, a: Action) -> (Option<f64>, Option<f64>) {
        match a {
            Action::Hold => {}
            Action::Set(centi_kpa) => {
                self.twin.apply(f64::from(centi_kpa) * 10.0);
                self.read();
            }
            Action::Begin(seed) => {
                self.twin.reset(seed);
                self.read();
            }
        }
        (self.pressure.then_some(self.last.0), self.angle.then_some(self.last.1))
    }
}

/// A small xorshift for garbage bytes (no need for a real generator).
struct Noise(u64);

impl Noise {
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n)
            .map(|_| {
                self.0 ^= self.0 << 13;
                self.0 ^= self.0 >> 7;
                self.0 ^= self.0 << 17;
                (self.0 >> 24) as u8
            })
            .collect()
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    anyhow::ensure!(args.rate_hz.is_finite() && args.rate_hz > 0.0 && args.rate_hz <= 1000.0, "--rate-hz must be in (0, 1000]");
    let twin = Twin::new(&TwinParams::default(), 1.0 / args.rate_hz, args.seed).map_err(|e| anyhow::anyhow!("twin: {e}"))?;
    let mut plant = Plant { twin, pressure: !args.no_pressure, angle: !args.no_angle, last: (0.0, 0.0) };
    plant.read();
    let pty = Pty::open().context("cannot open a pseudo-terminal")?;
    println!("pty {}", pty.path().display());
    if let Some(link) = &args.link {
        replace_symlink(pty.path(), link).with_context(|| format!("cannot link {}", link.display()))?;
        println!("link {}", link.display());
    }
    println!("ready");

    let (tx, rx) = mpsc::channel::<Option<String>>();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines().map_while(Result::ok) {
            if tx.send(Some(line)).is_err() {
                return;
            }
        }
        let _ = tx.send(None);
    });

    let start = Instant::now();
    let mut board = Board::new();
    let mut decoder = Decoder::new();
    let mut faults = Faults::default();
    let mut noise = Noise(0x9E37_79B9_7F4A_7C15 ^ args.seed);
    let mut replies: u64 = 0;
    let mut master = pty.master();
    let mut buf = [0u8; 1024];
    let mut out: Vec<u8> = Vec::with_capacity(4096);
    loop {
        while let Ok(cmd) = rx.try_recv() {
            let Some(line) = cmd else { return finish(&args) };
            match faults.command(line.trim()) {
                Ok(true) => println!("ok {}", line.trim()),
                Ok(false) => return finish(&args),
                Err(e) => println!("error {e}"),
            }
        }
        if std::mem::take(&mut faults.reboot) {
            board = Board::new();
            println!("rebooted: not configured, 0 kPa");
        }
        let now_ms = start.elapsed().as_millis() as u64;
        if !faults.silent && board.tick(now_ms) {
            println!("vented at {now_ms} ms: no valid frame for the vent timeout");
        }
        if !pty.wait_readable(2)? {
            continue;
        }
        let n = match master.read(&mut buf) {
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => continue,
            Err(e) if e.raw_os_error() == Some(libc::EIO) => continue, // no slave open right now
            Err(e) => return Err(e).context("pty read"),
        };
        if faults.silent {
            continue;
        }
        out.clear();
        let now_ms = start.elapsed().as_millis() as u64;
        decoder.feed(&buf[..n], |r| {
            let Ok(p) = r else { return board.bad_frame() };
            let msg = match board.handle(now_ms, &p) {
                Answer::Error(e) => e,
                Answer::Status(a) => {
                    match a {
                        Action::Begin(seed) => println!("begin seed {seed}"),
                        Action::Hold if p.kind == fingerlab_link::msg::kind::CONFIG => println!("configured"),
                        _ => {}
                    }
                    let (pr, an) = plant.act(a);
                    BoardMsg::Status(board.status(pr, an))
                }
            };
            replies += 1;
            if faults.drop_every > 0 && replies % faults.drop_every == 0 {
                return;
            }
            if faults.noise {
                out.extend(noise.bytes(24));
            }
            if faults.garbage {
                out.extend(noise.bytes(16));
                return;
            }
            let packet = msg.packet(p.seq);
            let frame = if faults.checksum { packet.encode_bad_crc() } else { packet.encode() };
            out.extend_from_slice(frame.as_bytes());
        });
        if !out.is_empty() {
            // non-blocking: with nobody reading the slave, replies are lost like on a real line
            let _ = master.write(&out);
        }
    }
}

fn finish(args: &Args) -> anyhow::Result<()> {
    if let Some(link) = &args.link {
        let _ = std::fs::remove_file(link);
    }
    println!("unplugged");
    Ok(())
}
