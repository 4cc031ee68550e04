//! Frame sources behind one trait (issue: camera process): the synthetic
//! renderer of the twin, a replay of image files, and (feature `v4l2`) a
//! Linux camera device. Each writes one frame straight into the sample the
//! frame publisher loaned from shared memory, through a [`FrameWriter`].

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, bail};

use crate::frames::{FrameWriter, TruthMsg};
use crate::render::{RenderConfig, Renderer};

/// How a source decides when to produce a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pacing {
    /// One frame per truth sample from the server (the synthetic camera of
    /// the twin: it "captures" when the simulated finger has moved), and at
    /// `idle` intervals while no truth has come for a second.
    Truth {
        /// Frame interval while no truth arrives.
        idle: Duration,
    },
    /// A free-running camera at a fixed interval.
    Interval(Duration),
}

/// A frame source. `write` appends the whole frame to `out`; a frame it
/// leaves incomplete is not sent (the publisher counts it in
/// `FramePublisher::incomplete`), so no source can send memory it did not write.
pub trait FrameSource {
    /// A short name (`synthetic`, `replay`, `v4l2`).
    fn name(&self) -> &'static str;
    /// Frame size (px) of the next frame.
    fn size(&self) -> (u32, u32);
    /// When to produce frames.
    fn pacing(&self) -> Pacing;
    /// Writes the next frame (`size()` RGB pixels, `out.len()` bytes) through
    /// `out`; `truth` is the newest truth sample, if any. `Ok(false)` when the
    /// source has ended.
    fn write(&mut self, truth: Option<&TruthMsg>, out: &mut FrameWriter<'_>) -> anyhow::Result<bool>;
}

/// The synthetic camera: the finger drawn at the twin's visible angle.
pub struct Synthetic {
    renderer: Renderer,
    idle: Duration,
}

impl Synthetic {
    /// A renderer with `config` and noise `seed`; `idle` paces frames while
    /// no truth arrives.
    pub fn new(config: RenderConfig, seed: u64, idle: Duration) -> Self {
        Self { renderer: Renderer::new(config, seed), idle }
    }
}

impl FrameSource for Synthetic {
    fn name(&self) -> &'static str {
        "synthetic"
    }

    fn size(&self) -> (u32, u32) {
        let c = self.renderer.config();
        (c.width as u32, c.height as u32)
    }

    fn pacing(&self) -> Pacing {
        Pacing::Truth { idle: self.idle }
    }

    fn write(&mut self, truth: Option<&TruthMsg>, out: &mut FrameWriter<'_>) -> anyhow::Result<bool> {
        anyhow::ensure!(
            out.remaining() == self.renderer.frame_len(),
            "frames.size: {} bytes to write, a synthetic frame has {}",
            out.remaining(),
            self.renderer.frame_len()
        );
        // before the server speaks, the finger is at rest
        let angle = truth.map_or(0.0, |t| t.angle_rad);
        self.renderer.render_into(if angle.is_finite() { angle } else { 0.0 }, out);
        Ok(true)
    }
}

/// Replays image files (PNG or JPEG, all of one size) at a fixed rate.
pub struct Replay {
    frames: Vec<Vec<u8>>,
    size: (u32, u32),
    next: usize,
    looping: bool,
    interval: Duration,
}

impl Replay {
    /// Loads every `.png`, `.jpg` and `.jpeg` in `dir`, in name order.
    pub fn open(dir: &Path, fps: f64, looping: bool) -> anyhow::Result<Self> {
        let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
            .with_context(|| format!("replay folder {}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().and_then(|e| e.to_str()).is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg")))
            .collect();
        paths.sort();
        if paths.is_empty() {
            bail!("replay folder {} holds no .png or .jpg frames", dir.display());
        }
        let mut frames = Vec::with_capacity(paths.len());
        let mut size = None;
        for p in &paths {
            let img = image::open(p).with_context(|| format!("cannot read frame {}", p.display()))?.to_rgb8();
            let s = img.dimensions();
            if *size.get_or_insert(s) != s {
                bail!("frame {} is {}x{}, the first frame is {}x{}: a replay has one size", p.display(), s.0, s.1, size.unwrap().0, size.unwrap().1);
            }
            frames.push(img.into_raw());
        }
        anyhow::ensure!(fps.is_finite() && fps > 0.0 && fps <= 10_000.0, "--fps must be in (0, 10000]");
        Ok(Self { frames, size: size.unwrap_or_default(), next: 0, looping, interval: Duration::from_secs_f64(1.0 / fps) })
    }
}

impl FrameSource for Replay {
    fn name(&self) -> &'static str {
        "replay"
    }

    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn pacing(&self) -> Pacing {
        Pacing::Interval(self.interval)
    }

    fn write(&mut self, _truth: Option<&TruthMsg>, out: &mut FrameWriter<'_>) -> anyhow::Result<bool> {
        if self.next == self.frames.len() {
            if !self.looping {
                return Ok(false);
            }
            self.next = 0;
        }
        let frame = &self.frames[self.next];
        self.next += 1;
        anyhow::ensure!(out.remaining() == frame.len(), "frames.size: {} bytes to write, a replay frame has {}", out.remaining(), frame.len());
        // the decoded file is this source's capture buffer; this is the one
        // write into the loaned sample
        out.extend_from_slice(frame);
        Ok(true)
    }
}

#[cfg(feature = "v4l2")]
pub use crate::v4l2::V4l2;

#[cfg(test)]
mod tests {
    use super::*;

    fn frame_of(src: &mut dyn FrameSource) -> Option<Vec<u8>> {
        let (w, h) = src.size();
        let mut mem = vec![std::mem::MaybeUninit::uninit(); (w * h * 3) as usize];
        let mut out = FrameWriter::new(&mut mem);
        src.write(None, &mut out).unwrap().then(|| out.into_init().expect("a whole frame").to_vec())
    }

    #[test]
    fn replay_plays_the_folder_in_name_order_and_loops_or_ends() {
        let dir = tempfile::tempdir().unwrap();
        for (name, v) in [("b.png", 20u8), ("a.png", 10), ("c.jpg", 200)] {
            let img = image::RgbImage::from_pixel(8, 4, image::Rgb([v, v, v]));
            img.save(dir.path().join(name)).unwrap();
        }
        std::fs::write(dir.path().join("notes.txt"), "not a frame").unwrap();
        let mut once = Replay::open(dir.path(), 30.0, false).unwrap();
        assert_eq!(once.size(), (8, 4));
        assert_eq!(once.pacing(), Pacing::Interval(Duration::from_secs_f64(1.0 / 30.0)));
        let firsts: Vec<u8> = (0..3).map(|_| frame_of(&mut once).unwrap()[0]).collect();
        assert_eq!(&firsts[..2], &[10, 20]);
        assert!(firsts[2].abs_diff(200) <= 3, "jpeg {}", firsts[2]);
        assert!(frame_of(&mut once).is_none(), "a replay without --loop ends");
        let mut looping = Replay::open(dir.path(), 30.0, true).unwrap();
        let v: Vec<u8> = (0..4).map(|_| frame_of(&mut looping).unwrap()[0]).collect();
        assert_eq!((v[0], v[3]), (10, 10));
    }

    #[test]
    fn replay_refuses_what_it_cannot_play() {
        let dir = tempfile::tempdir().unwrap();
        let e = Replay::open(dir.path(), 30.0, false).err().unwrap().to_string();
        assert!(e.contains("no .png or .jpg"), "{e}");
        image::RgbImage::new(8, 4).save(dir.path().join("a.png")).unwrap();
        image::RgbImage::new(9, 4).save(dir.path().join("b.png")).unwrap();
        let e = Replay::open(dir.path(), 30.0, false).err().unwrap().to_string();
        assert!(e.contains("one size"), "{e}");
        assert!(Replay::open(&dir.path().join("missing"), 30.0, false).is_err());
    }

    #[test]
    fn the_synthetic_source_draws_the_truth() {
        let cfg = RenderConfig { noise_sigma: 0.0, ..RenderConfig::default() };
        let mut s = Synthetic::new(cfg.clone(), 1, Duration::from_millis(33));
        let t = TruthMsg { seq: 3, angle_rad: 1.2, unix_ns: 0 };
        let (w, h) = s.size();
        let mut mem = vec![std::mem::MaybeUninit::uninit(); (w * h * 3) as usize];
        let mut out = FrameWriter::new(&mut mem);
        assert!(s.write(Some(&t), &mut out).unwrap());
        assert_eq!(out.into_init().expect("a whole frame"), &Renderer::new(cfg, 1).frame(1.2)[..]);
        // a sample of the wrong size is refused, not half written
        let mut small = vec![std::mem::MaybeUninit::uninit(); 12];
        assert!(s.write(Some(&t), &mut FrameWriter::new(&mut small)).is_err());
    }
}
