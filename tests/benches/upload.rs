//! P9 over zenoh: a reference of 1 000 000 points (CSV) validated and
//! installed within 2 s, the loop undisturbed (atomic swap).
//!
//!     cargo bench -p fingerlab-tests --bench benches -- upload
//!
//! Measures, against a server looping at 1 kHz: the time from sending
//! `cmd/reference` to its reply (the server has parsed, validated and handed
//! the trajectory to the loop, which swaps it at its next step), and the same
//! through `fingerlab upload` (which also validates locally first); and the
//! loop's deadline misses and lateness during the uploads. Median of 5.
//! Under `cargo test` it runs once with 100 000 points. `P9_REALTIME=1` asks
//! for `[realtime] priority = 50, cpu = 1`; the output names the scheduling
//! the server reported in its start banner.

use std::process::Command;
use std::time::Instant;

use fingerlab_tests::{ServerProc, binary, query, session, status};

fn csv(points: usize) -> String {
    let mut s = String::with_capacity(points * 24);
    s.push_str("t_s,angle_rad\n");
    for k in 0..points {
        let t = k as f64 * 1e-3;
        s.push_str(&format!("{t},{}\n", 0.8 + 0.5 * (t * 0.7).sin()));
    }
    s
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

pub fn main() {
    let bench = std::env::args().any(|a| a == "--bench");
    let (points, repeats) = if bench { (1_000_000, 5) } else { (100_000, 1) };
    let rt = std::env::var("P9_REALTIME").is_ok();
    let server = ServerProc::start(1000.0, if rt { "[realtime]\npriority = 50\ncpu = 1\n" } else { "" });
    // what the server was granted, as it reported it at start (not what was asked)
    println!("P9 loop scheduling (the server's report): {}", server.scheduling());
    let s = session(&server.endpoint());
    let text = csv(points);
    let file = server.config.with_file_name("big.csv");
    std::fs::write(&file, &text).unwrap();
    let before = status(&s)["timing"].clone();
    let mut direct = vec![];
    let mut cli = vec![];
    for _ in 0..repeats {
        let t0 = Instant::now();
        let r = query(&s, "fingerlab/twin/cmd/reference", Some(text.as_bytes()), None);
        direct.push(t0.elapsed().as_secs_f64());
        assert_eq!(r["ok"], true, "{r}");
        assert_eq!(r["data"]["points"], points);
        // this session holds the lease now; hand it back so that the CLI (another holder) may write
        let r = query(&s, "fingerlab/twin/cmd/lease", Some(br#"{"schema":1,"action":"release"}"#), None);
        assert_eq!(r["ok"], true, "{r}");
        let t0 = Instant::now();
        let out = Command::new(binary("fingerlab"))
            .args(["upload", "twin"])
            .arg(&file)
            .args(["--connect", &server.endpoint(), "--client", "bench"])
            .output()
            .unwrap();
        cli.push(t0.elapsed().as_secs_f64());
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
    let after = status(&s)["timing"].clone();
    println!(
        "P9 zenoh: {points} points ({:.1} MB CSV): query-to-reply median {:.3} s (all {:?}), `fingerlab upload` median {:.3} s",
        text.len() as f64 / 1e6,
        median(&mut direct),
        direct.iter().map(|x| (x * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
        median(&mut cli)
    );
    println!(
        "P9 loop during the uploads: steps {} -> {}, deadline misses {} -> {}, lateness max {} us (p99 {} us)",
        before["steps"], after["steps"], before["deadline_misses"], after["deadline_misses"], after["lateness_max_us"], after["lateness_p99_us"]
    );
}
