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
//!
//! Drawing is analytic: for each pixel near the finger the distance to the
//! centre-line arc (circle of radius `L0 / theta` about `base + n L0 /
//! theta`, or the segment when straight) and the arc parameter of the nearest
//! point give the coverage (a one-pixel linear edge) and the layer (red where
//! the parameter is below `marker_fraction`, blue above `1 - marker_fraction`,
//! body between). Pixels are appended in order through a
//! [`FrameWriter`], so a frame can be rendered straight into a loaned,
//! uninitialised shared-memory sample, and one that was not completely
//! drawn cannot be sent.
//! Only the pixels near the centre line are drawn: each row's span of them
//! comes from points along the arc, and the rest of the frame is copied from
//! a noisy background made once (issue 25: a full pass over every pixel cost
//! the camera process most of its CPU; see [`Renderer`]).
//! Sensor noise comes from a seeded table of Gaussian levels, one per byte,
//! read from an offset drawn per frame (same seed, same frames).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::frames::FrameWriter;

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

impl RenderConfig {
    /// The default scene drawn at `width x height`: the same finger in the
    /// same place, scaled with the smaller of the two ratios to 640x480.
    pub fn scaled_to(self, width: usize, height: usize) -> Self {
        let k = (width as f64 / self.width as f64).min(height as f64 / self.height as f64);
        Self { width, height, px_per_m: self.px_per_m * k, base_px: (self.base_px.0 * k, self.base_px.1 * k), ..self }
    }
}

const BACKGROUND: [f32; 3] = [70.0, 78.0, 74.0];
const BODY: [f32; 3] = [225.0, 215.0, 190.0];
const RED: [f32; 3] = [215.0, 30.0, 35.0];
const BLUE: [f32; 3] = [30.0, 60.0, 210.0];
const LAYERS: [[f32; 3]; 3] = [BODY, RED, BLUE];
/// Pixels by which a frame's noise may start shifted into the noise table
/// (a frame's offset is drawn from these).
const NOISE_SHIFTS: usize = 1 << 16;
/// At most this many pixels of noise before the frame's noise repeats
/// (larger frames wrap around in the table).
const NOISE_SPAN_MAX: usize = 1 << 20;
/// Copies of the finger drawn for motion blur.
const BLUR_COPIES: usize = 5;

/// Renders frames into caller-owned buffers (so a frame can be written in
/// place into shared memory). Allocates only in [`Renderer::new`].
///
/// The sensor noise is a table of independent Gaussian levels, one per
/// byte of a frame (up to [`NOISE_SPAN_MAX`] pixels) and [`NOISE_SHIFTS`]
/// pixels more; each frame reads it from an offset drawn per frame, so
/// within a frame every byte has its own draw and from one frame to the next
/// each pixel's noise changes. Beside it the noisy background is kept, byte
/// for byte the background level plus that noise, clamped: what a pixel the
/// finger does not touch is. A frame is then the noisy background copied row
/// by row, and only the pixels near the finger's centre line (each row's
/// span, from points along the arc) drawn.
#[derive(Debug, Clone)]
pub struct Renderer {
    config: RenderConfig,
    rng: ChaCha8Rng,
    /// Gaussian noise levels, `noise_sigma` standard deviation, rounded.
    noise: Vec<i16>,
    /// `BACKGROUND[k % 3] + noise[k]`, clamped to a byte.
    background: Vec<u8>,
    /// Bytes of noise a frame reads before it wraps around (a multiple of 3).
    span: usize,
    /// Per row, the first and last pixel the finger may touch (first > last: none).
    rows: Vec<(usize, usize)>,
}

/// The finger's centre line for one angle, in pixels.
#[derive(Debug, Clone, Copy)]
struct Arc {
    base: (f64, f64),
    dir: (f64, f64),
    /// Unit normal towards the centre of curvature.
    normal: (f64, f64),
    length_px: f64,
    /// |theta|; 0 for a straight finger.
    turn: f64,
    radius_px: f64,
    centre: (f64, f64),
    tip: (f64, f64),
}

impl Arc {
    fn new(c: &RenderConfig, theta: f64) -> Self {
        let length_px = c.length_m * c.px_per_m;
        let dir = (c.base_dir_rad.cos(), c.base_dir_rad.sin());
        // image coordinates, y down: the finger bends towards +normal for theta > 0
        let sign = if theta < 0.0 { -1.0 } else { 1.0 };
        let normal = (-dir.1 * sign, dir.0 * sign);
        let turn = theta.abs();
        if turn < 1e-6 {
            let tip = (c.base_px.0 + length_px * dir.0, c.base_px.1 + length_px * dir.1);
            return Self { base: c.base_px, dir, normal, length_px, turn: 0.0, radius_px: f64::INFINITY, centre: tip, tip };
        }
        let radius_px = length_px / turn;
        let centre = (c.base_px.0 + radius_px * normal.0, c.base_px.1 + radius_px * normal.1);
        let tip = Self::on_circle(centre, radius_px, dir, normal, turn);
        Self { base: c.base_px, dir, normal, length_px, turn, radius_px, centre, tip }
    }

    fn on_circle(centre: (f64, f64), r: f64, dir: (f64, f64), normal: (f64, f64), phi: f64) -> (f64, f64) {
        let (s, c) = phi.sin_cos();
        (centre.0 + r * (s * dir.0 - c * normal.0), centre.1 + r * (s * dir.1 - c * normal.1))
    }

    /// The point at arc fraction `u`.
    fn point(&self, u: f64) -> (f64, f64) {
        if self.turn == 0.0 {
            (self.base.0 + u * self.length_px * self.dir.0, self.base.1 + u * self.length_px * self.dir.1)
        } else {
            Self::on_circle(self.centre, self.radius_px, self.dir, self.normal, u * self.turn)
        }
    }

    /// Distance (px) from `(x, y)` to the centre line and the arc fraction of
    /// the nearest point, or `None` when farther than `reach`.
    fn nearest(&self, x: f64, y: f64, reach: f64) -> Option<(f64, f64)> {
        let reach2 = reach * reach;
        let (bx, by) = (x - self.base.0, y - self.base.1);
        if self.turn == 0.0 {
            let a = (bx * self.dir.0 + by * self.dir.1).clamp(0.0, self.length_px);
            let (dx, dy) = (bx - a * self.dir.0, by - a * self.dir.1);
            let d2 = dx * dx + dy * dy;
            return (d2 <= reach2).then(|| (d2.sqrt(), a / self.length_px));
        }
        let (vx, vy) = (x - self.centre.0, y - self.centre.1);
        let r2 = vx * vx + vy * vy;
        let (inner, outer) = ((self.radius_px - reach).max(0.0), self.radius_px + reach);
        if r2 >= inner * inner && r2 <= outer * outer {
            let mut phi = (vx * self.dir.0 + vy * self.dir.1).atan2(-(vx * self.normal.0 + vy * self.normal.1));
            // put the gap opposite the arc so that [0, turn] is one interval
            if phi < -(std::f64::consts::PI - self.turn / 2.0) {
                phi += std::f64::consts::TAU;
            }
            if (0.0..=self.turn).contains(&phi) {
                return Some(((r2.sqrt() - self.radius_px).abs(), phi / self.turn));
            }
        }
        // outside the arc's span: the nearest point is an end
        let db = bx * bx + by * by;
        let (tx, ty) = (x - self.tip.0, y - self.tip.1);
        let dt = tx * tx + ty * ty;
        let (d2, u) = if db <= dt { (db, 0.0) } else { (dt, 1.0) };
        (d2 <= reach2).then(|| (d2.sqrt(), u))
    }
}

/// A channel's level with noise added, as the sensor gives it: rounded, clamped to a byte.
#[inline]
fn level(clean: f32, noise: i16) -> u8 {
    (clean.round() as i16 + noise).clamp(0, 255) as u8
}

impl Renderer {
    /// A renderer with its own seeded noise.
    pub fn new(config: RenderConfig, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let sigma = if config.noise_sigma.is_finite() { config.noise_sigma.max(0.0) } else { 0.0 };
        let normal = Normal::new(0.0, sigma).unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("zero noise"));
        let span = (config.width * config.height).clamp(1, NOISE_SPAN_MAX) * BYTES_PER_PIXEL;
        let len = span + NOISE_SHIFTS * BYTES_PER_PIXEL;
        let noise: Vec<i16> = (0..len).map(|_| normal.sample(&mut rng).round().clamp(-255.0, 255.0) as i16).collect();
        let background = noise.iter().enumerate().map(|(k, &n)| level(BACKGROUND[k % BYTES_PER_PIXEL], n)).collect();
        let rows = vec![(1, 0); config.height];
        Self { config, rng, noise, background, span, rows }
    }

    /// The configuration.
    pub fn config(&self) -> &RenderConfig {
        &self.config
    }

    /// Bytes of one frame.
    pub fn frame_len(&self) -> usize {
        self.config.width * self.config.height * BYTES_PER_PIXEL
    }

    /// For each row, the first and last pixel within `reach` of any of
    /// `arcs` (into `self.rows`; first > last where none is).
    ///
    /// Points are taken along each arc at most one pixel of arc length
    /// apart, so every point of the arc is within half a pixel of one; a
    /// pixel whose centre is within `reach` of the arc is then within
    /// `reach + 0.5` of a point, and inside the box of half-width
    /// `reach + 1` around it, rounded outwards. Every pixel the finger
    /// colours is in its row's span: the spans are a superset, never a cut.
    fn spans(&mut self, arcs: &[Arc], reach: f64) {
        let (w, h) = (self.config.width, self.config.height);
        self.rows.fill((1, 0));
        let r = reach + 1.0;
        let clamp = |v: f64, n: usize| v.clamp(0.0, (n - 1) as f64) as usize;
        for arc in arcs {
            let n = arc.length_px.ceil().max(1.0) as usize;
            for i in 0..=n {
                let (x, y) = arc.point(i as f64 / n as f64);
                if !(x + r >= 0.0 && y + r >= 0.0 && x - r < w as f64 && y - r < h as f64) {
                    continue;
                }
                let (x0, x1) = (clamp((x - r).floor(), w), clamp((x + r).ceil(), w));
                for row in &mut self.rows[clamp((y - r).floor(), h)..=clamp((y + r).ceil(), h)] {
                    *row = if row.0 > row.1 { (x0, x1) } else { (row.0.min(x0), row.1.max(x1)) };
                }
            }
        }
    }

    /// Draws the finger at `theta_rad` through `out`: appends the frame's
    /// `width x height` RGB pixels, top row first (`frame_len()` bytes).
    /// `out` may be over uninitialised memory (a loaned shared-memory sample).
    ///
    /// # Panics
    /// If fewer than [`Renderer::frame_len`] bytes remain in `out`.
    pub fn render_into(&mut self, theta_rad: f64, out: &mut FrameWriter<'_>) {
        let c = &self.config;
        let pixels = c.width * c.height;
        assert!(
            out.remaining() >= pixels * BYTES_PER_PIXEL,
            "a {}x{} frame needs {} bytes, the writer has {}",
            c.width,
            c.height,
            pixels * BYTES_PER_PIXEL,
            out.remaining()
        );
        let copies = if c.blur_rad > 0.0 { BLUR_COPIES } else { 1 };
        let mut arcs = [Arc::new(c, theta_rad); BLUR_COPIES];
        if copies > 1 {
            for (a, arc) in arcs.iter_mut().enumerate() {
                *arc = Arc::new(c, theta_rad + c.blur_rad * (a as f64 / (copies - 1) as f64 - 0.5));
            }
        }
        let arcs = &arcs[..copies];
        let half_w = c.thickness_m * c.px_per_m / 2.0;
        let reach = half_w + 0.5;
        self.spans(arcs, reach);
        // this frame's noise: the table from a random pixel on
        let offset = (self.rng.random::<u64>() % NOISE_SHIFTS as u64) as usize * BYTES_PER_PIXEL;
        let c = &self.config;
        let (width, mf, occlusion) = (c.width, c.marker_fraction, c.occlusion);
        let (span, noise, background) = (self.span, &self.noise[..], &self.background[..]);
        // the noisy background of bytes `k..k + n` of the frame
        let copy_background = |out: &mut FrameWriter<'_>, mut k: usize, mut n: usize| {
            while n > 0 {
                let at = k % span;
                let m = n.min(span - at);
                out.extend_from_slice(&background[offset + at..offset + at + m]);
                (k, n) = (k + m, n - m);
            }
        };
        for (y, &(x0, x1)) in self.rows.iter().enumerate() {
            let row = y * width * BYTES_PER_PIXEL;
            if x0 > x1 {
                copy_background(out, row, width * BYTES_PER_PIXEL);
                continue;
            }
            copy_background(out, row, x0 * BYTES_PER_PIXEL);
            for x in x0..=x1 {
                let k = row + x * BYTES_PER_PIXEL;
                let occluded = occlusion.is_some_and(|(ox0, oy0, ox1, oy1)| x >= ox0 && x < ox1 && y >= oy0 && y < oy1);
                let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
                let mut acc = [0.0f32; 3];
                let mut hit = false;
                for arc in arcs.iter().filter(|_| !occluded) {
                    match arc.nearest(fx, fy, reach) {
                        Some((d, u)) => {
                            hit = true;
                            let cover = (half_w + 0.5 - d).clamp(0.0, 1.0) as f32;
                            let layer = if u < mf {
                                1
                            } else if u > 1.0 - mf {
                                2
                            } else {
                                0
                            };
                            for ch in 0..3 {
                                acc[ch] += cover * LAYERS[layer][ch] + (1.0 - cover) * BACKGROUND[ch];
                            }
                        }
                        None => (0..3).for_each(|ch| acc[ch] += BACKGROUND[ch]),
                    }
                }
                if !hit {
                    copy_background(out, k, BYTES_PER_PIXEL);
                    continue;
                }
                let n = copies as f32;
                let at = offset + k % span;
                out.push_rgb([level(acc[0] / n, noise[at]), level(acc[1] / n, noise[at + 1]), level(acc[2] / n, noise[at + 2])]);
            }
            copy_background(out, row + (x1 + 1) * BYTES_PER_PIXEL, (width - 1 - x1) * BYTES_PER_PIXEL);
        }
    }

    /// Draws the finger at `theta_rad` into an initialised buffer.
    ///
    /// # Panics
    /// If `frame` is shorter than [`Renderer::frame_len`].
    pub fn render(&mut self, theta_rad: f64, frame: &mut [u8]) {
        self.render_into(theta_rad, &mut FrameWriter::over(frame));
    }

    /// A new frame buffer with the finger at `theta_rad`.
    pub fn frame(&mut self, theta_rad: f64) -> Vec<u8> {
        let mut f = vec![0u8; self.frame_len()];
        self.render(theta_rad, &mut f);
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_frame_and_every_byte_written() {
        let mut a = Renderer::new(RenderConfig::default(), 4);
        let mut b = Renderer::new(RenderConfig::default(), 4);
        assert_eq!(a.frame(1.0), b.frame(1.0));
        // every byte: a frame drawn over a buffer of 0x00 and one drawn over
        // 0xFF (same seed) agree at every byte, so none was left as it was;
        // and into uninitialised memory the writer ends full with the same bytes
        let configs = [
            RenderConfig::default(),
            RenderConfig { noise_sigma: 0.0, blur_rad: 0.2, occlusion: Some((200, 100, 300, 200)), ..RenderConfig::default() },
            RenderConfig::default().scaled_to(33, 17),
        ];
        for cfg in configs {
            for theta in [0.0, 1.0, -2.5] {
                let len = cfg.width * cfg.height * BYTES_PER_PIXEL;
                let mut zeros = vec![0x00u8; len];
                let mut ones = vec![0xFFu8; len];
                Renderer::new(cfg.clone(), 9).render(theta, &mut zeros);
                Renderer::new(cfg.clone(), 9).render(theta, &mut ones);
                let differ = zeros.iter().zip(&ones).filter(|(a, b)| a != b).count();
                assert_eq!(differ, 0, "{differ} bytes kept the buffer's old value ({}x{}, theta {theta})", cfg.width, cfg.height);
                let mut mem = vec![std::mem::MaybeUninit::<u8>::uninit(); len];
                let mut w = FrameWriter::new(&mut mem);
                Renderer::new(cfg.clone(), 9).render_into(theta, &mut w);
                assert_eq!(w.into_init().expect("every byte written"), &zeros[..]);
            }
        }
    }

    /// The frame without noise as a full pass over every pixel draws it:
    /// each pixel's colour from its distance to the arc(s), none skipped.
    fn full_pass(c: &RenderConfig, theta: f64) -> Vec<u8> {
        let copies = if c.blur_rad > 0.0 { BLUR_COPIES } else { 1 };
        let arcs: Vec<Arc> =
            (0..copies).map(|a| Arc::new(c, if copies > 1 { theta + c.blur_rad * (a as f64 / (copies - 1) as f64 - 0.5) } else { theta })).collect();
        let half_w = c.thickness_m * c.px_per_m / 2.0;
        let mut out = Vec::with_capacity(c.width * c.height * 3);
        for y in 0..c.height {
            for x in 0..c.width {
                let occluded = c.occlusion.is_some_and(|(x0, y0, x1, y1)| x >= x0 && x < x1 && y >= y0 && y < y1);
                let mut acc = [0.0f32; 3];
                let mut hit = false;
                for arc in &arcs {
                    let near = if occluded { None } else { arc.nearest(x as f64 + 0.5, y as f64 + 0.5, half_w + 0.5) };
                    let (cover, layer) = near.map_or((0.0, 0), |(d, u)| {
                        hit = true;
                        (
                            (half_w + 0.5 - d).clamp(0.0, 1.0) as f32,
                            if u < c.marker_fraction {
                                1
                            } else if u > 1.0 - c.marker_fraction {
                                2
                            } else {
                                0
                            },
                        )
                    });
                    (0..3).for_each(|ch| acc[ch] += cover * LAYERS[layer][ch] + (1.0 - cover) * BACKGROUND[ch]);
                }
                let rgb = if hit { acc.map(|a| a / copies as f32) } else { BACKGROUND };
                out.extend(rgb.map(|v| level(v, 0)));
            }
        }
        out
    }

    #[test]
    fn only_the_finger_is_drawn_and_nothing_of_it_is_cut() {
        // without noise, the row spans give exactly the full pass's frame
        let configs = [
            RenderConfig { noise_sigma: 0.0, ..RenderConfig::default() },
            RenderConfig { noise_sigma: 0.0, blur_rad: 0.3, ..RenderConfig::default() },
            RenderConfig { noise_sigma: 0.0, occlusion: Some((200, 100, 300, 200)), ..RenderConfig::default() },
            // pointing up and left, its base near the edge: the finger leaves the frame
            RenderConfig { noise_sigma: 0.0, base_dir_rad: 2.4, base_px: (20.0, 300.0), ..RenderConfig::default() },
            RenderConfig { noise_sigma: 0.0, ..RenderConfig::default() }.scaled_to(160, 90),
        ];
        for cfg in configs {
            for theta in [0.0, 0.05, 0.7, 1.6, 2.5, std::f64::consts::PI, -1.0] {
                let got = Renderer::new(cfg.clone(), 3).frame(theta);
                let want = full_pass(&cfg, theta);
                let differ = got.iter().zip(&want).filter(|(a, b)| a != b).count();
                assert_eq!(differ, 0, "{differ} bytes differ from the full pass (theta {theta}, {cfg:?})");
                assert!(want.chunks(3).any(|p| p[0] > 150), "the finger is in the frame (theta {theta})");
            }
        }
    }

    #[test]
    fn the_noise_is_gaussian_per_byte_and_new_every_frame() {
        let cfg = RenderConfig::default();
        let clean = full_pass(&cfg, 1.0);
        let mut r = Renderer::new(cfg, 5);
        let (a, b) = (r.frame(1.0), r.frame(1.0));
        let noise: Vec<f64> = a.iter().zip(&clean).map(|(&p, &q)| p as f64 - q as f64).collect();
        let mean = noise.iter().sum::<f64>() / noise.len() as f64;
        let sd = (noise.iter().map(|n| (n - mean) * (n - mean)).sum::<f64>() / noise.len() as f64).sqrt();
        assert!(mean.abs() < 0.05 && (sd - 3.0).abs() < 0.1, "noise mean {mean}, sd {sd}");
        // neighbours are independent: no correlation between a byte and the next of its channel
        let lag: f64 = noise.windows(4).map(|w| (w[0] - mean) * (w[3] - mean)).sum::<f64>() / (noise.len() - 3) as f64 / (sd * sd);
        assert!(lag.abs() < 0.02, "correlation of neighbouring pixels {lag}");
        // the next frame of the same scene has other noise at (nearly) every pixel
        let same = a.iter().zip(&b).filter(|(p, q)| p == q).count() as f64 / a.len() as f64;
        assert!(same < 0.2, "{same} of the bytes kept their noise from one frame to the next");
    }

    #[test]
    fn a_frame_larger_than_the_noise_table_is_written_whole() {
        // 1100x1000 px: more than NOISE_SPAN_MAX pixels, its noise wraps around
        let cfg = RenderConfig::default().scaled_to(1100, 1000);
        assert!(cfg.width * cfg.height > NOISE_SPAN_MAX);
        let len = cfg.width * cfg.height * BYTES_PER_PIXEL;
        let mut mem = vec![std::mem::MaybeUninit::<u8>::uninit(); len];
        let mut w = FrameWriter::new(&mut mem);
        Renderer::new(cfg, 1).render_into(0.8, &mut w);
        assert!(w.into_init().is_ok(), "every byte written");
    }

    #[test]
    fn nearest_point_on_the_arc() {
        let c = RenderConfig::default();
        for theta in [0.0, 0.3, -0.7, 1.5, std::f64::consts::PI] {
            let arc = Arc::new(&c, theta);
            for i in 0..=20 {
                let u = i as f64 / 20.0;
                let (x, y) = arc.point(u);
                let (d, got) = arc.nearest(x, y, 5.0).expect("on the line");
                assert!(d < 1e-6, "theta {theta} u {u}: d {d}");
                assert!((got - u).abs() < 1e-6, "theta {theta} u {u}: got {got}");
            }
            // the tip is turned by theta
            let (x0, y0) = arc.point(0.999_999);
            let t = (arc.tip.1 - y0).atan2(arc.tip.0 - x0);
            assert!((t - theta).abs() < 1e-4, "tip direction {t} vs {theta}");
        }
    }
}
