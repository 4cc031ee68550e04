//! A Linux camera device as a frame source (feature `v4l2`, off by default).
//!
//! Asks the device for RGB24, or else YUYV at the configured size, and
//! writes each captured frame as RGB straight into the loaned sample, row by
//! row (rows may be padded: the device's bytes per line); a YUYV frame is
//! converted on the way ([`crate::yuyv`], tested without the feature). The
//! capture blocks until the device delivers, so the device paces the frames.
//!
//! Not testable on the project's machines (they have no camera device): the
//! README's test command compiles it (`cargo check -p fingerlab-camera
//! --features v4l2`), and the conversion it relies on has unit tests.

use std::time::Duration;

use anyhow::{Context, bail};
use linuxvideo::format::{PixFormat, PixelFormat};
use linuxvideo::stream::ReadStream;
use linuxvideo::{BufType, Device};

use crate::frames::{FrameWriter, TruthMsg};
use crate::source::{FrameSource, Pacing};

/// A V4L2 capture device.
pub struct V4l2 {
    stream: ReadStream,
    size: (u32, u32),
    format: PixelFormat,
    /// Bytes a row in the device's buffers.
    stride: usize,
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
        let (size, format, stride) = ((f.width(), f.height()), f.pixel_format(), f.bytes_per_line() as usize);
        let stream = capture.into_stream().with_context(|| format!("{device}: cannot start streaming"))?;
        Ok(Self { stream, size, format, stride })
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

    fn write(&mut self, _truth: Option<&TruthMsg>, out: &mut FrameWriter<'_>) -> anyhow::Result<bool> {
        let (w, h) = (self.size.0 as usize, self.size.1 as usize);
        anyhow::ensure!(out.remaining() == w * h * 3, "frames.size: {} bytes to write, a {w}x{h} RGB frame has {}", out.remaining(), w * h * 3);
        let (format, stride) = (self.format, self.stride);
        let written = self.stream.dequeue(|buf| {
            let data: &[u8] = &buf;
            Ok(match format {
                PixelFormat::RGB3 => {
                    let stride = stride.max(3 * w);
                    let need = if h == 0 { 0 } else { (h - 1) * stride + 3 * w };
                    if data.len() < need {
                        Err(format!("v4l2.short_frame: {} bytes, a {w}x{h} RGB24 frame needs {need}", data.len()))
                    } else {
                        for y in 0..h {
                            out.extend_from_slice(&data[y * stride..y * stride + 3 * w]);
                        }
                        Ok(())
                    }
                }
                PixelFormat::YUYV => crate::yuyv::to_rgb(data, w, h, stride, out).map_err(|e| e.to_string()),
                other => Err(format!("v4l2.format: the device delivers {other:?}, not RGB24 or YUYV")),
            })
        })?;
        written.map_err(anyhow::Error::msg)?;
        Ok(true)
    }
}
