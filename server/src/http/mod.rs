//! The HTTP adapter (system.md, HTTP interface and Security): REST under
//! `/api/v1` mirroring the zenoh commands and queries through the same
//! [`Handler`], the WebSocket stream, camera snapshots, runs and downloads,
//! `/metrics`, the OpenAPI document generated from the routes, and the
//! dashboard at `/`.
//!
//! It runs on its own small tokio runtime beside the zenoh adapter; the loop
//! never waits for it (the stream is a subscriber of the telemetry hub, with
//! a queue of its own, read by a thread that feeds the per-client rings).
//!
//! - [`api`]: the routes and their OpenAPI annotations;
//! - [`reply`]: bodies, bearer tokens, error codes to HTTP statuses;
//! - [`stream`]: the WebSocket hub, decimated per client, bounded queues;
//! - [`metrics`]: the Prometheus text.

pub mod api;
pub mod metrics;
pub mod reply;
pub mod stream;

use std::sync::{Arc, OnceLock};
use std::time::Duration;

use anyhow::Context;
use axum::http::{HeaderName, HeaderValue, Method, StatusCode};
use tower_http::cors::{AllowOrigin, CorsLayer};
use tower_http::services::{ServeDir, ServeFile};
use tower_http::timeout::TimeoutLayer;

use crate::config::{HttpConfig, ServerConfig};
use crate::handler::Handler;
use crate::rt_loop::LoopShared;
use crate::telemetry::Telemetry;
use crate::runs::Runs;
use stream::StreamHub;

/// The latest camera frame as a JPEG with the detected markers drawn, if there is one.
pub type CameraSnapshot = Arc<dyn Fn() -> Option<Vec<u8>> + Send + Sync>;

/// What every route reads.
pub struct App {
    /// The one command handler.
    pub handler: Arc<Handler>,
    /// Loop counters and the lateness histogram.
    pub shared: Arc<LoopShared>,
    /// The stream hub.
    pub hub: Arc<StreamHub>,
    /// The configuration.
    pub config: Arc<ServerConfig>,
    /// The run archive.
    pub runs: Runs,
    /// The camera's latest annotated frame (`None`: no camera configured).
    pub camera: Option<CameraSnapshot>,
    /// The OpenAPI document (set once the router is built).
    pub openapi: OnceLock<String>,
}

/// Shared state of the routes.
pub type AppState = Arc<App>;

/// The running HTTP server.
pub struct HttpAdapter {
    runtime: Option<tokio::runtime::Runtime>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    /// The address it listens on (the port is known even when 0 was asked for).
    pub local_addr: std::net::SocketAddr,
    /// The stream hub (fed from the telemetry hub).
    pub hub: Arc<StreamHub>,
    feeder: Option<std::thread::JoinHandle<()>>,
}

/// The router and its OpenAPI document, from one list of routes.
pub fn router(app: AppState) -> (axum::Router, utoipa::openapi::OpenApi) {
    let (api, openapi) = api::routes().split_for_parts();
    let _ = app.openapi.set(serde_json::to_string_pretty(&openapi).unwrap_or_default());
    let cfg = &app.config.http;
    let mut router = api.fallback(api::not_found);
    let index = cfg.web_dir.join("index.html");
    router = if index.exists() {
        router.fallback_service(ServeDir::new(&cfg.web_dir).append_index_html_on_directories(true).fallback(ServeFile::new(index)))
    } else {
        router.fallback(api::no_dashboard)
    };
    let router = router.with_state(app.clone()).layer(TimeoutLayer::with_status_code(
        StatusCode::REQUEST_TIMEOUT,
        Duration::from_secs_f64(cfg.request_timeout_s),
    ));
    (with_cors(router, cfg), openapi)
}

/// CORS: closed (no headers, browsers refuse other sites) unless origins are configured.
fn with_cors(router: axum::Router, cfg: &HttpConfig) -> axum::Router {
    if cfg.cors_origins.is_empty() {
        return router;
    }
    let origins: Vec<HeaderValue> = cfg.cors_origins.iter().filter_map(|o| HeaderValue::from_str(o).ok()).collect();
    router.layer(
        CorsLayer::new()
            .allow_origin(AllowOrigin::list(origins))
            .allow_methods([Method::GET, Method::POST])
            .allow_headers([axum::http::header::AUTHORIZATION, axum::http::header::CONTENT_TYPE, HeaderName::from_static(reply::CLIENT_HEADER)]),
    )
}

impl HttpAdapter {
    /// Binds the listener (errors now, not later) and serves on a runtime of its own.
    pub fn start(
        config: Arc<ServerConfig>,
        handler: Arc<Handler>,
        shared: Arc<LoopShared>,
        camera: Option<CameraSnapshot>,
        telemetry: crossbeam_channel::Receiver<Telemetry>,
    ) -> anyhow::Result<Self> {
        let cfg = &config.http;
        let listener = std::net::TcpListener::bind(&cfg.listen).with_context(|| format!("http: cannot listen on {}", cfg.listen))?;
        listener.set_nonblocking(true)?;
        let local_addr = listener.local_addr()?;
        let hub = Arc::new(StreamHub::new(cfg.stream_queue));
        handler.add_outlet(hub.clone());
        // the stream's queue of the telemetry hub, into the per-client rings
        let feed = hub.clone();
        let feeder = std::thread::Builder::new().name("http-telemetry".into()).spawn(move || {
            for t in telemetry {
                feed.sample(&t);
            }
        })?;
        let app = Arc::new(App {
            runs: Runs::new(&config.data_dir),
            handler,
            shared,
            hub: hub.clone(),
            config: config.clone(),
            camera,
            openapi: OnceLock::new(),
        });
        let (router, _) = router(app);
        let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).thread_name("http").enable_all().build()?;
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let listener = {
            let _guard = runtime.enter();
            tokio::net::TcpListener::from_std(listener)?
        };
        runtime.spawn(async move {
            let serve = axum::serve(listener, router.into_make_service_with_connect_info::<std::net::SocketAddr>()).with_graceful_shutdown(async {
                let _ = stopped.await;
            });
            if let Err(e) = serve.await {
                tracing::error!("http server ended: {e}");
            }
        });
        Ok(Self { runtime: Some(runtime), stop: Some(stop), local_addr, hub, feeder: Some(feeder) })
    }

    /// Stops serving (open streams are dropped after a short grace).
    pub fn close(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(Duration::from_millis(500));
        }
        // the loop has ended by now: its queue is closed
        if let Some(f) = self.feeder.take() {
            let _ = f.join();
        }
    }
}
