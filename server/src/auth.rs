//! Access: tokens with roles, configured as SHA-256 hashes (system.md, Security).
//!
//! A write carries its token in the zenoh query attachment (and, over HTTP,
//! as a bearer token): either the token text itself or JSON
//! `{"token": "...", "client": "name"}`. Tokens are hashed on arrival and only
//! hashes are compared, kept or logged — never the token.

use sha2::{Digest, Sha256};

use crate::config::TokenConfig;

/// What a caller may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Role {
    /// Read only.
    Viewer,
    /// Write commands.
    Operator,
    /// Operator, and manage the control lease.
    Admin,
}

impl Role {
    /// Parses `viewer`, `operator`, `admin`.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "viewer" => Ok(Self::Viewer),
            "operator" => Ok(Self::Operator),
            "admin" => Ok(Self::Admin),
            other => Err(format!("role '{other}' must be viewer, operator or admin")),
        }
    }

    /// The name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Viewer => "viewer",
            Self::Operator => "operator",
            Self::Admin => "admin",
        }
    }
}

/// Who sent a command.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Caller {
    /// Client name (lease holder identity).
    pub client: String,
    /// Role, or `None` when the token was missing or wrong.
    pub role: Option<Role>,
    /// Why there is no role: `auth.missing_token` or `auth.bad_token`.
    pub refusal: Option<&'static str>,
}

/// Hex SHA-256 of a token (what the configuration stores).
pub fn hash_token(token: &str) -> String {
    let digest = Sha256::digest(token.as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Whether a zenoh endpoint listens on loopback only.
pub fn is_loopback_endpoint(endpoint: &str) -> bool {
    let addr = endpoint.split_once('/').map(|(_, a)| a).unwrap_or(endpoint);
    let host = addr.split('#').next().unwrap_or(addr);
    let host = match host.rsplit_once(':') {
        Some((h, _)) => h,
        None => host,
    };
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host == "localhost" || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// Checks tokens against the configured hashes.
#[derive(Debug, Clone)]
pub struct Auth {
    tokens: Vec<(String, String, Role)>,
}

impl Auth {
    /// From the configured tokens (already checked by the config).
    pub fn new(tokens: &[TokenConfig]) -> Self {
        Self {
            tokens: tokens
                .iter()
                .map(|t| (t.sha256.to_ascii_lowercase(), t.name.clone(), Role::parse(&t.role).unwrap_or(Role::Viewer)))
                .collect(),
        }
    }

    /// Whether tokens are required (any configured).
    pub fn enabled(&self) -> bool {
        !self.tokens.is_empty()
    }

    /// Identifies the caller from an attachment (or a bearer token).
    pub fn caller(&self, attachment: Option<&[u8]>) -> Caller {
        let (token, client) = parse_attachment(attachment);
        if !self.enabled() {
            // loopback-only mode: every local caller operates
            return Caller { client: client.unwrap_or_else(|| "local".into()), role: Some(Role::Operator), refusal: None };
        }
        let Some(token) = token else {
            return Caller { client: client.unwrap_or_else(|| "anonymous".into()), role: None, refusal: Some("auth.missing_token") };
        };
        let hash = hash_token(&token);
        match self.tokens.iter().find(|(h, _, _)| *h == hash) {
            Some((_, name, role)) => Caller { client: client.unwrap_or_else(|| name.clone()), role: Some(*role), refusal: None },
            None => Caller { client: client.unwrap_or_else(|| "anonymous".into()), role: None, refusal: Some("auth.bad_token") },
        }
    }
}

/// `(token, client)` from an attachment: JSON `{"token":..,"client":..}` or the token text.
fn parse_attachment(attachment: Option<&[u8]>) -> (Option<String>, Option<String>) {
    let Some(text) = attachment.and_then(|a| std::str::from_utf8(a).ok()).map(str::trim).filter(|t| !t.is_empty()) else {
        return (None, None);
    };
    if text.starts_with('{') {
        let v: serde_json::Value = serde_json::from_str(text).unwrap_or_default();
        let s = |k: &str| v.get(k).and_then(|x| x.as_str()).map(|x| x.chars().take(64).collect::<String>());
        return (s("token"), s("client"));
    }
    (Some(text.to_string()), None)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tokens() -> Auth {
        Auth::new(&[
            TokenConfig { name: "ada".into(), role: "operator".into(), sha256: hash_token("op-secret") },
            TokenConfig { name: "vic".into(), role: "viewer".into(), sha256: hash_token("view-secret") },
        ])
    }

    #[test]
    fn roles_from_tokens() {
        let a = tokens();
        assert_eq!(a.caller(Some(b"op-secret")).role, Some(Role::Operator));
        assert_eq!(a.caller(Some(br#"{"token":"op-secret","client":"lab-pc"}"#)).client, "lab-pc");
        assert_eq!(a.caller(Some(b"view-secret")).role, Some(Role::Viewer));
        assert_eq!(a.caller(Some(b"nope")).refusal, Some("auth.bad_token"));
        assert_eq!(a.caller(None).refusal, Some("auth.missing_token"));
        assert_eq!(Auth::new(&[]).caller(None).role, Some(Role::Operator));
        assert_eq!(hash_token("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    }

    #[test]
    fn loopback_endpoints() {
        assert!(is_loopback_endpoint("tcp/127.0.0.1:7447"));
        assert!(is_loopback_endpoint("tcp/[::1]:7447"));
        assert!(is_loopback_endpoint("tcp/localhost:7447"));
        assert!(!is_loopback_endpoint("tcp/0.0.0.0:7447"));
        assert!(!is_loopback_endpoint("tcp/192.168.1.2:7447"));
    }
}
