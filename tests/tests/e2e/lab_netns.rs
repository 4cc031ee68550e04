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

use std::process::Output;
use std::time::{Duration, Instant};

use fingerlab_tests::lab::{Site, text, tokens_toml};
use fingerlab_tests::netns;
use serde_json::Value;

const TOKEN: &str = "ada-lab-token";

fn fl(site: &Site, args: &[&str], conn: &[String]) -> Output {
    site.fingerlab("client", args, conn, &[("FINGERLAB_TOKEN", TOKEN), ("FINGERLAB_CLIENT", "ada")])
}

#[test]
fn a_lab_across_hosts_over_mutual_tls_with_access_control() {
    if !fingerlab_tests::required("netns", netns::available()) {
        return;
    }
    let started = Instant::now();
    let mut site = Site::tls(&["rig1", "rig2", "client"], &["--rig", "rig1", "--rig", "rig2", "--client", "ada", "--client", "mallory", "--viewer", "guest"]);
    let certs = site.certs.clone().expect("a TLS lab");
    // credentials of another CA: a stranger's
    let foreign = site.path("foreign");
    let o = std::process::Command::new(fingerlab_tests::binary("fingerlab-server"))
        .args(["lab-certs", "--out", foreign.to_str().unwrap(), "--client", "ada"])
        .output()
        .unwrap();
    assert!(o.status.success(), "lab-certs: {}", text(&o));

    site.start_router();
    let router_ep = site.endpoint.clone();
    for rig in ["rig1", "rig2"] {
        site.start_rig(rig, &tokens_toml(&[("ada", "operator", TOKEN)]));
    }
    site.wait_rigs_ready();
    let up = started.elapsed();

    // both rigs listed from the client host, through the router, over TLS
    let ada = site.cli("ada");
    let end = Instant::now() + Duration::from_secs(10);
    let listed = loop {
        let o = fl(&site, &["rigs", "--json"], &ada);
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
    let watch = site.lab.spawn("client", &fingerlab_tests::binary("fingerlab"), &watch_a, &site.path("watch.log"));
    assert!(watch.wait_line(Duration::from_secs(10), |l| l.starts_with('{')).is_some(), "watch saw no sample of the idle loop");
    let o = fl(&site, &["run", "rig2", "start", "--duration", "2", "--seed", "3", "--wait"], &ada);
    let out = text(&o);
    assert!(o.status.success(), "run: {out}");
    let n: usize =
        out.split("completed with ").nth(1).and_then(|r| r.split_whitespace().next()).and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("{out}"));
    assert_eq!(n, 100, "2 s at 50 Hz: {out}");
    let mut watch = watch;
    let lines = watch.finish(Duration::from_secs(15));
    // the server's side first: rig2 handed zenoh every step (a loss after it is the network's)
    let o = fl(&site, &["status", "rig2", "--json"], &ada);
    let timing = serde_json::from_slice::<Value>(&o.stdout).map(|v| v["timing"].clone()).unwrap_or(Value::Null);
    assert_eq!(timing["telemetry_dropped"].as_u64(), Some(0), "rig2 dropped samples: {}", text(&o));
    fingerlab_tests::lab::assert_whole_run(&lines, n, "the CLI's watch");

    // the Python example on the client host, through the router over mutual
    // TLS, with deploy/zenoh/client.json5 (this lab's router address and
    // ada's certificate from lab-certs put in): a run on rig2 of its own,
    // every sample gap-free, each command's reply proven by the rig
    let py_started = Instant::now();
    let deployed = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/zenoh/client.json5")).unwrap();
    assert!(deployed.contains("tls/10.0.0.1:7447") && deployed.contains("/etc/fingerlab/certs/ada.pem"), "{deployed}");
    let client_json5 = site.path("client.json5");
    let certs_dir = certs.display().to_string();
    std::fs::write(&client_json5, deployed.replace("10.0.0.1", "10.77.0.1").replace("/etc/fingerlab/certs", &certs_dir)).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/python/upload_and_run.py");
    let py_args = [script, "--zenoh-config", client_json5.to_str().unwrap(), "--rig", "rig2"];
    let o = site.lab.run("client", std::path::Path::new("python3"), &py_args, &[("FINGERLAB_TOKEN", TOKEN)]);
    let out = text(&o);
    assert!(o.status.success(), "the Python example over TLS: {out}");
    assert_eq!(out.lines().filter(|l| l.starts_with("t ")).count(), 150, "{out}");
    assert!(out.contains("received 150 of 150 samples") && out.contains("gap-free"), "{out}");
    for cmd in ["reference", "run"] {
        assert!(out.contains(&format!("cmd/{cmd}: reply proven by the rig")), "{out}");
    }
    assert!(out.contains("recorded 150 samples (completed), RMSE"), "{out}");
    eprintln!("lab_netns: the Python example's run over TLS took {:.1} s", py_started.elapsed().as_secs_f64());

    // a plain-TCP connection to the router, or to a rig, is refused
    for ep in ["tcp/10.77.0.1:7447", "tcp/10.77.0.2:7447"] {
        let o = fl(&site, &["rigs"], &["--connect".into(), ep.into(), "--timeout".into(), "3".into()]);
        assert!(o.status.code() == Some(6) && text(&o).contains("rig.unreachable"), "{ep}: {}", text(&o));
    }
    // a participant without lab credentials cannot join: no certificate, or one of another CA
    let mut no_cert = vec![router_ep.clone(), "--ca".into(), certs.join("ca.pem").display().to_string()];
    no_cert.extend(["sub".into(), "fingerlab/**".into()]);
    let p = site.peer("client", "no-cert", &no_cert);
    let r = p.wait_line(Duration::from_secs(10), |l| l == "open" || l.starts_with("refused"));
    assert!(r.as_deref().is_some_and(|l| l.starts_with("refused")), "without a certificate: {r:?}");
    let f = |n: &str| foreign.join(n).display().to_string();
    let mut stranger = vec![router_ep.clone(), "--ca".into(), certs.join("ca.pem").display().to_string()];
    stranger.extend(["--cert".into(), f("ada.pem"), "--key".into(), f("ada.key")]);
    stranger.extend(["sub".into(), "fingerlab/**".into()]);
    let p = site.peer("client", "stranger", &stranger);
    let r = p.wait_line(Duration::from_secs(10), |l| l == "open" || l.starts_with("refused"));
    assert!(r.as_deref().is_some_and(|l| l.starts_with("refused")), "with a certificate of another CA: {r:?}");

    // a participant with client credentials answers rig1's commands (the
    // scenario of issue 13's "What was found") and forges its samples
    let rogue_q = {
        let mut a = site.peer_args(Some("mallory"));
        a.extend(["queryable".into(), "fingerlab/rig1/cmd/**".into()]);
        site.peer("client", "rogue-queryable", &a)
    };
    assert_eq!(rogue_q.wait_line(Duration::from_secs(10), |l| l == "open" || l.starts_with("refused")).as_deref(), Some("open"));
    let rogue_put = {
        let mut a = site.peer_args(Some("mallory"));
        a.extend(["put".into(), "fingerlab/rig1/angle".into()]);
        site.peer("client", "rogue-put", &a)
    };
    assert_eq!(rogue_put.wait_line(Duration::from_secs(10), |l| l == "open" || l.starts_with("refused")).as_deref(), Some("open"));
    let listener = {
        let mut a = site.peer_args(Some("ada"));
        a.extend(["sub".into(), "fingerlab/rig1/angle".into()]);
        site.peer("client", "listener", &a)
    };
    assert_eq!(listener.wait_line(Duration::from_secs(10), |l| l == "open" || l.starts_with("refused")).as_deref(), Some("open"));
    // the declarations have settled once the listener hears the rig (the
    // positive control of the absences below: this path carries samples)
    assert!(
        listener.wait_line(Duration::from_secs(10), |l| l.starts_with("sample fingerlab/rig1/angle") && !l.contains("forged")).is_some(),
        "the listener never heard the rig"
    );
    let o = fl(&site, &["gains", "rig1", "--kp", "-0.4"], &ada);
    let out = text(&o);
    assert!(o.status.success() && out.contains("Kp -0.4") && !out.contains("Kp -0.1"), "the rig's own reply: {out}");
    // 2 s of forging (a put every 20 ms) after the listener opened, while rig1 publishes at 50 Hz
    assert!(rogue_put.wait_line(Duration::from_secs(10), |l| l.starts_with("put 150")).is_some(), "the rogue kept putting");
    let heard = listener.drain();
    let real = heard.iter().filter(|l| l.starts_with("sample fingerlab/rig1/angle") && !l.contains("forged")).count();
    let forged = heard.iter().filter(|l| l.contains("forged")).count();
    assert!(real >= 50, "the listener hears rig1 itself ({real} samples)");
    assert_eq!(forged, 0, "forged samples reached a subscriber");
    let asked: Vec<String> = rogue_q.drain().into_iter().filter(|l| l.starts_with("query")).collect();
    assert!(asked.is_empty(), "the rogue queryable was given queries: {asked:?}");

    // a viewer reads, but its commands never reach the rig (even with an
    // operator's token: the router drops the query before any rig sees it)
    let guest = site.cli("guest");
    let o = fl(&site, &["status", "rig1", "--json"], &guest);
    assert!(o.status.success(), "a viewer's status: {}", text(&o));
    let o = fl(&site, &["gains", "rig1", "--kp", "-0.3"], &guest);
    assert!(!o.status.success(), "a viewer's command: {}", text(&o));
    let o = fl(&site, &["status", "rig1", "--json"], &ada);
    let v: Value = serde_json::from_slice(&o.stdout).unwrap_or(Value::Null);
    assert_eq!(v["gains"]["kp"].as_f64(), Some(-0.4), "{}", text(&o));

    site.kill_router();
    eprintln!("lab_netns: up in {:.1} s, whole scenario {:.1} s", up.as_secs_f64(), started.elapsed().as_secs_f64());
}
