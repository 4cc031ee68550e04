//! Access: who a caller is (docs/ARCHITECTURE.md, Security).
//!
//! Adapters turn what arrives into [`Credentials`] — over zenoh the query
//! attachment (a command proof, `fingerlab_proto::sign`: the token never
//! travels; or, on a rig without tokens, `{"client": .., "host": ..}`), over
//! HTTP the bearer token, the `X-Fingerlab-Client` header and the peer's
//! address — and [`Auth::identify`] turns those into a [`Caller`]: a name a
//! person can act on, the interface and host it came through, and a role.
//!
//! Tokens are configured as SHA-256 hashes; a bearer token is hashed on
//! arrival and only hashes are compared or kept — never the token, never in a
//! log. The same hash is the key that command proofs are verified with, and
//! that the rig proves its replies with.

use std::sync::Mutex;

use fingerlab_proto::sign::{CommandProof, Key, ProofRefusal, ReplayGuard};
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
    /// A command proof (zenoh), to be checked against the query's key and payload.
    pub proof: Option<CommandProof>,
    /// A token sent in the clear where a proof belongs (zenoh): refused.
    pub token_in_clear: bool,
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
    /// A token in the clear over zenoh.
    TokenInClear,
    /// A proof whose MAC does not verify.
    BadProof,
    /// A proof made too long ago.
    StaleProof,
    /// A proof seen before.
    Replayed,
    /// More commands within a replay window than the rig remembers.
    Busy,
}

impl Refusal {
    /// Stable code.
    pub fn code(self) -> ErrorCode {
        match self {
            Self::MissingToken => ErrorCode::AuthMissingToken,
            Self::BadToken => ErrorCode::AuthBadToken,
            Self::BadClientName => ErrorCode::ClientBadName,
            Self::BadAttachment => ErrorCode::AuthBadAttachment,
            Self::TokenInClear => ErrorCode::AuthTokenInClear,
            Self::BadProof => ErrorCode::AuthBadProof,
            Self::StaleProof => ErrorCode::AuthStaleProof,
            Self::Replayed => ErrorCode::AuthReplayed,
            Self::Busy => ErrorCode::ServerBusy,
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
            Self::BadAttachment => {
                "the query attachment must be a command proof (docs/ZENOH.md, Access) or, on a rig without tokens, JSON {\"client\": .., \"host\": ..}".into()
            }
            Self::TokenInClear => {
                "over zenoh a token is never sent: send a command proof made with it (the CLI, the Python example and the gateway do; docs/ZENOH.md, Access)"
                    .into()
            }
            Self::BadProof => "the command proof does not verify: the token is not valid for this rig, or the command was changed on the way".into(),
            Self::StaleProof => format!(
                "the command proof is more than {} s away from this rig's clock: check both clocks (NTP), then send it again",
                fingerlab_proto::sign::MAX_SKEW_MS / 1000
            ),
            Self::Replayed => "this command proof was used before: a replayed command is refused (send a new one)".into(),
            Self::Busy => "too many commands at once to check them for replays; try again".into(),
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
    /// The command's proof was verified with this key: the rig proves its reply with it.
    pub proven: Option<(Key, String)>,
}

impl Caller {
    /// A caller inside the server (the camera link, tests): an operator.
    pub fn internal(name: &str) -> Self {
        Self { name: name.into(), token: false, client: None, interface: Interface::Zenoh, host: None, role: Some(Role::Operator), refusal: None, proven: None }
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

/// A configured token: its holder, role and key (its SHA-256).
#[derive(Debug)]
struct Token {
    name: String,
    role: Role,
    hash: String,
    key: Key,
    key_id: String,
}

/// The configured tokens, as hashes, and the nonces of recent proofs.
#[derive(Debug)]
pub struct Auth {
    tokens: Vec<Token>,
    replays: Mutex<ReplayGuard>,
}

/// Nonces a rig remembers within one replay window: far more commands than a
/// lab sends in 30 s; beyond it commands are refused as busy, never unchecked.
const REPLAY_CAPACITY: usize = 100_000;

impl Auth {
    /// From the configured tokens (checked by the config: 64 hex digits).
    pub fn new(tokens: &[TokenConfig]) -> Self {
        let tokens = tokens
            .iter()
            .filter_map(|t| {
                let key = Key::from_hex(&t.sha256)?;
                Some(Token { name: t.name.clone(), role: t.role, hash: t.sha256.to_ascii_lowercase(), key_id: key.id(), key })
            })
            .collect();
        Self { tokens, replays: Mutex::new(ReplayGuard::new(REPLAY_CAPACITY)) }
    }

    /// Whether tokens are required (any configured).
    pub fn enabled(&self) -> bool {
        !self.tokens.is_empty()
    }

    /// Who the caller is, and what it may do. `signed` is the query's key
    /// expression and payload, which a command proof must cover (zenoh writes).
    pub fn identify(&self, creds: &Credentials, interface: Interface, signed: Option<(&str, &[u8])>) -> Caller {
        self.identify_at(creds, interface, signed, fingerlab_proto::sign::now_ms())
    }

    fn identify_at(&self, creds: &Credentials, interface: Interface, signed: Option<(&str, &[u8])>, now_ms: u64) -> Caller {
        let (given, host) = match &creds.proof {
            Some(p) => (Some(p.client.clone()), p.host.clone()),
            None => (creds.client.clone(), creds.host.clone()),
        };
        let mut caller = Caller {
            name: given.clone().unwrap_or_else(|| format!("{interface}-client")),
            token: false,
            client: None,
            interface,
            host,
            role: None,
            refusal: None,
            proven: None,
        };
        let refuse = |mut c: Caller, r: Refusal| {
            c.refusal = Some(r);
            c
        };
        if creds.malformed {
            return refuse(caller, Refusal::BadAttachment);
        }
        if creds.token_in_clear {
            return refuse(caller, Refusal::TokenInClear);
        }
        if given.as_deref().is_some_and(|g| client_name(g).is_err()) || caller.host.as_deref().is_some_and(|h| client_name(h).is_err()) {
            // never shown: the name is not one a page or a log should carry
            caller.name = format!("{interface}-client");
            caller.host = None;
            return refuse(caller, Refusal::BadClientName);
        }
        if let Some(proof) = &creds.proof {
            let Some(t) = self.tokens.iter().find(|t| t.key_id == proof.key_id) else {
                return refuse(caller, if self.enabled() { Refusal::BadToken } else { Refusal::BadProof });
            };
            let Some((key_expr, payload)) = signed else { return refuse(caller, Refusal::BadProof) };
            if !proof.verify(&t.key, key_expr, payload) {
                return refuse(caller, Refusal::BadProof);
            }
            // only a proof that verifies spends its nonce: forgeries cannot block real commands
            let admitted = self.replays.lock().unwrap_or_else(|p| p.into_inner()).admit(&proof.nonce, proof.ts_ms, now_ms);
            match admitted {
                Err(ProofRefusal::Stale) => return refuse(caller, Refusal::StaleProof),
                Err(ProofRefusal::Replayed) => return refuse(caller, Refusal::Replayed),
                Err(ProofRefusal::Busy) => return refuse(caller, Refusal::Busy),
                Ok(()) => {}
            }
            return Caller {
                name: t.name.clone(),
                token: true,
                client: given,
                role: Some(t.role),
                proven: Some((t.key.clone(), proof.nonce.clone())),
                ..caller
            };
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
        match self.tokens.iter().find(|t| t.hash == hash) {
            Some(t) => Caller { name: t.name.clone(), token: true, client: given, role: Some(t.role), ..caller },
            None if !self.enabled() => {
                // a token where none is configured proves nothing: a local operator
                caller.role = Some(Role::Operator);
                caller
            }
            None => refuse(caller, Refusal::BadToken),
        }
    }
}

/// Credentials from a zenoh attachment: a command proof, or on a rig without
/// tokens `{"client": .., "host": ..}`. A token in the clear (the text alone,
/// or a `token` field) is marked to be refused: over zenoh whoever answers a
/// query reads its attachment.
pub fn zenoh_credentials(attachment: Option<&[u8]>) -> Credentials {
    let Some(bytes) = attachment else { return Credentials::default() };
    let Ok(text) = std::str::from_utf8(bytes) else { return Credentials { malformed: true, ..Credentials::default() } };
    let text = text.trim();
    if text.is_empty() {
        return Credentials::default();
    }
    if !text.starts_with('{') {
        return Credentials { token_in_clear: true, ..Credentials::default() };
    }
    let Ok(serde_json::Value::Object(v)) = fingerlab_proto::json::parse(text) else {
        return Credentials { malformed: true, ..Credentials::default() };
    };
    if v.contains_key("mac") {
        return match serde_json::from_value::<CommandProof>(serde_json::Value::Object(v)) {
            Ok(p) => Credentials { proof: Some(p), ..Credentials::default() },
            Err(_) => Credentials { malformed: true, ..Credentials::default() },
        };
    }
    if v.contains_key("token") {
        return Credentials { token_in_clear: true, ..Credentials::default() };
    }
    let field = |k: &str| match v.get(k) {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(serde_json::Value::String(s)) => Ok(Some(s.clone())),
        Some(_) => Err(()),
    };
    if v.keys().any(|k| k != "client" && k != "host") {
        return Credentials { malformed: true, ..Credentials::default() };
    }
    match (field("client"), field("host")) {
        (Ok(client), Ok(host)) => Credentials { client, host, ..Credentials::default() },
        _ => Credentials { malformed: true, ..Credentials::default() },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KEY_EXPR: &str = "fingerlab/twin/cmd/gains";
    const PAYLOAD: &[u8] = br#"{"schema":1,"kp":-0.5}"#;

    fn tokens() -> Auth {
        Auth::new(&[
            TokenConfig { name: "ada".into(), role: Role::Operator, sha256: hash_token("op-secret") },
            TokenConfig { name: "vic".into(), role: Role::Viewer, sha256: hash_token("view-secret") },
        ])
    }

    fn zenoh(a: &Auth, att: &[u8]) -> Caller {
        a.identify(&zenoh_credentials(Some(att)), Interface::Zenoh, Some((KEY_EXPR, PAYLOAD)))
    }

    fn proof(token: &str, client: &str, host: Option<&str>, nonce: u8) -> String {
        CommandProof::sign(&Key::of_token(token), KEY_EXPR, client, host, fingerlab_proto::sign::now_ms(), &[nonce; 16], PAYLOAD).to_json()
    }

    #[test]
    fn roles_from_proofs_and_bearer_tokens() {
        let a = tokens();
        let c = zenoh(&a, proof("op-secret", "lab-pc", Some("vm"), 1).as_bytes());
        // the token names the person; the client name says through what
        assert_eq!((c.name.as_str(), c.client.as_deref(), c.token, c.role), ("ada", Some("lab-pc"), true, Some(Role::Operator)));
        assert_eq!(c.describe(), "ada (lab-pc) via zenoh from vm");
        assert!(c.proven.is_some(), "the reply is to be proven");
        assert_eq!(zenoh(&a, proof("view-secret", "v", None, 2).as_bytes()).role, Some(Role::Viewer));
        assert_eq!(zenoh(&a, proof("nope", "x", None, 3).as_bytes()).refusal, Some(Refusal::BadToken));
        let bearer = |t: &str| a.identify(&Credentials { token: Some(t.into()), ..Default::default() }, Interface::Http, None);
        assert_eq!(bearer("op-secret").role, Some(Role::Operator));
        assert_eq!(bearer("nope").refusal, Some(Refusal::BadToken));
        assert_eq!(a.identify(&Credentials::default(), Interface::Http, None).refusal, Some(Refusal::MissingToken));
        assert_eq!(Auth::new(&[]).identify(&Credentials::default(), Interface::Http, None).role, Some(Role::Operator));
        assert_eq!(hash_token("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    }

    #[test]
    fn over_zenoh_a_token_in_the_clear_is_refused_and_a_proof_counts_once() {
        let a = tokens();
        assert_eq!(zenoh(&a, b"op-secret").refusal, Some(Refusal::TokenInClear));
        assert_eq!(zenoh(&a, br#"{"token":"op-secret","client":"lab-pc"}"#).refusal, Some(Refusal::TokenInClear));
        let p = proof("op-secret", "ada", None, 9);
        assert_eq!(zenoh(&a, p.as_bytes()).role, Some(Role::Operator));
        assert_eq!(zenoh(&a, p.as_bytes()).refusal, Some(Refusal::Replayed), "the same command again");
        // a proof for another payload or key is no proof for this one
        let other = a.identify(&zenoh_credentials(Some(proof("op-secret", "ada", None, 10).as_bytes())), Interface::Zenoh, Some((KEY_EXPR, b"{}")));
        assert_eq!(other.refusal, Some(Refusal::BadProof));
        // a forged proof spends no nonce: the real command still goes through
        let real = CommandProof::sign(&Key::of_token("op-secret"), KEY_EXPR, "ada", None, fingerlab_proto::sign::now_ms(), &[11; 16], PAYLOAD);
        let forged = CommandProof { mac: "00".repeat(32), ..real.clone() };
        assert_eq!(zenoh(&a, forged.to_json().as_bytes()).refusal, Some(Refusal::BadProof));
        assert_eq!(zenoh(&a, real.to_json().as_bytes()).role, Some(Role::Operator));
        // a proof from long ago
        let old = CommandProof::sign(&Key::of_token("op-secret"), KEY_EXPR, "ada", None, 1_000, &[12; 16], PAYLOAD);
        assert_eq!(zenoh(&a, old.to_json().as_bytes()).refusal, Some(Refusal::StaleProof));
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
        assert_eq!(zenoh(&a, br#"{"client":"x","role":"admin"}"#).refusal, Some(Refusal::BadAttachment));
        assert_eq!(zenoh(&a, br#"{"mac":"00"}"#).refusal, Some(Refusal::BadAttachment));
        assert_eq!(zenoh(&a, b"\xff").refusal, Some(Refusal::BadAttachment));
    }

    #[test]
    fn two_local_callers_without_tokens_are_distinct_holders() {
        let a = Auth::new(&[]);
        let dashboard =
            a.identify(&Credentials { client: Some("dashboard".into()), host: Some("127.0.0.1".into()), ..Default::default() }, Interface::Http, None);
        let cli = zenoh(&a, br#"{"client":"root","host":"vm"}"#);
        assert!(!dashboard.same_holder(&cli));
        assert_ne!(dashboard.describe(), cli.describe());
        assert_eq!(dashboard.describe(), "dashboard via http from 127.0.0.1 (no token)");
        assert!(cli.same_holder(&zenoh(&a, br#"{"client":"root","host":"vm"}"#)));
        // a nameless caller is named after its interface, never "local"
        assert_eq!(a.identify(&Credentials::default(), Interface::Http, None).name, "http-client");
        // one token is one person, whatever the interface
        let t = tokens();
        let http = t.identify(&Credentials { token: Some("op-secret".into()), host: Some("10.0.0.7".into()), ..Default::default() }, Interface::Http, None);
        assert!(http.same_holder(&zenoh(&t, proof("op-secret", "lab-pc", None, 20).as_bytes())));
    }
}
