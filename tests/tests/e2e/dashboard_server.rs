//! The dashboard as an installed server serves it (issue 11, items 1 and 3):
//! the debug `fingerlab-server`, started in an empty folder with no
//! `http.web_dir`, serves the dashboard built into it — the page and every
//! asset the page names, byte for byte those of `web/dist` — with the
//! security headers on every response, and the OpenAPI document it serves
//! is `web/openapi.json`, the snapshot the dashboard's types come from.
//!
//! The dashboard is embedded when the server is built after `web/dist`
//! (`scripts/test.sh` builds it first). A server built without it serves a
//! page that says how to build it; this test then checks that page, unless
//! `FINGERLAB_REQUIRE_DASHBOARD` is set (the test script sets it), when a
//! missing dashboard fails.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fingerlab_tests::http::{Http, Resp};
use fingerlab_tests::{binary, free_port};

fn web() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../web")
}

/// A server whose working folder is `cwd` (empty), with its config elsewhere.
struct Server {
    child: Child,
    http: Http,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start(cwd: &Path, config_dir: &Path, http_extra: &str) -> Server {
    let (zport, hport) = (free_port(), free_port());
    let config = config_dir.join("server.toml");
    // data_dir is relative: it lands in the (empty) working folder
    std::fs::write(
        &config,
        format!(
            "rig = \"twin\"\nrate_hz = 10.0\nmeasurement = \"twin\"\ndata_dir = \"data\"\n[zenoh]\nlisten = [\"tcp/127.0.0.1:{zport}\"]\n\
             [http]\nlisten = \"127.0.0.1:{hport}\"\n{http_extra}\n"
        ),
    )
    .unwrap();
    let mut child = Command::new(binary("fingerlab-server"))
        .arg("--config")
        .arg(&config)
        .current_dir(cwd)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start fingerlab-server");
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut printed = vec![];
    loop {
        match rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
            Ok(l) if l == "ready" => break,
            Ok(l) => printed.push(l),
            Err(_) => panic!("server not ready: {printed:?}; exit {:?}", child.try_wait()),
        }
    }
    Server { child, http: Http::new(&format!("http://127.0.0.1:{hport}")) }
}

/// The three headers every response carries (server/src/http/mod.rs).
fn assert_security_headers(r: &Resp, what: &str) {
    let csp = r.header("content-security-policy").unwrap_or_else(|| panic!("{what}: no Content-Security-Policy"));
    let directives: Vec<&str> = csp.split(';').map(str::trim).collect();
    for d in ["default-src 'none'", "script-src 'self'", "style-src 'self'", "object-src 'none'", "base-uri 'none'", "frame-ancestors 'none'"] {
        assert!(directives.contains(&d), "{what}: {d} missing from {csp}");
    }
    assert!(!csp.contains("unsafe"), "{what}: {csp}");
    assert_eq!(r.header("x-content-type-options"), Some("nosniff"), "{what}");
    assert_eq!(r.header("referrer-policy"), Some("no-referrer"), "{what}");
}

/// `/assets/...` paths the page names in `src=` and `href=`.
fn assets(html: &str) -> Vec<String> {
    let mut out = vec![];
    for attr in ["src=\"", "href=\""] {
        let mut rest = html;
        while let Some(i) = rest.find(attr) {
            rest = &rest[i + attr.len()..];
            let end = rest.find('"').unwrap_or(0);
            if rest[..end].starts_with("/assets/") {
                out.push(rest[..end].to_string());
            }
        }
    }
    out
}

#[test]
fn an_installed_server_serves_its_built_in_dashboard_from_an_empty_folder_with_the_security_headers() {
    let cwd = tempfile::tempdir().unwrap();
    let cfg = tempfile::tempdir().unwrap();
    let server = start(cwd.path(), cfg.path(), "");
    let http = &server.http;
    let index = http.get("/", None);
    assert_security_headers(&index, "/");
    let dist = web().join("dist");
    let built = dist.join("index.html").is_file();
    if !built {
        assert!(
            std::env::var_os("FINGERLAB_REQUIRE_DASHBOARD").is_none(),
            "web/dist is not built, so the server has no dashboard in it: run bash scripts/web.sh before cargo test"
        );
        // the page that says how to build it
        assert_eq!(index.status, 404);
        assert!(index.text().contains("bash scripts/web.sh") && index.text().contains("cargo"), "{}", index.text());
        eprintln!("web/dist is not built: checked the page that says how; the embedded dashboard is checked after bash scripts/web.sh");
        return;
    }
    assert_eq!(index.status, 200, "{}", index.text());
    assert!(index.content_type.starts_with("text/html"), "{}", index.content_type);
    assert_eq!(index.body, std::fs::read(dist.join("index.html")).unwrap(), "/ is web/dist/index.html");
    let names = assets(&index.text());
    assert!(names.iter().any(|a| a.ends_with(".js")) && names.iter().any(|a| a.ends_with(".css")), "{names:?}");
    for a in &names {
        let r = http.get(a, None);
        assert_eq!(r.status, 200, "{a}");
        assert_security_headers(&r, a);
        let want = if a.ends_with(".js") { "javascript" } else { "text/css" };
        assert!(r.content_type.contains(want), "{a}: {}", r.content_type);
        assert_eq!(r.body, std::fs::read(dist.join(a.trim_start_matches('/'))).unwrap(), "{a} is the built file");
        // content-hashed names: kept by browsers; the page itself is revalidated
        assert!(r.header("cache-control").unwrap_or("").contains("immutable"), "{a}");
        let etag = r.header("etag").expect("etag").to_string();
        let again = http.get_with(a, &[("if-none-match", etag.as_str())]);
        assert_eq!(again.status, 304, "{a} with its ETag");
        assert_security_headers(&again, &format!("{a} (304)"));
    }
    assert_eq!(index.header("cache-control"), Some("no-cache"));
    // carried by the binary itself, not read from the checkout at run time
    // (rust-embed without `debug-embed` reads its folder in debug builds)
    let exe = std::fs::read(binary("fingerlab-server")).unwrap();
    for a in names.iter().chain(std::iter::once(&"/index.html".to_string())) {
        let file = std::fs::read(dist.join(a.trim_start_matches('/'))).unwrap();
        let needle = &file[file.len() / 2..(file.len() / 2 + 64).min(file.len())];
        assert!(exe.windows(needle.len()).any(|w| w == needle), "{a} is not inside the fingerlab-server binary");
    }
    // the working folder held nothing to serve: the server made only its data folder there
    let made: Vec<String> = std::fs::read_dir(cwd.path()).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    assert!(made.iter().all(|n| n == "data"), "{made:?}");
}

#[test]
fn every_kind_of_response_carries_the_security_headers() {
    let cwd = tempfile::tempdir().unwrap();
    let cfg = tempfile::tempdir().unwrap();
    let server = start(cwd.path(), cfg.path(), "");
    let http = &server.http;
    let cases: Vec<(&str, Resp, u16)> = vec![
        ("status", http.get("/api/v1/status", None), 200),
        ("openapi", http.get("/api/v1/openapi.json", None), 200),
        ("metrics", http.get("/metrics", None), 200),
        ("an unknown API route", http.get("/api/v1/no-such-route", None), 404),
        ("an unknown page", http.get("/no-such-page.js", None), 404),
        ("a bad run id", http.get("/api/v1/runs/bad%20id", None), 400),
        ("a refused command", http.cmd("gains", br#"{"schema":1,"kp":0.5}"#, None), 400),
        ("a wrong method on a page", http.post_with("/", b"", &[]), 405),
        ("the WebSocket upgrade refused", http.get("/api/v1/stream", None), 400),
    ];
    for (what, r, status) in &cases {
        assert_eq!(r.status, *status, "{what}: {}", r.text());
        assert_security_headers(r, what);
    }
    // an unknown API path is the API's JSON 404, never the dashboard's page
    assert_eq!(cases[3].1.json()["code"], "http.not_found");
    // docs/HTTP.md quotes the policy the server sends
    let csp = cases[0].1.header("content-security-policy").unwrap();
    let doc = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/HTTP.md")).unwrap();
    assert!(doc.contains(&format!("`{csp}`")), "docs/HTTP.md does not quote the CSP the server sends: {csp}");
}

#[test]
fn the_openapi_document_served_is_the_dashboards_snapshot() {
    let cwd = tempfile::tempdir().unwrap();
    let cfg = tempfile::tempdir().unwrap();
    let server = start(cwd.path(), cfg.path(), "");
    let served = server.http.get("/api/v1/openapi.json", None).text();
    let snapshot = std::fs::read_to_string(web().join("openapi.json")).unwrap();
    assert!(
        snapshot.trim_end() == served,
        "web/openapi.json is not what the server serves: FINGERLAB_UPDATE_OPENAPI=1 cargo test -p fingerlab-server openapi_snapshot writes it anew"
    );
}

#[test]
fn a_web_dir_override_serves_that_folder_and_a_wrong_one_is_refused_at_start() {
    let cwd = tempfile::tempdir().unwrap();
    let cfg = tempfile::tempdir().unwrap();
    let dev = tempfile::tempdir().unwrap();
    std::fs::write(dev.path().join("index.html"), "<!doctype html><title>dev build</title>").unwrap();
    let server = start(cwd.path(), cfg.path(), &format!("web_dir = {:?}", dev.path().display().to_string()));
    let r = server.http.get("/", None);
    assert_eq!((r.status, r.text().contains("dev build")), (200, true), "{}", r.text());
    assert_security_headers(&r, "/ from web_dir");
    let missing = server.http.get("/api/v1/nope", None);
    assert_eq!(missing.json()["code"], "http.not_found");
    drop(server);
    // a folder without a built dashboard: an error at start that says what to do
    let empty = tempfile::tempdir().unwrap();
    std::fs::write(
        cfg.path().join("server.toml"),
        format!(
            "rig = \"twin\"\nmeasurement = \"twin\"\n[zenoh]\nlisten = [\"tcp/127.0.0.1:{}\"]\n[http]\nlisten = \"127.0.0.1:{}\"\nweb_dir = {:?}\n",
            free_port(),
            free_port(),
            empty.path().display().to_string()
        ),
    )
    .unwrap();
    let out = Command::new(binary("fingerlab-server")).arg("--config").arg(cfg.path().join("server.toml")).current_dir(cwd.path()).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "started with an empty web_dir");
    assert!(err.contains("http.web_dir") && err.contains("index.html"), "{err}");
}
