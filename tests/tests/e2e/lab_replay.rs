//! A captured command across hosts (issue 13, "Show"), on a lab that has not
//! set up TLS nor zenoh access control: the router on plain TCP forwards
//! every query to every queryable, and rig1's server runs with
//! `zenoh.insecure = true`. Only the command proof stands (docs/DEPLOY.md,
//! layer 1). A rogue participant on its own host (`fingerlab-lab-peer
//! capture`) answers rig1's commands, keeps the bytes of each query it was
//! given, and sends one of them again, byte for byte, to the rig.
//!
//! `command_proof.rs` shows the same on loopback, in one process; this is the
//! real processes on different hosts, through the official router.

use std::process::Output;
use std::time::{Duration, Instant};

use fingerlab_tests::lab::{Site, text, tokens_toml};
use fingerlab_tests::{netns, wait_for};
use serde_json::Value;

const TOKEN: &str = "ada-plain-token";

fn fl(site: &Site, args: &[&str], conn: &[String]) -> Output {
    site.fingerlab("client", args, conn, &[("FINGERLAB_TOKEN", TOKEN), ("FINGERLAB_CLIENT", "ada")])
}

fn gains(site: &Site, conn: &[String]) -> Value {
    let o = fl(site, &["status", "rig1", "--json"], conn);
    assert!(o.status.success(), "status: {}", text(&o));
    let s: Value = serde_json::from_slice(&o.stdout).unwrap_or(Value::Null);
    s["gains"].clone()
}

fn contains(hay: &[u8], needle: &[u8]) -> bool {
    hay.windows(needle.len()).any(|w| w == needle)
}

#[test]
fn a_command_captured_on_another_host_holds_no_token_and_its_replay_is_refused() {
    if !fingerlab_tests::required("netns", netns::available()) {
        return;
    }
    let started = Instant::now();
    let mut site = Site::plain(&["rig1", "client", "rogue"]);
    site.start_router();
    site.start_rig("rig1", &tokens_toml(&[("ada", "operator", TOKEN)]));
    let banner = site.wait_rigs_ready().concat();
    assert!(banner.iter().any(|l| l.starts_with("WARNING: zenoh.insecure = true")), "an insecure rig says so at start: {banner:?}");
    let conn = site.cli("ada");
    assert!(site.wait_listed(&conn, Duration::from_secs(15), |l| l.iter().any(|r| r == "rig1")).is_some(), "rigs: {:?}", site.listed(&conn));

    // the rogue, on its own host, takes rig1's commands
    let dir = site.path("captured");
    std::fs::create_dir(&dir).unwrap();
    let mut a = site.peer_args(None);
    a.extend(["capture".into(), "fingerlab/rig1/cmd/**".into(), dir.display().to_string()]);
    let rogue = site.peer("rogue", "rogue", &a);
    assert_eq!(rogue.wait_line(Duration::from_secs(10), |l| l == "open" || l.starts_with("refused")).as_deref(), Some("open"));

    // the operator changes a gain until the rogue is given the command (its
    // declaration has reached the router), then once more: the CLI prints
    // the rig's reply, never the rogue's
    let send = |kp: &str| {
        let o = fl(&site, &["gains", "rig1", "--kp", kp], &conn);
        let out = text(&o);
        assert!(o.status.success() && out.contains(&format!("Kp {kp}")) && !out.contains("Kp -0.1"), "the rig's own reply: {out}");
    };
    let number = |l: &str| l.strip_prefix("captured ").and_then(|r| r.strip_suffix(" fingerlab/rig1/cmd/gains")).and_then(|n| n.parse::<u32>().ok());
    let mut first = None;
    let given = wait_for(Duration::from_secs(20), || {
        send("-0.4");
        first = rogue.wait_line(Duration::from_millis(500), |l| number(l).is_some()).and_then(|l| number(&l));
        first.is_some()
    });
    assert!(given, "the rogue was never given the command");
    send("-0.3");
    let captures = rogue
        .wait_line(Duration::from_secs(5), |l| number(l).is_some_and(|n| Some(n) > first))
        .and_then(|l| number(&l))
        .expect("the rogue was given the second command");
    let before = gains(&site, &conn);
    assert_eq!(before["kp"].as_f64(), Some(-0.3), "{before}");

    // what the client host sent holds neither the token nor its SHA-256 (the key of the proof)
    let hash = fingerlab_server::auth::hash_token(TOKEN);
    for n in 1..=captures {
        for ext in ["selector", "payload", "attachment"] {
            let bytes = std::fs::read(dir.join(format!("{n}.{ext}"))).unwrap();
            for secret in [TOKEN.to_string(), hash.to_lowercase(), hash.to_uppercase()] {
                assert!(!contains(&bytes, secret.as_bytes()), "capture {n}.{ext} holds a secret: {}", String::from_utf8_lossy(&bytes));
            }
        }
        let att = std::fs::read_to_string(dir.join(format!("{n}.attachment"))).unwrap();
        assert!(att.contains("\"mac\"") && att.contains("\"nonce\""), "a proof travelled instead: {att}");
    }

    // the first command, sent again by the rogue byte for byte: the rig refuses it
    std::fs::write(dir.join("replay"), "1").unwrap();
    let mut replies: Vec<Value> = vec![];
    let end = Instant::now() + Duration::from_secs(15);
    let done = loop {
        match rogue.lines.recv_timeout(end.saturating_duration_since(Instant::now())) {
            Ok(l) if l.starts_with("replayed ") => break l,
            Ok(l) => replies.extend(l.strip_prefix("reply ").map(|r| serde_json::from_str(r).unwrap_or_else(|e| panic!("{e}: {r}")))),
            Err(_) => panic!("the rogue's replay did not finish: {}", site.log("rogue")),
        }
    };
    assert_eq!(done, format!("replayed 1 {}", replies.len()));
    // the rogue stopped answering before it replayed: every reply is the rig's
    assert_eq!(replies.len(), 1, "one reply, the rig's: {replies:?}");
    assert_eq!(replies[0]["ok"], false, "{replies:?}");
    assert_eq!(replies[0]["code"], "auth.replayed", "{replies:?}");
    let after = gains(&site, &conn);
    assert_eq!(after, before, "the replayed command changed nothing");
    site.kill_router();
    eprintln!(
        "lab_replay: the rig's answer to the replayed command: {} ({}); whole scenario {:.1} s",
        replies[0]["code"],
        replies[0]["message"],
        started.elapsed().as_secs_f64()
    );
}
