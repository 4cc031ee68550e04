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
//! ```
//! It prints `open` once the session is open, or `refused <why>` and exits 3.

use std::time::Duration;

use zenoh::Wait;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut it = args.iter();
    let Some(connect) = it.next() else { usage() };
    let mut c = zenoh::Config::default();
    let (mut action, mut key) = (None, None);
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
            _ => {
                key = Some(a.clone());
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
        _ => usage(),
    }
}

fn usage() -> ! {
    die("usage: fingerlab-lab-peer CONNECT [--ca F --cert F --key F] [--peer] sub|queryable|put KEY")
}

fn die(msg: &str) -> ! {
    eprintln!("fingerlab-lab-peer: {msg}");
    std::process::exit(2)
}
