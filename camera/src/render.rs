//! The synthetic frame source: renders the finger as the paper's camera sees
//! it — from the side, an arc of length `L0` bent to the twin's true angle,
//! its base end painted red and its tip end painted blue — over a background,
//! with sensor noise, and optionally motion blur and an occluder (for fault
//! tests).
//!
//! Geometry: the finger has constant curvature `kappa = theta / L0`. With its
//! base at `base_px` pointing along `base_dir_rad` (image coordinates, y
//! down), the centre line is `p(s) = base + R(base_dir) (sin(kappa s), 1 -
//! cos(kappa s)) / kappa` for `s` in `[0, L0]`; the tip's tangent is turned by
//! `theta`. The markers cover the same length at each end, so the chord
//! between their centroids is turned by exactly `theta / 2` from the base
//! direction — what the vision measures.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// RGB, 8 bits a channel, rows top to bottom.
pub const BYTES_PER_PIXEL: usize = 3;

/// What the renderer draws and how.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderConfig {
    /// Frame width (px).
    pub width: usize,
    /// Frame height (px).
    pub height: usize,
    /// Finger length `L0` (m), Table 1.
    pub length_m: f64,
    /// Finger thickness as drawn (m): `2R`.
    pub thickness_m: f64,
    /// Scale (px per m).
    pub px_per_m: f64,
    /// Where the base is (px).
    pub base_px: (f64, f64),
    /// Direction of the straight finger in the image (rad, 0 = +x, y down).
    pub base_dir_rad: f64,
    /// Fraction of the length painted at each end.
    pub marker_fraction: f64,
    /// Sensor noise, standard deviation per channel (levels of 255).
    pub noise_sigma: f64,
    /// Motion blur: the finger drawn at this many angles spread over `blur_rad`.
    pub blur_rad: f64,
    /// An occluding rectangle (x0, y0, x1, y1) in px, drawn in background grey.
    pub occlusion: Option<(usize, usize, usize, usize)>,
}

impl Default for RenderConfig {
    /// 640x480, the finger 13.5 mm long drawn 300 px long from (150, 120)
    /// pointing right, bending down; noise 3 levels.
    fn default() -> Self {
        let finger = fingerlab_control::FingerParams::default();
        Self {
            width: 640,
            height: 480,
            length_m: finger.l0_m,
            thickness_m: 2.0 * (finger.a_m + finger.b_m / 2.0),
            px_per_m: 300.0 / finger.l0_m,
            base_px: (150.0, 120.0),
            base_dir_rad: 0.0,
            marker_fraction: 0.15,
            noise_sigma: 3.0,
            blur_rad: 0.0,
            occlusion: None,
        }
    }
}

const BACKGROUND: [f64; 3] = [70.0, 78.0, 74.0];
const BODY: [f64; 3] = [225.0, 215.0, 190.0];
const RED: [f64; 3] = [215.0, 30.0, 35.0];
const BLUE: [f64; 3] = [30.0, 60.0, 210.0];

/// Renders frames into caller-owned buffers (so a frame can be written in
/// place into shared memory).
#[derive(Debug, Clone)]
pub struct Renderer {
    config: RenderConfig,
    rng: ChaCha8Rng,
    noise: Normal<f64>,
    /// Per-pixel coverage of body, red and blue (reused frame to frame).
    cover: Vec<[f32; 3]>,
}

impl Renderer {
    /// A renderer with its own seeded noise.
    pub fn new(config: RenderConfig, seed: u64) -> Self {
        let noise = Normal::new(0.0, config.noise_sigma.max(0.0)).unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("zero noise"));
        let cover = vec![[0.0; 3]; config.width * config.height];
        Self { config, rng: ChaCha8Rng::seed_from_u64(seed), noise, cover }
    }

    /// The configuration.
    pub fn config(&self) -> &RenderConfig {
        &self.config
    }

    /// Bytes of one frame.
    pub fn frame_len(&self) -> usize {
        self.config.width * self.config.height * BYTES_PER_PIXEL
    }

    /// A point of the centre line at arc length fraction `u` in [0, 1], in px.
    fn centre(&self, theta: f64, u: f64) -> (f64, f64) {
        let c = &self.config;
        let s = u * c.length_m;
        let (lx, ly) = if theta.abs() < 1e-9 {
            (s, 0.0)
        } else {
            let k = theta / c.length_m;
            ((k * s).sin() / k, (1.0 - (k * s).cos()) / k)
        };
        let (cos, sin) = (c.base_dir_rad.cos(), c.base_dir_rad.sin());
        (c.base_px.0 + c.px_per_m * (lx * cos - ly * sin), c.base_px.1 + c.px_per_m * (lx * sin + ly * cos))
    }

    /// Draws the finger at `theta_rad` into `frame` (RGB, `frame_len()` bytes).
    ///
    /// # Panics
    /// If `frame` is shorter than [`Renderer::frame_len`].
    pub fn render(&mut self, theta_rad: f64, frame: &mut [u8]) {
        let c = self.config.clone();
        let len = self.frame_len();
        let frame = &mut frame[..len];
        // coverage of each colour, accumulated over sub-samples along the arc and blur copies
        let angles = if c.blur_rad > 0.0 { 5 } else { 1 };
        let half_w = c.thickness_m * c.px_per_m / 2.0;
        let steps = (c.length_m * c.px_per_m * 3.0).ceil() as usize;
        let mut cover = std::mem::take(&mut self.cover);
        cover.iter_mut().for_each(|c| *c = [0.0; 3]);
        for a in 0..angles {
            let theta = if angles > 1 { theta_rad + c.blur_rad * (a as f64 / (angles - 1) as f64 - 0.5) } else { theta_rad };
            let weight = 1.0 / angles as f32;
            for i in 0..=steps {
                let u = i as f64 / steps as f64;
                let (x, y) = self.centre(theta, u);
                let layer = if u < c.marker_fraction {
                    1
                } else if u > 1.0 - c.marker_fraction {
                    2
                } else {
                    0
                };
                // a disc of the finger's half width, 4 x 4 supersampled at its edge
                let (x0, x1) = ((x - half_w - 1.0).floor().max(0.0) as usize, ((x + half_w + 1.0).ceil() as usize).min(c.width - 1));
                let (y0, y1) = ((y - half_w - 1.0).floor().max(0.0) as usize, ((y + half_w + 1.0).ceil() as usize).min(c.height - 1));
                for py in y0..=y1 {
                    for px in x0..=x1 {
                        let cell = &mut cover[py * c.width + px];
                        let mut hit = 0.0f32;
                        for sy in 0..4 {
                            for sx in 0..4 {
                                let dx = px as f64 + (sx as f64 + 0.5) / 4.0 - x;
                                let dy = py as f64 + (sy as f64 + 0.5) / 4.0 - y;
                                if dx * dx + dy * dy <= half_w * half_w {
                                    hit += 1.0 / 16.0;
                                }
                            }
                        }
                        let v = hit * weight;
                        if v > cell[layer] {
                            cell[layer] = v;
                        }
                    }
                }
            }
        }
        for (i, cell) in cover.iter().enumerate() {
            // markers are painted over the body
            let red = cell[1] as f64;
            let blue = (cell[2] as f64).min(1.0 - red);
            let body = (cell[0] as f64).max(red + blue).min(1.0) - red - blue;
            let bg = 1.0 - body - red - blue;
            let occluded = c.occlusion.is_some_and(|(x0, y0, x1, y1)| {
                let (x, y) = (i % c.width, i / c.width);
                x >= x0 && x < x1 && y >= y0 && y < y1
            });
            for ch in 0..3 {
                let mut v = if occluded { BACKGROUND[ch] } else { bg * BACKGROUND[ch] + body * BODY[ch] + red * RED[ch] + blue * BLUE[ch] };
                if c.noise_sigma > 0.0 {
                    v += self.noise.sample(&mut self.rng);
                }
                frame[i * 3 + ch] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
        self.cover = cover;
    }

    /// A new frame buffer with the finger at `theta_rad`.
    pub fn frame(&mut self, theta_rad: f64) -> Vec<u8> {
        let mut f = vec![0u8; self.frame_len()];
        self.render(theta_rad, &mut f);
        f
    }
}
