//! The camera process: one frame source, published over the iceoryx2 frame
//! services ([`crate::frames`]). Run by the `fingerlab-camera` binary and, identically, by
//! `fingerlab-server camera` (how the server starts its camera process, so
//! that one `cargo run -p fingerlab-server` brings both).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::bail;
use clap::{Args, ValueEnum};

use crate::frames::{self, FramePublisher, FramesConfig, TruthMsg, TruthSubscriber};
use crate::render::RenderConfig;
use crate::source::{FrameSource, Pacing, Replay, Synthetic};

/// Which frame source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SourceKind {
    /// Render the twin's finger from the truth the server publishes.
    Synthetic,
    /// Play image files from `--replay-dir`.
    Replay,
    /// A Linux camera device (build with `--features v4l2`).
    V4l2,
}

/// The camera process's options.
#[derive(Debug, Clone, Args)]
pub struct CameraArgs {
    /// Rig id: the frames go to `fingerlab/<rig>/camera/...`.
    #[arg(long, default_value = "twin")]
    pub rig: String,
    /// Frame service prefix instead of `fingerlab/<rig>`.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Frame source.
    #[arg(long, value_enum, default_value_t = SourceKind::Synthetic)]
    pub source: SourceKind,
    /// Frame rate (frames/s): replay and device rate; the synthetic camera's
    /// rate while the server sends no truth (with truth it renders one frame per truth sample).
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Synthetic frame width (px).
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Synthetic frame height (px).
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Synthetic sensor noise, standard deviation (levels of 255).
    #[arg(long, default_value_t = 3.0)]
    pub noise_sigma: f64,
    /// Synthetic motion blur (rad spread).
    #[arg(long, default_value_t = 0.0)]
    pub blur_rad: f64,
    /// Synthetic occluder `x0,y0,x1,y1` (px), for fault tests.
    #[arg(long, value_parser = parse_rect)]
    pub occlude: Option<(usize, usize, usize, usize)>,
    /// Noise seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Replay: folder of PNG/JPEG frames.
    #[arg(long)]
    pub replay_dir: Option<std::path::PathBuf>,
    /// Replay: start again at the end.
    #[arg(long)]
    pub r#loop: bool,
    /// V4L2 device.
    #[arg(long, default_value = "/dev/video0")]
    pub device: String,
    /// Stop after this many frames (0: run until SIGINT/SIGTERM).
    #[arg(long, default_value_t = 0)]
    pub frames: u64,
}

fn parse_rect(s: &str) -> Result<(usize, usize, usize, usize), String> {
    let v: Vec<usize> = s.split(',').map(|p| p.trim().parse::<usize>()).collect::<Result<_, _>>().map_err(|e| format!("'{s}': {e}"))?;
    match v.as_slice() {
        [x0, y0, x1, y1] if x0 < x1 && y0 < y1 => Ok((*x0, *y0, *x1, *y1)),
        _ => Err(format!("'{s}' must be x0,y0,x1,y1 with x0 < x1 and y0 < y1")),
    }
}

impl CameraArgs {
    /// The frame services this camera publishes on (the default frame size
    /// is the synthetic one; larger replay frames grow the pool).
    pub fn frames_config(&self) -> FramesConfig {
        let mut cfg = FramesConfig::for_rig(&self.rig);
        if let Some(p) = &self.prefix {
            cfg.prefix = p.clone();
        }
        cfg.max_frame_bytes = (self.width as usize * self.height as usize * 3).max(1);
        cfg
    }

    /// The synthetic renderer's configuration.
    pub fn render_config(&self) -> anyhow::Result<RenderConfig> {
        if !(16..=8192).contains(&self.width) || !(16..=8192).contains(&self.height) {
            bail!("--width and --height must be in [16, 8192] px");
        }
        anyhow::ensure!(self.noise_sigma.is_finite() && self.noise_sigma >= 0.0, "--noise-sigma must be >= 0");
        anyhow::ensure!(self.blur_rad.is_finite() && self.blur_rad >= 0.0, "--blur-rad must be >= 0");
        Ok(RenderConfig::default().scaled_to(self.width as usize, self.height as usize)).map(|c| RenderConfig {
            noise_sigma: self.noise_sigma,
            blur_rad: self.blur_rad,
            occlusion: self.occlude,
            ..c
        })
    }

    fn open_source(&self) -> anyhow::Result<Box<dyn FrameSource>> {
        anyhow::ensure!(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 10_000.0, "--fps must be in (0, 10000]");
        Ok(match self.source {
            SourceKind::Synthetic => Box::new(Synthetic::new(self.render_config()?, self.seed, Duration::from_secs_f64(1.0 / self.fps))),
            SourceKind::Replay => {
                let Some(dir) = &self.replay_dir else { bail!("--source replay needs --replay-dir DIR") };
                Box::new(Replay::open(dir, self.fps, self.r#loop)?)
            }
            #[cfg(feature = "v4l2")]
            SourceKind::V4l2 => Box::new(crate::v4l2::V4l2::open(&self.device, self.width, self.height)?),
            #[cfg(not(feature = "v4l2"))]
            SourceKind::V4l2 => bail!("this build has no V4L2 support: build fingerlab-camera with `--features v4l2` (device {})", self.device),
        })
    }
}

/// Without truth for this long, the synthetic camera free-runs at `--fps`.
const TRUTH_SILENCE: Duration = Duration::from_secs(1);

/// What a camera run did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CameraReport {
    /// Frames sent.
    pub sent: u64,
    /// Frames dropped at the camera (pool exhausted).
    pub dropped: u64,
    /// Frames the source left incomplete (not sent).
    pub incomplete: u64,
}

/// The camera process's main: publishes until SIGINT or SIGTERM and says
/// what it did on stderr (the `fingerlab-camera` binary and
/// `fingerlab-server camera` both run this).
pub fn run_until_signalled(args: &CameraArgs) -> anyhow::Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone())?;
    }
    let report = run(args, stop, |line| eprintln!("{line}"))?;
    eprintln!("fingerlab-camera: stopped after {} frames ({} dropped at the camera, {} incomplete)", report.sent, report.dropped, report.incomplete);
    Ok(())
}

/// Publishes frames until `stop` is set, the source ends, or `--frames` were sent.
/// `on_start` gets one line describing what runs.
pub fn run(args: &CameraArgs, stop: Arc<AtomicBool>, on_start: impl FnOnce(String)) -> anyhow::Result<CameraReport> {
    let mut source = args.open_source()?;
    let frames_cfg = args.frames_config();
    let node = frames::node(&format!("fingerlab-camera-{}", std::process::id()))?;
    let mut publisher = FramePublisher::new(&node, &frames_cfg)?;
    let truth = TruthSubscriber::new(&node, &frames_cfg)?;
    let (w, h) = source.size();
    let pacing = source.pacing();
    on_start(format!(
        "fingerlab-camera: {} source, {w}x{h} RGB, on {}/camera/frames ({})",
        source.name(),
        frames_cfg.prefix,
        match pacing {
            Pacing::Truth { idle } => format!("one frame per truth sample; {:.0} frames/s without", 1.0 / idle.as_secs_f64()),
            Pacing::Interval(i) => format!("{:.1} frames/s", 1.0 / i.as_secs_f64()),
        }
    ));
    let mut last_truth: Option<TruthMsg> = None;
    let mut truth_at: Option<Instant> = None;
    let mut next_due = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let newest = truth.latest()?;
        let fresh = newest.is_some_and(|t| last_truth.is_none_or(|l| l.seq != t.seq));
        let now = Instant::now();
        if newest.is_some() {
            last_truth = newest;
        }
        if fresh {
            truth_at = Some(now);
        }
        let due = match pacing {
            // a frame per truth sample; free-running only while the server sends none
            Pacing::Truth { .. } => fresh || (truth_at.is_none_or(|t| now.duration_since(t) > TRUTH_SILENCE) && now >= next_due),
            Pacing::Interval(_) => now >= next_due,
        };
        if !due {
            std::thread::sleep(Duration::from_micros(200).min(next_due.saturating_duration_since(now)));
            continue;
        }
        let interval = match pacing {
            Pacing::Truth { idle } => idle,
            Pacing::Interval(i) => i,
        };
        // absolute schedule; after a stall, start again from now
        next_due = if next_due + interval < now { now + interval } else { next_due + interval };
        let (w, h) = source.size();
        let mut result = Ok(true);
        publisher.publish(w, h, last_truth.as_ref(), |out| {
            result = source.write(last_truth.as_ref(), out);
            matches!(result, Ok(true))
        });
        if !result? {
            break;
        }
        if args.frames > 0 && publisher.sent + publisher.dropped + publisher.incomplete >= args.frames {
            break;
        }
    }
    Ok(CameraReport { sent: publisher.sent, dropped: publisher.dropped, incomplete: publisher.incomplete })
}
