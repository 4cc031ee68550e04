//! Faults of a lab across hosts (issue 13, "Show"): the lab of
//! `lab_netns.rs` (hosts `router`, `rig1`, `rig2`, `client`; the real
//! `zenohd` with mutual TLS and access control; two twin servers, zenoh
//! clients of the router; the CLI and a subscriber on `client`).
//!
//! 1. The router killed (SIGKILL) during a run on rig2 driven from `client`,
//!    and started again with the same configuration: rig2's loop and its
//!    recording go on untouched (the run completes, its `samples.csv` holds
//!    every planned sample gap-free in `seq`, nothing trips), the subscriber
//!    on `client` gets samples again within seconds (zenoh clients reconnect
//!    by themselves: 1 s, then up to 4 s between tries), `fingerlab rigs`
//!    lists rig2 again.
//! 2. rig1's host cut off (its veth `eth0` down inside its namespace) during
//!    a run on rig1 while the operator on `client` holds rig1's control
//!    lease: rig1 leaves `fingerlab rigs` once the router's zenoh lease on
//!    the link runs out (10 s, zenoh's default, which no configuration here
//!    changes), rig2 stays. The server has no safety rule on losing its
//!    zenoh link (docs/ARCHITECTURE.md, Safety: the watchdogs watch camera
//!    frames, the backend and the loop's deadlines); the one rule a silent
//!    client meets is that the control lease expires when its holder goes
//!    silent. So rig1's loop goes on (its own recording keeps growing while
//!    it is cut off), the run completes gap-free, nothing trips, and the
//!    lease has expired. rig1 is listed again once the link is back. The
//!    same holds for the lab page's source, the `/api/v1/rigs` of a
//!    `fingerlab-server gateway` on `client` (the browser test
//!    `web/tests/lab.mjs` shows the page dropping a rig that leaves that list).
//!
//! A safety trip fails the test, but for one kind: a trip of the deadline
//! watchdog (`safety.deadline_missed`), which a machine too busy to wake the
//! loop in time causes without any fault in the code; then the scenario runs
//! once more on a new lab ([`fingerlab_tests::rerun_once_if_stalled`]), and
//! a second such trip fails.
//!
//! The measured times are printed (`cargo test -p fingerlab-tests --test
//! lab_faults -- --nocapture`).

use std::path::Path;
use std::process::Output;
use std::time::{Duration, Instant};

use fingerlab_tests::lab::{Site, closed_manifest, gap_free, recorded_events, recorded_rows, recorded_seqs, text, tokens_toml};
use fingerlab_tests::{Stalled, netns, rerun_once_if_stalled};
use serde_json::Value;

const TOKEN: &str = "ada-faults-token";
const RATE_HZ: f64 = 50.0;
/// The control lease (`[lease] timeout_s`): shorter than the time rig1 is
/// cut off, so that it has run out when the link comes back.
const LEASE_S: f64 = 4.0;
/// zenoh's lease on a link (`transport/link/tx/lease`, 10 s by default; the
/// router's, the servers' and the CLI's configurations keep it).
const ZENOH_LEASE_S: f64 = 10.0;
/// rig2's run, across the router's restart.
const RUN2_S: f64 = 15.0;
/// rig1's run, across its link's cut.
const RUN1_S: f64 = 30.0;

fn fl(site: &Site, args: &[&str], conn: &[String]) -> Output {
    site.fingerlab("client", args, conn, &[("FINGERLAB_TOKEN", TOKEN), ("FINGERLAB_CLIENT", "ada")])
}

/// `rig`'s status, read from `client`.
fn status(site: &Site, rig: &str, conn: &[String]) -> Value {
    let o = fl(site, &["status", rig, "--json"], conn);
    assert!(o.status.success(), "status {rig}: {}", text(&o));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("status {rig}: {e}: {}", text(&o)))
}

/// Loop steps per second of the rig's own clock between two statuses.
fn step_rate(a: &Value, b: &Value) -> f64 {
    let steps = b["timing"]["steps"].as_u64().unwrap_or(0).saturating_sub(a["timing"]["steps"].as_u64().unwrap_or(0));
    let dt = b["uptime_s"].as_f64().unwrap_or(0.0) - a["uptime_s"].as_f64().unwrap_or(0.0);
    assert!(dt > 1.0, "statuses {dt} s apart");
    steps as f64 / dt
}

fn misses(s: &Value) -> u64 {
    s["timing"]["deadline_misses"].as_u64().unwrap_or(0)
}

fn trips(s: &Value) -> u64 {
    s["safety"]["trips"].as_u64().unwrap_or(u64::MAX)
}

/// `Ok` if `rig` tripped no more between `before` and `after`; a trip of the
/// deadline watchdog is [`Stalled`], any other fails the test.
fn no_trip(rig: &str, before: &Value, after: &Value) -> Result<(), Stalled> {
    if trips(after) == trips(before) && after["safety"]["state"] == "ok" {
        return Ok(());
    }
    let code = after["safety"]["code"].as_str().unwrap_or("?");
    if code == "safety.deadline_missed" {
        return Err(Stalled(format!("{rig}: {}", after["safety"]["reason"])));
    }
    panic!("{rig} tripped ({code}): {after}");
}

fn has(list: &[String], rig: &str) -> bool {
    list.iter().any(|r| r == rig)
}

fn secs(d: Option<Duration>, limit: &str) -> String {
    d.map_or(format!("never ({limit})"), |d| format!("{:.1} s", d.as_secs_f64()))
}

/// `fingerlab run <rig> start`: the run's id and planned samples.
fn start_run(site: &Site, rig: &str, duration_s: f64, conn: &[String]) -> (String, usize) {
    let o = fl(site, &["run", rig, "start", "--duration", &duration_s.to_string(), "--seed", "5"], conn);
    let out = text(&o);
    assert!(o.status.success(), "run {rig}: {out}");
    // "<rig>: run <id> started (<n> samples)"
    let rest = out.split_once(&format!("{rig}: run ")).map(|(_, r)| r).unwrap_or_else(|| panic!("{out}"));
    let run_id = rest.split_whitespace().next().unwrap_or_else(|| panic!("{out}")).to_string();
    let planned = rest.split(" started (").nth(1).and_then(|r| r.split_whitespace().next()).and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("{out}"));
    assert_eq!(planned, (duration_s * RATE_HZ) as usize, "{out}");
    (run_id, planned)
}

/// `Err(Stalled)` if the run recorded a trip of the deadline watchdog.
fn stalled_in(rig: &str, data: &Path, run_id: &str) -> Result<(), Stalled> {
    match recorded_events(data, run_id).into_iter().find(|e| e["kind"] == "safety_trip" && e["code"] == "safety.deadline_missed") {
        Some(e) => Err(Stalled(format!("{rig}'s run {run_id}: {}", e["message"]))),
        None => Ok(()),
    }
}

/// The run completed with every planned sample recorded gap-free, and no
/// safety trip among its events. Returns the first and last `seq`.
fn assert_recorded_whole(rig: &str, data: &Path, run_id: &str, planned: usize, timeout: Duration) -> Result<(u64, u64), Stalled> {
    let manifest = closed_manifest(data, run_id, timeout);
    stalled_in(rig, data, run_id)?;
    assert_eq!(manifest["status"], "completed", "{rig}'s run {run_id}: {manifest}");
    let seqs = recorded_seqs(data, run_id);
    assert_eq!(seqs.len(), planned, "{rig}'s run {run_id}: every planned sample recorded");
    assert!(gap_free(&seqs), "{rig}'s run {run_id}: the recording is gap-free in seq");
    let tripped: Vec<Value> = recorded_events(data, run_id).into_iter().filter(|e| e["kind"] == "safety_trip").collect();
    assert!(tripped.is_empty(), "{rig}'s run {run_id} recorded safety trips: {tripped:?}");
    Ok((seqs[0], seqs[seqs.len() - 1]))
}

#[test]
fn a_rigs_loop_and_recording_outlive_a_router_restart_and_a_link_cut() {
    if !fingerlab_tests::required("netns", netns::available()) {
        return;
    }
    rerun_once_if_stalled("lab_faults", scenario);
}

fn scenario() -> Result<(), Stalled> {
    let started = Instant::now();
    let mut site = Site::tls(&["rig1", "rig2", "client"], &["--rig", "rig1", "--rig", "rig2", "--client", "ada", "--client", "gateway"]);
    site.start_router();
    let tables = format!("{}\n[lease]\ntimeout_s = {LEASE_S:?}\n", tokens_toml(&[("ada", "operator", TOKEN)]));
    site.start_rig("rig1", &tables);
    site.start_rig("rig2", &tables);
    site.wait_rigs_ready();
    let ada = site.cli("ada");
    assert!(site.wait_listed(&ada, Duration::from_secs(15), |l| has(l, "rig1") && has(l, "rig2")).is_some(), "rigs: {:?}", site.listed(&ada));
    // the lab page's source: the gateway's /api/v1/rigs, the gateway on `client`
    site.start_gateway("client", "gateway");
    assert!(
        site.wait_gateway_lists(Duration::from_secs(15), |l| has(l, "rig1") && has(l, "rig2")).is_some(),
        "the gateway lists both rigs: {:?} {}",
        site.gateway_rigs(),
        site.log("gateway")
    );
    let up = started.elapsed();

    // ---- 1. the router killed and started again during a run on rig2 --------
    let mut sub_args = site.peer_args(Some("ada"));
    sub_args.extend(["sub".into(), "fingerlab/rig2/angle".into()]);
    let sub = site.peer("client", "sub", &sub_args);
    assert!(sub.wait_line(Duration::from_secs(10), |l| l.starts_with("sample ")).is_some(), "the subscriber got no sample of rig2");
    let rig2_before = status(&site, "rig2", &ada);
    let (run2, planned2) = start_run(&site, "rig2", RUN2_S, &ada);
    let run2_started = Instant::now();
    std::thread::sleep(Duration::from_secs(1));
    let before_kill = status(&site, "rig2", &ada);
    site.kill_router();
    let killed = Instant::now();
    std::thread::sleep(Duration::from_secs(2));
    let _ = sub.drain();
    let rows_router_down = recorded_rows(&site.data_dir("rig2"), &run2);
    let restart = Instant::now();
    let router_up = site.start_router();
    let samples_again = sub.wait_line(Duration::from_secs(20), |l| l.starts_with("sample ")).map(|_| restart.elapsed());
    let listed_again = site.wait_listed(&ada, Duration::from_secs(20), |l| has(l, "rig2")).map(|_| restart.elapsed());
    eprintln!(
        "lab_faults: router down {:.1} s (rig2 recorded {rows_router_down} rows of run {run2} meanwhile); restarted: a lab client could open \
         a session {:.1} s after its start, the client's subscriber got rig2's samples again {} after it, `fingerlab rigs` listed rig2 \
         again {} after it",
        (restart - killed).as_secs_f64(),
        router_up.as_secs_f64(),
        secs(samples_again, "20 s"),
        secs(listed_again, "20 s"),
    );
    let samples_again = samples_again.unwrap_or_else(|| panic!("no sample reached the client's subscriber after the router restart: {}", site.log("sub")));
    assert!(samples_again < Duration::from_secs(5), "R7: the subscriber got samples again only {:.1} s after the restart", samples_again.as_secs_f64());
    assert!(listed_again.is_some(), "rig2 not listed after the router restart: {}", site.log("rig2"));
    assert!(listed_again < Some(Duration::from_secs(15)), "rig2 listed again only {} after the restart", secs(listed_again, ""));
    // rig1 came back with it (the next fault is rig1's)
    assert!(site.wait_listed(&ada, Duration::from_secs(20), |l| has(l, "rig1")).is_some(), "rig1 not listed after the router restart: {}", site.log("rig1"));
    let after_restart = status(&site, "rig2", &ada);
    let rate = step_rate(&before_kill, &after_restart);
    eprintln!(
        "lab_faults: rig2's loop across the router's restart: {rate:.1} steps/s (rate {RATE_HZ} Hz), {} deadline misses added",
        misses(&after_restart) - misses(&before_kill)
    );
    assert!((rate - RATE_HZ).abs() < 0.1 * RATE_HZ, "rig2's loop kept its rate: {rate:.1} steps/s");
    no_trip("rig2", &rig2_before, &after_restart)?;
    let run_on = after_restart["run"]["active"] == true && after_restart["run"]["run_id"].as_str() == Some(run2.as_str());
    assert!(run_on || run2_started.elapsed().as_secs_f64() >= RUN2_S, "the run went on: {after_restart}");

    // ---- 2. rig1's link cut during a run, the operator holding its lease -----
    let rig1_before = status(&site, "rig1", &ada);
    let (run1, planned1) = start_run(&site, "rig1", RUN1_S, &ada);
    let run1_started = Instant::now();
    let o = fl(&site, &["lease", "rig1", "acquire"], &ada);
    assert!(o.status.success(), "lease: {}", text(&o));
    let before_cut = status(&site, "rig1", &ada);
    assert_eq!(before_cut["lease"]["holder"], "ada", "{before_cut}");
    let rows_at_cut = recorded_rows(&site.data_dir("rig1"), &run1);
    site.lab.link("rig1", false).expect("link down");
    let cut = Instant::now();
    let gone = site.wait_listed(&ada, Duration::from_secs(30), |l| !has(l, "rig1") && has(l, "rig2")).map(|_| cut.elapsed());
    let rows_gone = recorded_rows(&site.data_dir("rig1"), &run1);
    let cut_for = cut.elapsed();
    eprintln!(
        "lab_faults: rig1's link cut: rig1 left `fingerlab rigs` {} after it (rig2 stayed); rig1's own recording grew by {} rows in those {:.1} s",
        secs(gone, "30 s"),
        rows_gone - rows_at_cut,
        cut_for.as_secs_f64()
    );
    let gone = gone.unwrap_or_else(|| panic!("rig1 still listed 30 s after its link was cut: {:?}", site.listed(&ada)));
    // and from the lab page (the gateway's list, which the page redraws every 2 s)
    let page_gone = site.wait_gateway_lists(Duration::from_secs(15), |l| !has(l, "rig1") && has(l, "rig2")).map(|_| cut.elapsed());
    eprintln!("lab_faults: rig1 left the gateway's /api/v1/rigs (the lab page) {} after the cut", secs(page_gone, "cut + 15 s"));
    assert!(page_gone.is_some(), "rig1 still on the lab page after its link was cut: {:?}", site.gateway_rigs());
    assert!(gone.as_secs_f64() < ZENOH_LEASE_S + 5.0, "rig1 left the list only {:.1} s after the cut", gone.as_secs_f64());
    // its loop and recording go on while it is cut off (the recorder flushes every 0.5 s)
    stalled_in("rig1", &site.data_dir("rig1"), &run1)?;
    let expected = (cut_for.as_secs_f64() - 1.0) * RATE_HZ;
    let run1_left = (RUN1_S - run1_started.elapsed().as_secs_f64()).max(0.0);
    assert!(
        (rows_gone - rows_at_cut) as f64 >= 0.9 * expected || run1_left == 0.0,
        "rig1's recording went on while it was cut off: {} rows in {:.1} s",
        rows_gone - rows_at_cut,
        cut_for.as_secs_f64()
    );
    // cut off for longer than the control lease: its holder has been silent beyond it
    std::thread::sleep(Duration::from_secs_f64((LEASE_S + 1.0 - cut.elapsed().as_secs_f64()).max(0.0)));
    site.lab.link("rig1", true).expect("link up");
    let back = Instant::now();
    let reappeared = site.wait_listed(&ada, Duration::from_secs(30), |l| has(l, "rig1")).map(|_| back.elapsed());
    eprintln!("lab_faults: rig1's link back after {:.1} s down: rig1 listed again {} after it", (back - cut).as_secs_f64(), secs(reappeared, "30 s"));
    let reappeared = reappeared.unwrap_or_else(|| panic!("rig1 not listed again after its link came back: {}", site.log("rig1")));
    assert!(reappeared < Duration::from_secs(15), "rig1 listed again only {:.1} s after the link came back", reappeared.as_secs_f64());
    let page_back = site.wait_gateway_lists(Duration::from_secs(15), |l| has(l, "rig1") && has(l, "rig2")).map(|_| back.elapsed());
    eprintln!("lab_faults: rig1 back on the gateway's /api/v1/rigs {} after the link came back", secs(page_back, "15 s more"));
    assert!(page_back.is_some(), "rig1 not on the lab page again after its link came back: {:?}", site.gateway_rigs());
    let after_cut = status(&site, "rig1", &ada);
    let rate = step_rate(&before_cut, &after_cut);
    eprintln!("lab_faults: rig1's loop across the cut: {rate:.1} steps/s, {} deadline misses added", misses(&after_cut) - misses(&before_cut));
    assert!((rate - RATE_HZ).abs() < 0.1 * RATE_HZ, "rig1's loop kept its rate while cut off: {rate:.1} steps/s");
    // the safety rules: a silent holder's lease expires; nothing else happens
    assert!(after_cut["lease"].is_null(), "the lease of a holder silent for {:.0} s expired: {after_cut}", (back - cut).as_secs_f64());
    no_trip("rig1", &rig1_before, &after_cut)?;
    let run_on = after_cut["run"]["active"] == true && after_cut["run"]["run_id"].as_str() == Some(run1.as_str());
    assert!(run_on || run1_started.elapsed().as_secs_f64() >= RUN1_S, "the run went on: {after_cut}");

    // ---- both runs' recordings: complete, gap-free, no trip ------------------
    for (rig, run, planned, before, dur, t0) in
        [("rig2", &run2, planned2, &rig2_before, RUN2_S, run2_started), ("rig1", &run1, planned1, &rig1_before, RUN1_S, run1_started)]
    {
        let left = Duration::from_secs_f64(dur + 20.0).saturating_sub(t0.elapsed());
        let (first, last) = assert_recorded_whole(rig, &site.data_dir(rig), run, planned, left)?;
        let after = status(&site, rig, &ada);
        let added = misses(&after) - misses(before);
        let steps = after["timing"]["steps"].as_u64().unwrap_or(0) - before["timing"]["steps"].as_u64().unwrap_or(0);
        eprintln!(
            "lab_faults: {rig}'s run {run}: {planned} of {planned} samples recorded, seq {first}..{last} gap-free; {added} deadline misses in {steps} \
             steps, lateness p99 {} us, {} telemetry samples dropped, safety {} ({} trips)",
            after["timing"]["lateness_p99_us"],
            after["timing"]["telemetry_dropped"],
            after["safety"]["state"],
            trips(&after)
        );
        no_trip(rig, before, &after)?;
    }
    site.kill_router();
    eprintln!("lab_faults: lab up in {:.1} s, whole scenario {:.1} s", up.as_secs_f64(), started.elapsed().as_secs_f64());
    Ok(())
}
