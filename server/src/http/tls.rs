//! HTTPS for the HTTP interface (docs/HTTP.md, HTTPS; docs/DEPLOY.md, HTTPS):
//! rustls with the `ring` provider, the certificate chain and key of
//! `[http.tls]`, HTTP/1.1 only (what the router speaks; WebSocket upgrades
//! included).
//!
//! [`serve`] is the one place a router meets its listener, plain or TLS, so
//! that the rig server and any other process serving the same routes (a
//! gateway) behave alike: `ConnectInfo<SocketAddr>` for the routes, graceful
//! shutdown, and over TLS the HSTS header on every response.
//!
//! Handshakes run in tasks of their own, each with a deadline, at most
//! [`MAX_HANDSHAKES`] at once: a client that stalls its handshake, speaks
//! plain HTTP to the TLS port or sends garbage only loses its own connection
//! (it gets a TLS alert, never an HTTP reply), and the server goes on
//! accepting others.

use std::future::Future;
use std::io;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use axum::http::HeaderValue;
use axum::http::header::STRICT_TRANSPORT_SECURITY;
use axum::serve::{Listener, ListenerExt};
use rustls_pki_types::pem::PemObject;
use rustls_pki_types::{CertificateDer, PrivateKeyDer};
use tokio::net::{TcpListener, TcpStream};
use tokio::task::JoinSet;
use tokio_rustls::TlsAcceptor;
use tokio_rustls::server::TlsStream;
use tower_http::set_header::SetResponseHeaderLayer;

use crate::config::{HttpConfig, HttpTls};

/// `Strict-Transport-Security` of every response [`serve`] sends over TLS:
/// a browser that saw it uses HTTPS only for this host for a year
/// (docs/HTTP.md, HTTPS). Never sent over plain HTTP, where it means nothing.
pub const HSTS: &str = "max-age=31536000";

/// A handshake that has not finished after this long is dropped.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// Handshakes in progress at once; beyond that, new connections wait in the
/// kernel's backlog until one finishes.
pub const MAX_HANDSHAKES: usize = 256;

/// The rustls configuration of an HTTPS listener: the PEM certificate chain
/// of `tls.cert` (the server's certificate first) and the PEM private key of
/// `tls.key`, protocol versions TLS 1.2 and 1.3, ALPN `http/1.1`. Errors
/// name the field and the file.
pub fn server_config(tls: &HttpTls) -> anyhow::Result<Arc<rustls::ServerConfig>> {
    let certs = CertificateDer::pem_file_iter(&tls.cert)
        .and_then(|it| it.collect::<Result<Vec<_>, _>>())
        .with_context(|| format!("http.tls.cert: cannot read a PEM certificate chain from '{}'", tls.cert.display()))?;
    if certs.is_empty() {
        anyhow::bail!("http.tls.cert: '{}' holds no PEM certificate", tls.cert.display());
    }
    let key = PrivateKeyDer::from_pem_file(&tls.key)
        .with_context(|| format!("http.tls.key: cannot read a PEM private key (PKCS#8, PKCS#1 or SEC1) from '{}'", tls.key.display()))?;
    let provider = ring_provider();
    let mut config = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .context("http.tls: no TLS protocol version available")?
        .with_no_client_auth()
        .with_single_cert(certs, key)
        .with_context(|| {
            format!(
                "http.tls: the key '{}' cannot be used with the certificate '{}' (not its key, or of a kind rustls refuses)",
                tls.key.display(),
                tls.cert.display()
            )
        })?;
    config.alpn_protocols = vec![b"http/1.1".to_vec()];
    Ok(Arc::new(config))
}

/// Serves `router` on `listener` until `shutdown` resolves, then lets open
/// requests finish: plain HTTP with `tls = None`, HTTPS otherwise (and then
/// every response also carries [`super::HSTS`]). The routes get the peer's
/// address as `ConnectInfo<SocketAddr>` either way, and WebSocket upgrades
/// work over both. A client's failed TLS handshake ends that connection
/// only. Returns when the server has stopped.
pub async fn serve(
    listener: TcpListener,
    router: axum::Router,
    tls: Option<Arc<rustls::ServerConfig>>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> io::Result<()> {
    match tls {
        None => axum::serve(listener, router.into_make_service_with_connect_info::<SocketAddr>()).with_graceful_shutdown(shutdown).await,
        Some(config) => {
            // set last, on every response (routes, fallbacks, refusals, upgrades)
            let router = router.layer(SetResponseHeaderLayer::overriding(STRICT_TRANSPORT_SECURITY, HeaderValue::from_static(HSTS)));
            // axum gives `ConnectInfo<L::Addr>` for a listener of ours through
            // its `TapIo` adapter (axum 0.8 connect_info.rs); the tap itself does nothing
            let listener = TlsListener::new(listener, config).tap_io(|_| {});
            axum::serve(listener, router.into_make_service_with_connect_info::<SocketAddr>()).with_graceful_shutdown(shutdown).await
        }
    }
}

/// The start banner's lines about an HTTP interface of `cfg` listening on
/// `local_addr`: where it is (`http://` or `https://`) and, while
/// `http.insecure` is in effect, its warning ([`HttpConfig::insecure_warning`]).
pub fn banner_lines(cfg: &HttpConfig, local_addr: SocketAddr) -> Vec<String> {
    let scheme = if cfg.tls.is_some() { "https" } else { "http" };
    let mut lines = vec![format!("http on {scheme}://{local_addr}/ : dashboard at /, API under /api/v1 (described at /api/v1/openapi.json)")];
    if let Some(t) = &cfg.tls {
        lines.push(format!("https: certificate {}, HSTS on every response", t.cert.display()));
    }
    lines.extend(cfg.insecure_warning());
    lines
}

/// rustls' `ring` provider.
#[expect(deprecated, reason = "ring, as zenoh's TLS uses it (no aws-lc-rs C build); rustls 0.23.48 deprecates it for lacking post-quantum key exchange")]
fn ring_provider() -> Arc<rustls::crypto::CryptoProvider> {
    Arc::new(rustls::crypto::ring::default_provider())
}

/// A TCP listener that hands out connections once their TLS handshake is done.
struct TlsListener {
    tcp: TcpListener,
    acceptor: TlsAcceptor,
    handshakes: JoinSet<Option<(TlsStream<TcpStream>, SocketAddr)>>,
}

impl TlsListener {
    /// TLS with `config` on `tcp`.
    fn new(tcp: TcpListener, config: Arc<rustls::ServerConfig>) -> Self {
        Self { tcp, acceptor: TlsAcceptor::from(config), handshakes: JoinSet::new() }
    }
}

impl Listener for TlsListener {
    type Io = TlsStream<TcpStream>;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (Self::Io, Self::Addr) {
        loop {
            tokio::select! {
                Some(done) = self.handshakes.join_next(), if !self.handshakes.is_empty() => {
                    if let Ok(Some(conn)) = done {
                        return conn;
                    }
                }
                accepted = self.tcp.accept(), if self.handshakes.len() < MAX_HANDSHAKES => match accepted {
                    Ok((tcp, peer)) => {
                        self.handshakes.spawn(handshake(self.acceptor.clone(), tcp, peer));
                    }
                    Err(e) => accept_error(e).await,
                },
            }
        }
    }

    fn local_addr(&self) -> io::Result<Self::Addr> {
        self.tcp.local_addr()
    }
}

/// One client's handshake, within [`HANDSHAKE_TIMEOUT`]; `None` if it failed
/// (logged at debug level: scanners and plain-HTTP clients are not news).
async fn handshake(acceptor: TlsAcceptor, tcp: TcpStream, peer: SocketAddr) -> Option<(TlsStream<TcpStream>, SocketAddr)> {
    match tokio::time::timeout(HANDSHAKE_TIMEOUT, acceptor.accept(tcp)).await {
        Ok(Ok(tls)) => Some((tls, peer)),
        Ok(Err(e)) => {
            tracing::debug!("https: TLS handshake with {peer} failed: {e}");
            None
        }
        Err(_) => {
            tracing::debug!("https: TLS handshake with {peer} did not finish within {HANDSHAKE_TIMEOUT:?}");
            None
        }
    }
}

/// A failed `accept`: a connection reset before it was taken is nothing; any
/// other error (out of file descriptors, say) is logged and waited out.
async fn accept_error(e: io::Error) {
    if matches!(e.kind(), io::ErrorKind::ConnectionRefused | io::ErrorKind::ConnectionAborted | io::ErrorKind::ConnectionReset) {
        return;
    }
    tracing::error!("https: accept failed: {e}; retrying in 1 s");
    tokio::time::sleep(Duration::from_secs(1)).await;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lab(dir: &std::path::Path) -> (std::path::PathBuf, std::path::PathBuf) {
        let args = crate::lab_certs::LabCertsArgs {
            out: dir.into(),
            rigs: vec!["twin".into()],
            clients: vec![],
            viewers: vec![],
            routers: vec!["router".into()],
            sans: vec!["127.0.0.1".into()],
            router_listen: "tls/127.0.0.1:7447".into(),
            router_connect: None,
            days: 1,
        };
        crate::lab_certs::run(&args).unwrap();
        crate::lab_certs::cert_files(dir, "twin")
    }

    #[test]
    fn the_banner_says_https_and_warns_while_insecure() {
        let addr: SocketAddr = "127.0.0.1:8443".parse().unwrap();
        let mut cfg = HttpConfig::default();
        let lines = banner_lines(&cfg, addr);
        assert!(lines[0].starts_with("http on http://127.0.0.1:8443/") && lines.len() == 1, "{lines:?}");
        cfg.tls = Some(HttpTls { cert: "twin.pem".into(), key: "twin.key".into() });
        let lines = banner_lines(&cfg, addr);
        assert!(lines[0].starts_with("http on https://127.0.0.1:8443/") && lines[1].contains("twin.pem") && lines[1].contains("HSTS"), "{lines:?}");
        cfg.tls = None;
        cfg.insecure = true;
        cfg.listen = "0.0.0.0:8443".into();
        let lines = banner_lines(&cfg, cfg.listen.parse().unwrap());
        assert!(lines.iter().any(|l| l.starts_with("WARNING: http.insecure = true")), "{lines:?}");
        assert_eq!(HeaderValue::from_static(HSTS), "max-age=31536000");
    }

    #[test]
    fn a_lab_certificate_loads_and_bad_files_are_refused_by_field() {
        let dir = tempfile::tempdir().unwrap();
        let (cert, key) = lab(dir.path());
        let c = server_config(&HttpTls { cert: cert.clone(), key: key.clone() }).unwrap();
        assert_eq!(c.alpn_protocols, vec![b"http/1.1".to_vec()]);
        // another identity's key does not fit the certificate
        let (_, other_key) = crate::lab_certs::cert_files(dir.path(), "router");
        let e = format!("{:#}", server_config(&HttpTls { cert: cert.clone(), key: other_key }).unwrap_err());
        assert!(e.contains("cannot be used with the certificate"), "{e}");
        // a key where the certificate should be, and the other way round
        let e = format!("{:#}", server_config(&HttpTls { cert: key.clone(), key: key.clone() }).unwrap_err());
        assert!(e.contains("http.tls.cert"), "{e}");
        let e = format!("{:#}", server_config(&HttpTls { cert: cert.clone(), key: cert.clone() }).unwrap_err());
        assert!(e.contains("http.tls.key"), "{e}");
        let e = format!("{:#}", server_config(&HttpTls { cert: dir.path().join("missing.pem"), key }).unwrap_err());
        assert!(e.contains("http.tls.cert") && e.contains("missing.pem"), "{e}");
    }
}
