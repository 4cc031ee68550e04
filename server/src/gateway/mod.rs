//! The lab gateway (docs/ARCHITECTURE.md, Across hosts; docs/HTTP.md, Many rigs):
//! one HTTP(S) entry point for every rig a lab's zenoh network reaches —
//! the HTTP API under `/api/v1/rigs/{rig}/...`, the WebSocket stream, and the
//! dashboard with its lab page — while the rigs stay on the lab network.
//! `fingerlab-server gateway --config gateway.toml`.
//!
//! It has no backend and no private channel to the rigs: it is a zenoh
//! client of the interface in docs/ZENOH.md, as the CLI is. Reads are the
//! rigs' queries; the stream is their `angle`, `pressure`, `state` and
//! `events` subscribed per WebSocket; a write is the rig's `cmd/*` query
//! with a command proof made from the caller's bearer token
//! (`fingerlab_proto::sign`), and only a reply the rig proved with that key
//! is passed back — a peer answering in the rig's place gets
//! `rig.unproven_reply`. The bearer token reaches the gateway over HTTPS
//! and goes no further (docs/DEPLOY.md, threat model: the gateway is the
//! lab's, trusted like the rigs; it keeps no token).
//!
//! - [`config`], the configuration: `gateway.toml`;
//! - [`rigs`], the zenoh side: discovery, reads, proven commands;
//! - [`routes`], the HTTP side;
//! - [`stream`], the WebSocket stream from the rig's zenoh streams.

pub mod config;
pub mod rigs;
pub mod routes;
pub mod stream;

use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;

pub use config::GatewayConfig;

/// A running gateway.
pub struct Gateway {
    runtime: Option<tokio::runtime::Runtime>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    /// The HTTP address it listens on.
    pub local_addr: std::net::SocketAddr,
    /// What it prints at start.
    pub banner: Vec<String>,
}

impl Gateway {
    /// Checks the configuration, opens the zenoh session and binds the listener (errors now, not later).
    pub fn start(cfg: GatewayConfig) -> anyhow::Result<Self> {
        let banner = cfg.check()?;
        for line in banner.iter().filter(|l| l.starts_with("WARNING")) {
            tracing::warn!("{line}");
        }
        let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).thread_name("gateway").enable_all().build()?;
        let zcfg = crate::zenoh_adapter::zenoh_config(&cfg.zenoh)?;
        let session = runtime.block_on(async { zenoh::open(zcfg).await }).map_err(|e| anyhow::anyhow!("cannot open the zenoh session: {e}"))?;
        let dashboard = crate::http::dashboard::Source::from_config(cfg.http.web_dir.as_deref())?;
        // certificate errors now, before anything listens
        let tls = cfg.http.tls.as_ref().map(crate::http::tls::server_config).transpose()?;
        let listener = std::net::TcpListener::bind(&cfg.http.listen).with_context(|| format!("http: cannot listen on {}", cfg.http.listen))?;
        listener.set_nonblocking(true)?;
        let local_addr = listener.local_addr()?;
        let rigs = rigs::Rigs::new(session, Duration::from_secs_f64(cfg.gateway.query_timeout_s), cfg.gateway.name.clone());
        let state = Arc::new(routes::Gw { rigs, http: cfg.http.clone(), dashboard });
        let router = routes::router(state);
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let listener = {
            let _guard = runtime.enter();
            tokio::net::TcpListener::from_std(listener)?
        };
        runtime.spawn(async move {
            let stopped = async {
                let _ = stopped.await;
            };
            if let Err(e) = crate::http::tls::serve(listener, router, tls, stopped).await {
                tracing::error!("gateway http server ended: {e}");
            }
        });
        let mut banner = banner;
        let scheme = if cfg.http.tls.is_some() { "https" } else { "http" };
        banner.push(format!("gateway: lab page {scheme}://{local_addr}/, zenoh {:?} {}", cfg.zenoh.mode, cfg.zenoh.connect.join(", ")));
        if cfg.http.tls.is_some() {
            banner.push("https: HSTS on every response".into());
        }
        Ok(Self { runtime: Some(runtime), stop: Some(stop), local_addr, banner })
    }

    /// Stops serving and closes the zenoh session.
    pub fn shutdown(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(Duration::from_millis(500));
        }
    }
}
