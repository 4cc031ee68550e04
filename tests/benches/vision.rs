//! P5: vision on a 640x480 frame against one plain pass that reads every pixel,
//! side by side in one run.
//!
//!     cargo bench -p fingerlab-tests --bench benches -- vision

use std::hint::black_box;

use criterion::Criterion;
use fingerlab_camera::render::{RenderConfig, Renderer};
use fingerlab_server::vision::{ColorSpace, VisionConfig, detect};

fn p5(c: &mut Criterion) {
    let cfg = RenderConfig::default();
    let (w, h) = (cfg.width, cfg.height);
    let mut r = Renderer::new(cfg, 3);
    let frame = r.frame(1.2);
    let mut g = c.benchmark_group("p5_640x480");
    g.bench_function("plain_pass_sum_of_bytes", |b| {
        b.iter(|| black_box(&frame).chunks_exact(3).fold(0u64, |a, p| a + p[0] as u64 + p[1] as u64 + p[2] as u64))
    });
    let rgb = VisionConfig::default();
    g.bench_function("vision_rgb", |b| b.iter(|| black_box(detect(black_box(&frame), w, h, &rgb).unwrap())));
    let hsv = VisionConfig { space: ColorSpace::Hsv, ..VisionConfig::default() };
    g.bench_function("vision_hsv", |b| b.iter(|| black_box(detect(black_box(&frame), w, h, &hsv).unwrap())));
    g.finish();
    let mut buf = vec![0u8; r.frame_len()];
    c.bench_function("render_640x480", |b| b.iter(|| r.render(black_box(1.2), &mut buf)));
}

/// Criterion reads `--bench` (else its test mode, one pass of each) from
/// the command line; the bench names the dispatcher selects by are not
/// criterion's filter, so every benchmark here runs.
pub fn main() {
    let mut c = Criterion::default().configure_from_args().with_filter("");
    p5(&mut c);
    c.final_summary();
}
