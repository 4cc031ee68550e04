//! The HTTP adapter (docs/ARCHITECTURE.md, HTTP interface and Security): REST under
//! `/api/v1` mirroring the zenoh commands and queries through the same
//! [`Handler`], the WebSocket stream, camera snapshots, runs and downloads,
//! `/metrics`, the OpenAPI document generated from the routes, and the
//! dashboard at `/`.
//!
//! Every response, whatever produced it (a route, a refusal, a 404, a
//! timeout, the dashboard's files, a refused WebSocket upgrade), carries the
//! security headers of [`SECURITY_HEADERS`] (docs/ARCHITECTURE.md, Security; docs/QUALITY.md
//! R8): a strict Content-Security-Policy, `nosniff` and no referrer. Over
//! HTTPS ([`tls`], `[http.tls]`) every response also carries [`tls::HSTS`].
//!
//! It runs on its own small tokio runtime beside the zenoh adapter; the loop
//! never waits for it (the stream is a subscriber of the telemetry hub, with
//! a queue of its own, read by a thread that feeds the per-client rings).
//!
//! - [`api`]: the routes and their OpenAPI annotations;
//! - [`reply`]: bodies, bearer tokens, error codes to HTTP statuses;
//! - [`stream`]: the WebSocket hub, decimated per client, bounded queues;
//! - [`metrics`]: the Prometheus text;
//! - [`dashboard`]: the dashboard's files, built in or from `http.web_dir`;
//! - [`tls`]: serving the router, plain or HTTPS.

pub mod api;
pub mod dashboard;
pub mod metrics;
pub mod reply;
pub mod stream;
pub mod tls;

use std::sync::{Arc, OnceLock};
use std::time::Duration;

use anyhow::Context;
use axum::http::{HeaderName, HeaderValue, Method, StatusCode};
use fingerlab_proto::{ErrorCode, ProtoError};
use tower_http::cors::{AllowOrigin, CorsLayer};
use tower_http::set_header::SetResponseHeaderLayer;
use tower_http::timeout::TimeoutLayer;

use crate::config::{HttpConfig, ServerConfig};
use crate::handler::Handler;
use crate::rt_loop::LoopShared;
use crate::runs::Runs;
use crate::telemetry::Telemetry;
use dashboard::Source;
use stream::StreamHub;

/// The Content-Security-Policy of every response. Scripts, styles, images
/// and connections come from this server only: no inline script or style, no
/// `eval`, no plugin, no `<base>`, no framing by another page, forms post
/// nowhere (the login form is handled by the script). Camera frames are shown
/// from `blob:` URLs. Trusted Types with no policy make every HTML-parsing
/// sink (`innerHTML` and its kin) throw in browsers that enforce them, so a
/// dashboard bug that would insert data as markup fails loudly instead.
/// uPlot sets element styles through the CSSOM (`el.style.x = ..`), which
/// `style-src` does not govern.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob:; \
    connect-src 'self'; font-src 'self'; manifest-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'; \
    object-src 'none'; require-trusted-types-for 'script'; trusted-types 'none'";

/// The headers every response carries (names and values).
pub const SECURITY_HEADERS: [(&str, &str); 4] = [
    ("content-security-policy", CONTENT_SECURITY_POLICY),
    ("x-content-type-options", "nosniff"),
    ("referrer-policy", "no-referrer"),
    // for browsers that predate `frame-ancestors`
    ("x-frame-options", "DENY"),
];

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
    /// The trip snapshots.
    pub snapshots: Runs,
    /// The camera's latest annotated frame (`None`: no camera configured).
    pub camera: Option<CameraSnapshot>,
    /// The OpenAPI document (set once the router is built).
    pub openapi: OnceLock<String>,
    /// Where the dashboard's files come from.
    pub dashboard: Source,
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
    let _ = app.openapi.set(openapi_json(&openapi));
    let cfg = &app.config.http;
    // an unknown path under /api/ is a JSON 404, never the dashboard's page
    let router = api.route("/api/{*rest}", axum::routing::any(api::not_found)).method_not_allowed_fallback(api::method_not_allowed);
    let router = router.fallback_service(dashboard::service(&app.dashboard, dashboard::Home::Rig));
    let router =
        router.with_state(app.clone()).layer(TimeoutLayer::with_status_code(StatusCode::REQUEST_TIMEOUT, Duration::from_secs_f64(cfg.request_timeout_s)));
    let router = with_rig_routes(router, app.clone());
    (with_security_headers(with_cors(router, cfg)), openapi)
}

/// The lab's routes on a single-rig server (docs/HTTP.md, Many rigs):
/// `/api/v1/rigs/<this rig>/...` is
/// `/api/v1/...`, so that the dashboard and scripts address a rig the same
/// way here and through a gateway. Another rig's id is `rig.unknown`.
fn with_rig_routes(inner: axum::Router, app: AppState) -> axum::Router {
    use axum::extract::{Path, Request};
    use tower::ServiceExt;
    let forward = inner.clone();
    inner.route(
        "/api/v1/rigs/{rig}/{*rest}",
        axum::routing::any(move |Path((rig, rest)): Path<(String, String)>, mut req: Request| {
            let (own, inner) = (app.config.rig.clone(), forward.clone());
            async move {
                if rig != own {
                    return reply::error(&ProtoError::new(ErrorCode::RigUnknown, format!("this server is rig '{own}'; there is no rig '{rig}' here")));
                }
                let query = req.uri().query().map(|q| format!("?{q}")).unwrap_or_default();
                match format!("/api/v1/{rest}{query}").parse() {
                    Ok(uri) => *req.uri_mut() = uri,
                    Err(_) => return reply::error(&ProtoError::new(ErrorCode::HttpNotFound, format!("no route /api/v1/rigs/{rig}/{rest}"))),
                }
                // routed afresh: only what the connection gave (the peer, a WebSocket's upgrade), not
                // this route's matched parameters, which the inner route's `Path` would see as its own
                let mut old = std::mem::take(req.extensions_mut());
                if let Some(peer) = old.remove::<axum::extract::ConnectInfo<std::net::SocketAddr>>() {
                    req.extensions_mut().insert(peer);
                }
                if let Some(upgrade) = old.remove::<hyper::upgrade::OnUpgrade>() {
                    req.extensions_mut().insert(upgrade);
                }
                match inner.oneshot(req).await {
                    Ok(r) => r,
                    Err(never) => match never {},
                }
            }
        }),
    )
}

/// One rig of `/api/v1/rigs`: its id and its status (null when it did not answer).
#[derive(serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct RigEntry {
    /// The rig id.
    pub rig: String,
    /// Its `status`, or null when it did not answer in time.
    pub status: Option<fingerlab_proto::StatusMsg>,
}

/// The OpenAPI document as `/api/v1/openapi.json` serves it (and as
/// `web/openapi.json`, from which the dashboard's types are generated, holds it).
pub fn openapi_json(openapi: &utoipa::openapi::OpenApi) -> String {
    serde_json::to_string_pretty(openapi).unwrap_or_default()
}

/// [`SECURITY_HEADERS`] on every response, set last so that nothing inside
/// (a route, a fallback, CORS, the timeout) can leave them out.
pub(crate) fn with_security_headers(mut router: axum::Router) -> axum::Router {
    for (name, value) in SECURITY_HEADERS {
        router = router.layer(SetResponseHeaderLayer::overriding(HeaderName::from_static(name), HeaderValue::from_static(value)));
    }
    router
}

/// CORS: closed (no headers, browsers refuse other sites) unless origins are configured.
pub(crate) fn with_cors(router: axum::Router, cfg: &HttpConfig) -> axum::Router {
    if cfg.cors_origins.is_empty() {
        return router;
    }
    let origins: Vec<HeaderValue> = cfg.cors_origins.iter().filter_map(|o| HeaderValue::from_str(o).ok()).collect();
    router.layer(CorsLayer::new().allow_origin(AllowOrigin::list(origins)).allow_methods([Method::GET, Method::POST]).allow_headers([
        axum::http::header::AUTHORIZATION,
        axum::http::header::CONTENT_TYPE,
        HeaderName::from_static(reply::CLIENT_HEADER),
    ]))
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
        let dashboard = Source::from_config(cfg.web_dir.as_deref())?;
        // certificate errors now, before anything listens
        let tls = cfg.tls.as_ref().map(tls::server_config).transpose()?;
        if dashboard == Source::Embedded && !dashboard::is_built() {
            tracing::warn!("the dashboard is not built into this server: / says how to build it");
        }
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
            snapshots: Runs::snapshots(&config.data_dir),
            handler,
            shared,
            hub: hub.clone(),
            config: config.clone(),
            camera,
            openapi: OnceLock::new(),
            dashboard,
        });
        let (router, _) = router(app);
        let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).thread_name("http").enable_all().build()?;
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let listener = {
            let _guard = runtime.enter();
            tokio::net::TcpListener::from_std(listener)?
        };
        runtime.spawn(async move {
            let serve = tls::serve(listener, router, tls, async {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// `web/openapi.json` is what the dashboard's TypeScript types are
    /// generated from (`npm run build`): it must be the document this server
    /// serves. After a change of the API, write it anew with
    /// `FINGERLAB_UPDATE_OPENAPI=1 cargo test -p fingerlab-server openapi_snapshot`.
    #[test]
    fn openapi_snapshot_for_the_dashboard_is_current() {
        let served = openapi_json(&api::routes().split_for_parts().1);
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../web/openapi.json");
        if std::env::var_os("FINGERLAB_UPDATE_OPENAPI").is_some() {
            std::fs::write(&path, format!("{served}\n")).unwrap();
        }
        let snapshot = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            snapshot.trim_end() == served,
            "web/openapi.json differs from the document the server serves; write it anew with \
             FINGERLAB_UPDATE_OPENAPI=1 cargo test -p fingerlab-server openapi_snapshot, then npm run build in web/"
        );
    }

    #[test]
    fn the_csp_is_strict() {
        let d: Vec<&str> = CONTENT_SECURITY_POLICY.split(';').map(str::trim).collect();
        for want in ["default-src 'none'", "script-src 'self'", "style-src 'self'", "frame-ancestors 'none'", "object-src 'none'", "base-uri 'none'"] {
            assert!(d.contains(&want), "{want} missing from {CONTENT_SECURITY_POLICY}");
        }
        assert!(!CONTENT_SECURITY_POLICY.contains("unsafe"), "{CONTENT_SECURITY_POLICY}");
        // header values must be valid, or the layer could not be built
        for (name, value) in SECURITY_HEADERS {
            HeaderName::from_static(name);
            HeaderValue::from_static(value);
        }
    }
}
