//! P2's second half (docs/QUALITY.md): the whole `fingerlab compare` command,
//! 6 methods x 5 seeds of the 60 s staircase on the twin — 30 runs, 30 CSV
//! files, the summary and every figure as PNG and SVG — timed end to end as a
//! user runs it, from process start to exit. Median, min and max of several.
//!
//!     cargo build --release -p fingerlab && cargo bench -p fingerlab-tests --bench benches -- compare
//!
//! `BENCH_REPEATS` (default 7) sets how many times. The computation alone is
//! criterion's `p2_compare` in `control/benches/control.rs`. Under
//! `cargo test` it runs the (debug) command once and checks what it wrote.

use std::process::Command;
use std::time::Instant;

pub fn main() {
    let bench = std::env::args().any(|a| a == "--bench");
    let repeats: usize = if bench { std::env::var("BENCH_REPEATS").ok().and_then(|s| s.parse().ok()).unwrap_or(7) } else { 1 };
    let exe = fingerlab_tests::binary("fingerlab");
    let mut times = vec![];
    for _ in 0..repeats {
        let out = tempfile::tempdir().expect("tempdir");
        let t0 = Instant::now();
        let r = Command::new(&exe).args(["compare", "--methods", "all", "--seeds", "5", "--out"]).arg(out.path()).output().expect("run fingerlab");
        times.push(t0.elapsed().as_secs_f64());
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        // it did the whole job: every run's CSV, the summary, the figures
        let csvs = std::fs::read_dir(out.path().join("runs")).expect("runs/").count();
        assert_eq!(csvs, 30, "6 methods x 5 seeds");
        assert!(out.path().join("summary.json").exists() && out.path().join("summary.md").exists());
        let figures: Vec<String> =
            std::fs::read_dir(out.path().join("figures")).expect("figures/").flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
        assert!(figures.iter().any(|f| f == "errors.png") && figures.iter().any(|f| f == "errors.svg"), "{figures:?}");
    }
    times.sort_by(f64::total_cmp);
    println!(
        "P2 `fingerlab compare --methods all --seeds 5` ({}): median {:.3} s, min {:.3} s, max {:.3} s over {repeats} runs",
        exe.display(),
        times[times.len() / 2],
        times[0],
        times[times.len() - 1]
    );
}
