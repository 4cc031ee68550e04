//! `fingerlab-camera`: today, renders a synthetic frame of the finger to a PNG
//! (to look at what the vision sees). Publishing frames over iceoryx2 comes next.

use clap::Parser;
use fingerlab_camera::render::{RenderConfig, Renderer};

/// Render one synthetic camera frame of the finger.
#[derive(Debug, Parser)]
#[command(name = "fingerlab-camera", version, after_help = "Example:\n  fingerlab-camera --angle 1.2 --out frame.png")]
struct Cli {
    /// Bending angle (rad), 0 to pi.
    #[arg(long, default_value_t = 1.0)]
    angle: f64,
    /// Output PNG.
    #[arg(long)]
    out: std::path::PathBuf,
    /// Noise seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    anyhow::ensure!(cli.angle.is_finite() && (0.0..=std::f64::consts::PI).contains(&cli.angle), "--angle must be in [0, pi] rad");
    let config = RenderConfig::default();
    let (w, h) = (config.width as u32, config.height as u32);
    let mut r = Renderer::new(config, cli.seed);
    let frame = r.frame(cli.angle);
    let img = image::RgbImage::from_raw(w, h, frame).ok_or_else(|| anyhow::anyhow!("frame size"))?;
    img.save(&cli.out)?;
    println!("wrote {} ({w}x{h}, angle {} rad)", cli.out.display(), cli.angle);
    Ok(())
}
