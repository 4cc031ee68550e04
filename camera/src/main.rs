//! `fingerlab-camera`: the camera process. Publishes frames from one source
//! (synthetic renderer of the twin, image replay, V4L2 device) over the
//! iceoryx2 frame services until SIGINT/SIGTERM; or, with `--snapshot FILE`,
//! writes one synthetic frame as a PNG and exits.

use clap::Parser;
use fingerlab_camera::process::{self, CameraArgs};
use fingerlab_camera::render::Renderer;

/// The fingerlab camera process.
#[derive(Debug, Parser)]
#[command(
    name = "fingerlab-camera",
    version,
    after_help = "Examples:\n  fingerlab-camera --rig twin                      # synthetic camera of the twin, paced by the server\n  fingerlab-camera --source replay --replay-dir frames/ --fps 30 --loop\n  fingerlab-camera --snapshot frame.png --angle 1.2  # one frame to look at"
)]
struct Cli {
    #[command(flatten)]
    camera: CameraArgs,
    /// Write one synthetic frame at `--angle` to this PNG and exit.
    #[arg(long)]
    snapshot: Option<std::path::PathBuf>,
    /// Bending angle (rad) of the snapshot.
    #[arg(long, default_value_t = 1.0)]
    angle: f64,
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    if let Some(out) = &cli.snapshot {
        anyhow::ensure!(cli.angle.is_finite() && cli.angle.abs() <= std::f64::consts::PI, "--angle must be in [-pi, pi] rad");
        let config = cli.camera.render_config()?;
        let (w, h) = (config.width as u32, config.height as u32);
        let frame = Renderer::new(config, cli.camera.seed).frame(cli.angle);
        let img = image::RgbImage::from_raw(w, h, frame).ok_or_else(|| anyhow::anyhow!("frame size"))?;
        img.save(out)?;
        println!("wrote {} ({w}x{h}, angle {} rad)", out.display(), cli.angle);
        return Ok(());
    }
    process::run_until_signalled(&cli.camera)
}
