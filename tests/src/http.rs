//! HTTP helpers for the end-to-end tests: a blocking client for the server's
//! REST routes (bearer tokens, any body and content type, every status
//! returned rather than raised) and a WebSocket client for its stream, over
//! plain HTTP or HTTPS with a given CA (rustls with the `ring` provider).

use std::time::Duration;

use serde_json::Value;

/// A response, whatever its status.
#[derive(Debug)]
pub struct Resp {
    /// HTTP status.
    pub status: u16,
    /// Content-Type.
    pub content_type: String,
    /// Every header, lower-case names.
    pub headers: Vec<(String, String)>,
    /// The body.
    pub body: Vec<u8>,
}

impl Resp {
    /// The body as JSON (panics with the body when it is not).
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| panic!("{e}: status {} body {:?}", self.status, self.text()))
    }

    /// The body as text.
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }

    /// A header's value.
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers.iter().find(|(k, _)| k == name).map(|(_, v)| v.as_str())
    }
}

/// A client of one server's HTTP interface.
pub struct Http {
    agent: ureq::Agent,
    /// `http://127.0.0.1:PORT`.
    pub base: String,
}

/// The content type a write is sent with: CSV for a reference that is not JSON, else JSON.
pub fn content_type_for(command: &str, payload: &[u8]) -> &'static str {
    if command == "reference" && !payload.trim_ascii_start().starts_with(b"{") { "text/csv" } else { "application/json" }
}

impl Http {
    /// A client of `base`.
    pub fn new(base: &str) -> Self {
        let agent = ureq::Agent::config_builder().http_status_as_error(false).timeout_global(Some(Duration::from_secs(60))).build().into();
        Self { agent, base: base.to_string() }
    }

    /// A client of an HTTPS server at `base` whose certificate must chain to
    /// `ca` (PEM), or to Mozilla's public roots when `ca` is `None`.
    pub fn https(base: &str, ca: Option<&std::path::Path>) -> Self {
        let mut tls = ureq::tls::TlsConfig::builder().provider(ureq::tls::TlsProvider::Rustls).unversioned_rustls_crypto_provider(ring_provider());
        if let Some(ca) = ca {
            let pem = std::fs::read(ca).expect("read the CA");
            tls = tls.root_certs(ureq::tls::RootCerts::new_with_certs(&[ureq::tls::Certificate::from_pem(&pem).expect("a PEM CA")]));
        }
        let agent =
            ureq::Agent::config_builder().http_status_as_error(false).timeout_global(Some(Duration::from_secs(60))).tls_config(tls.build()).build().into();
        Self { agent, base: base.to_string() }
    }

    /// `GET path`, the transport's error returned rather than raised.
    pub fn try_get(&self, path: &str) -> Result<Resp, ureq::Error> {
        let r = self.agent.get(format!("{}{path}", self.base)).call()?;
        Ok(Self::finish(Ok(r), path))
    }

    fn finish(r: Result<ureq::http::Response<ureq::Body>, ureq::Error>, what: &str) -> Resp {
        let mut r = r.unwrap_or_else(|e| panic!("{what}: {e}"));
        let headers = r.headers().iter().map(|(k, v)| (k.as_str().to_string(), v.to_str().unwrap_or("").to_string())).collect();
        let content_type = r.headers().get("content-type").and_then(|v| v.to_str().ok()).unwrap_or("").to_string();
        let status = r.status().as_u16();
        let body = r.body_mut().with_config().limit(1 << 30).read_to_vec().unwrap_or_default();
        Resp { status, content_type, headers, body }
    }

    /// `GET path` with extra headers.
    pub fn get_with(&self, path: &str, headers: &[(&str, &str)]) -> Resp {
        let mut req = self.agent.get(format!("{}{path}", self.base));
        for (k, v) in headers {
            req = req.header(*k, *v);
        }
        Self::finish(req.call(), path)
    }

    /// `GET path`, with a bearer token.
    pub fn get(&self, path: &str, token: Option<&str>) -> Resp {
        let auth = token.map(|t| format!("Bearer {t}"));
        let headers: Vec<(&str, &str)> = auth.iter().map(|a| ("authorization", a.as_str())).collect();
        self.get_with(path, &headers)
    }

    /// `POST path` with a body and extra headers.
    pub fn post_with(&self, path: &str, body: &[u8], headers: &[(&str, &str)]) -> Resp {
        let mut req = self.agent.post(format!("{}{path}", self.base));
        for (k, v) in headers {
            req = req.header(*k, *v);
        }
        Self::finish(req.send(body), path)
    }

    /// A write command (`/api/v1/<name>`) with its content type and a bearer token.
    pub fn cmd(&self, name: &str, payload: &[u8], token: Option<&str>) -> Resp {
        let auth = token.map(|t| format!("Bearer {t}"));
        let mut headers = vec![("content-type", content_type_for(name, payload))];
        if let Some(a) = &auth {
            headers.push(("authorization", a.as_str()));
        }
        self.post_with(&format!("/api/v1/{name}"), payload, &headers)
    }

    /// The status (panics unless 200).
    pub fn status(&self) -> Value {
        let r = self.get("/api/v1/status", None);
        assert_eq!(r.status, 200, "{}", r.text());
        r.json()
    }
}

/// A WebSocket to the server's stream.
pub type Ws = tungstenite::WebSocket<std::net::TcpStream>;

/// Opens `/api/v1/stream?<query>` on `127.0.0.1:port`.
pub fn stream(port: u16, query: &str) -> Ws {
    handshake(std::net::TcpStream::connect(("127.0.0.1", port)).expect("connect"), port, query)
}

/// Opens the stream like [`stream`], on a connection whose kernel buffers
/// hold little: a 4 KiB receive buffer and a 536-byte segment size, which the
/// server's end sizes its send buffer by (loopback's 64 KiB segments give it
/// megabytes). A client that stops reading then backs the server up within
/// a second or two instead of after minutes.
pub fn stream_small_buffers(port: u16, query: &str) -> Ws {
    use socket2::{Domain, Protocol, Socket, Type};
    let sock = Socket::new(Domain::IPV4, Type::STREAM, Some(Protocol::TCP)).expect("socket");
    sock.set_recv_buffer_size(4096).expect("SO_RCVBUF");
    sock.set_tcp_mss(536).expect("TCP_MAXSEG");
    sock.connect(&std::net::SocketAddr::from(([127, 0, 0, 1], port)).into()).expect("connect");
    handshake(sock.into(), port, query)
}

/// Opens the WebSocket at `path` (with its query) on `127.0.0.1:port`, e.g. a gateway's `/api/v1/rigs/finger2/stream?rate_hz=100`.
pub fn stream_at(port: u16, path: &str) -> Ws {
    let tcp = std::net::TcpStream::connect(("127.0.0.1", port)).expect("connect");
    tcp.set_read_timeout(Some(Duration::from_secs(10))).expect("timeout");
    let (ws, _) = tungstenite::client(format!("ws://127.0.0.1:{port}{path}"), tcp).expect("websocket handshake");
    ws
}

fn handshake(tcp: std::net::TcpStream, port: u16, query: &str) -> Ws {
    tcp.set_read_timeout(Some(Duration::from_secs(10))).expect("timeout");
    let url = format!("ws://127.0.0.1:{port}/api/v1/stream?{query}");
    let (ws, _) = tungstenite::client(url, tcp).expect("websocket handshake");
    ws
}

/// rustls' `ring` provider.
#[expect(deprecated, reason = "ring, as zenoh's TLS uses it (no aws-lc-rs C build); rustls 0.23.48 deprecates it for lacking post-quantum key exchange")]
fn ring_provider() -> std::sync::Arc<rustls::crypto::CryptoProvider> {
    std::sync::Arc::new(rustls::crypto::ring::default_provider())
}

/// A rustls client configuration that trusts `ca` (PEM) only.
pub fn tls_client(ca: &std::path::Path) -> std::sync::Arc<rustls::ClientConfig> {
    use rustls_pki_types::{CertificateDer, pem::PemObject};
    let mut roots = rustls::RootCertStore::empty();
    for c in CertificateDer::pem_file_iter(ca).expect("read the CA") {
        roots.add(c.expect("a PEM certificate")).expect("a CA certificate");
    }
    let provider = ring_provider();
    let config = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .expect("TLS versions")
        .with_root_certificates(roots)
        .with_no_client_auth();
    std::sync::Arc::new(config)
}

/// A TLS connection to `127.0.0.1:port` checked against `ca`.
pub type TlsTcp = rustls::StreamOwned<rustls::ClientConnection, std::net::TcpStream>;

/// A WebSocket to the server's stream over TLS.
pub type Wss = tungstenite::WebSocket<TlsTcp>;

/// Opens `wss://127.0.0.1:port/api/v1/stream?<query>`, the server's
/// certificate checked against `ca` (for the name 127.0.0.1).
pub fn stream_tls(port: u16, ca: &std::path::Path, query: &str) -> Wss {
    let tcp = std::net::TcpStream::connect(("127.0.0.1", port)).expect("connect");
    tcp.set_read_timeout(Some(Duration::from_secs(10))).expect("timeout");
    let name = rustls_pki_types::ServerName::try_from("127.0.0.1").expect("server name");
    let conn = rustls::ClientConnection::new(tls_client(ca), name).expect("TLS client");
    let url = format!("wss://127.0.0.1:{port}/api/v1/stream?{query}");
    let (ws, _) = tungstenite::client(url, rustls::StreamOwned::new(conn, tcp)).expect("websocket handshake over TLS");
    ws
}

/// The next JSON text message of a stream.
pub fn next_json<S: std::io::Read + std::io::Write>(ws: &mut tungstenite::WebSocket<S>) -> Value {
    loop {
        match ws.read().expect("stream message") {
            tungstenite::Message::Text(t) => return serde_json::from_str(&t).expect("JSON message"),
            tungstenite::Message::Close(c) => panic!("stream closed: {c:?}"),
            _ => {}
        }
    }
}
