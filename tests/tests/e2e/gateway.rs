//! The lab gateway (issue 13, item 5): two twin rigs, `finger1` and
//! `finger2`, zenoh clients of the real `zenohd` on loopback, and
//! `fingerlab-server gateway`, a client of the same router — one HTTP entry
//! point for both. Shown here: both rigs listed with their state; reads,
//! the session and a run driven on `finger2` through the gateway (every
//! sample of the stream, gap-free); writes proven end to end (a wrong token
//! refused by the rig, a peer answering in a rig's place not taken); a rig
//! that stops leaves the list; and a single-rig server's rig-scoped routes.
//!
//! One start of everything, several checks after it.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fingerlab_tests::http::{Http, next_json, stream_at};
use fingerlab_tests::{ServerProc, binary, free_port, wait_for, zenohd};
use serde_json::{Value, json};
use zenoh::Wait;

const OPERATOR: &str = "ada-gateway-token";
const OPERATOR2: &str = "bob-gateway-token";
const ADMIN: &str = "root-gateway-token";

/// A child killed when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn router(dir: &Path, port: u16) -> Proc {
    let cfg = dir.join("router.json5");
    std::fs::write(
        &cfg,
        format!(
            "{{ mode: \"router\", listen: {{ endpoints: [\"tcp/127.0.0.1:{port}\"] }}, \
             scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }} }}"
        ),
    )
    .unwrap();
    let log = std::fs::File::create(dir.join("zenohd.log")).unwrap();
    let child = Command::new(zenohd()).arg("-c").arg(&cfg).stdout(Stdio::null()).stderr(log).spawn().expect("start zenohd");
    // the router listens when its port answers
    assert!(wait_for(Duration::from_secs(20), || std::net::TcpStream::connect(("127.0.0.1", port)).is_ok()), "zenohd did not listen");
    Proc(child)
}

fn hash(token: &str) -> String {
    let o = Command::new(binary("fingerlab-server")).args(["hash-token", token]).output().unwrap();
    String::from_utf8(o.stdout).unwrap().trim().to_string()
}

/// A twin rig `rig`, a zenoh client of the router.
fn rig(dir: &Path, rig: &str, router_port: u16) -> ServerProc {
    let data = dir.join(format!("data-{rig}"));
    let http_port = free_port();
    let config = dir.join(format!("{rig}.toml"));
    std::fs::write(
        &config,
        format!(
            "rig = \"{rig}\"\nrate_hz = 200.0\nmeasurement = \"twin\"\ndata_dir = {:?}\n\
             [[tokens]]\nname = \"ada\"\nrole = \"operator\"\nsha256 = \"{}\"\n\
             [[tokens]]\nname = \"bob\"\nrole = \"operator\"\nsha256 = \"{}\"\n\
             [[tokens]]\nname = \"root\"\nrole = \"admin\"\nsha256 = \"{}\"\n\
             [zenoh]\nmode = \"client\"\nlisten = []\nconnect = [\"tcp/127.0.0.1:{router_port}\"]\n\
             [http]\nlisten = \"127.0.0.1:{http_port}\"\n",
            data.display().to_string(),
            hash(OPERATOR),
            hash(OPERATOR2),
            hash(ADMIN)
        ),
    )
    .unwrap();
    ServerProc::start_file(&config, &data, dir, 0, http_port)
}

fn gateway(dir: &Path, router_port: u16, http_port: u16) -> Proc {
    let config = dir.join("gateway.toml");
    std::fs::write(
        &config,
        format!(
            "[zenoh]\nconnect = [\"tcp/127.0.0.1:{router_port}\"]\n[http]\nlisten = \"127.0.0.1:{http_port}\"\n\
             [gateway]\nquery_timeout_s = 3.0\n"
        ),
    )
    .unwrap();
    let log = std::fs::File::create(dir.join("gateway.log")).unwrap();
    let child = Command::new(binary("fingerlab-server"))
        .arg("gateway")
        .arg("--config")
        .arg(&config)
        .stdout(Stdio::piped())
        .stderr(log)
        .spawn()
        .expect("start the gateway");
    let mut p = Proc(child);
    let out = p.0.stdout.take().unwrap();
    let mut lines = std::io::BufRead::lines(std::io::BufReader::new(out));
    let ready = lines.any(|l| l.is_ok_and(|l| l == "ready"));
    assert!(ready, "the gateway did not start: {}", std::fs::read_to_string(dir.join("gateway.log")).unwrap_or_default());
    p
}

fn rigs_listed(gw: &Http) -> Vec<String> {
    let r = gw.get("/api/v1/rigs", None);
    assert_eq!(r.status, 200, "{}", r.text());
    r.json().as_array().unwrap().iter().map(|e| e["rig"].as_str().unwrap().to_string()).collect()
}

fn post(gw: &Http, path: &str, body: Value, token: Option<&str>) -> (u16, Value) {
    let auth = token.map(|t| format!("Bearer {t}"));
    let mut headers = vec![("content-type", "application/json")];
    if let Some(a) = &auth {
        headers.push(("authorization", a.as_str()));
    }
    let r = gw.post_with(path, body.to_string().as_bytes(), &headers);
    (r.status, r.json())
}

#[test]
fn a_lab_of_two_rigs_through_one_gateway() {
    let dir = tempfile::tempdir().unwrap();
    let rport = free_port();
    let _router = router(dir.path(), rport);
    let mut finger1 = rig(dir.path(), "finger1", rport);
    let finger2 = rig(dir.path(), "finger2", rport);
    let gport = free_port();
    let _gw_proc = gateway(dir.path(), rport, gport);
    let gw = Http::new(&format!("http://127.0.0.1:{gport}"));

    // both rigs, with their state
    assert!(wait_for(Duration::from_secs(15), || rigs_listed(&gw) == ["finger1", "finger2"]), "rigs listed: {:?}", rigs_listed(&gw));
    let list = gw.get("/api/v1/rigs", None).json();
    for (i, rig) in ["finger1", "finger2"].iter().enumerate() {
        assert_eq!(list[i]["status"]["rig"], *rig, "{list}");
        assert_eq!(list[i]["status"]["backend"], "twin", "{list}");
    }
    // the lab page is the gateway's home, a rig's dashboard is under /rigs/<rig>/
    let home = gw.get("/", None);
    let rig_page = gw.get("/rigs/finger2/", None);
    if home.status == 200 {
        assert!(home.text().contains("fingerlab lab"), "the gateway's / is the lab page");
        assert_eq!(rig_page.status, 200);
        assert!(rig_page.text().contains("EMERGENCY STOP"), "/rigs/finger2/ is the rig's dashboard");
    }

    // reads are each rig's own
    let s2 = gw.get("/api/v1/rigs/finger2/status", None);
    assert_eq!((s2.status, s2.json()["rig"].clone()), (200, json!("finger2")), "{}", s2.text());
    let limits = gw.get("/api/v1/rigs/finger2/limits", None).json();
    assert_eq!(limits["rate_hz"], 200.0, "{limits}");
    assert!(limits["gains"].as_array().is_some_and(|g| !g.is_empty()), "{limits}");
    let who = gw.get("/api/v1/rigs/finger2/session", Some(OPERATOR)).json();
    assert_eq!((who["role"].clone(), who["can_write"].clone()), (json!("operator"), json!(true)), "{who}");
    let anon = gw.get("/api/v1/rigs/finger2/session", None).json();
    assert_eq!((anon["role"].clone(), anon["refusal"].clone()), (Value::Null, json!("auth.missing_token")), "{anon}");
    let unknown = gw.get("/api/v1/rigs/nope/status", None);
    assert_eq!((unknown.status, unknown.json()["code"].clone()), (504, json!("rig.unreachable")), "{}", unknown.text());
    let bad = gw.get("/api/v1/rigs/Bad%20Rig/status", None);
    assert_eq!(bad.json()["code"], "rig.invalid_id", "{}", bad.text());
    assert_eq!(gw.get("/api/v1/rigs/finger2/camera.jpg", None).json()["code"], "camera.none");

    // a write, proven end to end: only finger2 changes
    let (code, r) = post(&gw, "/api/v1/rigs/finger2/gains", json!({"schema": 1, "kp": -0.4}), Some(OPERATOR));
    assert_eq!((code, r["ok"].clone()), (200, json!(true)), "{r}");
    assert_eq!(gw.get("/api/v1/rigs/finger2/status", None).json()["gains"]["kp"], -0.4);
    assert_ne!(gw.get("/api/v1/rigs/finger1/status", None).json()["gains"]["kp"], -0.4, "finger1 is another rig");
    let (code, r) = post(&gw, "/api/v1/rigs/finger2/gains", json!({"schema": 1, "kp": -0.3}), Some("not-the-token"));
    assert_eq!((code, r["code"].clone()), (401, json!("auth.bad_token")), "{r}");
    let (code, r) = post(&gw, "/api/v1/rigs/finger2/gains", json!({"schema": 1, "kp": 5.0}), Some(OPERATOR));
    assert_eq!((code, r["code"].clone()), (400, json!("gain.kp_out_of_range")), "the rig's own refusal, with its status: {r}");
    assert_eq!(gw.get("/api/v1/rigs/finger2/status", None).json()["gains"]["kp"], -0.4, "refused writes changed nothing");

    // the lease's line, its turns' admin actions and bookings through the gateway (cmd/lease, cmd/book),
    // each caller proven to the rig as themselves
    let (code, r) = post(&gw, "/api/v1/rigs/finger1/gains", json!({"schema": 1, "kp": -0.45}), Some(OPERATOR));
    assert_eq!((code, r["ok"].clone()), (200, json!(true)), "{r}");
    let (code, r) = post(&gw, "/api/v1/rigs/finger1/gains", json!({"schema": 1, "kp": -0.35}), Some(OPERATOR2));
    assert_eq!((code, r["code"].clone()), (409, json!("lease.held")), "{r}");
    let (code, r) = post(&gw, "/api/v1/rigs/finger1/lease", json!({"schema": 1, "action": "queue"}), Some(OPERATOR2));
    assert_eq!((code, r["data"]["position"].clone()), (200, json!(1)), "{r}");
    let s1 = gw.get("/api/v1/rigs/finger1/status", None).json();
    assert_eq!((s1["lease"]["holder"].clone(), s1["queue"][0]["name"].clone()), (json!("ada"), json!("bob")), "{s1}");
    let (code, r) = post(&gw, "/api/v1/rigs/finger1/lease", json!({"schema": 1, "action": "extend", "seconds": 60}), Some(OPERATOR2));
    assert_eq!((code, r["code"].clone()), (403, json!("auth.forbidden")), "only an admin extends a turn: {r}");
    let (code, r) = post(&gw, "/api/v1/rigs/finger1/lease", json!({"schema": 1, "action": "release"}), Some(OPERATOR));
    assert_eq!(code, 200, "{r}");
    let s1 = gw.get("/api/v1/rigs/finger1/status", None).json();
    assert_eq!((s1["lease"]["holder"].clone(), s1["queue"].clone()), (json!("bob"), json!([])), "bob, next in line, holds finger1: {s1}");
    let (code, r) = post(&gw, "/api/v1/rigs/finger1/gains", json!({"schema": 1, "kp": -0.35}), Some(OPERATOR2));
    assert_eq!((code, r["ok"].clone()), (200, json!(true)), "{r}");
    let at = |from_now_s: u64| humantime::format_rfc3339_seconds(std::time::SystemTime::now() + Duration::from_secs(from_now_s)).to_string();
    let booking = json!({"schema": 1, "action": "add", "for": "ada", "from": at(3600), "to": at(7200)});
    let (code, r) = post(&gw, "/api/v1/rigs/finger1/book", booking.clone(), Some(OPERATOR));
    assert_eq!((code, r["code"].clone()), (403, json!("auth.forbidden")), "an operator may not book: {r}");
    let (code, r) = post(&gw, "/api/v1/rigs/finger1/book", booking, Some(ADMIN));
    assert_eq!(code, 200, "{r}");
    let b = gw.get("/api/v1/rigs/finger1/status", None).json()["bookings"].clone();
    assert_eq!((b[0]["for"].clone(), b[0]["active"].clone(), b.as_array().map(Vec::len)), (json!("ada"), json!(false), Some(1)), "{b}");
    let (code, r) = post(&gw, "/api/v1/rigs/finger1/book", json!({"schema": 1, "action": "cancel", "id": b[0]["id"].clone()}), Some(ADMIN));
    assert_eq!(code, 200, "{r}");
    assert_eq!(gw.get("/api/v1/rigs/finger1/status", None).json()["bookings"], json!([]));
    assert_eq!(gw.get("/api/v1/rigs/finger2/status", None).json()["queue"], json!([]), "finger2 is another rig");
    // finger1's audit log through the gateway: admins only, every command above with its caller and code
    let log = gw.get("/api/v1/rigs/finger1/audit?since_s=3600&limit=100", Some(ADMIN));
    assert_eq!(log.status, 200, "{}", log.text());
    let lines = log.json();
    let seen: Vec<(String, String, String)> = lines
        .as_array()
        .unwrap()
        .iter()
        .map(|l| {
            (l["caller"].as_str().unwrap_or("").to_string(), l["command"].as_str().unwrap_or("").to_string(), l["code"].as_str().unwrap_or("ok").to_string())
        })
        .collect();
    for want in
        [("bob", "gains", "lease.held"), ("bob", "lease", "ok"), ("bob", "lease", "auth.forbidden"), ("ada", "book", "auth.forbidden"), ("root", "book", "ok")]
    {
        assert!(seen.iter().any(|(c, cmd, code)| c.starts_with(want.0) && cmd == want.1 && code == want.2), "{want:?} not in the audit log: {seen:?}");
    }
    assert!(!log.text().contains(OPERATOR) && !log.text().contains(ADMIN), "a token in the audit log");
    let r = gw.get("/api/v1/rigs/finger1/audit", Some(OPERATOR));
    assert_eq!((r.status, r.json()["code"].clone()), (403, json!("auth.forbidden")), "{}", r.text());
    let r = gw.get("/api/v1/rigs/finger1/audit?limit=zero", Some(ADMIN));
    assert_eq!((r.status, r.json()["code"].clone()), (400, json!("audit.bad_query")), "{}", r.text());
    // the CLI over HTTP reaches a rig through the gateway as it reaches a rig server
    let cli = |args: &[&str], token: &str| {
        let out =
            Command::new(binary("fingerlab")).args(args).args(["--http", &format!("http://127.0.0.1:{gport}")]).env("FINGERLAB_TOKEN", token).output().unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (code, out, err) = cli(&["audit", "finger1", "--since", "1h", "--json"], ADMIN);
    assert_eq!(code, Some(0), "{err}");
    let printed: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("fingerlab audit --json: {e}: {out}"));
    assert!(printed.as_array().unwrap().iter().any(|l| l["command"] == "book" && l["caller"].as_str().is_some_and(|c| c.starts_with("root"))), "{out}");
    let (code, out, err) = cli(&["rigs"], OPERATOR);
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains("finger1") && out.contains("finger2"), "{out}");
    let (code, out, err) = cli(&["gains", "finger1", "--kp", "-0.3"], OPERATOR2);
    assert_eq!(code, Some(0), "{out}{err}");
    assert_eq!(gw.get("/api/v1/rigs/finger1/status", None).json()["gains"]["kp"], -0.3);

    // a run on finger2 driven through the gateway; its stream gap-free
    let mut ws = stream_at(gport, "/api/v1/rigs/finger2/stream?rate_hz=1000&frame_hz=20");
    let hello = next_json(&mut ws);
    assert_eq!((hello["type"].clone(), hello["every"].clone(), hello["status"]["rig"].clone()), (json!("hello"), json!(1), json!("finger2")), "{hello}");
    let (code, r) = post(&gw, "/api/v1/rigs/finger2/run", json!({"schema": 1, "action": "start", "label": "via-gateway", "duration_s": 2.0}), Some(OPERATOR));
    assert_eq!(code, 200, "{r}");
    let run = r["data"]["run"].as_u64().unwrap();
    let planned = r["data"]["planned_samples"].as_u64().unwrap();
    let run_id = r["data"]["run_id"].as_str().unwrap().to_string();
    let mut seqs: Vec<u64> = vec![];
    let mut stopped = false;
    let deadline = Instant::now() + Duration::from_secs(30);
    while !stopped && Instant::now() < deadline {
        let m = next_json(&mut ws);
        match m["type"].as_str() {
            Some("telemetry") => {
                assert_eq!(m["dropped"], 0, "{m}");
                for (s, r) in m["seq"].as_array().unwrap().iter().zip(m["run"].as_array().unwrap()) {
                    if r.as_u64() == Some(run) {
                        seqs.push(s.as_u64().unwrap());
                    }
                }
            }
            Some("event") => stopped |= m["event"]["kind"] == "run_stop",
            _ => {}
        }
    }
    assert!(stopped, "no run_stop event through the gateway");
    // the last frame may come after the event
    for _ in 0..3 {
        let m = next_json(&mut ws);
        if m["type"] == "telemetry" {
            for (s, r) in m["seq"].as_array().unwrap().iter().zip(m["run"].as_array().unwrap()) {
                if r.as_u64() == Some(run) {
                    seqs.push(s.as_u64().unwrap());
                }
            }
        }
    }
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "gaps in the run's samples through the gateway");
    assert_eq!(seqs.len() as u64, planned, "every sample of the run through the gateway");
    // the recording, through the gateway
    assert!(
        wait_for(Duration::from_secs(10), || gw.get(&format!("/api/v1/rigs/finger2/runs/{run_id}"), None).json()["samples"] == planned),
        "the manifest through the gateway"
    );
    let csv = gw.get(&format!("/api/v1/rigs/finger2/runs/{run_id}/samples.csv"), None);
    assert_eq!((csv.status, csv.text().lines().count() as u64), (200, planned + 1), "header and every sample");
    let scores = gw.get(&format!("/api/v1/rigs/finger2/runs/{run_id}/scores"), None).json();
    assert!(scores["measured"]["rmse_rad"].as_f64().is_some_and(f64::is_finite), "{scores}");
    assert_eq!(gw.get(&format!("/api/v1/rigs/finger2/runs/{run_id}/files/events.jsonl"), None).json()["code"], "runs.file_not_served");

    // a peer that answers in a rig's place is not taken: it can invent a rig, never prove its replies
    let rogue = zenoh::open({
        let mut c = zenoh::Config::default();
        c.insert_json5("mode", "\"client\"").unwrap();
        c.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{rport}\"]")).unwrap();
        c.insert_json5("scouting/multicast/enabled", "false").unwrap();
        c
    })
    .wait()
    .unwrap();
    let _alive = rogue.liveliness().declare_token("fingerlab/ghost/alive").wait().unwrap();
    let _q = rogue
        .declare_queryable("fingerlab/ghost/**")
        .callback(|q| {
            let _ = q.reply(q.key_expr().clone(), r#"{"schema":1,"ok":true,"data":{"kp":-0.1}}"#).wait();
        })
        .wait()
        .unwrap();
    assert!(wait_for(Duration::from_secs(10), || rigs_listed(&gw).contains(&"ghost".to_string())));
    let (code, r) = post(&gw, "/api/v1/rigs/ghost/gains", json!({"schema": 1, "kp": -0.1}), Some(OPERATOR));
    assert_eq!((code, r["code"].clone()), (502, json!("rig.unproven_reply")), "{r}");
    // ...and beside a real rig, the real rig's proven reply is the one taken
    let asked = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let counter = asked.clone();
    let _q2 = rogue
        .declare_queryable("fingerlab/finger2/cmd/**")
        .callback(move |q| {
            counter.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            let _ = q.reply(q.key_expr().clone(), r#"{"schema":1,"ok":false,"code":"lease.held","message":"forged"}"#).wait();
        })
        .wait()
        .unwrap();
    // sent until the rogue is among those asked (its queryable known to the
    // gateway's session); every reply taken is the rig's
    let rogue_asked = wait_for(Duration::from_secs(10), || {
        let (code, r) = post(&gw, "/api/v1/rigs/finger2/gains", json!({"schema": 1, "kp": -0.5}), Some(OPERATOR));
        assert_eq!((code, r["ok"].clone()), (200, json!(true)), "the forged refusal was taken: {r}");
        asked.load(std::sync::atomic::Ordering::SeqCst) > 0
    });
    assert!(rogue_asked, "the rogue queryable was never asked");
    drop(rogue);

    // a rig that stops leaves the list
    finger1.signal("TERM");
    assert!(finger1.wait_exit(Duration::from_secs(20)).is_some());
    assert!(wait_for(Duration::from_secs(15), || rigs_listed(&gw) == ["finger2"]), "after finger1 stopped: {:?}", rigs_listed(&gw));
    drop(finger2);
}

/// A single-rig server answers its rig-scoped routes as its own, and refuses another rig's.
#[test]
fn a_rig_server_s_routes_under_its_rig_id() {
    let server = ServerProc::start(100.0, "");
    let http = Http::new(&server.http_url());
    let own = http.get("/api/v1/rigs/twin/status", None);
    assert_eq!((own.status, own.json()["rig"].clone()), (200, json!("twin")), "{}", own.text());
    let list = http.get("/api/v1/rigs", None).json();
    assert_eq!(list[0]["rig"], "twin", "{list}");
    assert_eq!(list[0]["status"]["rig"], "twin", "{list}");
    let other = http.get("/api/v1/rigs/finger9/status", None);
    assert_eq!((other.status, other.json()["code"].clone()), (404, json!("rig.unknown")), "{}", other.text());
    let r = http.post_with("/api/v1/rigs/twin/gains", br#"{"schema":1,"kp":-0.45}"#, &[("content-type", "application/json")]);
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(http.status()["gains"]["kp"], -0.45);
    // routes with their own parameters too (the rig's id is not taken for one of them)
    let r = http.post_with("/api/v1/rigs/twin/run", br#"{"schema":1,"action":"start","duration_s":0.3}"#, &[("content-type", "application/json")]);
    assert_eq!(r.status, 200, "{}", r.text());
    let id = r.json()["data"]["run_id"].as_str().unwrap().to_string();
    // the run an accepted start names is readable at once, as running (issue 24)
    let at_once = http.get(&format!("/api/v1/runs/{id}"), None);
    assert_eq!((at_once.status, at_once.json()["status"].clone()), (200, json!("running")), "{}", at_once.text());
    let mut last = Value::Null;
    let ended = wait_for(Duration::from_secs(10), || {
        let m = http.get(&format!("/api/v1/runs/{id}"), None);
        last = m.json();
        m.status == 200 && last["status"].is_string() && last["status"] != "running"
    });
    assert!(ended, "run {id} did not end: {last}");
    for path in [format!("runs/{id}"), format!("runs/{id}/samples.csv"), format!("runs/{id}/scores"), "presets/staircase".into()] {
        let (plain, scoped) = (http.get(&format!("/api/v1/{path}"), None), http.get(&format!("/api/v1/rigs/twin/{path}"), None));
        assert_eq!((scoped.status, scoped.text()), (200, plain.text()), "/api/v1/rigs/twin/{path}");
    }
    // and the WebSocket stream (its upgrade survives the forwarding)
    let mut ws = stream_at(server.http_port, "/api/v1/rigs/twin/stream?rate_hz=10");
    let hello = next_json(&mut ws);
    assert_eq!((hello["type"].clone(), hello["status"]["rig"].clone()), (json!("hello"), json!("twin")), "{hello}");
    // the zenoh `limits` and `session` queries beside `status`
    let s = fingerlab_tests::session(&server.endpoint());
    let limits = fingerlab_tests::query(&s, "fingerlab/twin/limits", None, None);
    assert_eq!(limits["data"]["rate_hz"], 100.0, "{limits}");
    let who = fingerlab_tests::query(&s, "fingerlab/twin/session", None, Some(r#"{"client":"ada","host":"lab-pc"}"#));
    assert_eq!(who["data"]["client"], "ada", "{who}");
}
