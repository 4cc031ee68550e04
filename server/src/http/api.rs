//! The routes (docs/ARCHITECTURE.md, HTTP interface). Every write goes through
//! [`Handler::command`](crate::handler::Handler::command) exactly as a zenoh
//! query does (rights, lease, validation, change), so codes and sentences are
//! the same; reads call the same handler queries. Each route carries its
//! OpenAPI annotation and is registered once, in [`routes`], which yields the
//! router and the document together.

use axum::body::Body;
use fingerlab_proto::ErrorCode;
use std::net::SocketAddr;

use axum::extract::{ConnectInfo, Path, Query, State, WebSocketUpgrade};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use fingerlab_control::Trajectory;
use fingerlab_proto::validate::MAX_COMMAND_BYTES;
use fingerlab_proto::{ProtoError, Reply, StatusMsg};
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::reply::{self, check_origin, credentials, error, ok_json, read_body};
use super::{AppState, RigEntry, metrics, stream};
use crate::handler::views::{Limits, RunScores, SessionInfo};
use fingerlab_proto::RunManifest;
use fingerlab_proto::{Command, Interface};

/// The API's OpenAPI description (paths are added by [`routes`]).
#[derive(utoipa::OpenApi)]
#[openapi(
    info(title = "fingerlab rig server", description = "REST mirror of the zenoh interface of one rig (docs/ARCHITECTURE.md, HTTP interface). \
        Writes need `Authorization: Bearer <operator token>` when the server has tokens; errors are `{schema, ok: false, code, message, field}`."),
    modifiers(&BearerAuth),
    // the WebSocket stream's payloads (no route returns them, so they are named here for the dashboard's types)
    components(schemas(fingerlab_proto::StateMsg, fingerlab_proto::EventMsg, fingerlab_proto::AngleMsg, fingerlab_proto::PressureMsg)),
    tags((name = "commands", description = "Writes: the zenoh cmd/* queries"), (name = "queries", description = "Reads"), (name = "runs", description = "Recorded runs and trip snapshots"))
)]
struct ApiDoc;

struct BearerAuth;

impl utoipa::Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme("bearer", SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()));
    }
}

/// Every route, registered once for both the router and the OpenAPI document.
pub fn routes() -> OpenApiRouter<AppState> {
    use utoipa::OpenApi;
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(post_reference))
        .routes(routes!(post_gains))
        .routes(routes!(post_method))
        .routes(routes!(post_run))
        .routes(routes!(post_estop))
        .routes(routes!(post_lease))
        .routes(routes!(post_fault))
        .routes(routes!(post_calibrate))
        .routes(routes!(post_book))
        .routes(routes!(get_rigs))
        .routes(routes!(get_status))
        .routes(routes!(get_session))
        .routes(routes!(get_limits))
        .routes(routes!(get_presets))
        .routes(routes!(get_preset))
        .routes(routes!(get_runs))
        .routes(routes!(get_run))
        .routes(routes!(get_run_samples))
        .routes(routes!(get_run_scores))
        .routes(routes!(get_run_file))
        .routes(routes!(get_snapshots))
        .routes(routes!(get_snapshot))
        .routes(routes!(get_snapshot_file))
        .routes(routes!(get_audit))
        .routes(routes!(get_stream))
        .routes(routes!(get_camera))
        .routes(routes!(get_metrics))
        .routes(routes!(get_openapi))
}

/// What every write over HTTP is checked for before it reaches a rig — here
/// or through a gateway: the page's origin, a reference's content type, the
/// body under its limit. The payload, or the refusal.
pub(crate) async fn command_payload(headers: &HeaderMap, body: Body, cmd: Command, cfg: &crate::config::HttpConfig) -> Result<Vec<u8>, ProtoError> {
    check_origin(headers, cfg)?;
    if cmd == Command::Reference {
        let ct = headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("");
        let mime = ct.split(';').next().unwrap_or("").trim().to_ascii_lowercase();
        if !matches!(mime.as_str(), "application/json" | "text/csv") {
            return Err(ProtoError::new(
                ErrorCode::HttpUnsupportedMediaType,
                format!("Content-Type '{ct}' is not accepted for a reference; send application/json or text/csv"),
            ));
        }
    }
    let max = if cmd == Command::Reference { cfg.body_limit_bytes } else { MAX_COMMAND_BYTES };
    read_body(body, cmd, max).await
}

/// A write: [`command_payload`], then the handler.
async fn command(app: AppState, peer: SocketAddr, headers: HeaderMap, body: Body, cmd: Command) -> Response {
    let caller = app.handler.caller(&credentials(&headers, peer), Interface::Http, None);
    let payload = match command_payload(&headers, body, cmd, &app.config.http).await {
        Ok(p) => p,
        Err(e) => {
            // refused before the handler: logged all the same (its size as the client declared it)
            let declared = headers.get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()).and_then(|v| v.parse().ok()).unwrap_or(0);
            app.handler.audit_refusal(cmd, &caller, declared, &e);
            return error(&e);
        }
    };
    let handler = app.handler.clone();
    // a million-point reference is parsed off the async threads
    let r = tokio::task::spawn_blocking(move || handler.command(cmd, &payload, &caller)).await;
    match r {
        Ok(r) => reply::reply(&r),
        Err(_) => error(&ProtoError::new(ErrorCode::ServerBusy, "the command could not be run; try again")),
    }
}

/// Install a reference trajectory (zenoh `cmd/reference`).
#[utoipa::path(post, path = "/api/v1/reference", tag = "commands",
    request_body(description = "CSV `t_s,angle_rad` or JSON `{\"schema\":1,\"points\":[{\"t_s\":0,\"angle_rad\":0.5}]}`",
        content(("text/csv"), ("application/json"))),
    security(("bearer" = [])),
    responses((status = 200, body = Reply, description = "installed: points, duration, largest angle"),
        (status = 400, body = Reply, description = "refused with its code; nothing changed"),
        (status = 401, body = Reply), (status = 403, body = Reply), (status = 409, body = Reply), (status = 413, body = Reply), (status = 415, body = Reply)))]
async fn post_reference(State(app): State<AppState>, ConnectInfo(peer): ConnectInfo<SocketAddr>, headers: HeaderMap, body: Body) -> Response {
    command(app, peer, headers, body, Command::Reference).await
}

/// Change any subset of k, lambda, kp, kd, k_s, all or none (zenoh `cmd/gains`).
#[utoipa::path(post, path = "/api/v1/gains", tag = "commands",
    request_body(content = Object, content_type = "application/json", description = "`{\"schema\":1,\"kp\":-0.5}`"),
    security(("bearer" = [])),
    responses((status = 200, body = Reply), (status = 400, body = Reply), (status = 401, body = Reply), (status = 403, body = Reply), (status = 409, body = Reply)))]
async fn post_gains(State(app): State<AppState>, ConnectInfo(peer): ConnectInfo<SocketAddr>, headers: HeaderMap, body: Body) -> Response {
    command(app, peer, headers, body, Command::Gains).await
}

/// Switch the method, bumpless (zenoh `cmd/method`).
#[utoipa::path(post, path = "/api/v1/method", tag = "commands",
    request_body(content = Object, content_type = "application/json", description = "`{\"schema\":1,\"method\":\"proposed\"}`"),
    security(("bearer" = [])),
    responses((status = 200, body = Reply), (status = 400, body = Reply), (status = 401, body = Reply), (status = 403, body = Reply), (status = 409, body = Reply)))]
async fn post_method(State(app): State<AppState>, ConnectInfo(peer): ConnectInfo<SocketAddr>, headers: HeaderMap, body: Body) -> Response {
    command(app, peer, headers, body, Command::Method).await
}

/// Start or stop a run (zenoh `cmd/run`).
#[utoipa::path(post, path = "/api/v1/run", tag = "commands",
    request_body(content = Object, content_type = "application/json",
        description = "`{\"schema\":1,\"action\":\"start\",\"label\":\"trial-1\",\"seed\":1,\"duration_s\":60}` or `{\"schema\":1,\"action\":\"stop\"}`"),
    security(("bearer" = [])),
    responses((status = 200, body = Reply), (status = 400, body = Reply), (status = 401, body = Reply), (status = 403, body = Reply), (status = 409, body = Reply)))]
async fn post_run(State(app): State<AppState>, ConnectInfo(peer): ConnectInfo<SocketAddr>, headers: HeaderMap, body: Body) -> Response {
    command(app, peer, headers, body, Command::Run).await
}

/// Emergency stop: command 0 kPa, safe state; always honoured for an operator (zenoh `cmd/estop`).
#[utoipa::path(post, path = "/api/v1/estop", tag = "commands",
    request_body(content = Object, content_type = "application/json", description = "empty, or `{\"schema\":1}`"),
    security(("bearer" = [])),
    responses((status = 200, body = Reply), (status = 400, body = Reply), (status = 401, body = Reply), (status = 403, body = Reply)))]
async fn post_estop(State(app): State<AppState>, ConnectInfo(peer): ConnectInfo<SocketAddr>, headers: HeaderMap, body: Body) -> Response {
    command(app, peer, headers, body, Command::Estop).await
}

/// Acquire, renew, release, or (admin) take over the control lease (zenoh `cmd/lease`).
#[utoipa::path(post, path = "/api/v1/lease", tag = "commands",
    request_body(content = Object, content_type = "application/json", description = "`{\"schema\":1,\"action\":\"acquire\"|\"renew\"|\"release\"|\"take\"}`"),
    security(("bearer" = [])),
    responses((status = 200, body = Reply), (status = 400, body = Reply), (status = 401, body = Reply), (status = 403, body = Reply), (status = 409, body = Reply)))]
async fn post_lease(State(app): State<AppState>, ConnectInfo(peer): ConnectInfo<SocketAddr>, headers: HeaderMap, body: Body) -> Response {
    command(app, peer, headers, body, Command::Lease).await
}

/// Fault injection, for tests; refused unless the server enables it (zenoh `cmd/fault`).
#[utoipa::path(post, path = "/api/v1/fault", tag = "commands",
    request_body(content = Object, content_type = "application/json", description = "`{\"schema\":1,\"fault\":\"stall_backend\"|\"resume_backend\"|\"overrun\",\"samples\":5}`"),
    security(("bearer" = [])),
    responses((status = 200, body = Reply), (status = 400, body = Reply), (status = 403, body = Reply)))]
async fn post_fault(State(app): State<AppState>, ConnectInfo(peer): ConnectInfo<SocketAddr>, headers: HeaderMap, body: Body) -> Response {
    command(app, peer, headers, body, Command::Fault).await
}

/// Book the rig for one person and a time window, or cancel a booking (zenoh `cmd/book`; admins). During a
/// booking only its person (and admins) may take the lease; the line resumes after it.
#[utoipa::path(post, path = "/api/v1/book", tag = "commands",
    request_body(content = Object, content_type = "application/json",
        description = "`{\"schema\":1,\"action\":\"add\",\"for\":\"ada\",\"from\":\"2026-12-18T15:00:00Z\",\"to\":\"2026-12-18T15:30:00Z\"}` or `{\"schema\":1,\"action\":\"cancel\",\"id\":1}`"),
    security(("bearer" = [])),
    responses((status = 200, body = Reply, description = "booked (or cancelled): `{id}`"), (status = 400, body = Reply), (status = 401, body = Reply), (status = 403, body = Reply), (status = 404, body = Reply), (status = 409, body = Reply)))]
async fn post_book(State(app): State<AppState>, ConnectInfo(peer): ConnectInfo<SocketAddr>, headers: HeaderMap, body: Body) -> Response {
    command(app, peer, headers, body, Command::Book).await
}

/// Calibrate the camera's base direction from the newest frame, the finger at 0 kPa (zenoh `cmd/calibrate`).
#[utoipa::path(post, path = "/api/v1/calibrate", tag = "commands",
    request_body(content = Object, content_type = "application/json", description = "empty, or `{\"schema\":1}`"),
    security(("bearer" = [])),
    responses((status = 200, body = Reply), (status = 400, body = Reply), (status = 401, body = Reply), (status = 403, body = Reply), (status = 409, body = Reply)))]
async fn post_calibrate(State(app): State<AppState>, ConnectInfo(peer): ConnectInfo<SocketAddr>, headers: HeaderMap, body: Body) -> Response {
    command(app, peer, headers, body, Command::Calibrate).await
}

/// The rigs this interface reaches, each with its status: here this server's one rig (a lab gateway lists every
/// rig alive on the lab network). Each rig's routes are also under `/api/v1/rigs/{rig}/`, e.g.
/// `/api/v1/rigs/twin/status` (docs/HTTP.md, Many rigs).
#[utoipa::path(get, path = "/api/v1/rigs", tag = "queries", responses((status = 200, body = Vec<RigEntry>)))]
async fn get_rigs(State(app): State<AppState>) -> Response {
    ok_json(&[RigEntry { rig: app.config.rig.clone(), status: Some(app.handler.status()) }])
}

/// Everything `state` holds, plus version and uptime (zenoh `status`).
#[utoipa::path(get, path = "/api/v1/status", tag = "queries", responses((status = 200, body = StatusMsg)))]
async fn get_status(State(app): State<AppState>) -> Response {
    ok_json(&app.handler.status())
}

/// The caller's role from its bearer token (never echoes the token).
#[utoipa::path(get, path = "/api/v1/session", tag = "queries", security((), ("bearer" = [])), responses((status = 200, body = SessionInfo)))]
async fn get_session(State(app): State<AppState>, ConnectInfo(peer): ConnectInfo<SocketAddr>, headers: HeaderMap) -> Response {
    let c = app.handler.caller(&credentials(&headers, peer), Interface::Http, None);
    ok_json(&app.handler.session_info(c))
}

/// Gain bounds, methods, presets and limits (for checks in the page).
#[utoipa::path(get, path = "/api/v1/limits", tag = "queries", responses((status = 200, body = Limits)))]
async fn get_limits(State(app): State<AppState>) -> Response {
    ok_json(&app.handler.limits())
}

/// The reference presets' names.
#[utoipa::path(get, path = "/api/v1/presets", tag = "queries", responses((status = 200, body = Vec<String>)))]
async fn get_presets() -> Response {
    ok_json(&Trajectory::PRESETS)
}

/// One preset as a JSON trajectory, ready to upload to `/api/v1/reference`.
#[utoipa::path(get, path = "/api/v1/presets/{name}", tag = "queries", params(("name" = String, Path, description = "staircase, sine or ramp")),
    responses((status = 200, body = Object, content_type = "application/json"), (status = 404, body = Reply)))]
async fn get_preset(Path(name): Path<String>) -> Response {
    preset(&name)
}

/// One preset as a JSON trajectory, or `preset.unknown`.
pub(crate) fn preset(name: &str) -> Response {
    match Trajectory::preset(name) {
        Some(t) => reply::json(StatusCode::OK, fingerlab_proto::trajectory::to_json(&t)),
        None => {
            error(&ProtoError::new(ErrorCode::PresetUnknown, format!("no preset '{name}'; the presets are {}", Trajectory::PRESETS.join(", "))).field("name"))
        }
    }
}

/// Every recorded run's manifest, oldest first (zenoh `runs`).
#[utoipa::path(get, path = "/api/v1/runs", tag = "runs", responses((status = 200, body = Vec<RunManifest>)))]
async fn get_runs(State(app): State<AppState>) -> Response {
    ok_json(&app.runs.list())
}

/// One run's manifest (zenoh `runs/<id>`).
#[utoipa::path(get, path = "/api/v1/runs/{id}", tag = "runs", params(("id" = String, Path)),
    responses((status = 200, body = RunManifest), (status = 400, body = Reply), (status = 404, body = Reply)))]
async fn get_run(State(app): State<AppState>, Path(id): Path<String>) -> Response {
    match app.runs.manifest(&id) {
        Ok(m) => ok_json(&m),
        Err(e) => error(&e),
    }
}

pub(crate) fn download(content_type: &'static str, filename: String, body: Vec<u8>) -> Response {
    let mut r = (StatusCode::OK, [(header::CONTENT_TYPE, HeaderValue::from_static(content_type))], body).into_response();
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{filename}\"")) {
        r.headers_mut().insert(header::CONTENT_DISPOSITION, v);
    }
    r
}

/// One run's samples as the run CSV (zenoh `runs/<id>/samples`), up to the last complete line.
#[utoipa::path(get, path = "/api/v1/runs/{id}/samples.csv", tag = "runs", params(("id" = String, Path)),
    responses((status = 200, body = String, content_type = "text/csv"), (status = 404, body = Reply)))]
async fn get_run_samples(State(app): State<AppState>, Path(id): Path<String>) -> Response {
    match app.runs.samples(&id) {
        Ok(csv) => download("text/csv", format!("{id}.csv"), csv.into_bytes()),
        Err(e) => error(&e),
    }
}

/// Scores of one run (the comparison table of the paper's Fig. 18).
#[utoipa::path(get, path = "/api/v1/runs/{id}/scores", tag = "runs", params(("id" = String, Path)),
    responses((status = 200, body = RunScores), (status = 404, body = Reply)))]
async fn get_run_scores(State(app): State<AppState>, Path(id): Path<String>) -> Response {
    match app.runs.manifest(&id).and_then(|m| RunScores::of(m, &app.runs.samples(&id)?)) {
        Ok(s) => ok_json(&s),
        Err(e) => error(&e),
    }
}

/// One of the recording's own files: `manifest.json`, `samples.csv`, `events.jsonl` or `run.mcap`.
#[utoipa::path(get, path = "/api/v1/runs/{id}/files/{name}", tag = "runs",
    params(("id" = String, Path), ("name" = String, Path, description = "manifest.json, samples.csv, events.jsonl or run.mcap")),
    responses((status = 200, description = "the file"), (status = 404, body = Reply)))]
async fn get_run_file(State(app): State<AppState>, Path((id, name)): Path<(String, String)>) -> Response {
    match app.runs.file(&id, &name) {
        Ok((bytes, content_type)) => download(content_type, format!("{id}-{name}"), bytes),
        Err(e) => error(&e),
    }
}

/// Every trip snapshot's manifest, oldest first (zenoh `snapshots`): the seconds before each safety trip.
#[utoipa::path(get, path = "/api/v1/snapshots", tag = "runs", responses((status = 200, body = Vec<RunManifest>)))]
async fn get_snapshots(State(app): State<AppState>) -> Response {
    ok_json(&app.snapshots.list())
}

/// One trip snapshot's manifest (zenoh `snapshots/<id>`).
#[utoipa::path(get, path = "/api/v1/snapshots/{id}", tag = "runs", params(("id" = String, Path)),
    responses((status = 200, body = RunManifest), (status = 400, body = Reply), (status = 404, body = Reply)))]
async fn get_snapshot(State(app): State<AppState>, Path(id): Path<String>) -> Response {
    match app.snapshots.manifest(&id) {
        Ok(m) => ok_json(&m),
        Err(e) => error(&e),
    }
}

/// One of a trip snapshot's files: `manifest.json`, `samples.csv`, `events.jsonl` or `run.mcap`.
#[utoipa::path(get, path = "/api/v1/snapshots/{id}/files/{name}", tag = "runs",
    params(("id" = String, Path), ("name" = String, Path, description = "manifest.json, samples.csv, events.jsonl or run.mcap")),
    responses((status = 200, description = "the file"), (status = 404, body = Reply)))]
async fn get_snapshot_file(State(app): State<AppState>, Path((id, name)): Path<(String, String)>) -> Response {
    match app.snapshots.file(&id, &name) {
        Ok((bytes, content_type)) => download(content_type, format!("{id}-{name}"), bytes),
        Err(e) => error(&e),
    }
}

/// Query parameters of `/api/v1/audit` (read as text so that a bad one gets a code).
#[derive(Debug, Default, serde::Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub(crate) struct AuditParams {
    /// Only lines of the last `since_s` seconds (default: the whole log).
    #[param(value_type = Option<f64>)]
    since_s: Option<String>,
    /// At most this many lines, the newest (1 to 100 000; default 10 000).
    #[param(value_type = Option<u64>)]
    limit: Option<String>,
}

impl AuditParams {
    /// The query these parameters ask for, or a refusal naming the bad one.
    pub(crate) fn check(&self) -> Result<crate::audit::AuditQuery, ProtoError> {
        let bad = |name: &str, v: &str| ProtoError::new(ErrorCode::AuditBadQuery, format!("{name} '{v}' is not a number")).field(name);
        let since_s = self.since_s.as_deref().map(|v| v.trim().parse::<f64>().map_err(|_| bad("since_s", v))).transpose()?;
        let limit = self.limit.as_deref().map(|v| v.trim().parse::<usize>().map_err(|_| bad("limit", v))).transpose()?;
        crate::audit::AuditQuery::new(since_s, limit)
    }
}

/// The audit log, admins only (zenoh `audit`): every command, accepted or
/// refused, with caller, interface, host, time and result code, oldest first;
/// never a payload or a token. This read is logged too.
#[utoipa::path(get, path = "/api/v1/audit", tag = "queries", params(AuditParams), security(("bearer" = [])),
    responses((status = 200, body = Vec<fingerlab_proto::AuditEntry>), (status = 400, body = Reply), (status = 401, body = Reply), (status = 403, body = Reply)))]
async fn get_audit(State(app): State<AppState>, ConnectInfo(peer): ConnectInfo<SocketAddr>, headers: HeaderMap, Query(params): Query<AuditParams>) -> Response {
    let caller = app.handler.caller(&credentials(&headers, peer), Interface::Http, None);
    let handler = app.handler.clone();
    match tokio::task::spawn_blocking(move || handler.audit_query(&caller, params.check(), 0)).await {
        Ok(Ok(lines)) => ok_json(&lines),
        Ok(Err(e)) => error(&e),
        Err(_) => error(&ProtoError::new(ErrorCode::ServerBusy, "the audit log could not be read; try again")),
    }
}

/// Live angle, pressure, state and events over a WebSocket, decimated to `rate_hz` samples/s and sent
/// in frames at `frame_hz`. Messages are JSON: `hello`, `telemetry` (columns), `state`, `event`.
#[utoipa::path(get, path = "/api/v1/stream", tag = "queries", params(stream::StreamParams),
    responses((status = 101, description = "WebSocket"), (status = 400, body = Reply)))]
async fn get_stream(
    State(app): State<AppState>,
    headers: HeaderMap,
    Query(params): Query<stream::StreamParams>,
    ws: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> Response {
    // a WebSocket is not covered by CORS: another site's page must not read the rig either
    if let Err(e) = check_origin(&headers, &app.config.http) {
        return error(&e);
    }
    let p = match params.check(app.config.rate_hz) {
        Ok(p) => p,
        Err(e) => return error(&e),
    };
    match ws {
        Ok(ws) => ws.on_upgrade(move |socket| stream::client(socket, app, p)),
        Err(e) => error(&ProtoError::new(ErrorCode::StreamNotWebsocket, format!("/api/v1/stream is a WebSocket; open it with a WebSocket client ({e})"))),
    }
}

/// The latest camera frame with the detected markers (JPEG); poll it at a few frames per second.
#[utoipa::path(get, path = "/api/v1/camera.jpg", tag = "queries",
    responses((status = 200, body = [u8], content_type = "image/jpeg"), (status = 404, body = Reply, description = "camera.none: no camera configured"),
        (status = 503, body = Reply, description = "camera.no_frame")))]
async fn get_camera(State(app): State<AppState>) -> Response {
    let Some(camera) = app.camera.clone() else {
        return error(&ProtoError::new(ErrorCode::CameraNone, "this server has no camera configured; the twin's angle comes from its measurement model"));
    };
    match tokio::task::spawn_blocking(move || camera()).await.ok().flatten() {
        Some(jpeg) => (StatusCode::OK, [(header::CONTENT_TYPE, "image/jpeg"), (header::CACHE_CONTROL, "no-store")], jpeg).into_response(),
        None => error(&ProtoError::new(ErrorCode::CameraNoFrame, "the camera has not delivered a frame yet")),
    }
}

/// Prometheus text: loop lateness histogram, deadline misses, dropped samples, safety trips, clients.
#[utoipa::path(get, path = "/metrics", tag = "queries", responses((status = 200, body = String, content_type = "text/plain; version=0.0.4")))]
async fn get_metrics(State(app): State<AppState>) -> Response {
    let text = metrics::render(&app);
    (StatusCode::OK, [(header::CONTENT_TYPE, "text/plain; version=0.0.4; charset=utf-8")], text).into_response()
}

/// This document (OpenAPI 3, generated from the routes).
#[utoipa::path(get, path = "/api/v1/openapi.json", tag = "queries", responses((status = 200, body = Object)))]
async fn get_openapi(State(app): State<AppState>) -> Response {
    reply::json(StatusCode::OK, app.openapi.get().cloned().unwrap_or_default())
}

/// A route asked with a method it does not take: a JSON 405, never the
/// router's bodiless one.
pub async fn method_not_allowed(method: axum::http::Method, uri: axum::http::Uri) -> Response {
    error(&ProtoError::new(ErrorCode::HttpMethodNotAllowed, format!("{} does not take {method}; see /api/v1/openapi.json", uri.path())))
}

/// Unknown API paths: a JSON 404.
pub async fn not_found(uri: axum::http::Uri) -> Response {
    error(&ProtoError::new(ErrorCode::HttpNotFound, format!("no route {}; see /api/v1/openapi.json", uri.path())))
}
