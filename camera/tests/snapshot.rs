//! The `fingerlab-camera` binary itself (the tests elsewhere start the same
//! code as `fingerlab-server camera`): `--snapshot` writes one frame as a
//! PNG of the size asked for, with the finger drawn at the angle asked for —
//! its red base marker where the base is, its blue tip marker turned from
//! it by half the bending angle — and bad options are refused.

use std::process::Command;

fn camera() -> Command {
    Command::new(env!("CARGO_BIN_EXE_fingerlab-camera"))
}

/// Centroid and count of the pixels `is` picks.
fn centroid(img: &image::RgbImage, is: impl Fn([u8; 3]) -> bool) -> ((f64, f64), usize) {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
    for (x, y, p) in img.enumerate_pixels() {
        if is(p.0) {
            sx += x as f64;
            sy += y as f64;
            n += 1;
        }
    }
    ((sx / n.max(1) as f64, sy / n.max(1) as f64), n)
}

#[test]
fn a_snapshot_is_a_png_of_the_frame_with_both_markers() {
    let dir = tempfile::tempdir().unwrap();
    for (w, h, theta) in [(640u32, 480u32, 1.2f64), (320, 200, -0.8)] {
        let out = dir.path().join(format!("frame-{w}x{h}.png"));
        let run = camera()
            .args(["--snapshot"])
            .arg(&out)
            .args([format!("--angle={theta}"), format!("--width={w}"), format!("--height={h}"), "--noise-sigma=0".into()])
            .output()
            .unwrap();
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        assert!(String::from_utf8_lossy(&run.stdout).contains(&format!("({w}x{h}, angle {theta} rad)")));
        let bytes = std::fs::read(&out).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "a PNG file");
        let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (w, h));
        let (red, nr) = centroid(&img, |[r, g, b]| r > 150 && g < 100 && b < 100);
        let (blue, nb) = centroid(&img, |[r, g, b]| b > 150 && r < 100 && g < 120);
        // each marker is 15 % of a finger drawn 300 px long (at 640x480) and ~20 px thick
        let scale = (w as f64 / 640.0).min(h as f64 / 480.0);
        let min_px = (300.0 * scale * scale) as usize;
        assert!(nr > min_px && nb > min_px, "{w}x{h}: red {nr} px, blue {nb} px");
        // the base at (150, 120) of the 640x480 scene, pointing right (+x, y down)
        let base = (150.0 * scale, 120.0 * scale);
        let near = ((red.0 - base.0).powi(2) + (red.1 - base.1).powi(2)).sqrt();
        assert!(near < 40.0 * scale, "{w}x{h}: red marker at {red:?}, base at {base:?}");
        // the chord between the markers is turned by theta / 2 from the base direction
        let chord = (blue.1 - red.1).atan2(blue.0 - red.0);
        assert!((chord - theta / 2.0).abs() < 0.05, "{w}x{h}: chord at {chord:.3} rad, theta / 2 = {:.3}", theta / 2.0);
    }
}

#[test]
fn bad_snapshot_options_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never.png");
    for args in [vec!["--angle", "7"], vec!["--width", "8"], vec!["--noise-sigma", "-1"]] {
        let run = camera().arg("--snapshot").arg(&out).args(&args).output().unwrap();
        assert!(!run.status.success(), "{args:?} accepted");
        assert!(!String::from_utf8_lossy(&run.stderr).is_empty(), "{args:?}: no reason given");
        assert!(!out.exists(), "{args:?}: a file was written");
    }
}
