//! The dashboard at `/` (docs/ARCHITECTURE.md, Dashboard): the built `web/dist`,
//! carried inside the binary so that an installed `fingerlab-server` serves
//! it from any folder, or (`http.web_dir`, for dashboard development) a
//! folder read at each request.
//!
//! The files are embedded at compile time by rust-embed (also in debug
//! builds: the `debug-embed` feature), from `web/dist` as it was when the
//! server was built; `build.rs` makes cargo rebuild when it changes. A server
//! built before the dashboard serves [`not_built`], a page that says how to
//! build it, so that `cargo build` and `cargo test` work without npm.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use axum::body::Body;
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, Uri, header};
use axum::response::{IntoResponse, Response};

/// `web/dist` as it was at build time.
#[derive(rust_embed::Embed)]
#[folder = "$CARGO_MANIFEST_DIR/../web/dist/"]
#[allow_missing = true]
struct Built;

/// Where the dashboard comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// The files built into this binary.
    Embedded,
    /// A folder (`http.web_dir`), read at each request.
    Dir(PathBuf),
}

impl Source {
    /// From the configuration: a folder must hold an `index.html`, so that a
    /// wrong `web_dir` is an error at start, not a 404 later.
    pub fn from_config(web_dir: Option<&Path>) -> anyhow::Result<Self> {
        match web_dir {
            None => Ok(Self::Embedded),
            Some(dir) if dir.join("index.html").is_file() => Ok(Self::Dir(dir.to_path_buf())),
            Some(dir) => anyhow::bail!(
                "http.web_dir = {:?} holds no index.html: build the dashboard there (bash scripts/web.sh builds web/dist), \
                 or remove web_dir to serve the dashboard built into this binary",
                dir.display().to_string()
            ),
        }
    }
}

/// Whether this binary was built with the dashboard in it.
pub fn is_built() -> bool {
    Built::get("index.html").is_some()
}

/// What `/` shows: a rig's dashboard (a rig server) or the lab page (a gateway).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Home {
    /// `index.html`: the dashboard of this server's rig.
    Rig,
    /// `lab.html`: every rig the gateway sees.
    Lab,
}

/// The file a page path is served from: `/` is the home page, `/lab` the lab
/// page, `/rigs/<rig>/` a rig's dashboard (the page reads its rig from the
/// path); any other path is itself.
pub fn page_file(path: &str, home: Home) -> Cow<'_, str> {
    let p = path.trim_start_matches('/');
    let rig_page = p.strip_prefix("rigs/").is_some_and(|r| {
        let id = r.strip_suffix('/').unwrap_or(r);
        fingerlab_proto::RigId::new(id).is_ok()
    });
    match p {
        "" => Cow::Borrowed(if home == Home::Lab { "lab.html" } else { "index.html" }),
        "lab" | "lab/" => Cow::Borrowed("lab.html"),
        _ if rig_page => Cow::Borrowed("index.html"),
        _ => Cow::Borrowed(p),
    }
}

/// The dashboard's files as a service (the router's fallback): built in, or
/// from a folder, with [`page_file`]'s page paths.
pub fn service(source: &Source, home: Home) -> axum::routing::MethodRouter {
    match source {
        Source::Embedded => axum::routing::any(move |method: Method, uri: Uri, headers: HeaderMap| embedded(method, uri, headers, home)),
        Source::Dir(dir) => {
            use axum::handler::HandlerWithoutStateExt;
            use tower::ServiceExt;
            let files = tower_http::services::ServeDir::new(dir).not_found_service(super::api::not_found.into_service());
            let files = files.map_request(move |mut req: axum::extract::Request| {
                let file = page_file(req.uri().path(), home).into_owned();
                if let Ok(uri) = format!("/{file}").parse() {
                    *req.uri_mut() = uri;
                }
                req
            });
            axum::routing::any_service(files)
        }
    }
}

/// Serves one embedded file ([`page_file`]).
async fn embedded(method: Method, uri: Uri, headers: HeaderMap, home: Home) -> Response {
    if method != Method::GET && method != Method::HEAD {
        let mut r = StatusCode::METHOD_NOT_ALLOWED.into_response();
        r.headers_mut().insert(header::ALLOW, HeaderValue::from_static("GET, HEAD"));
        return r;
    }
    let path = page_file(uri.path(), home);
    let path = path.as_ref();
    match Built::get(path) {
        Some(file) => file_response(path, file, &headers),
        None if !is_built() => not_built(),
        None => super::api::not_found(uri).await,
    }
}

/// A file with its type, an ETag (its SHA-256) and caching: the page is
/// revalidated each time, the assets (content-hashed names) are kept.
fn file_response(path: &str, file: rust_embed::EmbeddedFile, headers: &HeaderMap) -> Response {
    let etag = format!("\"{}\"", hex(&file.metadata.sha256_hash()));
    let cache = if path.starts_with("assets/") { "public, max-age=31536000, immutable" } else { "no-cache" };
    let mut r = if headers.get(header::IF_NONE_MATCH).and_then(|v| v.to_str().ok()).is_some_and(|v| v.split(',').any(|t| t.trim() == etag)) {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        // embedded files are `'static`: served without a copy
        let body = match file.data {
            Cow::Borrowed(bytes) => Body::from(bytes),
            Cow::Owned(bytes) => Body::from(bytes),
        };
        let mut r = Response::new(body);
        if let Ok(v) = HeaderValue::from_str(&content_type(file.metadata.mimetype())) {
            r.headers_mut().insert(header::CONTENT_TYPE, v);
        }
        r
    };
    let h = r.headers_mut();
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static(cache));
    if let Ok(v) = HeaderValue::from_str(&etag) {
        h.insert(header::ETAG, v);
    }
    r
}

/// Text types say their charset (the build writes UTF-8).
fn content_type(mime: &str) -> String {
    if mime.starts_with("text/") || mime == "application/javascript" || mime == "image/svg+xml" { format!("{mime}; charset=utf-8") } else { mime.to_string() }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// `/` of a server built before its dashboard: how to build it.
pub fn not_built() -> Response {
    let page = "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>fingerlab: dashboard not built</title></head><body>\n\
        <h1>The dashboard is not built into this server</h1>\n\
        <p>This <code>fingerlab-server</code> was compiled before its dashboard was built. In the checkout, build the dashboard, \
        then the server again:</p>\n\
        <pre>bash scripts/web.sh            # cd web &amp;&amp; npm ci &amp;&amp; npm run build\n\
        cargo build --release -p fingerlab-server   # or: cargo install --path server</pre>\n\
        <p>(<code>bash scripts/serve.sh</code> does both.) To serve a dashboard folder instead, set <code>web_dir</code> \
        in the <code>[http]</code> table of the configuration.</p>\n\
        <p>The API works meanwhile: <a href=\"/api/v1/status\">/api/v1/status</a>, described at \
        <a href=\"/api/v1/openapi.json\">/api/v1/openapi.json</a>.</p>\n</body></html>\n";
    (StatusCode::NOT_FOUND, [(header::CONTENT_TYPE, "text/html; charset=utf-8")], page).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_web_dir_without_an_index_is_refused_at_start() {
        let dir = tempfile::tempdir().unwrap();
        let e = Source::from_config(Some(dir.path())).unwrap_err().to_string();
        assert!(e.contains("http.web_dir") && e.contains("index.html") && e.contains("scripts/web.sh"), "{e}");
        std::fs::write(dir.path().join("index.html"), "<!doctype html>").unwrap();
        assert_eq!(Source::from_config(Some(dir.path())).unwrap(), Source::Dir(dir.path().to_path_buf()));
        assert_eq!(Source::from_config(None).unwrap(), Source::Embedded);
    }

    #[test]
    fn text_types_carry_their_charset() {
        assert_eq!(content_type("text/html"), "text/html; charset=utf-8");
        assert_eq!(content_type("application/javascript"), "application/javascript; charset=utf-8");
        assert_eq!(content_type("image/png"), "image/png");
    }

    /// The embedded files are those of web/dist when the build had one (a
    /// dashboard built after the server would make this fail until cargo
    /// rebuilds it, which build.rs makes it do).
    #[test]
    fn the_embedded_files_are_web_dist() {
        let dist = Path::new(env!("CARGO_MANIFEST_DIR")).join("../web/dist");
        assert_eq!(is_built(), dist.join("index.html").is_file());
        let on_disk = walk(&dist);
        assert_eq!(Built::iter().count(), on_disk, "files embedded vs in web/dist");
        for name in Built::iter() {
            let on_disk = std::fs::read(dist.join(name.as_ref())).unwrap();
            assert_eq!(Built::get(&name).unwrap().data.as_ref(), on_disk.as_slice(), "{name}");
        }
    }

    fn walk(dir: &Path) -> usize {
        let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
        entries.flatten().map(|e| if e.path().is_dir() { walk(&e.path()) } else { 1 }).sum()
    }
}
