//! Talking to a rig over zenoh: one client session to an explicit endpoint
//! (multicast scouting off), commands as queries with the token in the
//! attachment, replies mapped to exit codes. With `--http URL` the same
//! commands go to the rig's HTTP interface instead (docs/HTTP.md): each key
//! maps to its route, the token travels as `Authorization: Bearer`, and the
//! replies and codes are the same.
//!
//! The token comes from `--token` or `FINGERLAB_TOKEN`. Over zenoh it is
//! never sent: each command carries a proof made with its key
//! (`fingerlab_proto::sign`), and only replies the rig proved are taken. Over
//! HTTP it is the bearer token (HTTPS beyond loopback). It is never printed.

use std::time::{Duration, Instant};

use clap::Args;
use fingerlab_proto::retry::ReadRetry;
use fingerlab_proto::sign::{CommandProof, Key, NoProvenReply, ReplyPick, now_ms};
use fingerlab_proto::{Command, Keys, RigId};
use serde_json::Value;
use zenoh::Wait;
use zenoh::query::{ConsolidationMode, QueryTarget};

use crate::failure::{Exit, Failure};

/// How to reach rigs.
#[derive(Debug, Clone, Args)]
pub struct RemoteArgs {
    /// zenoh endpoint of a rig or router.
    #[arg(long, env = "FINGERLAB_CONNECT", value_name = "ENDPOINT", default_value = "tcp/127.0.0.1:7447")]
    pub connect: String,
    /// Access token (or FINGERLAB_TOKEN): over zenoh it signs each command and is never sent; over HTTP it is the bearer token. Never printed.
    #[arg(long, env = "FINGERLAB_TOKEN", hide_env_values = true, value_name = "TOKEN")]
    pub token: Option<String>,
    /// Name shown as the control lease holder [default: user@host].
    #[arg(long, env = "FINGERLAB_CLIENT", value_name = "NAME")]
    pub client: Option<String>,
    /// Talk to the rig's HTTP interface at this URL instead of zenoh: https://HOST:PORT, or
    /// http://127.0.0.1:PORT on this machine (plain http:// beyond loopback is refused: the token would travel in clear).
    #[arg(long, env = "FINGERLAB_HTTP", value_name = "URL")]
    pub http: Option<String>,
    /// The lab CA (PEM) an https:// server's certificate must chain to, instead of the public roots.
    #[arg(long, env = "FINGERLAB_HTTP_CA", value_name = "CA.pem")]
    pub http_ca: Option<std::path::PathBuf>,
    /// Seconds to wait for a reply.
    #[arg(long, value_name = "S", default_value_t = 10.0)]
    pub timeout: f64,
    /// A zenoh configuration file (JSON5) to open the session with, e.g. one
    /// with TLS; its `connect` endpoints, when it has any, replace --connect.
    #[arg(long, env = "FINGERLAB_ZENOH_CONFIG", value_name = "FILE.json5", conflicts_with = "tls_ca")]
    pub zenoh_config: Option<std::path::PathBuf>,
    /// The lab CA for a tls/ endpoint (mutual TLS; with --tls-cert and --tls-key).
    #[arg(long, env = "FINGERLAB_TLS_CA", value_name = "CA.pem", requires_all = ["tls_cert", "tls_key"])]
    pub tls_ca: Option<std::path::PathBuf>,
    /// This client's certificate (its common name is who the router lets in).
    #[arg(long, env = "FINGERLAB_TLS_CERT", value_name = "CERT.pem", requires = "tls_ca")]
    pub tls_cert: Option<std::path::PathBuf>,
    /// This client's private key.
    #[arg(long, env = "FINGERLAB_TLS_KEY", value_name = "KEY.pem", requires = "tls_ca")]
    pub tls_key: Option<std::path::PathBuf>,
}

impl RemoteArgs {
    /// The zenoh configuration of the session: a client of `--connect` (or
    /// of the file's endpoints), multicast scouting off, TLS files if given.
    fn zenoh_config(&self) -> Result<zenoh::Config, String> {
        let mut c = match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path).map_err(|e| format!("zenoh config {}: {e}", path.display()))?,
            None => zenoh::Config::default(),
        };
        c.insert_json5("mode", "\"client\"").map_err(|e| e.to_string())?;
        let file_endpoints = c.get_json("connect/endpoints").ok().and_then(|j| serde_json::from_str::<Value>(&j).ok()).is_some_and(|v| {
            // a list, or a per-mode map of lists
            v.as_array().is_some_and(|a| !a.is_empty()) || v.as_object().is_some_and(|m| m.values().any(|l| l.as_array().is_some_and(|a| !a.is_empty())))
        });
        if !file_endpoints {
            c.insert_json5("connect/endpoints", &serde_json::to_string(&[&self.connect]).unwrap_or_default()).map_err(|e| format!("bad endpoint: {e}"))?;
        }
        c.insert_json5("scouting/multicast/enabled", "false").map_err(|e| e.to_string())?;
        if let (Some(ca), Some(cert), Some(key)) = (&self.tls_ca, &self.tls_cert, &self.tls_key) {
            for (k, p) in [("root_ca_certificate", ca), ("connect_certificate", cert), ("connect_private_key", key)] {
                if !p.is_file() {
                    return Err(format!("{}: not a readable file", p.display()));
                }
                c.insert_json5(&format!("transport/link/tls/{k}"), &serde_json::to_string(&p.display().to_string()).unwrap_or_default())
                    .map_err(|e| e.to_string())?;
            }
            c.insert_json5("transport/link/tls/enable_mtls", "true").map_err(|e| e.to_string())?;
        }
        Ok(c)
    }
}

/// A connected client.
pub struct Remote {
    /// The zenoh session (`None` over HTTP).
    pub session: Option<zenoh::Session>,
    http: Option<HttpRemote>,
    identity: Identity,
    timeout: Duration,
    endpoint: String,
}

/// Who this client says it is over zenoh, and the key of its token (the token
/// itself is never sent: commands carry a proof made with its key).
struct Identity {
    client: String,
    host: Option<String>,
    key: Option<Key>,
}

impl Identity {
    /// The attachment of a write to `key_expr` with `payload`, and the nonce
    /// its reply must be proven for (when there is a token).
    fn attachment(&self, key_expr: &str, payload: &[u8]) -> Result<(String, Option<String>), Failure> {
        let Some(key) = &self.key else {
            // a rig without tokens (loopback only): the name is all there is
            return Ok((serde_json::json!({ "client": self.client, "host": self.host }).to_string(), None));
        };
        let mut nonce = [0u8; 16];
        getrandom::fill(&mut nonce).map_err(|e| Failure::new(Exit::Internal, "io.random", format!("no random bytes for the command's nonce: {e}")))?;
        let proof = CommandProof::sign(key, key_expr, &self.client, self.host.as_deref(), now_ms(), &nonce, payload);
        let n = proof.nonce.clone();
        Ok((proof.to_json(), Some(n)))
    }
}

/// The name this client gives itself when `--client` is not set: the user's
/// login name, kept to the characters a client name may hold.
fn default_client() -> String {
    let user = std::env::var("USER").unwrap_or_else(|_| "user".into());
    let name: String = user.chars().filter(|c| c.is_ascii_alphanumeric() || "-_.".contains(*c)).take(32).collect();
    if name.is_empty() { "user".into() } else { name }
}

/// This machine's name, as the rig is told where a command comes from (over
/// zenoh the rig cannot see the address), kept to the allowed characters.
fn host_name() -> Option<String> {
    let h = std::fs::read_to_string("/etc/hostname").ok()?;
    let h: String = h.trim().chars().filter(|c| c.is_ascii_alphanumeric() || "-_.".contains(*c)).take(64).collect();
    (!h.is_empty()).then_some(h)
}

/// Checks `--client` before anything is sent, with the rig's own rule.
fn client_of(args: &RemoteArgs) -> Result<String, Failure> {
    match &args.client {
        Some(c) => fingerlab_proto::validate::client_name(c).map_err(|e| Failure::refused(&e.code.to_string(), e.message)),
        None => Ok(default_client()),
    }
}

/// Whether `body` is a refusal of the caller's credentials (`auth.*`).
/// Checks a rig id.
pub fn rig(id: &str) -> Result<Keys, Failure> {
    RigId::new(id).map(|r| Keys::new(&r)).map_err(|e| Failure::refused(&e.code.to_string(), e.message))
}

/// A reply's payload, or the error reply as a [`Failure`].
fn reply_bytes(key: &str, reply: zenoh::query::Reply) -> Result<Vec<u8>, Failure> {
    match reply.into_result() {
        Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
        Err(e) => Err(Failure::new(Exit::Internal, "rig.error_reply", format!("{key}: {}", String::from_utf8_lossy(&e.payload().to_bytes())))),
    }
}

impl Remote {
    /// Opens a client session to `args.connect`.
    pub fn connect(args: &RemoteArgs) -> Result<Self, Failure> {
        if let Some(url) = &args.http {
            return Self::connect_http(args, url);
        }
        let unreachable = |e: String| Failure::new(Exit::Unreachable, "rig.unreachable", format!("cannot reach {}: {e}", args.connect));
        let c = args.zenoh_config().map_err(unreachable)?;
        let client = client_of(args)?;
        if !(args.timeout.is_finite() && args.timeout > 0.0) {
            return Err(Failure::refused("config.timeout_out_of_range", "--timeout must be > 0 s"));
        }
        let session = zenoh::open(c).wait().map_err(|e| unreachable(e.to_string()))?;
        let identity = Identity { client, host: host_name(), key: args.token.as_deref().map(Key::of_token) };
        Ok(Self { session: Some(session), http: None, identity, timeout: Duration::from_secs_f64(args.timeout), endpoint: args.connect.clone() })
    }

    fn connect_http(args: &RemoteArgs, url: &str) -> Result<Self, Failure> {
        if !(args.timeout.is_finite() && args.timeout > 0.0) {
            return Err(Failure::refused("config.timeout_out_of_range", "--timeout must be > 0 s"));
        }
        let base = url.trim_end_matches('/').to_string();
        // the host as ureq will read it (the same parser), so that what is checked is what is reached
        let uri = base.parse::<ureq::http::Uri>().ok();
        let https = uri.as_ref().and_then(|u| u.scheme_str()) == Some("https");
        let Some(host) = uri.as_ref().filter(|u| https || u.scheme_str() == Some("http")).and_then(|u| u.host()).map(unbracket).filter(|h| !h.is_empty())
        else {
            return Err(Failure::refused("config.bad_url", format!("--http '{url}' must be an https:// or http:// URL, e.g. https://lab.example.org:8443")));
        };
        if !https && !is_loopback_host(host) {
            return Err(Failure::refused(
                "config.insecure_url",
                format!("--http '{url}': plain http:// is for this machine only (127.0.0.1, ::1, localhost): the token would travel in clear; use https://"),
            ));
        }
        if !https && args.http_ca.is_some() {
            return Err(Failure::refused("config.bad_url", format!("--http-ca is for https:// URLs; '{url}' is plain http://")));
        }
        let timeout = Duration::from_secs_f64(args.timeout);
        let mut tls = ureq::tls::TlsConfig::builder().provider(ureq::tls::TlsProvider::Rustls).unversioned_rustls_crypto_provider(ring_provider());
        if let Some(ca) = &args.http_ca {
            tls = tls.root_certs(ureq::tls::RootCerts::Specific(std::sync::Arc::new(lab_ca(ca)?)));
        }
        let agent = ureq::Agent::config_builder().http_status_as_error(false).timeout_global(Some(timeout)).tls_config(tls.build()).build().into();
        let client = client_of(args)?;
        let http = HttpRemote { agent, base: base.clone(), token: args.token.clone(), client: client.clone() };
        Ok(Self { session: None, http: Some(http), identity: Identity { client, host: None, key: None }, timeout, endpoint: base })
    }

    /// Sends a query and returns the payload of the rig's reply. A write
    /// (`with_token`) carries this client's proof and is sent to every
    /// queryable on the key; with a token, only a reply the rig proved with
    /// the same key is taken — any other (a peer answering in the rig's
    /// place) is passed over, and if no proven reply comes the command fails.
    pub fn get_raw(&self, key: &str, payload: Option<Vec<u8>>, with_token: bool) -> Result<Vec<u8>, Failure> {
        let Some(session) = &self.session else {
            return self.http.as_ref().map_or_else(|| Err(Failure::refused("rig.no_transport", "no transport")), |h| h.send(key, payload));
        };
        if !with_token {
            return self.read_raw(session, key, payload.as_deref());
        }
        let (attachment, nonce) = self.identity.attachment(key, payload.as_deref().unwrap_or_default())?;
        let mut get =
            session.get(key).timeout(self.timeout).attachment(attachment.into_bytes()).target(QueryTarget::All).consolidation(ConsolidationMode::None);
        if let Some(p) = payload {
            get = get.payload(p);
        }
        let replies = get.wait().map_err(|_| self.no_reply(key))?;
        let Some((nonce, k)) = nonce.zip(self.identity.key.clone()) else {
            // a rig without tokens: its reply is taken as it comes
            return match replies.recv() {
                Ok(reply) => reply_bytes(key, reply),
                Err(_) => Err(self.no_reply(key)),
            };
        };
        let mut pick = ReplyPick::new(k, key, &nonce);
        while let Ok(reply) = replies.recv() {
            match reply.into_result() {
                Ok(sample) => {
                    let attachment = sample.attachment().map(|a| a.to_bytes().into_owned());
                    if let Some(body) = pick.offer(sample.payload().to_bytes().into_owned(), attachment.as_deref()) {
                        return Ok(body);
                    }
                }
                Err(_) => pick.offer_error(),
            }
        }
        match pick.finish() {
            NoProvenReply::AuthRefusal(body) => Ok(body),
            NoProvenReply::Unproven(n) => Err(Failure::new(
                Exit::Auth,
                "rig.unproven_reply",
                format!(
                    "{key}: {n} repl{} came, none proven by the rig with this token's key: a peer that is not the rig answered, \
                     or the token is not this rig's",
                    if n == 1 { "y" } else { "ies" }
                ),
            )),
            NoProvenReply::NoReply => Err(self.no_reply(key)),
        }
    }

    /// A read (never a write) over zenoh: the first reply's payload, asked
    /// again while its queries end at once with no reply (`fingerlab_proto::retry`).
    fn read_raw(&self, session: &zenoh::Session, key: &str, payload: Option<&[u8]>) -> Result<Vec<u8>, Failure> {
        let retry = ReadRetry::new(self.timeout);
        loop {
            let asked = Instant::now();
            let mut get = session.get(key).timeout(self.timeout);
            if let Some(p) = payload {
                get = get.payload(p.to_vec());
            }
            let replies = get.wait().map_err(|_| self.no_reply(key))?;
            match replies.recv() {
                Ok(reply) => return reply_bytes(key, reply),
                Err(_) => std::thread::sleep(retry.again(asked).ok_or_else(|| self.no_reply(key))?),
            }
        }
    }

    fn no_reply(&self, key: &str) -> Failure {
        Failure::new(Exit::Unreachable, "rig.unreachable", format!("no reply from {key} via {} (is the rig running?)", self.endpoint))
    }

    /// Sends a query and returns the reply's `data`, or the rig's refusal as a [`Failure`].
    pub fn query(&self, key: &str, payload: Option<Vec<u8>>, with_token: bool) -> Result<Value, Failure> {
        let bytes = self.get_raw(key, payload, with_token)?;
        let v: Value =
            serde_json::from_slice(&bytes).map_err(|e| Failure::new(Exit::Internal, "rig.bad_reply", format!("{key}: the reply is not JSON: {e}")))?;
        if v["ok"] == true {
            return Ok(v["data"].clone());
        }
        if v.get("ok").is_none() {
            // an HTTP read answers with the data itself
            return Ok(v);
        }
        let code = v["code"].as_str().unwrap_or("rig.refused");
        let message = v["message"].as_str().unwrap_or("refused").to_string();
        let exit = if code.starts_with("auth.") || code.starts_with("lease.") { Exit::Auth } else { Exit::Refused };
        let at = v["field"].as_str().map(|f| format!(" ({f})")).unwrap_or_default();
        Err(Failure::new(exit, code, format!("{key}: {message}{at}")))
    }

    /// A write command to `keys`'s rig.
    pub fn command(&self, keys: &Keys, cmd: Command, payload: Vec<u8>) -> Result<Value, Failure> {
        self.query(&cmd.key(keys), Some(payload), true)
    }

    /// The rig's status.
    pub fn status(&self, keys: &Keys) -> Result<Value, Failure> {
        self.query(&keys.status(), None, false)
    }

    /// The rig ids alive on the network (liveliness tokens).
    pub fn rigs(&self) -> Result<Vec<String>, Failure> {
        let Some(session) = &self.session else {
            // `/api/v1/rigs`: a rig server lists itself, a gateway every rig it reaches
            let list = self.query(LIST_RIGS, None, false)?;
            let mut rigs: Vec<String> = list.as_array().into_iter().flatten().filter_map(|e| e["rig"].as_str().map(str::to_string)).collect();
            rigs.sort();
            rigs.dedup();
            return Ok(rigs);
        };
        let replies = session
            .liveliness()
            .get(Keys::all_alive())
            .timeout(self.timeout.min(Duration::from_secs(3)))
            .wait()
            .map_err(|e| Failure::new(Exit::Unreachable, "rig.unreachable", e.to_string()))?;
        let mut rigs: Vec<String> =
            replies.iter().filter_map(|r| r.into_result().ok()).filter_map(|s| s.key_expr().as_str().split('/').nth(1).map(str::to_string)).collect();
        rigs.sort();
        rigs.dedup();
        Ok(rigs)
    }
}

/// rustls' `ring` provider, for HTTPS.
#[expect(deprecated, reason = "ring, as zenoh's TLS uses it (no aws-lc-rs C build); rustls 0.23.48 deprecates it for lacking post-quantum key exchange")]
fn ring_provider() -> std::sync::Arc<rustls::crypto::CryptoProvider> {
    std::sync::Arc::new(rustls::crypto::ring::default_provider())
}

/// The TLS failure behind an HTTP error, if it is one: ureq reports a
/// handshake's error as its own or, from the stream, inside an I/O error.
fn tls_error(e: &ureq::Error) -> Option<&rustls::Error> {
    match e {
        ureq::Error::Rustls(tls) => Some(tls),
        ureq::Error::Io(io) => io.get_ref().and_then(|inner| inner.downcast_ref::<rustls::Error>()),
        _ => None,
    }
}

/// A URL's host without the brackets of an IPv6 address.
fn unbracket(host: &str) -> &str {
    host.strip_prefix('[').and_then(|h| h.strip_suffix(']')).unwrap_or(host)
}

/// Whether a URL's host is this machine: `localhost`, or a loopback address.
fn is_loopback_host(host: &str) -> bool {
    host.eq_ignore_ascii_case("localhost") || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// The certificates of `--http-ca` (PEM; at least one).
fn lab_ca(path: &std::path::Path) -> Result<Vec<ureq::tls::Certificate<'static>>, Failure> {
    let pem = std::fs::read(path).map_err(|e| Failure::bad_file(path, "config.bad_ca", format!("--http-ca: {e}")))?;
    let mut certs = vec![];
    for item in ureq::tls::parse_pem(&pem) {
        match item {
            Ok(ureq::tls::PemItem::Certificate(c)) => certs.push(c),
            Ok(_) => {}
            Err(e) => return Err(Failure::bad_file(path, "config.bad_ca", format!("--http-ca: not PEM: {e}"))),
        }
    }
    if certs.is_empty() {
        return Err(Failure::bad_file(path, "config.bad_ca", "--http-ca: no PEM certificate in it"));
    }
    Ok(certs)
}

/// The HTTP transport: zenoh keys mapped to the routes of docs/HTTP.md.
struct HttpRemote {
    agent: ureq::Agent,
    base: String,
    token: Option<String>,
    client: String,
}

/// The HTTP transport's stand-in key for the list of rigs (`GET /api/v1/rigs`; over zenoh, liveliness).
const LIST_RIGS: &str = "fingerlab/_/rigs";

/// The route of a zenoh key (`fingerlab/<rig>/...`): `(post, path)`, under
/// the rig (`/api/v1/rigs/<rig>/...`, docs/HTTP.md, Many rigs), so that the
/// same command reaches a rig server (which answers its own id's routes, and
/// refuses another's with `rig.unknown`) and a lab gateway alike.
fn route(key: &str) -> Option<(bool, String)> {
    if key == LIST_RIGS {
        return Some((false, "/api/v1/rigs".into()));
    }
    let mut it = key.splitn(3, '/');
    let (_, rig, rest) = (it.next()?, it.next()?, it.next()?);
    let parts: Vec<&str> = rest.split('/').collect();
    let (post, path) = match parts.as_slice() {
        ["cmd", name] => (true, Command::from_name(name)?.name().to_string()),
        ["status"] => (false, "status".into()),
        ["audit"] => (false, "audit".into()),
        ["runs"] => (false, "runs".into()),
        ["runs", id] => (false, format!("runs/{id}")),
        ["runs", id, "samples"] => (false, format!("runs/{id}/samples.csv")),
        _ => return None,
    };
    Some((post, format!("/api/v1/rigs/{rig}/{path}")))
}

impl HttpRemote {
    fn send(&self, key: &str, payload: Option<Vec<u8>>) -> Result<Vec<u8>, Failure> {
        let (post, path) = route(key).ok_or_else(|| Failure::refused("rig.no_route", format!("{key} has no HTTP route")))?;
        let url = format!("{}{path}", self.base);
        let unreachable = |e: ureq::Error| match tls_error(&e) {
            // a certificate that does not chain to the trusted roots, a name it does not hold, a server that is not TLS
            Some(tls) => Failure::new(
                Exit::Unreachable,
                "rig.tls_failed",
                format!("TLS with {url} failed: {tls} (is --http-ca the CA that signed the server's certificate, and does it name this host?)"),
            ),
            None => Failure::new(Exit::Unreachable, "rig.unreachable", format!("cannot reach {url}: {e}")),
        };
        let auth = self.token.as_ref().map(|t| format!("Bearer {t}"));
        let result = if post {
            let body = payload.unwrap_or_default();
            let json = !key.ends_with("cmd/reference") || body.trim_ascii_start().starts_with(b"{");
            let mut req = self.agent.post(&url).header("content-type", if json { "application/json" } else { "text/csv" });
            req = req.header("x-fingerlab-client", &self.client);
            if let Some(a) = &auth {
                req = req.header("authorization", a);
            }
            req.send(&body[..])
        } else {
            let mut req = self.agent.get(&url);
            if key.ends_with("/audit") {
                // an admin's read: the token as for a write, the query's fields as parameters
                let fields = payload.as_deref().and_then(|p| serde_json::from_slice::<serde_json::Map<String, Value>>(p).ok()).unwrap_or_default();
                for (name, value) in fields.iter().filter(|(name, _)| *name != "schema") {
                    req = req.query(name, value.to_string());
                }
                if let Some(a) = &auth {
                    req = req.header("authorization", a);
                }
            }
            req.call()
        };
        let mut resp = result.map_err(unreachable)?;
        resp.body_mut().with_config().limit(1 << 31).read_to_vec().map_err(unreachable)
    }
}

#[cfg(test)]
mod tests {
    use super::{Identity, LIST_RIGS, Remote, is_loopback_host, route, tls_error, unbracket};
    use fingerlab_proto::retry::READ_RETRY_FOR;
    use std::time::{Duration, Instant};
    use zenoh::Wait;

    /// A zenoh session of its own (no scouting, no listener) as a Remote: a
    /// query on it with no queryable declared ends at once with no reply, as
    /// the router's does in eclipse-zenoh/zenoh#2767.
    fn alone() -> Remote {
        let mut c = zenoh::Config::default();
        for (k, v) in [("mode", r#""peer""#), ("scouting/multicast/enabled", "false"), ("listen/endpoints", "[]")] {
            c.insert_json5(k, v).unwrap();
        }
        let session = zenoh::open(c).wait().unwrap();
        let identity = Identity { client: "test".into(), host: None, key: None };
        Remote { session: Some(session), http: None, identity, timeout: Duration::from_secs(10), endpoint: "itself".into() }
    }

    #[test]
    fn a_read_asks_again_when_its_query_ends_at_once_with_no_reply() {
        let remote = alone();
        let session = remote.session.clone().unwrap();
        let key = "fingerlab/late/status";
        let late = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(500));
            session.declare_queryable(key).callback(|q| q.reply(q.key_expr().clone(), "answered").wait().unwrap()).background().wait().unwrap();
        });
        let asked = Instant::now();
        let got = remote.get_raw(key, None, false);
        late.join().unwrap();
        assert_eq!(got.map_err(|f| f.to_string()).unwrap(), b"answered", "the read gave up before the queryable came");
        assert!(asked.elapsed() >= Duration::from_millis(500), "answered before the queryable was declared?");
    }

    #[test]
    fn a_read_with_nobody_to_answer_fails_after_its_retries_not_its_timeout() {
        let remote = alone();
        let asked = Instant::now();
        let err = remote.get_raw("fingerlab/nobody/status", None, false).unwrap_err();
        let took = asked.elapsed();
        assert_eq!(err.code, "rig.unreachable", "{err}");
        assert!(took + Duration::from_millis(200) >= READ_RETRY_FOR && took < remote.timeout, "{took:?}");
    }

    #[test]
    fn a_write_that_ends_at_once_with_no_reply_is_not_sent_again() {
        let remote = alone();
        let asked = Instant::now();
        let err = remote.get_raw("fingerlab/nobody/cmd/run", Some(b"{}".to_vec()), true).unwrap_err();
        assert_eq!(err.code, "rig.unreachable", "{err}");
        assert!(asked.elapsed() < READ_RETRY_FOR / 2, "the write was retried: {:?}", asked.elapsed());
    }

    #[test]
    fn tls_failures_are_told_from_other_errors_wherever_ureq_puts_them() {
        let bad = || rustls::Error::InvalidCertificate(rustls::CertificateError::UnknownIssuer);
        assert_eq!(tls_error(&ureq::Error::Rustls(bad())), Some(&bad()));
        let wrapped = ureq::Error::Io(std::io::Error::new(std::io::ErrorKind::InvalidData, bad()));
        assert_eq!(tls_error(&wrapped), Some(&bad()));
        assert_eq!(tls_error(&ureq::Error::Io(std::io::ErrorKind::ConnectionRefused.into())), None);
        assert_eq!(tls_error(&ureq::Error::Timeout(ureq::Timeout::Global)), None);
    }

    fn host(url: &str) -> String {
        unbracket(url.parse::<ureq::http::Uri>().unwrap().host().unwrap()).to_string()
    }

    #[test]
    fn url_hosts_and_loopback() {
        assert_eq!(host("http://127.0.0.1:8080/x"), "127.0.0.1");
        assert_eq!(host("http://[::1]:8080"), "::1");
        assert_eq!(host("https://user@lab.example.org:8443/?q"), "lab.example.org");
        assert_eq!(host("http://127.0.0.1@10.0.0.1:80"), "10.0.0.1");
        assert!(is_loopback_host("127.0.0.1") && is_loopback_host("::1") && is_loopback_host("LOCALHOST") && is_loopback_host("127.1.2.3"));
        // a name that only begins like loopback is not loopback
        assert!(!is_loopback_host("127.0.0.1.example.org") && !is_loopback_host("10.0.0.1") && !is_loopback_host("localhost.example.org"));
    }

    #[test]
    fn keys_map_to_routes() {
        assert_eq!(route("fingerlab/twin/cmd/gains"), Some((true, "/api/v1/rigs/twin/gains".into())));
        assert_eq!(route("fingerlab/twin/status"), Some((false, "/api/v1/rigs/twin/status".into())));
        assert_eq!(route("fingerlab/finger2/audit"), Some((false, "/api/v1/rigs/finger2/audit".into())));
        assert_eq!(route("fingerlab/twin/runs/r1/samples"), Some((false, "/api/v1/rigs/twin/runs/r1/samples.csv".into())));
        assert_eq!(route("fingerlab/twin/alive"), None);
        assert_eq!(route(LIST_RIGS), Some((false, "/api/v1/rigs".into())));
        assert_eq!(route("fingerlab/twin/cmd/nope"), None);
    }
}
