//! `[http]`: the HTTP interface and dashboard, and its HTTPS.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::is_loopback_endpoint;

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
}
