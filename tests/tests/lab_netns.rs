//! A lab across hosts (issue 13), in Linux network namespaces: hosts
//! `router`, `rig1`, `rig2` and `client` on one bridge; the real `zenohd`
//! 1.10.2 on `router` with the configuration `fingerlab-server lab-certs`
//! writes (the committed deploy/zenoh/router.json5 is the same function's
//! output, server/src/lab_certs.rs keeps them equal); two servers on the twin,
//! zenoh clients of the router over mutual TLS; the CLI and a rogue
//! participant (`fingerlab-lab-peer`) on `client`.
//!
//! One scenario, one start of everything: the lab takes seconds to come up
//! and each check after it is short.

use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::{Duration, Instant};

use fingerlab_tests::binary;
use fingerlab_tests::netns::{self, HostProc, Lab};
use serde_json::Value;

const TOKEN: &str = "ada-lab-token";

fn zenohd() -> PathBuf {
    let on_path = std::env::var_os("PATH")
        .and_then(|p| std::env::split_paths(&p).map(|d| d.join("zenohd")).find(|f| f.is_file()))
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo/bin/zenohd")).filter(|f| f.is_file()));
    on_path.expect("zenohd is not installed: `cargo install zenohd --version 1.10.2 --locked` (scripts/test.sh does)")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

struct Tls<'a> {
    dir: &'a Path,
}

impl Tls<'_> {
    /// The CLI's connection flags as identity `who`, to `endpoint`.
    fn cli(&self, who: &str, endpoint: &str) -> Vec<String> {
        let f = |n: &str| self.dir.join(n).display().to_string();
        vec![
            "--connect".into(),
            endpoint.into(),
            "--tls-ca".into(),
            f("ca.pem"),
            "--tls-cert".into(),
            f(&format!("{who}.pem")),
            "--tls-key".into(),
            f(&format!("{who}.key")),
            "--timeout".into(),
            "3".into(),
        ]
    }

    /// `fingerlab-lab-peer`'s flags as identity `who`.
    fn peer(&self, who: &str) -> Vec<String> {
        let f = |n: &str| self.dir.join(n).display().to_string();
        vec!["--ca".into(), f("ca.pem"), "--cert".into(), f(&format!("{who}.pem")), "--key".into(), f(&format!("{who}.key"))]
    }
}

fn fl(lab: &Lab, args: &[&str], conn: &[String]) -> Output {
    let mut all: Vec<&str> = args.to_vec();
    all.extend(conn.iter().map(String::as_str));
    lab.run("client", &binary("fingerlab"), &all, &[("FINGERLAB_TOKEN", TOKEN), ("FINGERLAB_CLIENT", "ada")])
}

fn server_toml(rig: &str, certs: &Path, data: &Path) -> String {
    let hash = fingerlab_server::auth::hash_token(TOKEN);
    let c = |n: &str| certs.join(n).display().to_string();
    format!(
        "rig = \"{rig}\"\nrate_hz = 50.0\nmeasurement = \"twin\"\ndata_dir = \"{data}\"\n\n\
         [zenoh]\nmode = \"client\"\nlisten = []\nconnect = [\"tls/10.77.0.1:7447\"]\n\n\
         [zenoh.tls]\nca = \"{ca}\"\ncert = \"{cert}\"\nkey = \"{key}\"\n\n\
         [http]\nenabled = false\n\n[[tokens]]\nname = \"ada\"\nrole = \"operator\"\nsha256 = \"{hash}\"\n",
        data = data.display(),
        ca = c("ca.pem"),
        cert = c(&format!("{rig}.pem")),
        key = c(&format!("{rig}.key")),
    )
}

fn peer(lab: &Lab, tmp: &Path, name: &str, args: &[String]) -> HostProc {
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    lab.spawn("client", &binary("fingerlab-lab-peer"), &a, &tmp.join(format!("{name}.log")))
}

#[test]
fn a_lab_across_hosts_over_mutual_tls_with_access_control() {
    if let Err(why) = netns::available() {
        eprintln!("lab_netns: skipped: {why}");
        return;
    }
    let started = Instant::now();
    let lab = Lab::new(&["rig1", "rig2", "client"]).expect("network namespaces");
    let tmp = tempfile::tempdir().unwrap();
    let certs = tmp.path().join("certs");
    let server = binary("fingerlab-server");
    let o = std::process::Command::new(&server)
        .args(["lab-certs", "--out", certs.to_str().unwrap(), "--rig", "rig1", "--rig", "rig2", "--client", "ada", "--client", "mallory"])
        .args(["--viewer", "guest", "--san", "10.77.0.1"])
        .output()
        .unwrap();
    assert!(o.status.success(), "lab-certs: {}", text(&o));
    // credentials of another CA: a stranger's
    let foreign = tmp.path().join("foreign");
    let o = std::process::Command::new(&server).args(["lab-certs", "--out", foreign.to_str().unwrap(), "--client", "ada"]).output().unwrap();
    assert!(o.status.success(), "lab-certs: {}", text(&o));

    let mut router = lab.spawn("router", &zenohd(), &["-c", certs.join("router.json5").to_str().unwrap()], &tmp.path().join("zenohd.log"));
    let router_ep = "tls/10.77.0.1:7447";
    let tls = Tls { dir: &certs };

    // the router is up once a lab client can open a session to it
    let end = Instant::now() + Duration::from_secs(15);
    loop {
        let mut args = vec![router_ep.to_string()];
        args.extend(tls.peer("ada"));
        args.extend(["sub".into(), "fingerlab/nothing".into()]);
        let p = peer(&lab, tmp.path(), "probe", &args);
        if p.wait_line(Duration::from_secs(5), |l| l == "open" || l.starts_with("refused")).as_deref() == Some("open") {
            break;
        }
        assert!(Instant::now() < end, "zenohd did not come up: {}", std::fs::read_to_string(tmp.path().join("zenohd.log")).unwrap_or_default());
        std::thread::sleep(Duration::from_millis(300));
    }

    let mut rigs = vec![];
    for rig in ["rig1", "rig2"] {
        let cfg = tmp.path().join(format!("{rig}.toml"));
        std::fs::write(&cfg, server_toml(rig, &certs, &tmp.path().join(format!("{rig}-data")))).unwrap();
        let p = lab.spawn(rig, &server, &["--config", cfg.to_str().unwrap()], &tmp.path().join(format!("{rig}.log")));
        rigs.push(p);
    }
    for (rig, p) in ["rig1", "rig2"].iter().zip(&rigs) {
        let log = || std::fs::read_to_string(tmp.path().join(format!("{rig}.log"))).unwrap_or_default();
        assert!(p.wait_line(Duration::from_secs(30), |l| l == "ready").is_some(), "{rig} did not start: {}", log());
    }
    let up = started.elapsed();

    // both rigs listed from the client host, through the router, over TLS
    let ada = tls.cli("ada", router_ep);
    let end = Instant::now() + Duration::from_secs(10);
    let listed = loop {
        let o = fl(&lab, &["rigs", "--json"], &ada);
        let v: Value = serde_json::from_slice(&o.stdout).unwrap_or(Value::Null);
        let names: Vec<&str> = v.as_array().map(|a| a.iter().filter_map(|r| r["rig"].as_str()).collect()).unwrap_or_default();
        if names.contains(&"rig1") && names.contains(&"rig2") {
            break names.len();
        }
        assert!(Instant::now() < end, "rigs: {}", text(&o));
        std::thread::sleep(Duration::from_millis(300));
    };
    assert_eq!(listed, 2);

    // a run on rig2 driven from the client: every sample reaches the CLI's watch, gap-free
    let mut watch_args: Vec<String> = ["watch", "rig2", "--json", "--duration", "12"].map(String::from).to_vec();
    watch_args.extend(ada.iter().cloned());
    let watch_a: Vec<&str> = watch_args.iter().map(String::as_str).collect();
    let watch = lab.spawn("client", &binary("fingerlab"), &watch_a, &tmp.path().join("watch.log"));
    assert!(watch.wait_line(Duration::from_secs(10), |l| l.starts_with('{')).is_some(), "watch saw no sample of the idle loop");
    let o = fl(&lab, &["run", "rig2", "start", "--duration", "2", "--seed", "3", "--wait"], &ada);
    let out = text(&o);
    assert!(o.status.success(), "run: {out}");
    let n: usize =
        out.split("completed with ").nth(1).and_then(|r| r.split_whitespace().next()).and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("{out}"));
    assert_eq!(n, 100, "2 s at 50 Hz: {out}");
    let mut watch = watch;
    let deadline = Instant::now() + Duration::from_secs(15);
    while watch.child.try_wait().ok().flatten().is_none() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    let lines = watch.drain();
    watch.kill();
    let samples: Vec<Value> = lines.iter().filter_map(|l| serde_json::from_str::<Value>(l).ok()).filter(|v| v["run"].is_u64()).collect();
    assert_eq!(samples.len(), n, "every sample of the run reached the CLI ({} lines in all)", lines.len());
    let seqs: Vec<u64> = samples.iter().filter_map(|v| v["seq"].as_u64()).collect();
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "gap-free seq: {seqs:?}");

    // a plain-TCP connection to the router, or to a rig, is refused
    for ep in ["tcp/10.77.0.1:7447", "tcp/10.77.0.2:7447"] {
        let o = fl(&lab, &["rigs"], &["--connect".into(), ep.into(), "--timeout".into(), "3".into()]);
        assert!(o.status.code() == Some(6) && text(&o).contains("rig.unreachable"), "{ep}: {}", text(&o));
    }
    // a participant without lab credentials cannot join: no certificate, or one of another CA
    let mut no_cert = vec![router_ep.to_string(), "--ca".into(), certs.join("ca.pem").display().to_string()];
    no_cert.extend(["sub".into(), "fingerlab/**".into()]);
    let p = peer(&lab, tmp.path(), "no-cert", &no_cert);
    let r = p.wait_line(Duration::from_secs(10), |l| l == "open" || l.starts_with("refused"));
    assert!(r.as_deref().is_some_and(|l| l.starts_with("refused")), "without a certificate: {r:?}");
    let mut stranger = vec![router_ep.to_string()];
    stranger.extend(Tls { dir: &foreign }.peer("ada"));
    stranger[2] = certs.join("ca.pem").display().to_string();
    stranger.extend(["sub".into(), "fingerlab/**".into()]);
    let p = peer(&lab, tmp.path(), "stranger", &stranger);
    let r = p.wait_line(Duration::from_secs(10), |l| l == "open" || l.starts_with("refused"));
    assert!(r.as_deref().is_some_and(|l| l.starts_with("refused")), "with a certificate of another CA: {r:?}");

    // a participant with client credentials answers rig1's commands (the
    // scenario of issue 13's "What was found") and forges its samples
    let rogue_q = {
        let mut a = vec![router_ep.to_string()];
        a.extend(tls.peer("mallory"));
        a.extend(["queryable".into(), "fingerlab/rig1/cmd/**".into()]);
        peer(&lab, tmp.path(), "rogue-queryable", &a)
    };
    assert_eq!(rogue_q.wait_line(Duration::from_secs(10), |l| l == "open" || l.starts_with("refused")).as_deref(), Some("open"));
    let rogue_put = {
        let mut a = vec![router_ep.to_string()];
        a.extend(tls.peer("mallory"));
        a.extend(["put".into(), "fingerlab/rig1/angle".into()]);
        peer(&lab, tmp.path(), "rogue-put", &a)
    };
    assert_eq!(rogue_put.wait_line(Duration::from_secs(10), |l| l == "open" || l.starts_with("refused")).as_deref(), Some("open"));
    let listener = {
        let mut a = vec![router_ep.to_string()];
        a.extend(tls.peer("ada"));
        a.extend(["sub".into(), "fingerlab/rig1/angle".into()]);
        peer(&lab, tmp.path(), "listener", &a)
    };
    assert_eq!(listener.wait_line(Duration::from_secs(10), |l| l == "open" || l.starts_with("refused")).as_deref(), Some("open"));
    // let the declarations settle as a real rogue would
    std::thread::sleep(Duration::from_secs(1));
    let o = fl(&lab, &["gains", "rig1", "--kp", "-0.4"], &ada);
    let out = text(&o);
    assert!(o.status.success() && out.contains("Kp -0.4") && !out.contains("Kp -0.1"), "the rig's own reply: {out}");
    assert!(rogue_put.wait_line(Duration::from_secs(5), |l| l.starts_with("put 50")).is_some(), "the rogue kept putting");
    let heard = listener.drain();
    let real = heard.iter().filter(|l| l.starts_with("sample fingerlab/rig1/angle") && !l.contains("forged")).count();
    let forged = heard.iter().filter(|l| l.contains("forged")).count();
    assert!(real > 50, "the listener hears rig1 itself ({real} samples)");
    assert_eq!(forged, 0, "forged samples reached a subscriber");
    let asked: Vec<String> = rogue_q.drain().into_iter().filter(|l| l.starts_with("query")).collect();
    assert!(asked.is_empty(), "the rogue queryable was given queries: {asked:?}");

    // a viewer reads, but its commands never reach the rig (even with an
    // operator's token: the router drops the query before any rig sees it)
    let guest = tls.cli("guest", router_ep);
    let o = fl(&lab, &["status", "rig1", "--json"], &guest);
    assert!(o.status.success(), "a viewer's status: {}", text(&o));
    let o = fl(&lab, &["gains", "rig1", "--kp", "-0.3"], &guest);
    assert!(!o.status.success(), "a viewer's command: {}", text(&o));
    let o = fl(&lab, &["status", "rig1", "--json"], &ada);
    let v: Value = serde_json::from_slice(&o.stdout).unwrap_or(Value::Null);
    assert_eq!(v["gains"]["kp"].as_f64(), Some(-0.4), "{}", text(&o));

    router.kill();
    eprintln!("lab_netns: up in {:.1} s, whole scenario {:.1} s", up.as_secs_f64(), started.elapsed().as_secs_f64());
}
