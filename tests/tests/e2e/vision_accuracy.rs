//! Renderer to vision (issue: camera, "Renderer to vision"): for angles from
//! 0 to pi in steps of 0.05 rad, |measured - true| <= 0.01 rad at 640x480 with
//! the default noise. Prints the error curve (docs/RESULTS.md holds it).

use fingerlab_camera::render::{RenderConfig, Renderer};
use fingerlab_server::vision::{ColorSpace, VisionConfig, angle, annotated_jpeg, calibrate, detect};

fn curve(space: ColorSpace) -> Vec<(f64, f64)> {
    let cfg = RenderConfig::default();
    let (w, h) = (cfg.width, cfg.height);
    let mut r = Renderer::new(cfg, 11);
    let vision = VisionConfig { space, ..VisionConfig::default() };
    let base = calibrate(&detect(&r.frame(0.0), w, h, &vision).expect("straight finger seen"));
    (0..=62)
        .map(|i| {
            let theta = (i as f64 * 0.05).min(std::f64::consts::PI);
            let d = detect(&r.frame(theta), w, h, &vision).unwrap_or_else(|e| panic!("theta {theta}: {e}"));
            (theta, angle(&d, base) - theta)
        })
        .collect()
}

#[test]
fn measured_angle_within_0_01_rad_from_0_to_pi() {
    for space in [ColorSpace::Rgb, ColorSpace::Hsv] {
        let c = curve(space);
        let worst = c.iter().map(|(_, e)| e.abs()).fold(0.0, f64::max);
        let mean = c.iter().map(|(_, e)| e.abs()).sum::<f64>() / c.len() as f64;
        println!("{space:?}: max |error| {worst:.5} rad, mean {mean:.5} rad");
        println!("theta_rad,error_rad");
        for (t, e) in &c {
            println!("{t:.2},{e:.6}");
        }
        assert!(worst <= 0.01, "{space:?}: worst error {worst} rad");
    }
}

#[test]
fn a_missing_or_occluded_marker_is_refused_with_a_reason() {
    let mut cfg = RenderConfig::default();
    let (w, h) = (cfg.width, cfg.height);
    // hide the tip: the blue marker goes
    cfg.occlusion = Some((300, 0, 640, 480));
    let mut r = Renderer::new(cfg, 1);
    let e = detect(&r.frame(0.0), w, h, &VisionConfig::default()).unwrap_err();
    assert_eq!(e.code(), "vision.marker_missing", "{e}");
    // partly hidden: too small
    let cfg = RenderConfig { occlusion: Some((0, 0, 175, 480)), ..RenderConfig::default() };
    let mut r = Renderer::new(cfg, 1);
    let vision = VisionConfig { min_pixels: 1500, ..VisionConfig::default() };
    let e = detect(&r.frame(0.0), w, h, &vision).unwrap_err();
    assert_eq!(e.code(), "vision.marker_too_small", "{e}");
    assert!(e.to_string().contains("red"));
    assert_eq!(detect(&[0u8; 10], w, h, &VisionConfig::default()).unwrap_err().code(), "vision.bad_frame");
}

#[test]
fn annotated_snapshot_is_a_jpeg() {
    let cfg = RenderConfig::default();
    let (w, h) = (cfg.width, cfg.height);
    let mut r = Renderer::new(cfg, 2);
    let f = r.frame(1.0);
    let d = detect(&f, w, h, &VisionConfig::default()).unwrap();
    let jpeg = annotated_jpeg(&f, w, h, Some(&d), 80).unwrap();
    assert_eq!(&jpeg[..2], &[0xff, 0xd8]);
    let back = image::load_from_memory(&jpeg).unwrap().to_rgb8();
    assert_eq!((back.width() as usize, back.height() as usize), (w, h));
    // the markers are drawn where the vision found them: a yellow cross on
    // each centroid, a white line between them (JPEG moves a colour a little)
    let near = |x: f64, y: f64, want: [u8; 3]| {
        let p = back.get_pixel(x as u32, y as u32).0;
        p.iter().zip(want).all(|(&a, b)| a.abs_diff(b) <= 60)
    };
    for (m, what) in [(d.red, "red"), (d.blue, "blue")] {
        assert!(near(m.x_px + 8.0, m.y_px, [255, 255, 0]), "no yellow cross on the {what} marker at ({}, {})", m.x_px, m.y_px);
        assert!(!near(m.x_px + 8.0, m.y_px, [255, 255, 0]) || !near(m.x_px + 40.0, m.y_px + 40.0, [255, 255, 0]), "yellow everywhere");
    }
    let (mx, my) = ((d.red.x_px + d.blue.x_px) / 2.0, (d.red.y_px + d.blue.y_px) / 2.0);
    assert!(near(mx, my, [255, 255, 255]), "no white line between the markers at ({mx}, {my})");
    // and the frame without a detection is the frame, unmarked
    let plain = image::load_from_memory(&annotated_jpeg(&f, w, h, None, 80).unwrap()).unwrap().to_rgb8();
    let p = plain.get_pixel((d.red.x_px + 8.0) as u32, d.red.y_px as u32).0;
    assert!(p[0] > 150 && p[1] < 100, "the red marker, unannotated: {p:?}");
}
