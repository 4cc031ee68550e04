//! `[camera]`: the camera process and the vision.

use serde::{Deserialize, Serialize};

/// The camera process and the vision (docs/ARCHITECTURE.md, Processes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Start the camera process (and start it again if it dies); `false`:
    /// expect one started by someone else on the same link.
    pub spawn: bool,
    /// The camera command; empty: this server's own `fingerlab-server camera`
    /// with the arguments below.
    pub command: Vec<String>,
    /// Extra arguments for the camera process (see `fingerlab-camera --help`),
    /// e.g. `["--source", "replay", "--replay-dir", "frames", "--loop"]`.
    pub args: Vec<String>,
    /// iceoryx2 service prefix; empty: `fingerlab/<rig>`.
    pub prefix: String,
    /// Frame width of the synthetic camera (px).
    pub width: u32,
    /// Frame height of the synthetic camera (px).
    pub height: u32,
    /// Sensor noise of the synthetic camera (levels of 255).
    pub noise_sigma: f64,
    /// The base direction (rad, image axes), if known; otherwise the stored
    /// calibration, or the automatic one.
    pub base_dir_rad: Option<f64>,
    /// Without a calibration, take the first good frame at 0 kPa as the
    /// straight finger (right for the twin, which starts straight).
    pub auto_calibrate: bool,
    /// A camera that sends no frame this long after the start (s) is
    /// reported as `camera.not_started` and the rig shown as degraded. Before
    /// its first frame the camera watchdog is not armed: a slow start never trips.
    pub start_timeout_s: f64,
    /// Marker colour thresholds.
    pub vision: crate::vision::VisionConfig,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            spawn: true,
            command: Vec::new(),
            args: Vec::new(),
            prefix: String::new(),
            width: 640,
            height: 480,
            noise_sigma: 3.0,
            base_dir_rad: None,
            auto_calibrate: true,
            start_timeout_s: 10.0,
            vision: crate::vision::VisionConfig::default(),
        }
    }
}

impl CameraConfig {
    /// The iceoryx2 link of rig `rig`.
    pub fn link(&self, rig: &str) -> fingerlab_camera::frames::FramesConfig {
        let mut l = fingerlab_camera::frames::FramesConfig::for_rig(rig);
        if !self.prefix.is_empty() {
            l.prefix = self.prefix.clone();
        }
        l.max_frame_bytes = self.width as usize * self.height as usize * 3;
        l
    }

    /// The command line of the camera process.
    pub fn command_line(&self, rig: &str, seed: u64) -> Vec<String> {
        let mut cmd = if self.command.is_empty() {
            let exe = std::env::current_exe().map(|p| p.display().to_string()).unwrap_or_else(|_| "fingerlab-server".into());
            vec![exe, "camera".into()]
        } else {
            self.command.clone()
        };
        let link = self.link(rig);
        cmd.extend(["--rig".into(), rig.into(), "--prefix".into(), link.prefix]);
        cmd.extend(["--width".into(), self.width.to_string(), "--height".into(), self.height.to_string()]);
        cmd.extend(["--noise-sigma".into(), self.noise_sigma.to_string(), "--seed".into(), seed.to_string()]);
        cmd.extend(self.args.iter().cloned());
        cmd
    }
}
