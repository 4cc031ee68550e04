//! Vision (docs/ARCHITECTURE.md, Processes): the paper's pipeline on one RGB frame —
//! select the red and blue pixels, take each marker's centroid, and measure
//! the bending angle from the two centroids and a calibrated base direction.
//!
//! For a finger of constant curvature with markers of equal length at its two
//! ends, the chord between the marker centroids is turned by exactly half the
//! bending angle from the straight finger's direction, so
//! `theta = 2 (chord - base)`. The base direction is the chord measured on a
//! frame taken at 0 kPa ([`calibrate`]).
//!
//! One pass over the pixels, no allocation.

use serde::{Deserialize, Serialize};

/// Which colour space the thresholds are in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColorSpace {
    /// A marker's channel at least `min` and at least `ratio` x each other channel.
    Rgb,
    /// A marker's hue within a window, with saturation and value at least `min_sv`.
    Hsv,
}

/// Colour thresholds for the two markers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VisionConfig {
    /// Colour space of the thresholds.
    pub space: ColorSpace,
    /// RGB: the marker's own channel must reach this (0-255).
    pub rgb_min: u8,
    /// RGB: ... and be at least this many times each other channel.
    pub rgb_ratio: f32,
    /// HSV: red hue window centred on 0 deg, half width (deg).
    pub red_hue_half_width_deg: f32,
    /// HSV: blue hue centre (deg).
    pub blue_hue_deg: f32,
    /// HSV: blue hue half width (deg).
    pub blue_hue_half_width_deg: f32,
    /// HSV: saturation and value minimum (0-1).
    pub min_sv: f32,
    /// A marker with fewer pixels is refused.
    pub min_pixels: u32,
}

impl Default for VisionConfig {
    fn default() -> Self {
        Self {
            space: ColorSpace::Rgb,
            rgb_min: 110,
            rgb_ratio: 2.0,
            red_hue_half_width_deg: 20.0,
            blue_hue_deg: 225.0,
            blue_hue_half_width_deg: 25.0,
            min_sv: 0.45,
            min_pixels: 200,
        }
    }
}

/// One marker's detection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// Centroid x (px).
    pub x_px: f64,
    /// Centroid y (px).
    pub y_px: f64,
    /// Pixels selected (the quality figure).
    pub pixels: u32,
}

/// Both markers and the chord between them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// The red (base) marker.
    pub red: Marker,
    /// The blue (tip) marker.
    pub blue: Marker,
    /// Direction from the red to the blue centroid (rad, image axes, y down).
    pub chord_rad: f64,
}

/// A refused frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VisionError {
    /// The buffer does not hold `width x height` RGB pixels.
    #[error("the frame holds {got} bytes, not {want} for {width}x{height} RGB")]
    BadFrame {
        /// Bytes given.
        got: usize,
        /// Bytes wanted.
        want: usize,
        /// Width.
        width: usize,
        /// Height.
        height: usize,
    },
    /// A marker has fewer pixels than `min_pixels` (none at all: missing).
    #[error("the {marker} marker has {pixels} pixels, fewer than the {min} needed")]
    Marker {
        /// `red` or `blue`.
        marker: &'static str,
        /// Pixels found.
        pixels: u32,
        /// Pixels needed.
        min: u32,
    },
}

impl VisionError {
    /// Stable code.
    pub fn code(&self) -> &'static str {
        match self {
            Self::BadFrame { .. } => "vision.bad_frame",
            Self::Marker { pixels: 0, .. } => "vision.marker_missing",
            Self::Marker { .. } => "vision.marker_too_small",
        }
    }
}

/// `ratio_q8` is the dominance ratio in 1/256 units, so the test is integer.
#[inline]
fn classify_rgb(r: u8, g: u8, b: u8, min: u8, ratio_q8: u32) -> u8 {
    let (r32, b32) = (r as u32 * 256, b as u32 * 256);
    if r >= min && r32 >= ratio_q8 * g as u32 && r32 >= ratio_q8 * b as u32 {
        1
    } else if b >= min && b32 >= ratio_q8 * r as u32 && b32 >= ratio_q8 * g as u32 {
        2
    } else {
        0
    }
}

#[inline]
fn classify_hsv(r: u8, g: u8, b: u8, c: &VisionConfig) -> u8 {
    let (rf, gf, bf) = (r as f32 / 255.0, g as f32 / 255.0, b as f32 / 255.0);
    let max = rf.max(gf).max(bf);
    let min = rf.min(gf).min(bf);
    let delta = max - min;
    if max < c.min_sv || max <= 0.0 || delta / max < c.min_sv {
        return 0;
    }
    let hue = if max == rf {
        60.0 * ((gf - bf) / delta).rem_euclid(6.0)
    } else if max == gf {
        60.0 * ((bf - rf) / delta + 2.0)
    } else {
        60.0 * ((rf - gf) / delta + 4.0)
    };
    let red_dist = hue.min(360.0 - hue);
    if red_dist <= c.red_hue_half_width_deg {
        1
    } else if (hue - c.blue_hue_deg).abs() <= c.blue_hue_half_width_deg {
        2
    } else {
        0
    }
}

/// Finds both markers in an RGB frame (`width x height`, rows top to bottom).
pub fn detect(frame: &[u8], width: usize, height: usize, config: &VisionConfig) -> Result<Detection, VisionError> {
    let want = width * height * 3;
    if frame.len() < want {
        return Err(VisionError::BadFrame { got: frame.len(), want, width, height });
    }
    // sums of x, y and counts per marker (index 0: neither, not summed)
    let mut acc = [[0u64; 3]; 3];
    let min = config.rgb_min;
    let ratio_q8 = (config.rgb_ratio.max(0.0) * 256.0) as u32;
    // HSV: value and saturation floors in integer form (s = (max - min) / max)
    let sv_q8 = (config.min_sv.clamp(0.0, 1.0) * 256.0) as u32;
    for (y, row) in frame[..want].chunks_exact(width * 3).enumerate() {
        for (x, px) in row.chunks_exact(3).enumerate() {
            let (r, g, b) = (px[0], px[1], px[2]);
            let class = match config.space {
                // most pixels are neither marker: one comparison pair rejects them
                ColorSpace::Rgb if r < min && b < min => continue,
                ColorSpace::Rgb => classify_rgb(r, g, b, min, ratio_q8),
                ColorSpace::Hsv => {
                    let (hi, lo) = (r.max(g).max(b) as u32, r.min(g).min(b) as u32);
                    if hi * 256 < sv_q8 * 255 || (hi - lo) * 256 < sv_q8 * hi {
                        continue;
                    }
                    classify_hsv(r, g, b, config)
                }
            } as usize;
            if class != 0 {
                let a = &mut acc[class];
                a[0] += x as u64;
                a[1] += y as u64;
                a[2] += 1;
            }
        }
    }
    let marker = |i: usize, name: &'static str| -> Result<Marker, VisionError> {
        let [sx, sy, n] = acc[i];
        if n < config.min_pixels as u64 {
            return Err(VisionError::Marker { marker: name, pixels: n as u32, min: config.min_pixels });
        }
        // pixel centres are at +0.5
        Ok(Marker { x_px: sx as f64 / n as f64 + 0.5, y_px: sy as f64 / n as f64 + 0.5, pixels: n as u32 })
    };
    let red = marker(1, "red")?;
    let blue = marker(2, "blue")?;
    Ok(Detection { red, blue, chord_rad: (blue.y_px - red.y_px).atan2(blue.x_px - red.x_px) })
}

/// The calibrated base direction: the chord on a frame of the straight finger (0 kPa).
pub fn calibrate(straight: &Detection) -> f64 {
    straight.chord_rad
}

/// The bending angle (rad): `2 (chord - base)`, the difference wrapped into (-pi, pi].
pub fn angle(detection: &Detection, base_dir_rad: f64) -> f64 {
    let mut d = detection.chord_rad - base_dir_rad;
    while d > std::f64::consts::PI {
        d -= 2.0 * std::f64::consts::PI;
    }
    while d <= -std::f64::consts::PI {
        d += 2.0 * std::f64::consts::PI;
    }
    2.0 * d
}

/// The frame as a JPEG with the detected markers drawn on it (a cross at each
/// centroid and the chord), for the dashboard's camera view.
pub fn annotated_jpeg(frame: &[u8], width: usize, height: usize, detection: Option<&Detection>, quality: u8) -> Result<Vec<u8>, VisionError> {
    let want = width * height * 3;
    if frame.len() < want {
        return Err(VisionError::BadFrame { got: frame.len(), want, width, height });
    }
    let mut img = image::RgbImage::from_raw(width as u32, height as u32, frame[..want].to_vec()).ok_or(VisionError::BadFrame {
        got: frame.len(),
        want,
        width,
        height,
    })?;
    if let Some(d) = detection {
        let mut put = |x: f64, y: f64, c: [u8; 3]| {
            if x >= 0.0 && y >= 0.0 && (x as u32) < width as u32 && (y as u32) < height as u32 {
                img.put_pixel(x as u32, y as u32, image::Rgb(c));
            }
        };
        for m in [d.red, d.blue] {
            for k in -12..=12 {
                for w in -1..=1 {
                    put(m.x_px + k as f64, m.y_px + w as f64, [255, 255, 0]);
                    put(m.x_px + w as f64, m.y_px + k as f64, [255, 255, 0]);
                }
            }
        }
        let n = 200;
        for i in 0..=n {
            let u = i as f64 / n as f64;
            put(d.red.x_px + u * (d.blue.x_px - d.red.x_px), d.red.y_px + u * (d.blue.y_px - d.red.y_px), [255, 255, 255]);
        }
    }
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality.clamp(1, 100)).encode_image(&img).map_err(|_| VisionError::BadFrame {
        got: frame.len(),
        want,
        width,
        height,
    })?;
    Ok(out)
}
