//! Tells cargo when the dashboard built into the binary (`web/dist`, embedded
//! by `http::dashboard` with rust-embed) has changed, so that `cargo build`
//! after `npm run build` embeds the new one.
//!
//! When `web/dist` is not built the server still builds (it then serves a
//! page that says how to build the dashboard); the build says so once, and
//! watches the `web/` folder so that the first dashboard build is noticed.
//! Watching `web/dist` alone when it exists keeps edits of the dashboard's
//! sources, its tests' screenshots or `node_modules` from rebuilding the
//! server.

use std::path::Path;

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    let manifest = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into());
    let web = Path::new(&manifest).join("../web");
    let dist = web.join("dist");
    if dist.join("index.html").is_file() {
        println!("cargo::rerun-if-changed={}", dist.display());
    } else {
        println!(
            "cargo::warning=the dashboard is not built (no web/dist/index.html): this fingerlab-server serves a page that says how to \
             build it. Build it with `bash scripts/web.sh` (npm ci && npm run build in web/), then `cargo build` again."
        );
        if web.is_dir() {
            println!("cargo::rerun-if-changed={}", web.display());
        }
    }
}
