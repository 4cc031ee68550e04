//! A lab of two sites (issue 13), in Linux network namespaces, run with the
//! committed deployment files: the real `zenohd` 1.10.2 with
//! deploy/zenoh/router.json5 on host `router` (site 1) and
//! deploy/zenoh/site2.json5 on host `site2` (site 2's router, linked to site
//! 1's over mutual TLS); twin servers with deploy/finger1.toml on `rig1` (a
//! zenoh client of site 1's router) and deploy/finger2.toml on `rig2` (a
//! client of site 2's); the CLI and rogue participants on `client` (site 2).
//! The files are used as committed, with only the certificate folder, the
//! routers' addresses, the data folder and the token hash put in.
//!
//! The sites reach each other's routers only: blackhole routes keep `client`
//! and `rig2` from site 1's router and `rig1` from site 2's, so whatever
//! `client` gets from finger1 crossed the router-to-router link, through both
//! routers' access control.

use std::path::Path;
use std::process::Output;
use std::time::{Duration, Instant};

use fingerlab_tests::binary;
use fingerlab_tests::netns::{self, HostProc, Lab};
use serde_json::Value;

const TOKEN: &str = "ada-sites-token";

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn repo(path: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `text` with every `(from, to)` replaced; each `from` must occur.
fn put_in(mut text: String, file: &str, subs: &[(&str, &str)]) -> String {
    for (from, to) in subs {
        assert!(text.contains(from), "{file} no longer holds '{from}': the test's substitutions need updating");
        text = text.replace(from, to);
    }
    text
}

/// The CLI's connection flags as identity `who`, to `endpoint`.
fn cli_tls(certs: &Path, who: &str, endpoint: &str) -> Vec<String> {
    let f = |n: &str| certs.join(n).display().to_string();
    ["--connect", endpoint, "--tls-ca", &f("ca.pem"), "--tls-cert", &f(&format!("{who}.pem")), "--tls-key", &f(&format!("{who}.key")), "--timeout", "3"]
        .map(String::from)
        .to_vec()
}

/// `fingerlab ARGS CONN` on `host`, as ada with her token.
fn fl(lab: &Lab, host: &str, args: &[&str], conn: &[String]) -> Output {
    let mut all: Vec<&str> = args.to_vec();
    all.extend(conn.iter().map(String::as_str));
    lab.run(host, &binary("fingerlab"), &all, &[("FINGERLAB_TOKEN", TOKEN), ("FINGERLAB_CLIENT", "ada")])
}

/// The lab and where its files are.
struct Site<'a> {
    lab: &'a Lab,
    tmp: &'a Path,
    certs: &'a Path,
}

impl Site<'_> {
    /// `fingerlab-lab-peer` on `host` as identity `who`: `ACTION KEY` through `endpoint`.
    fn peer(&self, host: &str, who: &str, endpoint: &str, action: &str, key: &str) -> HostProc {
        let f = |n: &str| self.certs.join(n).display().to_string();
        let args = [endpoint.to_string(), "--ca".into(), f("ca.pem"), "--cert".into(), f(&format!("{who}.pem")), "--key".into(), f(&format!("{who}.key"))];
        let mut a: Vec<&str> = args.iter().map(String::as_str).collect();
        a.extend([action, key]);
        self.lab.spawn(host, &binary("fingerlab-lab-peer"), &a, &self.tmp.join(format!("peer-{who}-{action}-{host}.log")))
    }

    /// Waits until identity `ada` on `host` opens a session through `endpoint`.
    fn wait_router(&self, host: &str, endpoint: &str, log: &str) {
        let end = Instant::now() + Duration::from_secs(15);
        loop {
            let p = self.peer(host, "ada", endpoint, "sub", "fingerlab/nothing");
            if p.wait_line(Duration::from_secs(5), |l| l == "open" || l.starts_with("refused")).as_deref() == Some("open") {
                return;
            }
            assert!(Instant::now() < end, "zenohd at {endpoint} did not come up: {}", std::fs::read_to_string(self.tmp.join(log)).unwrap_or_default());
            std::thread::sleep(Duration::from_millis(300));
        }
    }
}

#[test]
fn two_sites_linked_by_their_routers_with_the_committed_configs() {
    if !fingerlab_tests::required("netns", netns::available()) {
        return;
    }
    let zenohd = netns::zenohd().expect("zenohd is not installed: `cargo install zenohd --version 1.10.2 --locked` (scripts/test.sh does)");
    let started = Instant::now();
    // router 10.77.0.1 (site 1), site2 .2, rig1 .3, rig2 .4, client .5
    let lab = Lab::new(&["site2", "rig1", "rig2", "client"]).expect("network namespaces");
    let (site1, site2) = (lab.addr("router"), lab.addr("site2"));
    let (site1_ep, site2_ep) = (format!("tls/{site1}:7447"), format!("tls/{site2}:7447"));
    let tmp = tempfile::tempdir().unwrap();
    let log = |n: &str| std::fs::read_to_string(tmp.path().join(n)).unwrap_or_default();
    let certs = tmp.path().join("certs");
    let server = binary("fingerlab-server");
    // each site reaches its own router only
    lab.unroute("client", &site1).unwrap();
    lab.unroute("rig2", &site1).unwrap();
    lab.unroute("rig1", &site2).unwrap();

    // the lab of the committed router configurations (their opening comment), at this lab's addresses
    let o = std::process::Command::new(&server)
        .args(["lab-certs", "--out", certs.to_str().unwrap(), "--router", "router", "--router", "site2"])
        .args(["--rig", "finger1", "--rig", "finger2", "--rig", "finger3", "--client", "ada", "--client", "gateway", "--viewer", "guest"])
        .args(["--san", &format!("router={site1}"), "--san", &format!("site2={site2}"), "--router-connect", &site1_ep])
        .output()
        .unwrap();
    assert!(o.status.success(), "lab-certs: {}", text(&o));
    let certs = certs.canonicalize().unwrap();
    let certs_dir = certs.display().to_string();

    // the committed configurations, certificates and addresses put in; the
    // same as what lab-certs wrote for this lab
    let mut routers = vec![];
    for (host, file, written) in [("router", "router.json5", "router.json5"), ("site2", "site2.json5", "site2.json5")] {
        let path = format!("deploy/zenoh/{file}");
        let mut subs = vec![("/etc/fingerlab/certs", certs_dir.as_str())];
        if host == "site2" {
            subs.push(("tls/10.0.0.1:7447", site1_ep.as_str()));
        }
        let cfg = put_in(repo(&path), &path, &subs);
        let ours: Value = json5::from_str(&cfg).unwrap();
        let theirs: Value = json5::from_str(&std::fs::read_to_string(certs.join(written)).unwrap()).unwrap();
        assert_eq!(ours, theirs, "{path} is not what lab-certs writes for its lab");
        let at = tmp.path().join(format!("{host}.json5"));
        std::fs::write(&at, cfg).unwrap();
        routers.push(lab.spawn(host, &zenohd, &["-c", at.to_str().unwrap()], &tmp.path().join(format!("zenohd-{host}.log"))));
    }

    let site = Site { lab: &lab, tmp: tmp.path(), certs: &certs };
    site.wait_router("rig1", &site1_ep, "zenohd-router.log");
    site.wait_router("client", &site2_ep, "zenohd-site2.log");

    // the committed rig configurations, each a client of its own site's router
    let hash = fingerlab_server::auth::hash_token(TOKEN);
    let mut rigs = vec![];
    for (host, rig, router) in [("rig1", "finger1", &site1_ep), ("rig2", "finger2", &site2_ep)] {
        let path = format!("deploy/{rig}.toml");
        let data = tmp.path().join(format!("{rig}-data")).display().to_string();
        let cfg = put_in(
            repo(&path),
            &path,
            &[
                ("tls/router:7447", router.as_str()),
                ("/etc/fingerlab/certs", certs_dir.as_str()),
                ("/var/lib/fingerlab", data.as_str()),
                ("0000000000000000000000000000000000000000000000000000000000000000", hash.as_str()),
            ],
        );
        let at = tmp.path().join(format!("{rig}.toml"));
        std::fs::write(&at, cfg).unwrap();
        rigs.push((rig, lab.spawn(host, &server, &["--config", at.to_str().unwrap()], &tmp.path().join(format!("{rig}.log")))));
    }
    for (rig, p) in &rigs {
        assert!(p.wait_line(Duration::from_secs(30), |l| l == "ready").is_some(), "{rig} did not start: {}", log(&format!("{rig}.log")));
    }

    // both rigs listed from site 2's client: finger2 of its own router, finger1 through both
    let ada = cli_tls(&certs, "ada", &site2_ep);
    let end = Instant::now() + Duration::from_secs(20);
    loop {
        let o = fl(&lab, "client", &["rigs", "--json"], &ada);
        let v: Value = serde_json::from_slice(&o.stdout).unwrap_or(Value::Null);
        let mut names: Vec<&str> = v.as_array().map(|a| a.iter().filter_map(|r| r["rig"].as_str()).collect()).unwrap_or_default();
        names.sort_unstable();
        if names == ["finger1", "finger2"] {
            break;
        }
        assert!(Instant::now() < end, "rigs from site 2: {}\nsite 2's router: {}", text(&o), log("zenohd-site2.log"));
        std::thread::sleep(Duration::from_millis(300));
    }
    let listed = started.elapsed();
    // and only that way: site 1's router is out of the client's reach
    let o = fl(&lab, "client", &["rigs"], &cli_tls(&certs, "ada", &site1_ep));
    assert!(o.status.code() == Some(6) && text(&o).contains("rig.unreachable"), "the client reached site 1 directly: {}", text(&o));

    // finger1's status read across the two routers, and finger2's the other way
    let o = fl(&lab, "client", &["status", "finger1", "--json"], &ada);
    let v: Value = serde_json::from_slice(&o.stdout).unwrap_or(Value::Null);
    assert_eq!(v["rig"].as_str(), Some("finger1"), "finger1's status from site 2: {}", text(&o));
    let o = fl(&lab, "rig1", &["status", "finger2", "--json"], &cli_tls(&certs, "ada", &site1_ep));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap_or(Value::Null);
    assert_eq!(v["rig"].as_str(), Some("finger2"), "finger2's status from site 1: {}", text(&o));

    // a participant of site 2 with client credentials answers finger1's
    // commands and forges its samples; site 2's router gives it no query and
    // forwards none of its samples, and the real client gets the rig's reply
    let rogue_q = site.peer("client", "gateway", &site2_ep, "queryable", "fingerlab/finger1/cmd/**");
    let rogue_put = site.peer("client", "gateway", &site2_ep, "put", "fingerlab/finger1/angle");
    let listener = site.peer("client", "ada", &site2_ep, "sub", "fingerlab/finger1/angle");
    for p in [&rogue_q, &rogue_put, &listener] {
        assert_eq!(p.wait_line(Duration::from_secs(10), |l| l == "open" || l.starts_with("refused")).as_deref(), Some("open"));
    }
    // the declarations have settled once the listener hears the rig (the
    // positive control of the absences below: this path carries samples)
    assert!(
        listener.wait_line(Duration::from_secs(10), |l| l.starts_with("sample fingerlab/finger1/angle") && !l.contains("forged")).is_some(),
        "the listener never heard the rig"
    );
    let o = fl(&lab, "client", &["gains", "finger1", "--kp", "-0.4"], &ada);
    let out = text(&o);
    assert!(o.status.success() && out.contains("Kp -0.4") && !out.contains("Kp -0.1"), "finger1's own reply, from site 2: {out}");
    assert!(rogue_put.wait_line(Duration::from_secs(5), |l| l.starts_with("put 50")).is_some(), "the rogue kept putting");
    let heard = listener.drain();
    let real = heard.iter().filter(|l| l.starts_with("sample fingerlab/finger1/angle") && !l.contains("forged")).count();
    let forged = heard.iter().filter(|l| l.contains("forged")).count();
    assert!(real > 50, "site 2's listener hears finger1 itself ({real} samples)");
    assert_eq!(forged, 0, "forged samples reached a subscriber");
    let asked: Vec<String> = rogue_q.drain().into_iter().filter(|l| l.starts_with("query")).collect();
    assert!(asked.is_empty(), "the rogue queryable was given queries: {asked:?}");
    drop((rogue_q, rogue_put, listener));

    // a run on finger1 driven from site 2: every sample reaches site 2's watch, gap-free
    let mut watch_args: Vec<String> = ["watch", "finger1", "--json", "--duration", "12"].map(String::from).to_vec();
    watch_args.extend(ada.iter().cloned());
    let watch_a: Vec<&str> = watch_args.iter().map(String::as_str).collect();
    let mut watch = lab.spawn("client", &binary("fingerlab"), &watch_a, &tmp.path().join("watch.log"));
    assert!(watch.wait_line(Duration::from_secs(10), |l| l.starts_with('{')).is_some(), "watch saw no sample of the idle loop: {}", log("watch.log"));
    let run_started = Instant::now();
    let o = fl(&lab, "client", &["run", "finger1", "start", "--duration", "2", "--seed", "3", "--wait"], &ada);
    let out = text(&o);
    assert!(o.status.success(), "run: {out}");
    let run_took = run_started.elapsed();
    let n: usize =
        out.split("completed with ").nth(1).and_then(|r| r.split_whitespace().next()).and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("{out}"));
    assert_eq!(n, 200, "2 s at deploy/finger1.toml's 100 Hz: {out}");
    let lines = watch.finish(Duration::from_secs(15));
    fingerlab_tests::lab::assert_whole_run(&lines, n, "site 2's watch");

    // site 2's router applies the lab's rules to its own participants: a
    // viewer there reads finger1, but its command never leaves site 2
    let guest = cli_tls(&certs, "guest", &site2_ep);
    let o = fl(&lab, "client", &["status", "finger1", "--json"], &guest);
    assert!(o.status.success(), "a site-2 viewer's status: {}", text(&o));
    let o = fl(&lab, "client", &["gains", "finger1", "--kp", "-0.3"], &guest);
    assert!(!o.status.success(), "a site-2 viewer's command: {}", text(&o));
    let o = fl(&lab, "client", &["status", "finger1", "--json"], &ada);
    let v: Value = serde_json::from_slice(&o.stdout).unwrap_or(Value::Null);
    assert_eq!(v["gains"]["kp"].as_f64(), Some(-0.4), "{}", text(&o));

    drop(rigs);
    drop(routers);
    eprintln!(
        "lab_sites: both rigs listed from site 2 after {:.1} s, a 2 s run driven from site 2 took {:.1} s, whole scenario {:.1} s",
        listed.as_secs_f64(),
        run_took.as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
}
