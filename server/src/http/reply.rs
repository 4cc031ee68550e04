//! What HTTP adds around the handler's replies (docs/ARCHITECTURE.md, Security): the
//! bearer token, client name and peer address as the caller's credentials, the body read
//! under its limit, the page origin check, and error codes mapped to HTTP
//! statuses. Bodies are the zenoh [`Reply`] itself, so an error is
//! `{schema, ok: false, code, message, field}` over both interfaces.

use axum::body::Body;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use fingerlab_proto::ErrorCode;
use fingerlab_proto::{ProtoError, Reply};

use crate::auth::Credentials;

use crate::config::HttpConfig;

/// Header naming the client (the lease holder's name) when a token does not.
pub const CLIENT_HEADER: &str = "x-fingerlab-client";

/// A JSON response with a status.
pub fn json(status: StatusCode, body: String) -> Response {
    (status, [(header::CONTENT_TYPE, HeaderValue::from_static("application/json"))], body).into_response()
}

/// A reply: 200 when accepted, else the status of its code (401s say `Bearer`).
pub fn reply(r: &Reply) -> Response {
    let status = StatusCode::from_u16(r.http_status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
    let mut resp = json(status, r.to_json());
    if status == StatusCode::UNAUTHORIZED {
        resp.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
    }
    resp
}

/// A refusal.
pub fn error(e: &ProtoError) -> Response {
    reply(&Reply::rejected(e))
}

/// A serialisable value as a 200 JSON response.
pub fn ok_json<T: serde::Serialize>(v: &T) -> Response {
    json(StatusCode::OK, serde_json::to_string(v).unwrap_or_default())
}

/// The caller's credentials from `Authorization: Bearer <token>`, the client
/// header and the peer's address. The token is only passed on (hashed by
/// [`crate::auth`]), never logged.
pub fn credentials(headers: &HeaderMap, peer: std::net::SocketAddr) -> Credentials {
    let token = headers.get(header::AUTHORIZATION).map(|v| {
        let s = v.to_str().unwrap_or("").trim();
        match s.split_once(' ') {
            Some((scheme, t)) if scheme.eq_ignore_ascii_case("bearer") => t.trim().to_string(),
            // anything else is a wrong token, not a missing one
            _ => format!("not-a-bearer-token:{s}"),
        }
    });
    let (client, malformed) = match headers.get(CLIENT_HEADER).map(|v| v.to_str().map(str::trim)) {
        None => (None, false),
        Some(Ok(c)) => (Some(c.to_string()), false),
        Some(Err(_)) => (None, true),
    };
    Credentials { token, client, host: Some(peer.ip().to_string()), malformed, ..Credentials::default() }
}

/// Refuses a write (or a stream) from another site's page (CSRF): a browser
/// names the page's origin, which must be this server's own or a configured CORS origin.
pub fn check_origin(headers: &HeaderMap, cfg: &HttpConfig) -> Result<(), ProtoError> {
    let Some(origin) = headers.get(header::ORIGIN).map(|o| o.to_str().unwrap_or("null")) else {
        return Ok(()); // not a browser page
    };
    let host = headers.get(header::HOST).and_then(|h| h.to_str().ok()).unwrap_or("");
    let same = origin.split_once("://").is_some_and(|(_, rest)| !host.is_empty() && rest == host);
    if same || cfg.cors_origins.iter().any(|o| o == origin) {
        return Ok(());
    }
    Err(ProtoError::new(ErrorCode::HttpCrossOrigin, format!("requests from a page at {origin} are refused; add the origin to http.cors_origins to allow it")))
}

/// Reads a body of at most `max` bytes. A longer one is read to its end (up
/// to a cap, so the client sees the answer) and refused with the same
/// `<kind>.too_large` code and sentence as over zenoh.
pub async fn read_body(body: Body, kind: fingerlab_proto::Command, max: usize) -> Result<Vec<u8>, ProtoError> {
    use http_body_util::BodyExt;
    let cap = max.saturating_mul(2).saturating_add(1 << 20);
    let mut body = body;
    let mut out = Vec::new();
    let mut total = 0usize;
    while let Some(frame) = body.frame().await {
        let frame = frame.map_err(|e| ProtoError::new(ErrorCode::HttpBody, format!("the request body could not be read: {e}")))?;
        if let Some(data) = frame.data_ref() {
            total += data.len();
            if total <= max {
                out.extend_from_slice(data);
            } else if total > cap {
                return Err(fingerlab_proto::validate::too_large(kind, None, max));
            }
        }
    }
    if total > max {
        return Err(fingerlab_proto::validate::too_large(kind, Some(total), max));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_carry_their_code_s_status() {
        let status = |c| reply(&Reply::rejected(&ProtoError::new(c, "x"))).status();
        assert_eq!(status(ErrorCode::AuthMissingToken), StatusCode::UNAUTHORIZED);
        assert_eq!(status(ErrorCode::LeaseHeld), StatusCode::CONFLICT);
        assert_eq!(status(ErrorCode::Invalid("gain.kp_out_of_range")), StatusCode::BAD_REQUEST);
        assert_eq!(reply(&Reply::accepted(None)).status(), StatusCode::OK);
    }

    #[test]
    fn bearer_tokens_become_credentials() {
        let peer: std::net::SocketAddr = "10.0.0.7:5000".parse().unwrap();
        let mut h = HeaderMap::new();
        assert_eq!(credentials(&h, peer), Credentials { host: Some("10.0.0.7".into()), ..Credentials::default() });
        h.insert(header::AUTHORIZATION, HeaderValue::from_static("Bearer abc"));
        h.insert(CLIENT_HEADER, HeaderValue::from_static("dashboard"));
        let c = credentials(&h, peer);
        assert_eq!((c.token.as_deref(), c.client.as_deref()), (Some("abc"), Some("dashboard")));
        h.insert(header::AUTHORIZATION, HeaderValue::from_static("Basic abc"));
        assert_ne!(credentials(&h, peer).token.as_deref(), Some("abc"));
    }

    #[test]
    fn other_sites_cannot_write() {
        let cfg = HttpConfig::default();
        let mut h = HeaderMap::new();
        assert!(check_origin(&h, &cfg).is_ok());
        h.insert(header::HOST, HeaderValue::from_static("127.0.0.1:8080"));
        h.insert(header::ORIGIN, HeaderValue::from_static("http://127.0.0.1:8080"));
        assert!(check_origin(&h, &cfg).is_ok());
        h.insert(header::ORIGIN, HeaderValue::from_static("https://evil.example"));
        assert_eq!(check_origin(&h, &cfg).unwrap_err().code, "http.cross_origin");
    }
}
