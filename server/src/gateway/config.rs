//! `gateway.toml`: the gateway's zenoh session and HTTP listener, in the same
//! `[zenoh]` and `[http]` tables as a rig server's (docs/DEPLOY.md).
//!
//! ```toml
//! [zenoh]
//! mode = "client"
//! connect = ["tls/10.0.0.1:7447"]
//! [zenoh.tls]
//! ca = "/etc/fingerlab/certs/ca.pem"
//! cert = "/etc/fingerlab/certs/gateway.pem"
//! key = "/etc/fingerlab/certs/gateway.key"
//! [http]
//! listen = "0.0.0.0:8443"
//! [gateway]
//! query_timeout_s = 5.0
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, HttpConfig, ZenohConfig, ZenohMode};

/// The gateway's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GatewayConfig {
    /// The zenoh session: a client of the lab router (the default), never listening.
    pub zenoh: ZenohConfig,
    /// The HTTP(S) listener and the dashboard (`web_dir`, `cors_origins`, limits).
    pub http: HttpConfig,
    /// The gateway's own settings.
    pub gateway: GatewaySettings,
}

/// `[gateway]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GatewaySettings {
    /// How long a rig has to answer a query (s).
    pub query_timeout_s: f64,
    /// The host name its commands carry (the rig shows the lease holder as `ada (<name>) via zenoh`).
    pub name: String,
}

impl Default for GatewaySettings {
    fn default() -> Self {
        Self { query_timeout_s: 5.0, name: "gateway".into() }
    }
}

impl Default for GatewayConfig {
    fn default() -> Self {
        let zenoh = ZenohConfig { mode: ZenohMode::Client, listen: vec![], connect: vec!["tcp/127.0.0.1:7447".into()], ..ZenohConfig::default() };
        let http = HttpConfig { listen: "127.0.0.1:8090".into(), ..HttpConfig::default() };
        Self { zenoh, http, gateway: GatewaySettings::default() }
    }
}

impl GatewayConfig {
    /// Loads a TOML file; fields it leaves out take their defaults.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.into(), source })?;
        Self::parse(&text).map_err(|message| ConfigError::Parse { path: path.into(), message })
    }

    /// A configuration from TOML text. A `[zenoh]` table without `listen`
    /// listens on nothing (a rig server's default listener is not a
    /// gateway's: it only connects).
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut table: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
        if let Some(toml::Value::Table(z)) = table.get_mut("zenoh") {
            z.entry("listen").or_insert_with(|| toml::Value::Array(vec![]));
        }
        table.try_into().map_err(|e: toml::de::Error| e.to_string())
    }

    /// Checks what serde cannot, with the rules of a rig server (zenoh beyond
    /// loopback only over TLS; HTTP beyond loopback only over HTTPS) unless an
    /// `insecure` is set, which gives a warning line of the returned banner.
    pub fn check(&self) -> Result<Vec<String>, ConfigError> {
        let g = &self.gateway;
        if !(g.query_timeout_s.is_finite() && g.query_timeout_s > 0.0 && g.query_timeout_s <= 600.0) {
            return Err(ConfigError::Invalid(format!("gateway.query_timeout_s = {} must be in (0, 600]", g.query_timeout_s)));
        }
        fingerlab_proto::validate::client_name(&g.name).map_err(|e| ConfigError::Invalid(format!("gateway.name '{}': {}", g.name, e.message)))?;
        if !self.zenoh.listen.is_empty() {
            return Err(ConfigError::Invalid("zenoh.listen: a gateway does not listen for zenoh; it connects to the lab router (zenoh.connect)".into()));
        }
        if self.zenoh.connect.is_empty() {
            return Err(ConfigError::Invalid("zenoh.connect: name the lab router, e.g. [\"tls/10.0.0.1:7447\"]".into()));
        }
        self.zenoh.check()?;
        // the rigs hold the tokens: the gateway may listen beyond loopback, with the rules for HTTP there
        self.http.check(false)?;
        let mut banner: Vec<String> = self.http.insecure_warning().into_iter().collect();
        if self.zenoh.insecure {
            banner.push("WARNING: zenoh.insecure = true: the gateway's zenoh link may be unencrypted; anyone on the path reads the streams".into());
        }
        Ok(banner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_module_s_example_loads() {
        let doc = include_str!("config.rs");
        let start = doc.find("//! ```toml\n").unwrap() + 12;
        let end = doc[start..].find("//! ```").unwrap() + start;
        let toml_text: String = doc[start..end].lines().map(|l| l.strip_prefix("//! ").unwrap_or("")).collect::<Vec<_>>().join("\n");
        let c = GatewayConfig::parse(&toml_text).unwrap();
        assert_eq!(c.zenoh.mode, ZenohMode::Client);
        assert_eq!(c.gateway.query_timeout_s, 5.0);
        // no `listen` in [zenoh]: a gateway listens on nothing
        assert!(c.zenoh.listen.is_empty());
        assert!(GatewayConfig::parse("[zenoh]\nmode = \"client\"\nconnect = [\"tcp/127.0.0.1:7447\"]\n").unwrap().check().is_ok());
    }

    #[test]
    fn bad_settings_are_refused_with_what_to_set() {
        let mut c = GatewayConfig::default();
        assert!(c.check().is_ok());
        c.zenoh.listen = vec!["tcp/127.0.0.1:7447".into()];
        assert!(c.check().unwrap_err().to_string().contains("zenoh.connect"));
        c = GatewayConfig::default();
        c.zenoh.connect = vec!["tcp/10.0.0.1:7447".into()];
        assert!(c.check().unwrap_err().to_string().contains("tls/"), "plain tcp beyond loopback");
        c = GatewayConfig { gateway: GatewaySettings { query_timeout_s: 0.0, ..GatewaySettings::default() }, ..GatewayConfig::default() };
        assert!(c.check().unwrap_err().to_string().contains("query_timeout_s"));
        c = GatewayConfig { gateway: GatewaySettings { name: "a b".into(), ..GatewaySettings::default() }, ..GatewayConfig::default() };
        assert!(c.check().unwrap_err().to_string().contains("gateway.name"));
        assert!(GatewayConfig::parse("[gateway]\nnope = 1\n").is_err(), "unknown keys are refused");
    }
}
