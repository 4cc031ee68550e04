//! The checks of values that serde cannot make: ranges, files that must
//! exist, and the security policy (nothing beyond loopback without tokens,
//! nor in clear unless asked for).

use super::{BackendKind, CameraConfig, ConfigError, HttpConfig, MeasurementKind, SerialConfig, ServerConfig, ZenohConfig};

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

impl ServerConfig {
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

impl CameraConfig {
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

impl SerialConfig {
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

impl HttpConfig {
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
