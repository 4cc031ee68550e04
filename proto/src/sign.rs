//! The command proof (docs/ARCHITECTURE.md, Across hosts; docs/DEPLOY.md, threat model):
//! over zenoh a token never leaves its client. A write carries, in its query
//! attachment, who sends it, when, a fresh nonce and an HMAC-SHA256 of all of
//! that and of the payload, keyed by the token's key; the rig verifies it,
//! refuses a stale or repeated one, and proves its reply the same way, bound
//! to the command's nonce. A peer that answers a query in the rig's place, or
//! records a command to send it again, learns nothing it can use: it sees no
//! token, cannot make a proof the client accepts, and a replay is refused.
//!
//! **decision**: the key of a token is `SHA-256(token)` — exactly the hash the
//! server's configuration already stores for it (`[[tokens]] sha256`), so a
//! rig verifies proofs from the same configuration it checked bearer tokens
//! with. Those hashes are therefore secrets of the rig (as the tokens are of
//! their holders): a party that reads a rig's configuration can sign commands
//! to that rig, though it still cannot present the token over HTTP.
//!
//! Wire form (JSON, in the attachment of the query and of the reply):
//! - command: `{"v":1,"client":..,"host":..,"key_id":..,"ts_ms":..,"nonce":..,"mac":..}`
//! - reply: `{"v":1,"nonce":..,"mac":..}`
//!
//! The MACs cover, line by line: a domain (`fingerlab/cmd/v1` or
//! `fingerlab/reply/v1`), the query's key expression (so a proof for
//! `cmd/gains` of one rig is worth nothing on another key or rig), the
//! caller's name and host, the time, the nonce, and the SHA-256 of the payload.

use hmac::{Hmac, Mac};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// The proof format this crate writes and reads.
pub const PROOF_VERSION: u32 = 1;
/// How far a command's time may be from the rig's clock (ms). Commands
/// older than this are refused; a nonce is remembered at least this long.
pub const MAX_SKEW_MS: u64 = 30_000;

type HmacSha256 = Hmac<Sha256>;

/// The key a token gives: `SHA-256(token)`.
#[derive(Clone, PartialEq, Eq)]
pub struct Key([u8; 32]);

impl std::fmt::Debug for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // never the key itself
        write!(f, "Key({})", self.id())
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(text: &str) -> Option<Vec<u8>> {
    if text.len() % 2 != 0 || !text.bytes().all(|b| b.is_ascii_hexdigit()) {
        return None;
    }
    (0..text.len()).step_by(2).map(|i| u8::from_str_radix(&text[i..i + 2], 16).ok()).collect()
}

impl Key {
    /// The key of `token` (what a client computes).
    pub fn of_token(token: &str) -> Self {
        Self(Sha256::digest(token.as_bytes()).into())
    }

    /// The key from its hex form (what a rig's configuration stores).
    pub fn from_hex(text: &str) -> Option<Self> {
        let b = unhex(&text.to_ascii_lowercase())?;
        Some(Self(b.try_into().ok()?))
    }

    /// A short public name of the key, so a rig knows which key to verify
    /// with without trying them all: 16 hex digits of `SHA-256("fingerlab/key-id/v1" | key)`.
    pub fn id(&self) -> String {
        let mut h = Sha256::new();
        h.update(b"fingerlab/key-id/v1\n");
        h.update(self.0);
        hex(&h.finalize()[..8])
    }

    fn mac(&self, parts: &[&[u8]]) -> HmacSha256 {
        let mut m = HmacSha256::new_from_slice(&self.0).expect("HMAC takes a key of any length");
        for (i, p) in parts.iter().enumerate() {
            if i > 0 {
                m.update(b"\n");
            }
            m.update(p);
        }
        m
    }
}

fn payload_digest(payload: &[u8]) -> String {
    hex(&Sha256::digest(payload))
}

/// What a signed command carries (the query attachment).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandProof {
    /// [`PROOF_VERSION`].
    pub v: u32,
    /// Who sends it (a client name; the token's configured name is what the rig shows).
    pub client: String,
    /// Where from, as the client names it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
    /// [`Key::id`] of the token's key.
    pub key_id: String,
    /// The client's clock (ms since the Unix epoch).
    pub ts_ms: u64,
    /// 32 hex digits, fresh for every command.
    pub nonce: String,
    /// HMAC-SHA256, hex.
    pub mac: String,
}

fn command_mac(key: &Key, key_expr: &str, client: &str, host: Option<&str>, ts_ms: u64, nonce: &str, payload: &[u8]) -> HmacSha256 {
    let ts = ts_ms.to_string();
    let digest = payload_digest(payload);
    key.mac(&[b"fingerlab/cmd/v1", key_expr.as_bytes(), client.as_bytes(), host.unwrap_or("").as_bytes(), ts.as_bytes(), nonce.as_bytes(), digest.as_bytes()])
}

impl CommandProof {
    /// Signs `payload` for the query on `key_expr` (e.g. `fingerlab/finger1/cmd/gains`).
    /// `nonce` must be fresh random bytes (16 are plenty).
    pub fn sign(key: &Key, key_expr: &str, client: &str, host: Option<&str>, ts_ms: u64, nonce: &[u8], payload: &[u8]) -> Self {
        let nonce = hex(nonce);
        let mac = hex(&command_mac(key, key_expr, client, host, ts_ms, &nonce, payload).finalize().into_bytes());
        Self { v: PROOF_VERSION, client: client.into(), host: host.map(str::to_string), key_id: key.id(), ts_ms, nonce, mac }
    }

    /// Whether the MAC is right for `key`, `key_expr` and `payload`
    /// (time and replay are the verifier's: see [`ReplayGuard`]).
    pub fn verify(&self, key: &Key, key_expr: &str, payload: &[u8]) -> bool {
        let Some(mac) = unhex(&self.mac) else { return false };
        self.v == PROOF_VERSION && command_mac(key, key_expr, &self.client, self.host.as_deref(), self.ts_ms, &self.nonce, payload).verify_slice(&mac).is_ok()
    }

    /// The attachment text.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// What a rig's reply to a signed command carries (the reply attachment).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplyProof {
    /// [`PROOF_VERSION`].
    pub v: u32,
    /// The command's nonce.
    pub nonce: String,
    /// HMAC-SHA256, hex.
    pub mac: String,
}

fn reply_mac(key: &Key, key_expr: &str, nonce: &str, reply: &[u8]) -> HmacSha256 {
    let digest = payload_digest(reply);
    key.mac(&[b"fingerlab/reply/v1", key_expr.as_bytes(), nonce.as_bytes(), digest.as_bytes()])
}

impl ReplyProof {
    /// The rig proves its `reply` to the command with `nonce` on `key_expr`.
    pub fn sign(key: &Key, key_expr: &str, nonce: &str, reply: &[u8]) -> Self {
        Self { v: PROOF_VERSION, nonce: nonce.into(), mac: hex(&reply_mac(key, key_expr, nonce, reply).finalize().into_bytes()) }
    }

    /// Whether `reply` came from the holder of `key`, for the command with `nonce` on `key_expr`.
    pub fn verify(&self, key: &Key, key_expr: &str, nonce: &str, reply: &[u8]) -> bool {
        let Some(mac) = unhex(&self.mac) else { return false };
        self.v == PROOF_VERSION && self.nonce == nonce && reply_mac(key, key_expr, nonce, reply).verify_slice(&mac).is_ok()
    }

    /// The attachment text.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// Why a proof is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProofRefusal {
    /// Its time is further than [`MAX_SKEW_MS`] from the rig's clock.
    Stale,
    /// Its nonce was seen already: a replay.
    Replayed,
    /// Too many commands within the window to remember them all.
    Busy,
}

/// Remembers the nonces of the last [`MAX_SKEW_MS`], so that a command is
/// accepted once: a stale one is refused by its time, a repeated one by its nonce.
#[derive(Debug)]
pub struct ReplayGuard {
    seen: std::collections::HashMap<String, u64>,
    capacity: usize,
}

impl ReplayGuard {
    /// A guard that remembers at most `capacity` nonces (commands beyond it
    /// within one window are refused as busy, never let through unchecked).
    pub fn new(capacity: usize) -> Self {
        Self { seen: std::collections::HashMap::new(), capacity }
    }

    /// Admits a proof made at `ts_ms` with `nonce`, seen at `now_ms`, or says why not.
    pub fn admit(&mut self, nonce: &str, ts_ms: u64, now_ms: u64) -> Result<(), ProofRefusal> {
        if ts_ms.abs_diff(now_ms) > MAX_SKEW_MS {
            return Err(ProofRefusal::Stale);
        }
        // forget what no longer passes the time check anyway
        if self.seen.len() >= self.capacity {
            self.seen.retain(|_, t| t.abs_diff(now_ms) <= MAX_SKEW_MS);
        }
        if self.seen.contains_key(nonce) {
            return Err(ProofRefusal::Replayed);
        }
        if self.seen.len() >= self.capacity {
            return Err(ProofRefusal::Busy);
        }
        self.seen.insert(nonce.to_string(), ts_ms);
        Ok(())
    }
}

/// Choosing the rig's reply among every reply a proven command got (it is
/// sent to every queryable on its key): only a reply proven with the
/// command's key and nonce is taken. A refusal of the credentials themselves
/// (`auth.*`: an unknown token, a bad proof) cannot be proven — the rig has
/// no key to prove it with — so it is kept to report if nothing proven comes:
/// a forged one can only deny, never make a command appear to succeed.
/// The CLI and the gateway both choose with it.
#[derive(Debug)]
pub struct ReplyPick {
    key: Key,
    key_expr: String,
    nonce: String,
    unproven: usize,
    auth_refusal: Option<Vec<u8>>,
}

/// What a [`ReplyPick`] ends with when no reply was proven.
#[derive(Debug, PartialEq, Eq)]
pub enum NoProvenReply {
    /// An unproven `auth.*` refusal: the body to report.
    AuthRefusal(Vec<u8>),
    /// This many replies came, none proven: a peer that is not the rig answered, or the token is not this rig's.
    Unproven(usize),
    /// No reply at all.
    NoReply,
}

impl ReplyPick {
    /// For the command sent to `key_expr` with `nonce`, signed with `key`.
    pub fn new(key: Key, key_expr: &str, nonce: &str) -> Self {
        Self { key, key_expr: key_expr.into(), nonce: nonce.into(), unproven: 0, auth_refusal: None }
    }

    /// One reply (its payload and attachment): `Some(body)` when the rig proved it.
    pub fn offer(&mut self, body: Vec<u8>, attachment: Option<&[u8]>) -> Option<Vec<u8>> {
        let proven =
            attachment.and_then(|a| serde_json::from_slice::<ReplyProof>(a).ok()).is_some_and(|p| p.verify(&self.key, &self.key_expr, &self.nonce, &body));
        if proven {
            return Some(body);
        }
        if self.auth_refusal.is_none() && is_auth_refusal(&body) {
            self.auth_refusal = Some(body);
        }
        self.unproven += 1;
        None
    }

    /// An error reply (never proven).
    pub fn offer_error(&mut self) {
        self.unproven += 1;
    }

    /// Why nothing was taken.
    pub fn finish(self) -> NoProvenReply {
        match (self.auth_refusal, self.unproven) {
            (Some(body), _) => NoProvenReply::AuthRefusal(body),
            (None, 0) => NoProvenReply::NoReply,
            (None, n) => NoProvenReply::Unproven(n),
        }
    }
}

fn is_auth_refusal(body: &[u8]) -> bool {
    serde_json::from_slice::<serde_json::Value>(body).is_ok_and(|v| v["ok"] == false && v["code"].as_str().is_some_and(|c| c.starts_with("auth.")))
}

/// Milliseconds since the Unix epoch, now.
pub fn now_ms() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_millis() as u64).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    const KEY_EXPR: &str = "fingerlab/finger1/cmd/gains";

    #[test]
    fn only_the_rig_s_proven_reply_is_picked() {
        let key = Key::of_token("op-secret");
        let reply = br#"{"schema":1,"ok":true}"#.to_vec();
        let proof = ReplyProof::sign(&key, KEY_EXPR, "n1", &reply).to_json();
        let forged = ReplyProof::sign(&Key::of_token("guess"), KEY_EXPR, "n1", &reply).to_json();
        let other_nonce = ReplyProof::sign(&key, KEY_EXPR, "n2", &reply).to_json();
        let mut pick = ReplyPick::new(key.clone(), KEY_EXPR, "n1");
        assert_eq!(pick.offer(reply.clone(), None), None);
        assert_eq!(pick.offer(reply.clone(), Some(forged.as_bytes())), None);
        assert_eq!(pick.offer(reply.clone(), Some(other_nonce.as_bytes())), None);
        assert_eq!(pick.offer(reply.clone(), Some(proof.as_bytes())), Some(reply.clone()));
        assert_eq!(pick.finish(), NoProvenReply::Unproven(3));
        let mut pick = ReplyPick::new(key.clone(), KEY_EXPR, "n1");
        let refusal = br#"{"schema":1,"ok":false,"code":"auth.bad_token","message":"x"}"#.to_vec();
        assert_eq!(pick.offer(refusal.clone(), None), None);
        assert_eq!(pick.finish(), NoProvenReply::AuthRefusal(refusal));
        assert_eq!(ReplyPick::new(key, KEY_EXPR, "n1").finish(), NoProvenReply::NoReply);
    }

    #[test]
    fn a_proof_verifies_for_its_key_key_expression_and_payload_only() {
        let key = Key::of_token("op-secret");
        let p = CommandProof::sign(&key, KEY_EXPR, "ada", Some("lab-pc"), 1_000, &[7; 16], br#"{"schema":1,"kp":-0.5}"#);
        assert!(p.verify(&key, KEY_EXPR, br#"{"schema":1,"kp":-0.5}"#));
        assert!(!p.verify(&Key::of_token("other"), KEY_EXPR, br#"{"schema":1,"kp":-0.5}"#), "another key");
        assert!(!p.verify(&key, "fingerlab/finger2/cmd/gains", br#"{"schema":1,"kp":-0.5}"#), "another rig");
        assert!(!p.verify(&key, KEY_EXPR, br#"{"schema":1,"kp":-0.4}"#), "another payload");
        for tamper in [
            CommandProof { client: "bob".into(), ..p.clone() },
            CommandProof { host: None, ..p.clone() },
            CommandProof { ts_ms: 1_001, ..p.clone() },
            CommandProof { nonce: hex(&[8; 16]), ..p.clone() },
            CommandProof { mac: "zz".into(), ..p.clone() },
        ] {
            assert!(!tamper.verify(&key, KEY_EXPR, br#"{"schema":1,"kp":-0.5}"#), "{tamper:?}");
        }
        // what travels holds no token and no key
        let wire = p.to_json();
        assert!(!wire.contains("op-secret") && !wire.contains(&hex(&key.0)), "{wire}");
        assert_eq!(serde_json::from_str::<CommandProof>(&wire).unwrap(), p);
    }

    #[test]
    fn the_key_is_the_configured_hash_and_its_id_is_not_the_key() {
        let key = Key::of_token("abc");
        assert_eq!(Key::from_hex("BA7816BF8F01CFEA414140DE5DAE2223B00361A396177A9CB410FF61F20015AD"), Some(key.clone()));
        assert_eq!(Key::from_hex("ba78"), None);
        assert_eq!(key.id().len(), 16);
        assert!(!hex(&key.0).contains(&key.id()));
        assert!(!format!("{key:?}").contains(&hex(&key.0)));
    }

    #[test]
    fn a_reply_proof_binds_the_reply_to_the_command() {
        let key = Key::of_token("op-secret");
        let r = ReplyProof::sign(&key, KEY_EXPR, "n1", br#"{"ok":true}"#);
        assert!(r.verify(&key, KEY_EXPR, "n1", br#"{"ok":true}"#));
        assert!(!r.verify(&key, KEY_EXPR, "n2", br#"{"ok":true}"#), "another command's reply");
        assert!(!r.verify(&key, KEY_EXPR, "n1", br#"{"ok":true,"x":1}"#), "another reply");
        assert!(!r.verify(&Key::of_token("rogue"), KEY_EXPR, "n1", br#"{"ok":true}"#));
    }

    #[test]
    fn replays_and_stale_proofs_are_refused() {
        let mut g = ReplayGuard::new(3);
        assert_eq!(g.admit("a", 100_000, 100_000), Ok(()));
        assert_eq!(g.admit("a", 100_000, 100_001), Err(ProofRefusal::Replayed));
        assert_eq!(g.admit("b", 100_000 - MAX_SKEW_MS - 1, 100_000), Err(ProofRefusal::Stale));
        assert_eq!(g.admit("b", 100_000 + MAX_SKEW_MS + 1, 100_000), Err(ProofRefusal::Stale));
        assert_eq!(g.admit("b", 100_000, 100_000), Ok(()));
        assert_eq!(g.admit("c", 100_000, 100_000), Ok(()));
        assert_eq!(g.admit("d", 100_000, 100_000), Err(ProofRefusal::Busy), "full: refused, not let through");
        // a window later the old nonces are forgotten, and a replay of one is stale anyway
        assert_eq!(g.admit("d", 200_000, 200_000), Ok(()));
        assert_eq!(g.admit("a", 100_000, 200_000), Err(ProofRefusal::Stale));
    }
}
