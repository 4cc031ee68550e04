//! A Linux camera device as a frame source (feature `v4l2`, off by default).
//!
//! Asks the device for RGB24, or else YUYV at the configured size, and
//! writes each captured frame as RGB straight into the loaned sample (a
//! YUYV frame is converted on the way, BT.601 limited range). The capture
//! blocks until the device delivers, so the device paces the frames.
//!
//! Not testable on the project's machines (they have no camera device): it
//! compiles with `cargo build -p fingerlab-camera --features v4l2`, and is
//! otherwise unexercised.

use std::mem::MaybeUninit;
use std::time::Duration;

use anyhow::{Context, bail};
use linuxvideo::format::{PixFormat, PixelFormat};
use linuxvideo::stream::ReadStream;
use linuxvideo::{BufType, Device};

use crate::link::TruthMsg;
use crate::source::{FrameSource, Pacing};

/// A V4L2 capture device.
pub struct V4l2 {
    stream: ReadStream,
    size: (u32, u32),
    format: PixelFormat,
}

impl V4l2 {
    /// Opens `device` at `width x height` (the device may choose another size).
    pub fn open(device: &str, width: u32, height: u32) -> anyhow::Result<Self> {
        let dev = Device::open(device).with_context(|| format!("cannot open V4L2 device {device}"))?;
        let formats: Vec<PixelFormat> = dev.formats(BufType::VIDEO_CAPTURE).filter_map(|f| f.ok().map(|f| f.pixel_format())).collect();
        let format = if formats.contains(&PixelFormat::RGB3) {
            PixelFormat::RGB3
        } else if formats.contains(&PixelFormat::YUYV) {
            PixelFormat::YUYV
        } else {
            bail!("{device} offers neither RGB24 nor YUYV (it offers {formats:?})");
        };
        let capture = dev.video_capture(PixFormat::new(width, height, format)).with_context(|| format!("{device}: cannot set the capture format"))?;
        let f = capture.format();
        let (size, format) = ((f.width(), f.height()), f.pixel_format());
        let stream = capture.into_stream().with_context(|| format!("{device}: cannot start streaming"))?;
        Ok(Self { stream, size, format })
    }
}

fn clamp(v: i32) -> u8 {
    v.clamp(0, 255) as u8
}

/// One YUYV pair (Y0 U Y1 V) to two RGB pixels.
fn yuyv_to_rgb(src: &[u8], out: &mut [MaybeUninit<u8>]) {
    let (u, v) = (src[1] as i32 - 128, src[3] as i32 - 128);
    for (k, y) in [src[0], src[2]].into_iter().enumerate() {
        let c = 298 * (y as i32 - 16);
        let px = &mut out[k * 3..k * 3 + 3];
        px[0].write(clamp((c + 409 * v + 128) >> 8));
        px[1].write(clamp((c - 100 * u - 208 * v + 128) >> 8));
        px[2].write(clamp((c + 516 * u + 128) >> 8));
    }
}

impl FrameSource for V4l2 {
    fn name(&self) -> &'static str {
        "v4l2"
    }

    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn pacing(&self) -> Pacing {
        // the capture blocks until the device has a frame
        Pacing::Interval(Duration::ZERO)
    }

    fn write(&mut self, _truth: Option<&TruthMsg>, out: &mut [MaybeUninit<u8>]) -> anyhow::Result<bool> {
        let (w, h) = (self.size.0 as usize, self.size.1 as usize);
        let format = self.format;
        let written = self.stream.dequeue(|buf| {
            let data: &[u8] = &buf;
            Ok(match format {
                PixelFormat::RGB3 if data.len() >= w * h * 3 => {
                    for (o, &b) in out.iter_mut().zip(&data[..w * h * 3]) {
                        o.write(b);
                    }
                    true
                }
                PixelFormat::YUYV if data.len() >= w * h * 2 => {
                    for (src, dst) in data[..w * h * 2].chunks_exact(4).zip(out.chunks_exact_mut(6)) {
                        yuyv_to_rgb(src, dst);
                    }
                    true
                }
                _ => false,
            })
        })?;
        anyhow::ensure!(written, "the device delivered a short frame");
        Ok(true)
    }
}
