//! YUYV (YUV 4:2:2, `Y0 U Y1 V` per two pixels) to RGB, BT.601 limited
//! range, for the V4L2 source ([`crate::v4l2`]); compiled without the
//! feature so that it is tested everywhere.
//!
//! Each row is converted pixel by pixel: pixel `x` takes its luma from byte
//! `2x` of the row and its chroma from the pair `x / 2`. A row of odd width
//! ends in half a pair (`Y U`, no `V`): its last pixel takes the chroma of
//! the pair before it (grey for a one-pixel row). So every pixel of the frame
//! is written, whatever the width and height (the earlier conversion by
//! whole pairs over the frame left the last pixel of an odd-sized frame unwritten).

use crate::frames::FrameWriter;

/// The device's buffer is smaller than the frame it announces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("v4l2.short_frame: {got} bytes, a {width}x{height} YUYV frame with {stride} bytes a row needs {need}")]
pub struct ShortFrame {
    /// Bytes delivered.
    pub got: usize,
    /// Bytes needed.
    pub need: usize,
    /// Frame width (px).
    pub width: usize,
    /// Frame height (px).
    pub height: usize,
    /// Bytes a row.
    pub stride: usize,
}

fn clamp(v: i32) -> u8 {
    v.clamp(0, 255) as u8
}

/// One pixel: luma `y`, chroma `u`, `v` (BT.601, limited range, fixed point).
fn rgb(y: u8, u: u8, v: u8) -> [u8; 3] {
    let (c, d, e) = (298 * (y as i32 - 16), u as i32 - 128, v as i32 - 128);
    [clamp((c + 409 * e + 128) >> 8), clamp((c - 100 * d - 208 * e + 128) >> 8), clamp((c + 516 * d + 128) >> 8)]
}

/// Bytes a `width x height` frame with `stride` bytes a row needs: the last
/// row only up to its last luma byte.
pub fn needed(width: usize, height: usize, stride: usize) -> usize {
    if width == 0 || height == 0 { 0 } else { (height - 1) * stride + 2 * width }
}

/// Converts a `width x height` YUYV frame (`stride` bytes a row, at least
/// `2 * width`) and appends its RGB pixels to `out`.
///
/// # Panics
/// If `out` has room for fewer than `width * height` pixels.
pub fn to_rgb(data: &[u8], width: usize, height: usize, stride: usize, out: &mut FrameWriter<'_>) -> Result<(), ShortFrame> {
    let stride = stride.max(2 * width);
    let need = needed(width, height, stride);
    if data.len() < need {
        return Err(ShortFrame { got: data.len(), need, width, height, stride });
    }
    for y in 0..height {
        let start = y * stride;
        let row = &data[start..(start + stride).min(data.len())];
        // pairs with both chroma bytes inside the row
        let whole_pairs = row.len() / 4;
        for x in 0..width {
            let pair = (x / 2).min(whole_pairs.saturating_sub(1));
            let (u, v) = if whole_pairs == 0 { (128, 128) } else { (row[4 * pair + 1], row[4 * pair + 3]) };
            out.push_rgb(rgb(row[2 * x], u, v));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::MaybeUninit;

    fn convert(data: &[u8], w: usize, h: usize, stride: usize) -> Result<Vec<u8>, ShortFrame> {
        let mut mem = vec![MaybeUninit::uninit(); w * h * 3];
        let mut out = FrameWriter::new(&mut mem);
        to_rgb(data, w, h, stride, &mut out)?;
        Ok(out.into_init().expect("every pixel written").to_vec())
    }

    #[test]
    fn known_colours() {
        // white, black, then a red-ish pair
        let data = [235, 128, 16, 128, 81, 90, 81, 240];
        let got = convert(&data, 4, 1, 8).unwrap();
        assert_eq!(&got[..6], &[255, 255, 255, 0, 0, 0]);
        let (r, g, b) = (got[6], got[7], got[8]);
        assert!(r > 240 && g < 20 && b < 20, "{r} {g} {b}");
        assert_eq!(&got[6..9], &got[9..12]);
    }

    #[test]
    fn every_pixel_of_an_odd_sized_frame_is_written() {
        // 3x3, rows of 6 bytes (one pair and a half): 9 pixels, an odd count
        let row = [100, 90, 110, 160, 120, 60];
        let data: Vec<u8> = row.iter().cycle().take(18).copied().collect();
        let got = convert(&data, 3, 3, 6).unwrap();
        assert_eq!(got.len(), 27);
        // the last pixel of each row: its own luma, the chroma of the pair before it
        for y in 0..3 {
            assert_eq!(&got[y * 9 + 6..y * 9 + 9], &rgb(120, 90, 160));
        }
        // a one-pixel-wide frame: grey chroma
        assert_eq!(convert(&[50, 7, 60, 7, 70, 7], 1, 3, 2).unwrap(), [rgb(50, 128, 128), rgb(60, 128, 128), rgb(70, 128, 128)].concat());
    }

    #[test]
    fn row_padding_is_skipped_and_short_buffers_refused() {
        // 2x2 with 8 bytes a row (4 of padding, 0xEE)
        let data = [16, 128, 16, 128, 0xEE, 0xEE, 0xEE, 0xEE, 235, 128, 235, 128];
        let got = convert(&data, 2, 2, 8).unwrap();
        assert_eq!(got, [[0u8; 6], [255u8; 6]].concat());
        let e = convert(&data[..11], 2, 2, 8).unwrap_err();
        assert_eq!((e.got, e.need), (11, 12));
        assert!(e.to_string().starts_with("v4l2.short_frame"), "{e}");
    }
}
