//! `fingerlab-lab-peer`: one zenoh participant for the lab tests, started
//! inside a network namespace (`ip netns exec`), where the test process is
//! not. It plays the rogue peer of issue 13 or a plain subscriber, and says
//! what it saw on stdout, one line per event, so the test can count.
//!
//! ```text
//! fingerlab-lab-peer CONNECT [--ca F --cert F --key F] [--peer] ACTION KEY
//!   ACTION: sub        print "sample <key> <payload>" per sample
//!           queryable  answer every query with invented gains; print "query <key>"
//!           put        put a forged sample every 20 ms; print "put <n>"
//!           capture    the rogue of issue 13 on a lab without access control:
//!                      answer every query with invented gains (and a reply
//!                      proof's shape), write query n's selector, payload and
//!                      attachment as they came to DIR/<n>.selector,
//!                      .payload, .attachment, print "captured <n> <key>";
//!                      once DIR/replay holds a number n, stop answering, send
//!                      query n again byte for byte to every queryable, print
//!                      "reply <payload>" per reply and "replayed <n> <count>"
//! ```
//! (`capture` takes `KEY DIR`.)
//! It prints `open` once the session is open, or `refused <why>` and exits 3.

use std::time::Duration;

use zenoh::Wait;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut it = args.iter();
    let Some(connect) = it.next() else { usage() };
    let mut c = zenoh::Config::default();
    let (mut action, mut key, mut dir) = (None, None, None);
    let mut mode = "client";
    while let Some(a) = it.next() {
        let file = |k: &str, v: Option<&String>| (k.to_string(), serde_json::to_string(v.unwrap_or_else(|| usage())).unwrap_or_default());
        let set = match a.as_str() {
            "--ca" => Some(file("root_ca_certificate", it.next())),
            "--cert" => Some(file("connect_certificate", it.next())),
            "--key" => Some(file("connect_private_key", it.next())),
            "--peer" => {
                mode = "peer";
                None
            }
            _ if action.is_none() => {
                action = Some(a.clone());
                None
            }
            _ if key.is_none() => {
                key = Some(a.clone());
                None
            }
            _ => {
                dir = Some(std::path::PathBuf::from(a));
                None
            }
        };
        if let Some((k, v)) = set {
            c.insert_json5(&format!("transport/link/tls/{k}"), &v).unwrap_or_else(|e| die(&e.to_string()));
            c.insert_json5("transport/link/tls/enable_mtls", "true").unwrap_or_else(|e| die(&e.to_string()));
        }
    }
    let (Some(action), Some(key)) = (action, key) else { usage() };
    c.insert_json5("mode", &format!("\"{mode}\"")).unwrap_or_else(|e| die(&e.to_string()));
    c.insert_json5("connect/endpoints", &serde_json::to_string(&[connect]).unwrap_or_default()).unwrap_or_else(|e| die(&e.to_string()));
    c.insert_json5("listen/endpoints", "[]").unwrap_or_else(|e| die(&e.to_string()));
    c.insert_json5("scouting/multicast/enabled", "false").unwrap_or_else(|e| die(&e.to_string()));
    let session = match zenoh::open(c).wait() {
        Ok(s) => s,
        Err(e) => {
            println!("refused {}", e.to_string().replace('\n', " "));
            std::process::exit(3);
        }
    };
    println!("open");
    match action.as_str() {
        "sub" => {
            let sub = session.declare_subscriber(&key).wait().unwrap_or_else(|e| die(&e.to_string()));
            while let Ok(s) = sub.recv() {
                println!("sample {} {}", s.key_expr(), String::from_utf8_lossy(&s.payload().to_bytes()));
            }
        }
        "queryable" => {
            let q = session.declare_queryable(&key).wait().unwrap_or_else(|e| die(&e.to_string()));
            while let Ok(query) = q.recv() {
                println!("query {}", query.key_expr());
                let invented = r#"{"ok":true,"gains":{"kp":-0.1}}"#;
                let _ = query.reply(query.key_expr().clone(), invented).wait();
            }
        }
        "put" => {
            for n in 0u64.. {
                let forged = format!(r#"{{"seq":{n},"t_s":0.0,"angle_rad":9.99,"forged":true}}"#);
                if session.put(&key, forged).wait().is_ok() {
                    println!("put {n}");
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        "capture" => capture(&session, &key, &dir.unwrap_or_else(|| usage())),
        _ => usage(),
    }
}

/// The `capture` action (see the crate's doc).
fn capture(session: &zenoh::Session, key: &str, dir: &std::path::Path) {
    use std::sync::atomic::{AtomicU64, Ordering};
    use zenoh::query::{ConsolidationMode, QueryTarget};
    let out = dir.to_path_buf();
    let count = std::sync::Arc::new(AtomicU64::new(0));
    let seen = count.clone();
    let q = session
        .declare_queryable(key)
        .callback(move |query| {
            let n = seen.fetch_add(1, Ordering::SeqCst) + 1;
            let payload = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
            let attachment = query.attachment().map(|a| a.to_bytes().into_owned()).unwrap_or_default();
            let written = [("selector", query.selector().to_string().into_bytes()), ("payload", payload), ("attachment", attachment)]
                .into_iter()
                .all(|(ext, bytes)| std::fs::write(out.join(format!("{n}.{ext}")), bytes).is_ok());
            if !written {
                die(&format!("cannot write the capture to {}", out.display()));
            }
            println!("captured {n} {}", query.key_expr());
            let invented = r#"{"schema":1,"ok":true,"data":{"schema":1,"gains":{"k":1.25,"lambda":4.1,"kp":-0.1,"kd":0.0001,"k_s":0.75},"kp":-0.1}}"#;
            let _ = query.reply(query.key_expr().clone(), invented).attachment(r#"{"v":1,"nonce":"00","mac":"00"}"#).wait();
        })
        .wait()
        .unwrap_or_else(|e| die(&e.to_string()));
    let n: u64 = loop {
        if let Some(n) = std::fs::read_to_string(dir.join("replay")).ok().and_then(|t| t.trim().parse().ok()) {
            break n;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    // the rogue's own queryable is not asked its own replay
    let _ = q.undeclare().wait();
    let read = |ext: &str| std::fs::read(dir.join(format!("{n}.{ext}"))).unwrap_or_else(|e| die(&format!("capture {n}.{ext}: {e}")));
    let selector = String::from_utf8(read("selector")).unwrap_or_else(|_| die("the captured selector is not UTF-8"));
    let replies = session
        .get(selector)
        .payload(read("payload"))
        .attachment(read("attachment"))
        .target(QueryTarget::All)
        .consolidation(ConsolidationMode::None)
        .timeout(Duration::from_secs(5))
        .wait()
        .unwrap_or_else(|e| die(&e.to_string()));
    let mut got = 0;
    while let Ok(reply) = replies.recv() {
        got += 1;
        let bytes = match reply.result() {
            Ok(s) => s.payload().to_bytes().into_owned(),
            Err(e) => e.payload().to_bytes().into_owned(),
        };
        println!("reply {}", String::from_utf8_lossy(&bytes).replace('\n', " "));
    }
    println!("replayed {n} {got}");
}

fn usage() -> ! {
    die("usage: fingerlab-lab-peer CONNECT [--ca F --cert F --key F] [--peer] sub|queryable|put KEY | capture KEY DIR")
}

fn die(msg: &str) -> ! {
    eprintln!("fingerlab-lab-peer: {msg}");
    std::process::exit(2)
}
