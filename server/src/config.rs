//! The server's one typed configuration, loaded from TOML. Every default sits
//! in the `Default` impls of this file; `deploy/twin.toml` mirrors them (a
//! test keeps the two equal).

use std::path::{Path, PathBuf};

use fingerlab_control::{GainUpdate, Gains, Method, TwinParams};
use serde::{Deserialize, Serialize};

/// Everything the server is configured with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServerConfig {
    /// Rig id: the `<rig>` of every key expression.
    pub rig: String,
    /// Loop rate (Hz); also the controller's and the twin's `1/dt`.
    pub rate_hz: f64,
    /// Backend: `twin` (the digital twin of docs/MODEL.md §7) or `serial`
    /// (the rig's microcontroller, `[serial]`).
    pub backend: BackendKind,
    /// Where the loop's angle comes from: `camera` (frames from the camera
    /// process through iceoryx2 and the vision, `[camera]`) or `twin` (the
    /// twin's measurement model, no images; also runs at up to 1 kHz).
    pub measurement: MeasurementKind,
    /// The method at start (docs/MODEL.md §6).
    pub method: Method,
    /// The reference installed at start: a preset name or a trajectory file.
    pub reference: String,
    /// The gains at start (any subset of Table 1's, the rest default).
    pub gains: GainUpdate,
    /// Where runs are recorded.
    pub data_dir: PathBuf,
    /// zenoh session settings.
    pub zenoh: ZenohConfig,
    /// HTTP interface and dashboard (docs/ARCHITECTURE.md, HTTP interface).
    pub http: HttpConfig,
    /// The twin backend.
    pub twin: TwinConfig,
    /// The serial backend (firmware/PROTOCOL.md).
    pub serial: SerialConfig,
    /// The camera process and the vision (`measurement = "camera"`).
    pub camera: CameraConfig,
    /// The safety supervisor.
    pub safety: SafetyConfig,
    /// Control lease.
    pub lease: LeaseConfig,
    /// Loop thread scheduling.
    pub realtime: RealtimeConfig,
    /// Recorder.
    pub recorder: RecorderConfig,
    /// The audit log of commands (`data/audit.jsonl`).
    pub audit: AuditConfig,
    /// Access tokens (hashes only). Without any, the server binds loopback only.
    pub tokens: Vec<TokenConfig>,
    /// Accept `cmd/fault` (fault injection, for tests only).
    pub fault_injection: bool,
}

/// Which plant the loop drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// The digital twin (docs/MODEL.md §7).
    Twin,
    /// The rig's microcontroller over a serial device (`[serial]`).
    Serial,
}

impl BackendKind {
    /// The name, as in the config and in `status.backend`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Twin => "twin",
            Self::Serial => "serial",
        }
    }
}

impl std::fmt::Display for BackendKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Where the loop's angle comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MeasurementKind {
    /// Camera frames through iceoryx2 and the vision (`[camera]`).
    Camera,
    /// The backend's own angle: the twin's measurement model, or the angle a
    /// simulated board (`fingerlab-mcu-sim`) reports; no images.
    Twin,
}

/// How the server joins zenoh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ZenohMode {
    /// A peer: listens and connects, routes among its peers.
    Peer,
    /// A client of a router (or a peer) it connects to.
    Client,
}

impl ZenohMode {
    /// The name, as zenoh's configuration spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Peer => "peer",
            Self::Client => "client",
        }
    }
}

impl std::fmt::Display for ZenohMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            rig: "twin".into(),
            rate_hz: 30.0,
            backend: BackendKind::Twin,
            measurement: MeasurementKind::Camera,
            method: Method::Proposed,
            reference: "staircase".into(),
            gains: GainUpdate::default(),
            data_dir: PathBuf::from("data"),
            zenoh: ZenohConfig::default(),
            http: HttpConfig::default(),
            twin: TwinConfig::default(),
            serial: SerialConfig::default(),
            camera: CameraConfig::default(),
            safety: SafetyConfig::default(),
            lease: LeaseConfig::default(),
            realtime: RealtimeConfig::default(),
            recorder: RecorderConfig::default(),
            audit: AuditConfig::default(),
            tokens: Vec::new(),
            fault_injection: false,
        }
    }
}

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

    fn check(&self, rate_hz: f64) -> Result<(), ConfigError> {
        if !(16..=8192).contains(&self.width) || !(16..=8192).contains(&self.height) {
            return Err(ConfigError::Invalid("camera.width and camera.height must be in [16, 8192] px".into()));
        }
        if !(self.noise_sigma.is_finite() && self.noise_sigma >= 0.0) {
            return Err(ConfigError::Invalid("camera.noise_sigma must be >= 0".into()));
        }
        if rate_hz > 240.0 {
            return Err(ConfigError::Invalid(format!(
                "rate_hz = {rate_hz} is faster than a camera: with measurement = \"camera\" the loop runs at the frame rate (at most 240 Hz); \
                 use measurement = \"twin\" for faster loops"
            )));
        }
        if self.base_dir_rad.is_some_and(|b| !b.is_finite()) {
            return Err(ConfigError::Invalid("camera.base_dir_rad must be finite".into()));
        }
        if !(self.start_timeout_s > 0.0 && self.start_timeout_s <= 600.0) {
            return Err(ConfigError::Invalid("camera.start_timeout_s must be in (0, 600]".into()));
        }
        Ok(())
    }
}

/// zenoh session settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohConfig {
    /// `peer` or `client`.
    pub mode: ZenohMode,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Vec<String>,
    /// Endpoints to connect to (routers, other peers).
    pub connect: Vec<String>,
    /// Multicast scouting (off: peers are found through explicit endpoints).
    pub multicast_scouting: bool,
    /// Mutual TLS with the lab CA (`[zenoh.tls]`; `fingerlab-server
    /// lab-certs` makes the files): needed for any endpoint beyond loopback.
    pub tls: Option<ZenohTls>,
    /// Allow endpoints beyond loopback without TLS: anyone who reaches them
    /// reads the streams and can publish on them. Warned at every start.
    pub insecure: bool,
}

impl Default for ZenohConfig {
    fn default() -> Self {
        Self { mode: ZenohMode::Peer, listen: vec!["tcp/127.0.0.1:7447".into()], connect: vec![], multicast_scouting: false, tls: None, insecure: false }
    }
}

/// The certificate files of mutual TLS (PEM): this server's identity is its
/// certificate's common name, which the router's access control reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZenohTls {
    /// The lab CA that the other side's certificate must chain to.
    pub ca: PathBuf,
    /// This server's certificate (common name = the rig id).
    pub cert: PathBuf,
    /// Its private key.
    pub key: PathBuf,
}

impl ZenohConfig {
    /// Every endpoint beyond loopback is `tls/` with `[zenoh.tls]` set,
    /// unless `insecure`; the TLS files exist.
    pub(crate) fn check(&self) -> Result<(), ConfigError> {
        if let Some(t) = &self.tls {
            for (what, p) in [("ca", &t.ca), ("cert", &t.cert), ("key", &t.key)] {
                if !p.is_file() {
                    return Err(ConfigError::Invalid(format!("zenoh.tls.{what}: '{}' is not a readable file", p.display())));
                }
            }
        }
        if self.insecure {
            return Ok(());
        }
        for ep in self.listen.iter().chain(&self.connect) {
            if is_loopback_endpoint(ep) {
                continue;
            }
            if !ep.starts_with("tls/") || self.tls.is_none() {
                return Err(ConfigError::Invalid(format!(
                    "zenoh endpoint '{ep}' is beyond loopback: it must be tls/ with [zenoh.tls] set (ca, cert, key; \
                     `fingerlab-server lab-certs` makes them), or set zenoh.insecure = true to send the streams in clear"
                )));
            }
        }
        Ok(())
    }
}

/// HTTP interface and dashboard (docs/ARCHITECTURE.md, HTTP interface and Security).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HttpConfig {
    /// Serve HTTP at all.
    pub enabled: bool,
    /// Address to listen on (`host:port`); loopback only unless tokens are configured.
    pub listen: String,
    /// Largest request body (bytes): a reference upload; every other command has the protocol's 64 KiB.
    pub body_limit_bytes: usize,
    /// A request that takes longer is answered 408 (s); the stream is not limited.
    pub request_timeout_s: f64,
    /// Origins other sites' pages may call the API from (CORS); none by default.
    pub cors_origins: Vec<String>,
    /// A folder to serve the dashboard from instead of the one built into the
    /// binary (for dashboard development, e.g. `web/dist`); none by default.
    pub web_dir: Option<PathBuf>,
    /// Samples a stream client may fall behind by before its oldest are dropped (and counted).
    pub stream_queue: usize,
    /// HTTPS (`[http.tls]`): the certificate chain and key the server
    /// presents; needed for a `listen` beyond loopback. With it every
    /// response also carries HSTS (docs/HTTP.md, HTTPS).
    pub tls: Option<HttpTls>,
    /// Allow a `listen` beyond loopback without TLS: bearer tokens and
    /// everything else travel in clear. Warned at every start.
    pub insecure: bool,
}

/// The certificate files of HTTPS (PEM), e.g. a rig's certificate from
/// `fingerlab-server lab-certs --san ADDR` or one of the lab's own PKI.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HttpTls {
    /// The server's certificate, then any intermediates (its names must
    /// include the host or address clients use in the URL).
    pub cert: PathBuf,
    /// Its private key (PKCS#8, PKCS#1 or SEC1).
    pub key: PathBuf,
}

impl Default for HttpConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            listen: "127.0.0.1:8080".into(),
            body_limit_bytes: fingerlab_proto::validate::MAX_REFERENCE_BYTES,
            request_timeout_s: 30.0,
            cors_origins: vec![],
            web_dir: None,
            stream_queue: 8192,
            tls: None,
            insecure: false,
        }
    }
}

/// The twin backend.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TwinConfig {
    /// The twin's parameters (docs/MODEL.md §7), `[twin.plant]`.
    pub plant: TwinParams,
    /// Seed of a run that names none.
    pub seed: u64,
    /// Start every run from a fresh twin seeded with the run's seed, so a
    /// server run reproduces `fingerlab sim` with the same seed.
    pub reset_on_run: bool,
}

impl Default for TwinConfig {
    fn default() -> Self {
        Self { plant: TwinParams::default(), seed: 0, reset_on_run: true }
    }
}

/// The serial backend: the rig's microcontroller behind a USB serial device,
/// link protocol v1 (firmware/PROTOCOL.md); `deploy/serial.toml`
/// shows these defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SerialConfig {
    /// The device, e.g. `/dev/ttyACM0` (better a stable `/dev/serial/by-id/...` path).
    pub device: PathBuf,
    /// Baud rate.
    pub baud: u32,
    /// Send a HEARTBEAT when nothing else was sent for this long (s), while the loop lives.
    pub heartbeat_period_s: f64,
    /// The board vents to 0 kPa after this long without a valid frame (s; sent to it in CONFIG).
    pub vent_timeout_s: f64,
    /// A command's reply counts as lost after this long (s; at most half a loop period is waited).
    pub reply_timeout_s: f64,
    /// Try to open the device again this often while it is away (s).
    pub reconnect_interval_s: f64,
    /// The board's scaling of kPa to its DAC/PWM output.
    pub scaling: SerialScaling,
}

impl Default for SerialConfig {
    fn default() -> Self {
        Self {
            device: PathBuf::from("/dev/ttyACM0"),
            baud: 115_200,
            heartbeat_period_s: 0.1,
            vent_timeout_s: 0.3,
            reply_timeout_s: 0.02,
            reconnect_interval_s: 0.2,
            scaling: SerialScaling::default(),
        }
    }
}

/// kPa to output counts on the board: `zero + kPa * (max - zero) / full_scale_kpa`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SerialScaling {
    /// The pressure the regulator gives at full output (kPa; SMC ITV0010: 100 kPa at 10 V).
    pub full_scale_kpa: f64,
    /// Output counts at full scale (4095: 12-bit DAC; 255: 8-bit PWM).
    pub output_max: u16,
    /// Output counts at 0 kPa.
    pub output_zero: u16,
}

impl Default for SerialScaling {
    fn default() -> Self {
        Self { full_scale_kpa: 100.0, output_max: 4095, output_zero: 0 }
    }
}

impl SerialConfig {
    /// What CONFIG tells the board.
    pub fn board_config(&self) -> fingerlab_link::BoardConfig {
        fingerlab_link::BoardConfig {
            vent_timeout_ms: (self.vent_timeout_s * 1e3).round() as u16,
            full_scale_centi_kpa: fingerlab_link::msg::centi_kpa(self.scaling.full_scale_kpa * 1e3),
            output_max: self.scaling.output_max,
            output_zero: self.scaling.output_zero,
        }
    }

    fn check(&self, u_max_kpa: f64) -> Result<(), ConfigError> {
        let bad = |m: String| Err(ConfigError::Invalid(format!("serial.{m}")));
        if self.device.as_os_str().is_empty() {
            return bad("device must be a path".into());
        }
        if self.baud == 0 {
            return bad("baud must be > 0".into());
        }
        if !(self.heartbeat_period_s > 0.0 && self.heartbeat_period_s <= 1.0) {
            return bad("heartbeat_period_s must be in (0, 1]".into());
        }
        // between set-points the link thread sends heartbeats while the loop lives
        if !(self.vent_timeout_s >= 2.0 * self.heartbeat_period_s && self.vent_timeout_s <= 10.0) {
            return bad(format!("vent_timeout_s must be in [{}, 10]: at least two heartbeat periods", 2.0 * self.heartbeat_period_s));
        }
        if !(self.reply_timeout_s > 0.0 && self.reply_timeout_s <= 1.0) {
            return bad("reply_timeout_s must be in (0, 1]".into());
        }
        if !(self.reconnect_interval_s > 0.0 && self.reconnect_interval_s <= 60.0) {
            return bad("reconnect_interval_s must be in (0, 60]".into());
        }
        let sc = &self.scaling;
        if !(sc.full_scale_kpa >= u_max_kpa && sc.full_scale_kpa <= 655.0) {
            return bad(format!("scaling.full_scale_kpa must be in [safety.u_max_kpa = {u_max_kpa}, 655]"));
        }
        if sc.output_max <= sc.output_zero {
            return bad("scaling.output_max must be above scaling.output_zero".into());
        }
        Ok(())
    }
}

/// The safety supervisor (docs/ARCHITECTURE.md, Safety).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Upper command limit (kPa); the regulator's range.
    pub u_max_kpa: f64,
    /// Largest command change per second (kPa/s).
    pub slew_kpa_per_s: f64,
    /// Consecutive silent backend periods that trip the safe state.
    pub backend_silent_periods: u32,
    /// How long the regulator may hold a stale command (ms): the deadline
    /// watchdog trips when no loop step has run for this long (time, not
    /// periods; docs/ARCHITECTURE.md, Safety, gives the figure).
    pub max_stale_command_ms: f64,
    /// Replaced by `max_stale_command_ms` (the deadline watchdog counts
    /// time, not periods): still read so that old files load, but ignored,
    /// and warned about at start.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deadline_miss_periods: Option<u32>,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self { u_max_kpa: 60.0, slew_kpa_per_s: 1000.0, backend_silent_periods: 3, max_stale_command_ms: 100.0, deadline_miss_periods: None }
    }
}

impl SafetyConfig {
    /// The deadline watchdog's time.
    pub fn max_stale_command(&self) -> std::time::Duration {
        std::time::Duration::from_secs_f64(self.max_stale_command_ms / 1e3)
    }

    /// The warning at start for a file that still sets `deadline_miss_periods`.
    pub fn deprecation_warning(&self) -> Option<String> {
        self.deadline_miss_periods.map(|n| {
            format!(
                "WARNING: safety.deadline_miss_periods = {n} is ignored: the deadline watchdog counts time, not periods; \
                 set safety.max_stale_command_ms (now {} ms) instead",
                self.max_stale_command_ms
            )
        })
    }
}

/// Control lease.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LeaseConfig {
    /// A lease expires after this long without a command from its holder
    /// (s); so does a place in line without news from its holder.
    pub timeout_s: f64,
    /// Turns (s): with `turn_s > 0` each holding of the lease is a turn of
    /// at most this long, and every turn's end (released, gone silent, run
    /// out, ended or taken over by an admin) resets the rig — the run
    /// stopped and recorded, 0 kPa, the configured reference, method and
    /// gains — before the next in line gets the lease. 0: no turns, no reset
    /// (the lease as before; the line still works).
    pub turn_s: f64,
    /// Warnings before a turn ends (s left): events, and the dashboard's countdown.
    pub warn_s: [f64; 2],
}

impl Default for LeaseConfig {
    fn default() -> Self {
        Self { timeout_s: 30.0, turn_s: 0.0, warn_s: [300.0, 60.0] }
    }
}

/// Loop thread scheduling (`server/src/rt.rs`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// `"auto"`: SCHED_FIFO 50 for the loop thread and memory locked where
    /// the process may (root, CAP_SYS_NICE, RLIMIT_RTPRIO), else the default
    /// scheduler and one warning; `0`: the default scheduler; `1`-`99`: that
    /// SCHED_FIFO level. The camera process and the vision thread run 10
    /// levels below the loop when it runs SCHED_FIFO.
    pub priority: crate::rt::Priority,
    /// Pin the loop thread to this CPU.
    pub cpu: Option<usize>,
    /// Sleep until this long before a deadline, then spin (us; at most
    /// 2000 and below the period: the bound on the CPU a real-time loop
    /// keeps from others).
    pub spin_us: u64,
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        Self { priority: crate::rt::Priority::Auto, cpu: None, spin_us: 200 }
    }
}

impl Serialize for crate::rt::Priority {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Auto => s.serialize_str("auto"),
            Self::Fixed(p) => s.serialize_i32(*p),
        }
    }
}

impl<'de> Deserialize<'de> for crate::rt::Priority {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Word(String),
            Level(i64),
        }
        let bad = || serde::de::Error::custom("realtime.priority must be \"auto\", 0 (the default scheduler) or a SCHED_FIFO level 1-99");
        match Raw::deserialize(d).map_err(|_| bad())? {
            Raw::Word(w) if w == "auto" => Ok(Self::Auto),
            Raw::Level(p) if (0..=99).contains(&p) => Ok(Self::Fixed(p as i32)),
            _ => Err(bad()),
        }
    }
}

/// Recorder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderConfig {
    /// Flush to the OS at least this often (s); a SIGKILL loses at most this much.
    pub flush_interval_s: f64,
    /// Write each run's `run.mcap` beside its CSV (for Foxglove, Lichtblick, MCAP readers).
    pub mcap: bool,
    /// Annotated camera frames into the MCAP per second (0: none; at most 5).
    pub camera_frames_hz: f64,
    /// Seconds of samples kept for a trip snapshot (`data/snapshots/`; 0: no snapshots; at most 60).
    pub trip_snapshot_s: f64,
    /// Trip snapshots kept: after each one the oldest beyond this many are
    /// removed, so that a rig that trips again and again cannot fill its disk
    /// (0: keep all).
    pub keep_snapshots: usize,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        Self { flush_interval_s: 0.5, mcap: true, camera_frames_hz: 0.0, trip_snapshot_s: 10.0, keep_snapshots: 100 }
    }
}

/// The audit log: every command, accepted or refused (docs/ARCHITECTURE.md, Audit log).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AuditConfig {
    /// `audit.jsonl` is rotated (to `audit.1.jsonl`, ...) before it grows past this many bytes.
    pub max_bytes: u64,
    /// Rotated files kept besides the current one (the oldest beyond are removed).
    pub keep: u32,
}

impl Default for AuditConfig {
    fn default() -> Self {
        Self { max_bytes: 10_000_000, keep: 4 }
    }
}

/// One access token, stored as its SHA-256.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TokenConfig {
    /// Who holds it (shown as the lease holder; never the token).
    pub name: String,
    /// `viewer`, `operator` or `admin` (any other word is refused when the
    /// file is read, with its line and the allowed roles).
    pub role: fingerlab_proto::Role,
    /// Hex SHA-256 of the token (`fingerlab-server hash-token`).
    pub sha256: String,
}

/// Whether a zenoh endpoint (or an HTTP `host:port`) is on loopback only.
pub fn is_loopback_endpoint(endpoint: &str) -> bool {
    let addr = endpoint.split_once('/').map(|(_, a)| a).unwrap_or(endpoint);
    let host = addr.split('#').next().unwrap_or(addr);
    let host = match host.rsplit_once(':') {
        Some((h, _)) => h,
        None => host,
    };
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host == "localhost" || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this configuration.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// serde's message with line and column.
        message: String,
    },
    /// A value is out of range.
    #[error("config: {0}")]
    Invalid(String),
}

impl ServerConfig {
    /// Loads a TOML file; fields it leaves out take their defaults.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.into(), source })?;
        toml::from_str(&text).map_err(|e| ConfigError::Parse { path: path.into(), message: e.to_string() })
    }

    /// The admissible gains at start.
    pub fn start_gains(&self) -> Result<Gains, ConfigError> {
        self.gains.apply(&Gains::default()).map_err(|e| ConfigError::Invalid(format!("gains.{}: {e}", e.field())))
    }

    /// Checks values that serde cannot.
    pub fn check(&self) -> Result<(), ConfigError> {
        fingerlab_proto::RigId::new(&self.rig).map_err(|e| ConfigError::Invalid(e.message))?;
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 1000.0) {
            return Err(ConfigError::Invalid(format!("rate_hz = {} must be in (0, 1000]", self.rate_hz)));
        }
        if self.measurement == MeasurementKind::Camera {
            self.camera.check(self.rate_hz)?;
        }
        if self.backend == BackendKind::Serial {
            self.serial.check(self.safety.u_max_kpa)?;
        }
        let s = &self.safety;
        if !(s.u_max_kpa > 0.0 && s.u_max_kpa <= 60.0) {
            return Err(ConfigError::Invalid(format!("safety.u_max_kpa = {} must be in (0, 60]", s.u_max_kpa)));
        }
        if !(s.slew_kpa_per_s > 0.0 && s.slew_kpa_per_s.is_finite()) {
            return Err(ConfigError::Invalid("safety.slew_kpa_per_s must be > 0".into()));
        }
        if s.backend_silent_periods == 0 || s.backend_silent_periods > 3 {
            return Err(ConfigError::Invalid("safety watchdogs must trip within 1 to 3 periods".into()));
        }
        // above: the board's own vent timeout (serial.vent_timeout_s, 0.3 s) is the next line of defence
        if !(s.max_stale_command_ms >= 1.0 && s.max_stale_command_ms <= 300.0) {
            return Err(ConfigError::Invalid(format!(
                "safety.max_stale_command_ms = {} must be in [1, 300] (the regulator's stale-command limit; docs/ARCHITECTURE.md, Safety)",
                s.max_stale_command_ms
            )));
        }
        if !(self.lease.timeout_s > 0.0 && self.lease.timeout_s.is_finite()) {
            return Err(ConfigError::Invalid("lease.timeout_s must be > 0".into()));
        }
        if !(self.recorder.flush_interval_s > 0.0 && self.recorder.flush_interval_s <= 1.0) {
            return Err(ConfigError::Invalid("recorder.flush_interval_s must be in (0, 1] (R4: at most 1 s lost)".into()));
        }
        if !(0.0..=5.0).contains(&self.recorder.camera_frames_hz) {
            return Err(ConfigError::Invalid("recorder.camera_frames_hz must be in [0, 5] (0: no frames in the MCAP)".into()));
        }
        if !(self.lease.turn_s.is_finite() && self.lease.turn_s >= 0.0) || self.lease.warn_s.iter().any(|w| !(w.is_finite() && *w > 0.0)) {
            return Err(ConfigError::Invalid("lease.turn_s must be >= 0 (0: no turns) and lease.warn_s two numbers of seconds > 0".into()));
        }
        if self.audit.max_bytes < 4096 || self.audit.keep > 100 {
            return Err(ConfigError::Invalid("audit.max_bytes must be at least 4096 and audit.keep at most 100".into()));
        }
        if !(0.0..=60.0).contains(&self.recorder.trip_snapshot_s) {
            return Err(ConfigError::Invalid("recorder.trip_snapshot_s must be in [0, 60] (0: no trip snapshots)".into()));
        }
        if let crate::rt::Priority::Fixed(p) = self.realtime.priority
            && !(0..=99).contains(&p)
        {
            return Err(ConfigError::Invalid("realtime.priority must be \"auto\", 0 (off) or 1-99".into()));
        }
        if self.realtime.spin_us > 2000 || self.realtime.spin_us as f64 >= 1e6 / self.rate_hz {
            return Err(ConfigError::Invalid("realtime.spin_us must be at most 2000 and below the loop period".into()));
        }
        for t in &self.tokens {
            if t.sha256.len() != 64 || !t.sha256.bytes().all(|b| b.is_ascii_hexdigit()) {
                return Err(ConfigError::Invalid(format!("token '{}': sha256 must be 64 hex digits", t.name)));
            }
        }
        self.http.check(self.tokens.is_empty())?;
        self.zenoh.check()?;
        if self.tokens.is_empty() {
            // connecting to a router beyond this machine opens the rig to the lab as much as listening does
            for ep in self.zenoh.listen.iter().chain(&self.zenoh.connect) {
                if !is_loopback_endpoint(ep) {
                    return Err(ConfigError::Invalid(format!(
                        "no tokens are configured, so the server binds loopback only; '{ep}' is not a loopback endpoint \
                         (configure [[tokens]] to listen beyond this machine)"
                    )));
                }
            }
        }
        self.start_gains()?;
        fingerlab_control::Twin::new(&self.twin.plant, 1.0 / self.rate_hz, 0).map_err(|e| ConfigError::Invalid(format!("twin: {e}")))?;
        Ok(())
    }
}

impl HttpConfig {
    /// The warning printed at every start (banner and log) while
    /// `insecure` is in effect: a `listen` beyond loopback without TLS.
    pub fn insecure_warning(&self) -> Option<String> {
        (self.enabled && self.insecure && self.tls.is_none() && !is_loopback_endpoint(&self.listen)).then(|| {
            format!(
                "WARNING: http.insecure = true: http.listen {} is beyond loopback without TLS; bearer tokens and everything else \
                 travel in clear to anyone on the path (set [http.tls] to serve HTTPS)",
                self.listen
            )
        })
    }

    pub(crate) fn check(&self, no_tokens: bool) -> Result<(), ConfigError> {
        if !self.enabled {
            return Ok(());
        }
        if self.listen.parse::<std::net::SocketAddr>().is_err() && !self.listen.starts_with("localhost:") {
            return Err(ConfigError::Invalid(format!("http.listen '{}' must be host:port, e.g. 127.0.0.1:8080", self.listen)));
        }
        if no_tokens && !is_loopback_endpoint(&self.listen) {
            return Err(ConfigError::Invalid(format!(
                "no tokens are configured, so the server binds loopback only; http.listen '{}' is not a loopback address \
                 (configure [[tokens]] to listen beyond this machine)",
                self.listen
            )));
        }
        if let Some(t) = &self.tls {
            for (what, p) in [("cert", &t.cert), ("key", &t.key)] {
                if !p.is_file() || std::fs::File::open(p).is_err() {
                    return Err(ConfigError::Invalid(format!("http.tls.{what}: '{}' is not a readable file", p.display())));
                }
            }
        }
        if self.tls.is_none() && !self.insecure && !is_loopback_endpoint(&self.listen) {
            return Err(ConfigError::Invalid(format!(
                "http.listen '{}' is beyond loopback: set [http.tls] (cert, key: PEM files; `fingerlab-server lab-certs --san ADDR` \
                 makes them) to serve HTTPS, or set http.insecure = true to send bearer tokens and data in clear",
                self.listen
            )));
        }
        let (lo, hi) = (fingerlab_proto::validate::MAX_COMMAND_BYTES, fingerlab_proto::validate::MAX_REFERENCE_BYTES);
        if !(lo..=hi).contains(&self.body_limit_bytes) {
            return Err(ConfigError::Invalid(format!("http.body_limit_bytes must be in [{lo}, {hi}]")));
        }
        if !(self.request_timeout_s > 0.0 && self.request_timeout_s <= 3600.0) {
            return Err(ConfigError::Invalid("http.request_timeout_s must be in (0, 3600]".into()));
        }
        for o in &self.cors_origins {
            let ok = (o.starts_with("http://") || o.starts_with("https://")) && !o.ends_with('/') && o.bytes().all(|b| b.is_ascii_graphic());
            if !ok {
                return Err(ConfigError::Invalid(format!("http.cors_origins: '{o}' must be an origin like https://lab.example.org")));
            }
        }
        if !(16..=1 << 20).contains(&self.stream_queue) {
            return Err(ConfigError::Invalid("http.stream_queue must be in [16, 1048576]".into()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deploy_twin_toml_mirrors_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/twin.toml");
        let loaded = ServerConfig::load(&path).unwrap();
        assert_eq!(loaded, ServerConfig::default());
        loaded.check().unwrap();
    }

    #[test]
    fn deploy_serial_toml_shows_the_serial_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/serial.toml");
        let loaded = ServerConfig::load(&path).unwrap();
        assert_eq!(loaded.backend, BackendKind::Serial);
        assert_eq!(loaded.serial, SerialConfig::default());
        loaded.check().unwrap();
        let mut c = loaded.clone();
        c.serial.vent_timeout_s = 0.15;
        assert!(c.check().unwrap_err().to_string().contains("serial.vent_timeout_s"));
        let mut c = loaded;
        c.serial.scaling.full_scale_kpa = 50.0;
        assert!(c.check().unwrap_err().to_string().contains("u_max_kpa"));
    }

    #[test]
    fn an_unknown_role_is_refused_naming_the_file_the_entry_and_the_roles() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("lab.toml");
        let hash = crate::auth::hash_token("secret");
        std::fs::write(
            &path,
            format!("[[tokens]]\nname = \"ada\"\nrole = \"operator\"\nsha256 = \"{hash}\"\n\n[[tokens]]\nname = \"bob\"\nrole = \"superuser\"\nsha256 = \"{hash}\"\n"),
        )
        .unwrap();
        let e = ServerConfig::load(&path).unwrap_err().to_string();
        for part in [path.display().to_string().as_str(), "line 8", "role = \"superuser\"", "viewer", "operator", "admin"] {
            assert!(e.contains(part), "'{part}' missing from: {e}");
        }
    }

    #[test]
    #[expect(clippy::field_reassign_with_default, reason = "each case is the default with one field spoilt")]
    fn bad_configs_are_refused() {
        let mut c = ServerConfig::default();
        c.zenoh.listen = vec!["tcp/0.0.0.0:7447".into()];
        assert!(c.check().unwrap_err().to_string().contains("loopback"));
        let mut c = ServerConfig::default();
        c.http.listen = "0.0.0.0:8080".into();
        assert!(c.check().unwrap_err().to_string().contains("loopback"));
        c.http.listen = "8080".into();
        assert!(c.check().unwrap_err().to_string().contains("host:port"));
        let mut c = ServerConfig::default();
        c.http.cors_origins = vec!["*".into()];
        assert!(c.check().is_err());
        let mut c = ServerConfig::default();
        c.rate_hz = 0.0;
        assert!(c.check().is_err());
        let mut c = ServerConfig::default();
        c.gains.kp = Some(2.0);
        assert!(c.check().unwrap_err().to_string().contains("Kp"));
        assert!(toml::from_str::<ServerConfig>("nonsense = 1").is_err());
        // words that are not one of the choices are refused when the file is read, naming the choices
        for (text, choices) in [("backend = \"usb\"", "`twin`"), ("measurement = \"laser\"", "`camera`"), ("[zenoh]\nmode = \"router\"", "`peer`")] {
            let e = toml::from_str::<ServerConfig>(text).unwrap_err().to_string();
            assert!(e.contains("unknown variant") && e.contains(choices), "{text}: {e}");
        }
    }

    #[test]
    #[expect(clippy::field_reassign_with_default, reason = "each case is the default with one field changed")]
    fn zenoh_beyond_loopback_needs_tls_or_insecure() {
        let dir = tempfile::tempdir().unwrap();
        let file = |n: &str| {
            let p = dir.path().join(n);
            std::fs::write(&p, "x").unwrap();
            p
        };
        let tls = ZenohTls { ca: file("ca.pem"), cert: file("finger1.pem"), key: file("finger1.key") };
        let mut c = ServerConfig::default();
        c.tokens = vec![TokenConfig { name: "ada".into(), role: fingerlab_proto::Role::Operator, sha256: "0".repeat(64) }];
        c.check().unwrap();
        c.zenoh.mode = ZenohMode::Client;
        c.zenoh.listen = vec![];
        c.zenoh.connect = vec!["tcp/10.0.0.1:7447".into()];
        assert!(c.check().unwrap_err().to_string().contains("tls/"));
        c.zenoh.connect = vec!["tls/10.0.0.1:7447".into()];
        assert!(c.check().unwrap_err().to_string().contains("[zenoh.tls]"), "tls/ without the files");
        c.zenoh.tls = Some(tls.clone());
        c.check().unwrap();
        c.zenoh.listen = vec!["tcp/0.0.0.0:7447".into()];
        assert!(c.check().is_err(), "a plain listener beside a TLS connection");
        c.zenoh.insecure = true;
        c.check().unwrap();
        c.zenoh.tls = Some(ZenohTls { key: dir.path().join("missing.key"), ..tls });
        assert!(c.check().unwrap_err().to_string().contains("zenoh.tls.key"));
        let parsed: ServerConfig =
            toml::from_str("[zenoh]\nmode = \"client\"\nconnect = [\"tls/10.0.0.1:7447\"]\n[zenoh.tls]\nca = \"a\"\ncert = \"b\"\nkey = \"c\"\n").unwrap();
        assert_eq!(parsed.zenoh.tls.unwrap().cert, PathBuf::from("b"));
    }

    #[test]
    fn http_beyond_loopback_needs_tls_or_insecure() {
        let dir = tempfile::tempdir().unwrap();
        let file = |n: &str| {
            let p = dir.path().join(n);
            std::fs::write(&p, "x").unwrap();
            p
        };
        let tls = HttpTls { cert: file("twin.pem"), key: file("twin.key") };
        let mut c = ServerConfig::default();
        // loopback in clear, as always
        c.check().unwrap();
        assert_eq!(c.http.insecure_warning(), None);
        c.tokens = vec![TokenConfig { name: "ada".into(), role: fingerlab_proto::Role::Operator, sha256: "0".repeat(64) }];
        c.http.listen = "0.0.0.0:8443".into();
        let e = c.check().unwrap_err().to_string();
        assert!(e.contains("http.listen '0.0.0.0:8443' is beyond loopback") && e.contains("[http.tls]") && e.contains("http.insecure = true"), "{e}");
        c.http.tls = Some(tls.clone());
        c.check().unwrap();
        assert_eq!(c.http.insecure_warning(), None);
        // the files must be there, named by their field
        c.http.tls = Some(HttpTls { cert: dir.path().join("missing.pem"), ..tls.clone() });
        let e = c.check().unwrap_err().to_string();
        assert!(e.contains("http.tls.cert") && e.contains("missing.pem"), "{e}");
        c.http.tls = Some(HttpTls { key: dir.path().to_path_buf(), ..tls.clone() });
        assert!(c.check().unwrap_err().to_string().contains("http.tls.key"), "a folder is not a key file");
        // insecure: accepted, and warned about
        c.http.tls = None;
        c.http.insecure = true;
        c.check().unwrap();
        let w = c.http.insecure_warning().expect("a warning");
        assert!(w.starts_with("WARNING: http.insecure = true") && w.contains("0.0.0.0:8443") && w.contains("in clear"), "{w}");
        // without tokens the server stays on loopback, TLS or not
        c.tokens.clear();
        c.http.tls = Some(tls);
        assert!(c.check().unwrap_err().to_string().contains("no tokens are configured"));
        // the table as a file spells it; a field it does not know is refused
        let parsed: ServerConfig = toml::from_str("[http]\nlisten = \"0.0.0.0:8443\"\n[http.tls]\ncert = \"a.pem\"\nkey = \"a.key\"\n").unwrap();
        assert_eq!(parsed.http.tls, Some(HttpTls { cert: "a.pem".into(), key: "a.key".into() }));
        assert!(!parsed.http.insecure);
        let e = toml::from_str::<ServerConfig>("[http.tls]\ncert = \"a\"\nkey = \"b\"\nca = \"c\"\n").unwrap_err().to_string();
        assert!(e.contains("unknown field `ca`"), "{e}");
    }

    #[test]
    fn realtime_priority_is_auto_a_level_or_off() {
        use crate::rt::Priority;
        let p = |t: &str| toml::from_str::<ServerConfig>(&format!("[realtime]\npriority = {t}\n")).map(|c| c.realtime.priority);
        assert_eq!(ServerConfig::default().realtime.priority, Priority::Auto);
        assert_eq!(p("\"auto\"").unwrap(), Priority::Auto);
        assert_eq!(p("0").unwrap(), Priority::Fixed(0));
        assert_eq!(p("50").unwrap(), Priority::Fixed(50));
        for bad in ["100", "-1", "\"max\"", "true"] {
            let e = p(bad).unwrap_err().to_string();
            assert!(e.contains("\"auto\", 0") && e.contains("1-99"), "{bad}: {e}");
        }
        let c = ServerConfig { realtime: RealtimeConfig { spin_us: 40_000, ..RealtimeConfig::default() }, ..ServerConfig::default() };
        assert!(c.check().unwrap_err().to_string().contains("spin_us"));
    }

    #[test]
    fn the_deadline_watchdog_takes_time_and_old_files_still_load() {
        let c = ServerConfig::default();
        assert_eq!(c.safety.max_stale_command(), std::time::Duration::from_millis(100));
        let mut bad = c.clone();
        bad.safety.max_stale_command_ms = 0.5;
        assert!(bad.check().unwrap_err().to_string().contains("max_stale_command_ms"));
        let old: ServerConfig = toml::from_str("[safety]\ndeadline_miss_periods = 3\n").unwrap();
        old.check().unwrap();
        assert!(old.safety.deprecation_warning().unwrap().contains("max_stale_command_ms"));
        assert_eq!(c.safety.deprecation_warning(), None);
        let mut bad = c;
        bad.camera.start_timeout_s = 0.0;
        assert!(bad.check().unwrap_err().to_string().contains("camera.start_timeout_s"));
    }

    #[test]
    fn loopback_endpoints() {
        assert!(is_loopback_endpoint("tcp/127.0.0.1:7447"));
        assert!(is_loopback_endpoint("tcp/[::1]:7447"));
        assert!(is_loopback_endpoint("tcp/localhost:7447"));
        assert!(is_loopback_endpoint("127.0.0.1:8080"));
        assert!(!is_loopback_endpoint("tcp/0.0.0.0:7447"));
        assert!(!is_loopback_endpoint("tcp/192.168.1.2:7447"));
    }
}
