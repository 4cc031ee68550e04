//! Access: who a caller is (system.md, Security).
//!
//! Adapters turn what arrives into [`Credentials`] — over zenoh the query
//! attachment (`{"token": .., "client": .., "host": ..}` or the token text),
//! over HTTP the bearer token, the `X-Fingerlab-Client` header and the peer's
//! address — and [`Auth::identify`] turns those into a [`Caller`]: a name a
//! person can act on, the interface and host it came through, and a role.
//!
//! Tokens are configured as SHA-256 hashes; a token is hashed on arrival and
//! only hashes are compared or kept — never the token, never in a log.

use fingerlab_proto::validate::{CLIENT_PUNCTUATION, MAX_CLIENT_CHARS, client_name};
use fingerlab_proto::{ErrorCode, Interface, Role};
use sha2::{Digest, Sha256};

use crate::config::TokenConfig;

/// What a caller presented, as its adapter read it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Credentials {
    /// The token, if one was given.
    pub token: Option<String>,
    /// The name the caller gives itself, if any.
    pub client: Option<String>,
    /// Where it comes from: the peer address over HTTP; over zenoh, the host
    /// the client names (zenoh does not tell a queryable who asked).
    pub host: Option<String>,
    /// The attachment could not be read (not JSON where JSON was meant).
    pub malformed: bool,
}

/// Why a caller has no role.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// This rig needs a token and none was given.
    MissingToken,
    /// The token is not one of this rig's.
    BadToken,
    /// The caller's name breaks the rules of [`client_name`].
    BadClientName,
    /// The attachment is not the JSON it claims to be.
    BadAttachment,
}

impl Refusal {
    /// Stable code.
    pub fn code(self) -> ErrorCode {
        match self {
            Self::MissingToken => ErrorCode::AuthMissingToken,
            Self::BadToken => ErrorCode::AuthBadToken,
            Self::BadClientName => ErrorCode::ClientBadName,
            Self::BadAttachment => ErrorCode::AuthBadAttachment,
        }
    }

    /// What to do about it.
    pub fn message(self) -> String {
        match self {
            Self::MissingToken => "this rig needs a token for writes (zenoh: the query attachment; HTTP: Authorization: Bearer)".into(),
            Self::BadToken => "the token is not valid for this rig".into(),
            Self::BadClientName => format!(
                "the client or host name is refused: a name is 1 to {MAX_CLIENT_CHARS} ASCII letters, digits and {CLIENT_PUNCTUATION:?} (e.g. ada@lab-pc)"
            ),
            Self::BadAttachment => "the query attachment must be a token or JSON {\"token\": .., \"client\": .., \"host\": ..}".into(),
        }
    }
}

/// Who sent a command: the lease holder's identity and the caller's rights.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Caller {
    /// The name a person reads: the token's configured name when a token
    /// proved it, else the name the caller gave, else `<interface>-client`.
    pub name: String,
    /// Whether a token proved the name.
    pub token: bool,
    /// The name the caller gave itself, when a token also names it (the
    /// program or machine a person uses: `ada` through `lab-pc`).
    pub client: Option<String>,
    /// The interface it came through.
    pub interface: Interface,
    /// Where from, when known.
    pub host: Option<String>,
    /// Its role, or `None` with the reason in `refusal`.
    pub role: Option<Role>,
    /// Why there is no role.
    pub refusal: Option<Refusal>,
}

impl Caller {
    /// A caller inside the server (the camera link, tests): an operator.
    pub fn internal(name: &str) -> Self {
        Self { name: name.into(), token: false, client: None, interface: Interface::Zenoh, host: None, role: Some(Role::Operator), refusal: None }
    }

    /// Whether `other` is the same holder of the control lease: one person
    /// (one token) from any interface; without a token, the same name from
    /// the same interface and host.
    pub fn same_holder(&self, other: &Caller) -> bool {
        match (self.token, other.token) {
            (true, true) => self.name == other.name,
            (false, false) => self.name == other.name && self.interface == other.interface && self.host == other.host,
            _ => false,
        }
    }

    /// The holder as a person reads it: `ada via http from 10.0.0.7`,
    /// `root@vm via zenoh from vm (no token)`.
    pub fn describe(&self) -> String {
        let mut s = self.name.clone();
        if let Some(c) = self.client.as_ref().filter(|c| **c != self.name) {
            s.push_str(&format!(" ({c})"));
        }
        s.push_str(&format!(" via {}", self.interface));
        if let Some(h) = &self.host {
            s.push_str(&format!(" from {h}"));
        }
        if !self.token {
            s.push_str(" (no token)");
        }
        s
    }
}

/// Hex SHA-256 of a token (what the configuration stores).
pub fn hash_token(token: &str) -> String {
    let digest = Sha256::digest(token.as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// The configured tokens, as hashes.
#[derive(Debug, Clone)]
pub struct Auth {
    tokens: Vec<(String, String, Role)>,
}

impl Auth {
    /// From the configured tokens (checked by the config).
    pub fn new(tokens: &[TokenConfig]) -> Self {
        Self { tokens: tokens.iter().map(|t| (t.sha256.to_ascii_lowercase(), t.name.clone(), t.role)).collect() }
    }

    /// Whether tokens are required (any configured).
    pub fn enabled(&self) -> bool {
        !self.tokens.is_empty()
    }

    /// Who the caller is, and what it may do.
    pub fn identify(&self, creds: &Credentials, interface: Interface) -> Caller {
        let host = creds.host.clone();
        let given = creds.client.clone();
        let mut caller = Caller {
            name: given.clone().unwrap_or_else(|| format!("{interface}-client")),
            token: false,
            client: None,
            interface,
            host,
            role: None,
            refusal: None,
        };
        let refuse = |mut c: Caller, r: Refusal| {
            c.refusal = Some(r);
            c
        };
        if creds.malformed {
            return refuse(caller, Refusal::BadAttachment);
        }
        if given.as_deref().is_some_and(|g| client_name(g).is_err()) || caller.host.as_deref().is_some_and(|h| client_name(h).is_err()) {
            // never shown: the name is not one a page or a log should carry
            caller.name = format!("{interface}-client");
            caller.host = None;
            return refuse(caller, Refusal::BadClientName);
        }
        let Some(token) = &creds.token else {
            if self.enabled() {
                return refuse(caller, Refusal::MissingToken);
            }
            // loopback-only mode: every local caller operates
            caller.role = Some(Role::Operator);
            return caller;
        };
        let hash = hash_token(token);
        match self.tokens.iter().find(|(h, _, _)| *h == hash) {
            Some((_, name, role)) => Caller { name: name.clone(), token: true, client: given, role: Some(*role), ..caller },
            None if !self.enabled() => {
                // a token where none is configured proves nothing: a local operator
                caller.role = Some(Role::Operator);
                caller
            }
            None => refuse(caller, Refusal::BadToken),
        }
    }
}

/// Credentials from a zenoh attachment: JSON `{"token":..,"client":..,"host":..}` or the token text.
pub fn zenoh_credentials(attachment: Option<&[u8]>) -> Credentials {
    let Some(bytes) = attachment else { return Credentials::default() };
    let Ok(text) = std::str::from_utf8(bytes) else { return Credentials { malformed: true, ..Credentials::default() } };
    let text = text.trim();
    if text.is_empty() {
        return Credentials::default();
    }
    if !text.starts_with('{') {
        return Credentials { token: Some(text.to_string()), ..Credentials::default() };
    }
    let Ok(serde_json::Value::Object(v)) = fingerlab_proto::json::parse(text) else {
        return Credentials { malformed: true, ..Credentials::default() };
    };
    let field = |k: &str| match v.get(k) {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(serde_json::Value::String(s)) => Ok(Some(s.clone())),
        Some(_) => Err(()),
    };
    match (field("token"), field("client"), field("host")) {
        (Ok(token), Ok(client), Ok(host)) => Credentials { token, client, host, malformed: false },
        _ => Credentials { malformed: true, ..Credentials::default() },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tokens() -> Auth {
        Auth::new(&[
            TokenConfig { name: "ada".into(), role: Role::Operator, sha256: hash_token("op-secret") },
            TokenConfig { name: "vic".into(), role: Role::Viewer, sha256: hash_token("view-secret") },
        ])
    }

    fn zenoh(a: &Auth, att: &[u8]) -> Caller {
        a.identify(&zenoh_credentials(Some(att)), Interface::Zenoh)
    }

    #[test]
    fn roles_from_tokens() {
        let a = tokens();
        assert_eq!(zenoh(&a, b"op-secret").role, Some(Role::Operator));
        let c = zenoh(&a, br#"{"token":"op-secret","client":"lab-pc","host":"vm"}"#);
        // the token names the person; the client name says through what
        assert_eq!((c.name.as_str(), c.client.as_deref(), c.token), ("ada", Some("lab-pc"), true));
        assert_eq!(c.describe(), "ada (lab-pc) via zenoh from vm");
        assert_eq!(zenoh(&a, b"view-secret").role, Some(Role::Viewer));
        assert_eq!(zenoh(&a, b"nope").refusal, Some(Refusal::BadToken));
        assert_eq!(a.identify(&Credentials::default(), Interface::Http).refusal, Some(Refusal::MissingToken));
        assert_eq!(Auth::new(&[]).identify(&Credentials::default(), Interface::Http).role, Some(Role::Operator));
        assert_eq!(hash_token("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    }

    #[test]
    fn bad_names_and_attachments_are_refused() {
        let a = Auth::new(&[]);
        let c = zenoh(&a, br#"{"client":"<svg onload=alert(1)>"}"#);
        assert_eq!((c.refusal, c.role, c.name.as_str()), (Some(Refusal::BadClientName), None, "zenoh-client"));
        assert_eq!(zenoh(&a, br#"{"client":"ok","host":"a b"}"#).refusal, Some(Refusal::BadClientName));
        assert_eq!(zenoh(&a, br#"{"client":"#).refusal, Some(Refusal::BadAttachment));
        assert_eq!(zenoh(&a, br#"{"client":3}"#).refusal, Some(Refusal::BadAttachment));
        assert_eq!(zenoh(&a, br#"{"client":"x","client":"y"}"#).refusal, Some(Refusal::BadAttachment));
        assert_eq!(a.identify(&zenoh_credentials(Some(b"\xff")), Interface::Zenoh).refusal, Some(Refusal::BadAttachment));
    }

    #[test]
    fn two_local_callers_without_tokens_are_distinct_holders() {
        let a = Auth::new(&[]);
        let dashboard = a.identify(&Credentials { client: Some("dashboard".into()), host: Some("127.0.0.1".into()), ..Default::default() }, Interface::Http);
        let cli = zenoh(&a, br#"{"client":"root","host":"vm"}"#);
        assert!(!dashboard.same_holder(&cli));
        assert_ne!(dashboard.describe(), cli.describe());
        assert_eq!(dashboard.describe(), "dashboard via http from 127.0.0.1 (no token)");
        assert!(cli.same_holder(&zenoh(&a, br#"{"client":"root","host":"vm"}"#)));
        // a nameless caller is named after its interface, never "local"
        assert_eq!(a.identify(&Credentials::default(), Interface::Http).name, "http-client");
        // one token is one person, whatever the interface
        let t = tokens();
        let http = t.identify(&Credentials { token: Some("op-secret".into()), host: Some("10.0.0.7".into()), ..Default::default() }, Interface::Http);
        assert!(http.same_holder(&zenoh(&t, br#"{"token":"op-secret","client":"lab-pc"}"#)));
    }
}
