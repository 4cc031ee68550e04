//! `[zenoh]`: how the server joins zenoh, and its mutual TLS.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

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
