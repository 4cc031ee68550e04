//! The benchmarks of fingerlab-tests, one binary (issue 24: each bench
//! binary links zenoh, axum and iceoryx2, and `cargo test --benches` built
//! nine of them). Each module is one bench with its own `main`:
//!
//!     cargo bench -p fingerlab-tests --bench benches -- NAME [NAME ...]
//!
//! Without a name every bench runs, one after the other. Under
//! `cargo test` (no `--bench` argument) each runs its smoke version, which
//! the test command does. docs/BENCHMARKS.md has their figures.

mod camera_loop;
mod compare;
mod frame_link;
mod http;
mod lab;
mod loop_and_telemetry;
mod recorder;
mod upload;
mod vision;

/// Every bench, by the name that selects it.
const BENCHES: [(&str, fn()); 9] = [
    ("camera_loop", camera_loop::main),
    ("compare", compare::main),
    ("frame_link", frame_link::main),
    ("http", http::main),
    ("lab", lab::main),
    ("loop_and_telemetry", loop_and_telemetry::main),
    ("recorder", recorder::main),
    ("upload", upload::main),
    ("vision", vision::main),
];

fn main() {
    // the benches that start this binary again as a helper process of theirs
    if std::env::var_os("FRAME_BENCH_ROLE").is_some() {
        return frame_link::main();
    }
    if std::env::args().nth(1).as_deref() == Some("--bare-publisher") {
        return loop_and_telemetry::main();
    }
    let names: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with('-')).collect();
    if let Some(unknown) = names.iter().find(|n| !BENCHES.iter().any(|(b, _)| b == n)) {
        let known: Vec<&str> = BENCHES.iter().map(|(b, _)| *b).collect();
        eprintln!("no bench named {unknown:?}; the benches: {}", known.join(", "));
        std::process::exit(2);
    }
    // every bench runs, also after one failed; the test command reads the
    // `---- bench NAME: ok|FAILED (S s)` lines
    let mut failed = vec![];
    for (name, run) in BENCHES {
        if names.is_empty() || names.iter().any(|n| n == name) {
            eprintln!("---- bench {name}");
            let t = std::time::Instant::now();
            let verdict = if std::panic::catch_unwind(run).is_ok() { "ok" } else { "FAILED" };
            eprintln!("---- bench {name}: {verdict} ({:.1} s)", t.elapsed().as_secs_f64());
            if verdict != "ok" {
                failed.push(name);
            }
        }
    }
    if !failed.is_empty() {
        eprintln!("benches failed: {}", failed.join(", "));
        std::process::exit(1);
    }
}
