//! The gateway's HTTP side (docs/HTTP.md, Many rigs): the routes of a rig
//! server under `/api/v1/rigs/{rig}/`, each turned into that rig's zenoh
//! query; `/api/v1/rigs` lists every rig alive with its status; `/` is the
//! lab page and `/rigs/{rig}/` a rig's dashboard. Replies, codes and
//! statuses are the rig's own, so a page or a script cannot tell a rig
//! server from a rig behind the gateway — except for what zenoh does not
//! carry (camera frames, a run's event log), refused with their codes.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use axum::body::Body;
use axum::extract::{ConnectInfo, Path, Query, State, WebSocketUpgrade};
use axum::http::{HeaderMap, StatusCode};
use axum::response::Response;
use axum::routing::{any, get, post};
use fingerlab_proto::{Command, ErrorCode, ProtoError, Reply, RunManifest};
use tower_http::timeout::TimeoutLayer;

use super::rigs::{Rigs, keys};
use crate::config::HttpConfig;
use crate::handler::views::RunScores;
use crate::http::dashboard::{self, Home, Source};
use crate::http::reply::{self, credentials, error, ok_json};
use crate::http::{RigEntry, api};

/// What every route reads.
pub struct Gw {
    /// The rigs over zenoh.
    pub rigs: Rigs,
    /// Limits, origins and the dashboard folder of `[http]`.
    pub http: HttpConfig,
    /// Where the dashboard's files come from.
    pub dashboard: Source,
}

type GwState = Arc<Gw>;

/// The gateway's router.
pub fn router(gw: GwState) -> axum::Router {
    let cfg = gw.http.clone();
    let r = axum::Router::new()
        .route("/api/v1/rigs", get(list))
        .route("/api/v1/rigs/{rig}/status", get(status))
        .route("/api/v1/rigs/{rig}/limits", get(limits))
        .route("/api/v1/rigs/{rig}/session", get(session))
        .route("/api/v1/rigs/{rig}/presets", get(|| async { ok_json(&fingerlab_control::Trajectory::PRESETS) }))
        .route("/api/v1/rigs/{rig}/presets/{name}", get(|Path((_, name)): Path<(String, String)>| async move { api::preset(&name) }))
        .route("/api/v1/rigs/{rig}/runs", get(runs))
        .route("/api/v1/rigs/{rig}/runs/{id}", get(run))
        .route("/api/v1/rigs/{rig}/runs/{id}/samples.csv", get(run_samples))
        .route("/api/v1/rigs/{rig}/runs/{id}/scores", get(run_scores))
        .route("/api/v1/rigs/{rig}/runs/{id}/files/{name}", get(run_file))
        .route("/api/v1/rigs/{rig}/stream", get(stream))
        .route("/api/v1/rigs/{rig}/camera.jpg", get(camera))
        .route("/api/v1/rigs/{rig}/audit", get(audit))
        .route("/api/v1/rigs/{rig}/{cmd}", post(command))
        .route("/api/{*rest}", any(api::not_found))
        .fallback_service(dashboard::service(&gw.dashboard, Home::Lab))
        .with_state(gw)
        .layer(TimeoutLayer::with_status_code(StatusCode::REQUEST_TIMEOUT, Duration::from_secs_f64(cfg.request_timeout_s)));
    crate::http::with_security_headers(crate::http::with_cors(r, &cfg))
}

/// A rig's reply passed on: its `data` for a read (as a rig server's HTTP
/// reads answer), the whole reply for a write, with the status of its code.
fn pass_on(body: &[u8], read: bool) -> Response {
    let Ok(r) = serde_json::from_slice::<Reply>(body) else {
        return error(&ProtoError::new(ErrorCode::RigBadReply, "the rig's reply is not a fingerlab reply"));
    };
    if r.ok {
        return if read { ok_json(&r.data) } else { reply::json(StatusCode::OK, Reply { http_status: 200, ..r }.to_json()) };
    }
    let status = ErrorCode::http_status_of(r.code.as_deref().unwrap_or(""));
    reply::reply(&Reply { http_status: status, ..r })
}

async fn read(gw: &Gw, rig: &str, key: impl FnOnce(&fingerlab_proto::Keys) -> String) -> Response {
    let k = match keys(rig) {
        Ok(k) => k,
        Err(e) => return error(&e),
    };
    match gw.rigs.read(&key(&k)).await {
        Ok(body) => pass_on(&body, true),
        Err(e) => error(&e),
    }
}

/// Every rig alive on the lab network, with its status (null if it did not answer).
async fn list(State(gw): State<GwState>) -> Response {
    let rigs = match gw.rigs.alive().await {
        Ok(r) => r,
        Err(e) => return error(&e),
    };
    let mut asks = tokio::task::JoinSet::new();
    for (i, rig) in rigs.iter().enumerate() {
        let (gw, rig) = (gw.clone(), rig.clone());
        asks.spawn(async move {
            let key = keys(&rig).map(|k| k.status());
            let status = match key {
                Ok(key) => gw.rigs.read(&key).await.ok(),
                Err(_) => None,
            };
            let status = status.and_then(|b| serde_json::from_slice::<Reply>(&b).ok()).and_then(|r| r.data).and_then(|d| serde_json::from_value(d).ok());
            (i, RigEntry { rig, status })
        });
    }
    let mut entries: Vec<(usize, RigEntry)> = asks.join_all().await;
    entries.sort_by_key(|(i, _)| *i);
    ok_json(&entries.into_iter().map(|(_, e)| e).collect::<Vec<_>>())
}

async fn status(State(gw): State<GwState>, Path(rig): Path<String>) -> Response {
    read(&gw, &rig, |k| k.status()).await
}

async fn limits(State(gw): State<GwState>, Path(rig): Path<String>) -> Response {
    read(&gw, &rig, |k| k.limits()).await
}

async fn runs(State(gw): State<GwState>, Path(rig): Path<String>) -> Response {
    read(&gw, &rig, |k| k.runs()).await
}

async fn run(State(gw): State<GwState>, Path((rig, id)): Path<(String, String)>) -> Response {
    read(&gw, &rig, |k| k.run(&id)).await
}

/// The caller's name and token from the request (the token only to sign with).
fn caller(headers: &HeaderMap, peer: SocketAddr) -> (Option<String>, String) {
    let c = credentials(headers, peer);
    let name = c.client.filter(|n| fingerlab_proto::validate::client_name(n).is_ok()).unwrap_or_else(|| "http-client".into());
    (c.token, name)
}

/// Who the caller is for the rig: the rig's `session` query, proven with the caller's token.
async fn session(State(gw): State<GwState>, ConnectInfo(peer): ConnectInfo<SocketAddr>, Path(rig): Path<String>, headers: HeaderMap) -> Response {
    let k = match keys(&rig) {
        Ok(k) => k,
        Err(e) => return error(&e),
    };
    let (token, name) = caller(&headers, peer);
    match gw.rigs.proven(&k.session(), Vec::new(), token.as_deref(), &name).await {
        Ok(body) => pass_on(&body, true),
        Err(e) => error(&e),
    }
}

/// The rig's audit log (admins): its `audit` query, proven with the caller's
/// token like a command, the parameters checked here as a rig server checks
/// them (`since_s`, `limit`).
async fn audit(
    State(gw): State<GwState>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    Path(rig): Path<String>,
    headers: HeaderMap,
    Query(params): Query<api::AuditParams>,
) -> Response {
    let k = match keys(&rig) {
        Ok(k) => k,
        Err(e) => return error(&e),
    };
    let q = match params.check() {
        Ok(q) => q,
        Err(e) => return error(&e),
    };
    let payload = serde_json::json!({ "schema": fingerlab_proto::SCHEMA, "since_s": q.since_s, "limit": q.limit }).to_string().into_bytes();
    let (token, name) = caller(&headers, peer);
    match gw.rigs.proven(&k.audit(), payload, token.as_deref(), &name).await {
        Ok(body) => pass_on(&body, true),
        Err(e) => error(&e),
    }
}

/// A write: checked as a rig server checks it, then the rig's `cmd/<name>` with a proof.
async fn command(
    State(gw): State<GwState>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    Path((rig, name)): Path<(String, String)>,
    headers: HeaderMap,
    body: Body,
) -> Response {
    let Some(cmd) = Command::from_name(&name) else {
        return error(&ProtoError::new(ErrorCode::HttpNotFound, format!("no route /api/v1/rigs/{rig}/{name}; see docs/HTTP.md")));
    };
    let k = match keys(&rig) {
        Ok(k) => k,
        Err(e) => return error(&e),
    };
    let payload = match api::command_payload(&headers, body, cmd, &gw.http).await {
        Ok(p) => p,
        Err(e) => return error(&e),
    };
    let (token, name) = caller(&headers, peer);
    match gw.rigs.proven(&cmd.key(&k), payload, token.as_deref(), &name).await {
        Ok(body) => pass_on(&body, false),
        Err(e) => error(&e),
    }
}

/// A run's samples: the rig's `runs/<id>/samples` (CSV, or a refusal).
async fn samples(gw: &Gw, rig: &str, id: &str) -> Result<String, ProtoError> {
    let body = gw.rigs.read(&keys(rig)?.run_samples(id)).await?;
    // a refusal is a JSON reply; samples are CSV text, never starting with '{'
    if body.trim_ascii_start().starts_with(b"{") {
        let r = serde_json::from_slice::<Reply>(&body).map_err(|_| ProtoError::new(ErrorCode::RigBadReply, "the rig's reply is not a fingerlab reply"))?;
        let code = r.code.unwrap_or_default();
        return Err(refusal(&code, r.message.unwrap_or_default()));
    }
    String::from_utf8(body).map_err(|_| ProtoError::new(ErrorCode::RigBadReply, "the rig's samples are not UTF-8"))
}

async fn manifest(gw: &Gw, rig: &str, id: &str) -> Result<RunManifest, ProtoError> {
    let body = gw.rigs.read(&keys(rig)?.run(id)).await?;
    let r = serde_json::from_slice::<Reply>(&body).map_err(|_| ProtoError::new(ErrorCode::RigBadReply, "the rig's reply is not a fingerlab reply"))?;
    match (r.ok, r.data) {
        (true, Some(d)) => serde_json::from_value(d).map_err(|e| ProtoError::new(ErrorCode::RigBadReply, format!("the rig's manifest of '{id}': {e}"))),
        _ => Err(refusal(&r.code.unwrap_or_default(), r.message.unwrap_or_default())),
    }
}

/// A rig's refusal as a refusal here, keeping its code where this build knows it.
fn refusal(code: &str, message: String) -> ProtoError {
    let known = ErrorCode::FIXED.iter().find(|c| c.as_str() == code).copied();
    ProtoError::new(known.unwrap_or(ErrorCode::RigBadReply), if known.is_some() { message } else { format!("{code}: {message}") })
}

async fn run_samples(State(gw): State<GwState>, Path((rig, id)): Path<(String, String)>) -> Response {
    match samples(&gw, &rig, &id).await {
        Ok(csv) => api::download("text/csv", format!("{id}.csv"), csv.into_bytes()),
        Err(e) => error(&e),
    }
}

async fn run_scores(State(gw): State<GwState>, Path((rig, id)): Path<(String, String)>) -> Response {
    let scores = async { RunScores::of(manifest(&gw, &rig, &id).await?, &samples(&gw, &rig, &id).await?) };
    match scores.await {
        Ok(s) => ok_json(&s),
        Err(e) => error(&e),
    }
}

async fn run_file(State(gw): State<GwState>, Path((rig, id, name)): Path<(String, String, String)>) -> Response {
    let file = match name.as_str() {
        "manifest.json" => manifest(&gw, &rig, &id).await.map(|m| ("application/json", serde_json::to_vec_pretty(&m).unwrap_or_default())),
        "samples.csv" => samples(&gw, &rig, &id).await.map(|csv| ("text/csv", csv.into_bytes())),
        "events.jsonl" => Err(ProtoError::new(
            ErrorCode::RunsFileNotServed,
            "a run's event log is not carried over zenoh; download it from the rig's own HTTP interface on the lab network",
        )),
        other => Err(ProtoError::new(ErrorCode::RunsNotFound, format!("a run has manifest.json, samples.csv and events.jsonl, not '{other}'")).field("name")),
    };
    match file {
        Ok((content_type, bytes)) => api::download(content_type, format!("{id}-{name}"), bytes),
        Err(e) => error(&e),
    }
}

async fn camera() -> Response {
    error(&ProtoError::new(
        ErrorCode::CameraNone,
        "camera frames are not carried over zenoh: the gateway has none; the rig's own dashboard on the lab network shows them",
    ))
}

async fn stream(
    State(gw): State<GwState>,
    Path(rig): Path<String>,
    headers: HeaderMap,
    Query(params): Query<crate::http::stream::StreamParams>,
    ws: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> Response {
    if let Err(e) = reply::check_origin(&headers, &gw.http) {
        return error(&e);
    }
    let k = match keys(&rig) {
        Ok(k) => k,
        Err(e) => return error(&e),
    };
    // the hello carries the status, and the rate is checked against the rig's loop
    let status = match gw.rigs.read(&k.status()).await {
        Ok(body) => serde_json::from_slice::<Reply>(&body).ok().and_then(|r| r.data).and_then(|d| serde_json::from_value::<fingerlab_proto::StatusMsg>(d).ok()),
        Err(e) => return error(&e),
    };
    let Some(status) = status else {
        return error(&ProtoError::new(ErrorCode::RigBadReply, format!("rig '{rig}' sent no status the gateway can read")));
    };
    let p = match params.check(status.state.timing.rate_hz) {
        Ok(p) => p,
        Err(e) => return error(&e),
    };
    match ws {
        Ok(ws) => ws.on_upgrade(move |socket| super::stream::client(socket, gw, k, status, p)),
        Err(e) => error(&ProtoError::new(ErrorCode::StreamNotWebsocket, format!("the stream is a WebSocket; open it with a WebSocket client ({e})"))),
    }
}
