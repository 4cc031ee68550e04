//! HTTPS of the server's HTTP interface (docs/HTTP.md, HTTPS): the real
//! server binary with `[http.tls]` set to a rig certificate of a lab CA made
//! here (`fingerlab-server lab-certs`' library, `--san 127.0.0.1`), on free
//! loopback ports. Requests and the stream with the lab CA work and carry
//! HSTS; a client that does not trust the CA, or checks another name, fails
//! the handshake; plain HTTP, garbage and stalled handshakes on the TLS port
//! get no HTTP reply and stop nobody else; the CLI reads and writes over
//! HTTPS with `--http-ca` and refuses plain `http://` beyond loopback; the
//! stream works over `wss://`. Beyond loopback: without `[http.tls]` the
//! server refuses to start; inside network namespaces (hosts `rig` and
//! `client`, nothing on this machine's own interfaces) `insecure = true`
//! starts with its WARNING and HTTPS works from the other host.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use fingerlab_server::lab_certs::{LabCertsArgs, cert_files, run};
use fingerlab_tests::http::{Http, next_json, stream_tls, tls_client};
use fingerlab_tests::{ServerProc, binary, free_port, wait_for};

/// A lab CA and the rig `twin`'s certificate for 127.0.0.1, in `dir`.
struct Certs {
    ca: PathBuf,
    cert: PathBuf,
    key: PathBuf,
}

fn lab_certs(dir: &Path) -> Certs {
    let args = LabCertsArgs {
        out: dir.into(),
        rigs: vec!["twin".into()],
        clients: vec![],
        viewers: vec![],
        routers: vec!["router".into()],
        sans: vec!["127.0.0.1".into()],
        router_listen: "tls/127.0.0.1:7447".into(),
        router_connect: None,
        days: 1,
    };
    run(&args).expect("lab certificates");
    let (cert, key) = cert_files(dir, "twin");
    Certs { ca: dir.join("ca.pem"), cert, key }
}

/// A server on the twin serving HTTPS with `certs`, `extra` TOML at the top.
fn https_server(dir: &Path, certs: &Certs, extra: &str) -> ServerProc {
    let tls = format!("[http.tls]\ncert = {:?}\nkey = {:?}\n", certs.cert.display().to_string(), certs.key.display().to_string());
    ServerProc::start_with_http(&dir.join("data"), dir, 50.0, extra, free_port(), &tls)
}

fn https_url(server: &ServerProc) -> String {
    format!("https://127.0.0.1:{}", server.http_port)
}

const HSTS: &str = "max-age=31536000";

#[test]
fn status_over_https_with_the_lab_ca_carries_hsts() {
    let tmp = tempfile::tempdir().unwrap();
    let certs = lab_certs(&tmp.path().join("certs"));
    let server = https_server(tmp.path(), &certs, "");
    let want = format!("http on https://127.0.0.1:{}/", server.http_port);
    assert!(server.banner.iter().any(|l| l.starts_with(&want)), "{:?}", server.banner);
    let h = Http::https(&https_url(&server), Some(&certs.ca));
    let r = h.get("/api/v1/status", None);
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["rig"], "twin");
    // every response: a route, a JSON 404, the metrics, the dashboard (its page, or 404 where it is not built), a refusal
    for (path, status) in [("/api/v1/status", Some(200)), ("/api/v1/nope", Some(404)), ("/metrics", Some(200)), ("/", None)] {
        let r = h.get(path, None);
        assert!(status.is_none_or(|s| s == r.status), "{path}: {} {}", r.status, r.text());
        assert_eq!(r.header("strict-transport-security"), Some(HSTS), "{path}");
        assert_eq!(r.header("x-content-type-options"), Some("nosniff"), "{path}");
    }
    let r = h.cmd("gains", b"{not json", None);
    assert_eq!(r.status, 400, "{}", r.text());
    assert_eq!(r.header("strict-transport-security"), Some(HSTS));
    // the routes still see the peer's address (ConnectInfo) over TLS: a write names it
    let r = h.cmd("lease", br#"{"schema":1,"action":"acquire"}"#, None);
    assert_eq!(r.status, 200, "{}", r.text());
    let lease = h.status()["lease"]["description"].as_str().unwrap_or_default().to_string();
    assert!(lease.contains("via http from 127.0.0.1"), "{lease}");
    // ... and a plain HTTP server sends no HSTS
    let plain = ServerProc::start(30.0, "");
    let r = Http::new(&plain.http_url()).get("/api/v1/status", None);
    assert_eq!(r.status, 200);
    assert_eq!(r.header("strict-transport-security"), None);
}

#[test]
fn a_client_that_does_not_trust_the_lab_ca_fails_the_handshake() {
    let tmp = tempfile::tempdir().unwrap();
    let certs = lab_certs(&tmp.path().join("certs"));
    let other = lab_certs(&tmp.path().join("other-lab"));
    let server = https_server(tmp.path(), &certs, "");
    let url = https_url(&server);
    // the public roots only, and another lab's CA
    for (what, ca) in [("public roots", None), ("another lab's CA", Some(other.ca.as_path()))] {
        match Http::https(&url, ca).try_get("/api/v1/status") {
            // (another lab's CA has the same name as this one's: its signature is the one that fails)
            Err(e) => {
                assert!(["UnknownIssuer", "BadSignature"].iter().any(|w| e.to_string().contains(&format!("invalid peer certificate: {w}"))), "{what}: {e}")
            }
            Ok(r) => panic!("{what}: expected a certificate error, got {}", r.status),
        }
    }
    // the lab's CA, but a name the certificate does not hold
    let mut tcp = TcpStream::connect(("127.0.0.1", server.http_port)).unwrap();
    tcp.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let name = rustls_pki_types::ServerName::try_from("finger9.example.org").unwrap();
    let mut conn = rustls::ClientConnection::new(tls_client(&certs.ca), name).unwrap();
    let e = loop {
        match conn.complete_io(&mut tcp) {
            Ok(_) if !conn.is_handshaking() => panic!("the handshake succeeded for a name the certificate does not hold"),
            Ok(_) => {}
            Err(e) => break e,
        }
    };
    assert!(e.to_string().contains("not valid for name \"finger9.example.org\""), "{e}");
    // the server goes on serving those that trust it
    assert_eq!(Http::https(&url, Some(&certs.ca)).get("/api/v1/status", None).status, 200);
}

/// Everything the server sends on `tcp` until it closes (or 30 s pass).
fn read_to_close(tcp: &mut TcpStream) -> (Vec<u8>, bool) {
    tcp.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    let mut got = vec![];
    let mut buf = [0u8; 4096];
    loop {
        match tcp.read(&mut buf) {
            Ok(0) => return (got, true),
            Ok(n) => got.extend_from_slice(&buf[..n]),
            // reset by the server: closed too
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => return (got, true),
            Err(_) => return (got, false),
        }
    }
}

#[test]
fn plain_http_garbage_and_stalled_handshakes_get_no_http_reply_and_stop_nobody() {
    let tmp = tempfile::tempdir().unwrap();
    let certs = lab_certs(&tmp.path().join("certs"));
    let mut server = https_server(tmp.path(), &certs, "");
    let h = Http::https(&https_url(&server), Some(&certs.ca));
    // connections that never start their handshake, held open throughout
    let stalled: Vec<TcpStream> = (0..4).map(|_| TcpStream::connect(("127.0.0.1", server.http_port)).unwrap()).collect();
    let requests: [&[u8]; 3] = [
        b"GET /api/v1/status HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
        b"POST /api/v1/estop HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 2\r\n\r\n{}",
        &[0x16, 0x03, 0x01, 0xff, 0xff, 0x01, 0x00, 0x00, 0x00, 0xde, 0xad, 0xbe, 0xef],
    ];
    for req in requests {
        let mut tcp = TcpStream::connect(("127.0.0.1", server.http_port)).unwrap();
        tcp.write_all(req).unwrap();
        let (got, closed) = read_to_close(&mut tcp);
        assert!(closed, "the server kept a connection that spoke no TLS open");
        assert!(!got.starts_with(b"HTTP/"), "an HTTP reply on the TLS port: {:?}", String::from_utf8_lossy(&got));
        // at most a TLS alert record
        assert!(got.is_empty() || got[0] == 0x15, "{got:?}");
        // the server answers HTTPS at once all the same, the stalled handshakes notwithstanding
        let t = Instant::now();
        assert_eq!(h.get("/api/v1/status", None).status, 200);
        assert!(t.elapsed() < Duration::from_secs(8), "an HTTPS request waited {:?} behind stalled handshakes", t.elapsed());
    }
    // the estop sent in clear did nothing
    assert_ne!(h.status()["safety"]["code"], "safety.estop");
    // a stalled handshake is dropped after its deadline (10 s)
    for mut s in stalled {
        let (got, closed) = read_to_close(&mut s);
        assert!(closed && got.is_empty(), "a stalled handshake was kept open past its deadline");
    }
    assert!(server.child.try_wait().unwrap().is_none(), "the server exited");
    assert_eq!(h.get("/api/v1/status", None).status, 200);
}

fn fl(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(binary("fingerlab"));
    c.args(args).env_remove("FINGERLAB_HTTP_CA").env_remove("FINGERLAB_TOKEN").env_remove("FINGERLAB_HTTP");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run fingerlab")
}

fn says(out: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

#[test]
fn the_cli_reads_and_writes_over_https_and_refuses_plain_http_beyond_loopback() {
    let tmp = tempfile::tempdir().unwrap();
    let certs = lab_certs(&tmp.path().join("certs"));
    let out = Command::new(binary("fingerlab-server")).args(["hash-token", "op-token"]).output().unwrap();
    let op = String::from_utf8(out.stdout).unwrap().trim().to_string();
    let server = https_server(tmp.path(), &certs, &format!("[[tokens]]\nname = \"ada\"\nrole = \"operator\"\nsha256 = \"{op}\"\n"));
    let url = https_url(&server);
    let ca = certs.ca.to_str().unwrap();
    let out = fl(&["status", "twin", "--http", &url, "--http-ca", ca], &[]);
    assert!(out.status.success(), "{}", says(&out));
    assert!(says(&out).contains("method proposed"), "{}", says(&out));
    // a write with the bearer token, the CA from the environment
    let out = fl(&["gains", "twin", "--kp", "-0.55", "--http", &url], &[("FINGERLAB_TOKEN", "op-token"), ("FINGERLAB_HTTP_CA", ca)]);
    assert!(out.status.success(), "{}", says(&out));
    assert!(says(&out).contains("Kp -0.55"), "{}", says(&out));
    let h = Http::https(&url, Some(&certs.ca));
    assert_eq!(h.status()["gains"]["kp"], -0.55);
    // a wrong token is refused by the rig, over HTTPS
    let out = fl(&["estop", "twin", "--http", &url, "--http-ca", ca], &[("FINGERLAB_TOKEN", "wrong")]);
    assert_eq!(out.status.code(), Some(5), "{}", says(&out));
    assert!(says(&out).contains("error[auth.bad_token]"), "{}", says(&out));
    // without the lab CA: the handshake fails, exit 6, nothing sent
    let out = fl(&["gains", "twin", "--kp", "-0.4", "--http", &url], &[("FINGERLAB_TOKEN", "op-token")]);
    assert_eq!(out.status.code(), Some(6), "{}", says(&out));
    assert!(says(&out).contains("error[rig.tls_failed]"), "{}", says(&out));
    // another lab's CA: the same
    let other = lab_certs(&tmp.path().join("other-lab"));
    let out = fl(&["status", "twin", "--http", &url, "--http-ca", other.ca.to_str().unwrap()], &[]);
    assert_eq!(out.status.code(), Some(6), "{}", says(&out));
    assert!(says(&out).contains("error[rig.tls_failed]"), "{}", says(&out));
    assert_eq!(h.status()["gains"]["kp"], -0.55);
    // a CA file that is not one
    let out = fl(&["status", "twin", "--http", &url, "--http-ca", certs.key.to_str().unwrap()], &[]);
    assert!(says(&out).contains("error[config.bad_ca]"), "{}", says(&out));

    // plain http:// beyond loopback is refused before anything is sent: 0.0.0.0 reaches this
    // machine's listeners, so a CLI that sent anyway would get the plain server's reply
    let plain = ServerProc::start(30.0, "");
    for host in ["0.0.0.0", "[::ffff:127.0.0.1]"] {
        let beyond = format!("http://{host}:{}", plain.http_port);
        let out = fl(&["status", "twin", "--http", &beyond], &[]);
        assert_eq!(out.status.code(), Some(4), "{beyond}: {}", says(&out));
        assert!(says(&out).contains("error[config.insecure_url]"), "{}", says(&out));
    }
    let out = fl(&["status", "twin", "--http", &plain.http_url()], &[]);
    assert!(out.status.success(), "http:// on loopback still works: {}", says(&out));
    let out = fl(&["status", "twin", "--http", &plain.http_url(), "--http-ca", ca], &[]);
    assert!(says(&out).contains("error[config.bad_url]"), "{}", says(&out));
    assert!(!server.log().contains("op-token"));
}

#[test]
fn the_stream_over_wss() {
    let tmp = tempfile::tempdir().unwrap();
    let certs = lab_certs(&tmp.path().join("certs"));
    let server = https_server(tmp.path(), &certs, "");
    let mut ws = stream_tls(server.http_port, &certs.ca, "rate_hz=10");
    let hello = next_json(&mut ws);
    assert_eq!((hello["type"].as_str(), hello["rate_hz"].as_f64()), (Some("hello"), Some(10.0)), "{hello}");
    assert_eq!(hello["status"]["rig"], "twin");
    let mut seqs: Vec<u64> = vec![];
    let deadline = Instant::now() + Duration::from_secs(30);
    while seqs.len() < 10 && Instant::now() < deadline {
        let m = next_json(&mut ws);
        if m["type"] == "telemetry" {
            seqs.extend(m["seq"].as_array().unwrap().iter().map(|s| s.as_u64().unwrap()));
        }
    }
    assert!(seqs.len() >= 10, "telemetry over wss: {seqs:?}");
    assert!(seqs.windows(2).all(|w| w[1] > w[0]), "{seqs:?}");
    // the stream's upgrade in clear on the TLS port fails
    let tcp = TcpStream::connect(("127.0.0.1", server.http_port)).unwrap();
    tcp.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    assert!(tungstenite::client(format!("ws://127.0.0.1:{}/api/v1/stream", server.http_port), tcp).is_err());
    // and the TLS stream lives on
    assert!(wait_for(Duration::from_secs(10), || next_json(&mut ws)["type"].is_string()));
}

/// A server config of the twin with the operator token `op-token`, zenoh on
/// loopback, and `http` as its `[http]` table.
fn config_toml(data: &Path, zenoh_port: u16, http: &str) -> String {
    let hash = fingerlab_server::auth::hash_token("op-token");
    format!(
        "rig = \"twin\"\nrate_hz = 50.0\nmeasurement = \"twin\"\ndata_dir = {:?}\n\n[[tokens]]\nname = \"ada\"\nrole = \"operator\"\nsha256 = \"{hash}\"\n\n\
         [zenoh]\nlisten = [\"tcp/127.0.0.1:{zenoh_port}\"]\n\n[http]\n{http}\n",
        data.display().to_string()
    )
}

#[test]
fn beyond_loopback_without_tls_the_server_refuses_to_start() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("server.toml");
    // refused while the configuration is checked, before anything is bound
    std::fs::write(&config, config_toml(&tmp.path().join("data"), free_port(), &format!("listen = \"0.0.0.0:{}\"", free_port()))).unwrap();
    let mut child = Command::new(binary("fingerlab-server"))
        .arg("--config")
        .arg(&config)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start fingerlab-server");
    let exited = wait_for(Duration::from_secs(30), || child.try_wait().unwrap().is_some());
    if !exited {
        let _ = child.kill();
    }
    let out = child.wait_with_output().unwrap();
    assert!(exited, "the server started with http.listen 0.0.0.0 and no TLS: {}", says(&out));
    assert!(!out.status.success());
    let text = says(&out);
    assert!(text.contains("is beyond loopback: set [http.tls]") && text.contains("http.insecure = true"), "{text}");
    assert!(!String::from_utf8_lossy(&out.stdout).lines().any(|l| l == "ready"), "{text}");
}

/// Beyond loopback for real, inside network namespaces (host `rig` at
/// 10.77.0.2, host `client` at 10.77.0.3; nothing on this machine's own
/// interfaces): `insecure = true` starts with its WARNING, and the CLI on
/// another host refuses to send to it in clear; with `[http.tls]` the CLI on
/// the other host reads and writes over HTTPS with the lab CA.
#[test]
fn across_hosts_in_namespaces_insecure_warns_and_https_works() {
    use fingerlab_tests::netns::{self, Lab};
    if !fingerlab_tests::required("netns", netns::available()) {
        return;
    }
    let lab = Lab::new(&["rig", "client"]).expect("network namespaces");
    let rig_addr = lab.addr("rig");
    let tmp = tempfile::tempdir().unwrap();
    let server = binary("fingerlab-server");
    let start = |name: &str, http: &str| {
        let config = tmp.path().join(format!("{name}.toml"));
        std::fs::write(&config, config_toml(&tmp.path().join(name), 7447, http)).unwrap();
        let log = tmp.path().join(format!("{name}.log"));
        let p = lab.spawn("rig", &server, &["--config", config.to_str().unwrap()], &log);
        let mut banner = vec![];
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            match p.wait_line(deadline.saturating_duration_since(Instant::now()), |_| true) {
                Some(l) if l == "ready" => break,
                Some(l) => banner.push(l),
                None => panic!("{name}: not ready: {banner:?}\n{}", std::fs::read_to_string(&log).unwrap_or_default()),
            }
        }
        (p, banner, log)
    };

    // insecure: it starts, says so in its banner and its log, at every start
    for _ in 0..2 {
        let (mut p, banner, log) = start("insecure", "listen = \"0.0.0.0:8080\"\ninsecure = true");
        let warning = banner.iter().find(|l| l.starts_with("WARNING: http.insecure = true")).unwrap_or_else(|| panic!("{banner:?}"));
        assert!(warning.contains("0.0.0.0:8080") && warning.contains("in clear"), "{warning}");
        assert!(banner.iter().any(|l| l.starts_with("http on http://0.0.0.0:8080/")), "{banner:?}");
        let plain = format!("http://{rig_addr}:8080");
        let out = lab.run("client", &binary("fingerlab"), &["status", "twin", "--http", &plain], &[]);
        assert_eq!(out.status.code(), Some(4), "{}", says(&out));
        assert!(says(&out).contains("error[config.insecure_url]"), "{}", says(&out));
        p.kill();
        let text = std::fs::read_to_string(&log).unwrap();
        assert!(text.lines().any(|l| l.contains("WARN") && l.contains("http.insecure = true")), "{text}");
    }

    // HTTPS on the rig's address, a certificate that names it
    let certs_dir = tmp.path().join("certs");
    let args = LabCertsArgs {
        out: certs_dir.clone(),
        rigs: vec!["twin".into()],
        clients: vec![],
        viewers: vec![],
        routers: vec!["router".into()],
        sans: vec![format!("twin={rig_addr}")],
        router_listen: "tls/10.77.0.1:7447".into(),
        router_connect: None,
        days: 1,
    };
    run(&args).expect("lab certificates");
    let (cert, key) = cert_files(&certs_dir, "twin");
    let tls = format!("listen = \"{rig_addr}:8443\"\n[http.tls]\ncert = {:?}\nkey = {:?}", cert.display().to_string(), key.display().to_string());
    let (_p, banner, _) = start("https", &tls);
    assert!(banner.iter().any(|l| l.starts_with(&format!("http on https://{rig_addr}:8443/"))), "{banner:?}");
    assert!(!banner.iter().any(|l| l.contains("WARNING: http")), "{banner:?}");
    let url = format!("https://{rig_addr}:8443");
    let ca = certs_dir.join("ca.pem");
    let ca = ca.to_str().unwrap();
    let fl = |args: &[&str]| lab.run("client", &binary("fingerlab"), args, &[("FINGERLAB_TOKEN", "op-token")]);
    let out = fl(&["gains", "twin", "--kp", "-0.45", "--http", &url, "--http-ca", ca]);
    assert!(out.status.success() && says(&out).contains("Kp -0.45"), "{}", says(&out));
    let out = fl(&["status", "twin", "--http", &url, "--http-ca", ca]);
    assert!(out.status.success(), "{}", says(&out));
    let out = fl(&["status", "twin", "--http", &url]);
    assert_eq!(out.status.code(), Some(6), "{}", says(&out));
    assert!(says(&out).contains("error[rig.tls_failed]"), "{}", says(&out));
}
