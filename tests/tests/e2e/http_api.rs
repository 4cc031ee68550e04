//! The HTTP interface of the real server (docs/ARCHITECTURE.md, HTTP interface and
//! Security): every route, the hostile corpus over HTTP with the same codes
//! and sentences as over zenoh, tokens and roles (docs/QUALITY.md R5), the stream,
//! /metrics, and the OpenAPI document against the routes.

use std::collections::BTreeSet;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use fingerlab_tests::corpus::hostile;
use fingerlab_tests::http::{Http, next_json, stream, stream_small_buffers};
use fingerlab_tests::{ServerProc, binary, query, session, settable, wait_for};
use serde_json::Value;

/// Every route of the router: method, OpenAPI path, and what a bare
/// request to it answers on a server without tokens nor camera (a GET to
/// the path with `x` for an id and `staircase` for a name, a POST of `{}`):
/// its status and code (`None`: a reply without a code).
const ROUTES: [(&str, &str, u16, Option<&str>); 28] = [
    ("post", "/api/v1/reference", 400, Some("trajectory.syntax")),
    ("post", "/api/v1/gains", 400, Some("schema.missing")),
    ("post", "/api/v1/method", 400, Some("schema.missing")),
    ("post", "/api/v1/run", 400, Some("schema.missing")),
    ("post", "/api/v1/estop", 200, None),
    ("post", "/api/v1/lease", 400, Some("schema.missing")),
    ("post", "/api/v1/fault", 400, Some("schema.missing")),
    ("post", "/api/v1/calibrate", 404, Some("calibrate.no_camera")),
    ("post", "/api/v1/book", 403, Some("auth.forbidden")),
    ("get", "/api/v1/status", 200, None),
    ("get", "/api/v1/rigs", 200, None),
    ("get", "/api/v1/session", 200, None),
    ("get", "/api/v1/limits", 200, None),
    ("get", "/api/v1/presets", 200, None),
    ("get", "/api/v1/presets/{name}", 200, None),
    ("get", "/api/v1/runs", 200, None),
    ("get", "/api/v1/runs/{id}", 404, Some("runs.not_found")),
    ("get", "/api/v1/runs/{id}/samples.csv", 404, Some("runs.not_found")),
    ("get", "/api/v1/runs/{id}/scores", 404, Some("runs.not_found")),
    ("get", "/api/v1/runs/{id}/files/{name}", 404, Some("runs.not_found")),
    ("get", "/api/v1/snapshots", 200, None),
    ("get", "/api/v1/snapshots/{id}", 404, Some("runs.not_found")),
    ("get", "/api/v1/snapshots/{id}/files/{name}", 404, Some("runs.not_found")),
    ("get", "/api/v1/audit", 200, None),
    ("get", "/api/v1/stream", 400, Some("stream.not_websocket")),
    ("get", "/api/v1/camera.jpg", 404, Some("camera.none")),
    ("get", "/metrics", 200, None),
    ("get", "/api/v1/openapi.json", 200, None),
];
fn hash(token: &str) -> String {
    let out = std::process::Command::new(binary("fingerlab-server")).args(["hash-token", token]).output().unwrap();
    String::from_utf8(out.stdout).unwrap().trim().to_string()
}

fn tokens() -> String {
    [("ada", "operator", "ada-token"), ("bob", "operator", "bob-token"), ("vic", "viewer", "vic-token"), ("root", "admin", "root-token")]
        .iter()
        .map(|(n, r, t)| format!("[[tokens]]\nname = \"{n}\"\nrole = \"{r}\"\nsha256 = \"{}\"\n", hash(t)))
        .collect()
}

fn http(server: &ServerProc) -> Http {
    Http::new(&server.http_url())
}

#[test]
fn every_hostile_input_over_http_is_refused_like_over_zenoh_and_changes_nothing() {
    let server = ServerProc::start(20.0, "");
    let h = http(&server);
    let z = session(&server.endpoint());
    let before = settable(&h.status());
    let corpus = hostile();
    assert!(corpus.len() >= 50);
    for (name, payload, code) in &corpus {
        let r = h.cmd(name, payload, None);
        let what = format!("POST /api/v1/{name} {:?}", String::from_utf8_lossy(&payload[..payload.len().min(60)]));
        let body = r.json();
        assert_eq!(body["ok"], false, "{what} was accepted");
        assert_eq!(body["code"], *code, "{what}: {body}");
        let want = if code.ends_with(".too_large") {
            413
        } else if *code == "run.not_active" {
            409
        } else {
            400
        };
        assert_eq!(r.status, want, "{what}: {body}");
        assert_eq!(h.status().pipe(|s| settable(&s)), before, "{what} changed the state");
        // the same code, sentence and field as the zenoh reply
        let zr = query(&z, &format!("fingerlab/twin/cmd/{name}"), Some(payload), None);
        for k in ["code", "message", "field"] {
            assert_eq!(body[k], zr[k], "{what}: {k} over HTTP {body} vs zenoh {zr}");
        }
    }
    // a good command still works
    let r = h.cmd("gains", br#"{"schema":1,"kp":-0.5}"#, None);
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(h.status()["gains"]["kp"], -0.5);
}

trait Pipe: Sized {
    fn pipe<T>(self, f: impl FnOnce(Self) -> T) -> T {
        f(self)
    }
}
impl Pipe for Value {}

#[test]
fn every_route_answers() {
    let server = ServerProc::start(100.0, "");
    let h = http(&server);
    // reads
    let st = h.status();
    assert_eq!(st["rig"], "twin");
    assert!(st["version"].is_string() && st["uptime_s"].is_number());
    let s = h.get("/api/v1/session", None).json();
    assert_eq!((s["role"].as_str(), s["can_write"].as_bool(), s["tokens_required"].as_bool()), (Some("operator"), Some(true), Some(false)));
    let l = h.get("/api/v1/limits", None).json();
    assert_eq!(l["gains"].as_array().unwrap().len(), 5);
    assert!(l["methods"].as_array().unwrap().iter().any(|m| m == "proposed"));
    assert!(l["reference_limit_rad"].as_f64().unwrap() > 1.5);
    assert_eq!(h.get("/api/v1/presets", None).json(), serde_json::json!(["staircase", "sine", "ramp"]));
    let preset = h.get("/api/v1/presets/staircase", None);
    assert_eq!(preset.status, 200);
    assert_eq!(preset.json()["points"].as_array().unwrap().len(), 7);
    let r = h.get("/api/v1/presets/zigzag", None);
    assert_eq!((r.status, r.json()["code"].as_str()), (404, Some("preset.unknown")));

    // writes: a reference as CSV, as JSON (the preset as served), refused as something else
    let r = h.cmd("reference", b"t_s,angle_rad\n0,0.2\n1,0.4\n2,0.4\n", None);
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["data"]["points"], 3);
    assert_eq!(h.status()["reference"]["points"], 3);
    let r = h.cmd("reference", &preset.body, None);
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(h.status()["reference"]["points"], 7);
    let r = h.post_with("/api/v1/reference", b"t_s,angle_rad\n0,0.2\n", &[("content-type", "multipart/form-data")]);
    assert_eq!((r.status, r.json()["code"].as_str()), (415, Some("http.unsupported_media_type")));
    assert_eq!(h.cmd("gains", br#"{"schema":1,"kp":-0.55}"#, None).status, 200);
    assert_eq!(h.cmd("method", br#"{"schema":1,"method":"c-rcf"}"#, None).status, 200);
    assert_eq!(h.status()["method"], "c-rcf");
    assert_eq!(h.cmd("lease", br#"{"schema":1,"action":"acquire"}"#, None).status, 200);
    // no token, no client name: named after the interface, with the peer's address
    assert_eq!(h.status()["lease"]["description"], "http-client via http from 127.0.0.1 (no token)");

    // the stream: hello, then decimated telemetry (100 Hz loop, 10 samples/s asked), state and events
    let mut ws = stream(server.http_port, "rate_hz=10&frame_hz=5");
    let hello = next_json(&mut ws);
    assert_eq!((hello["type"].as_str(), hello["every"].as_u64(), hello["rate_hz"].as_f64()), (Some("hello"), Some(10), Some(10.0)));
    assert_eq!(hello["status"]["rig"], "twin");

    let r = h.cmd("run", br#"{"schema":1,"action":"start","label":"http-1","duration_s":1.0}"#, None);
    assert_eq!(r.status, 200, "{}", r.text());
    let run_id = r.json()["data"]["run_id"].as_str().unwrap().to_string();
    assert_eq!(h.cmd("run", br#"{"schema":1,"action":"start"}"#, None).json()["code"], "run.already_active");
    let (mut seqs, mut kinds, mut references) = (vec![], BTreeSet::new(), 0);
    let mut states = 0;
    while seqs.len() < 12 || !kinds.contains("run_stop") {
        let m = next_json(&mut ws);
        match m["type"].as_str().unwrap() {
            "telemetry" => {
                let n = m["seq"].as_array().unwrap().len();
                for k in ["t_s", "run", "reference_rad", "angle_rad", "error_rad", "true_angle_rad", "command_kpa", "pressure_kpa"] {
                    assert_eq!(m[k].as_array().unwrap().len(), n, "column {k}");
                }
                references += m["reference_rad"].as_array().unwrap().iter().filter(|v| v.is_number()).count();
                seqs.extend(m["seq"].as_array().unwrap().iter().map(|s| s.as_u64().unwrap()));
            }
            "event" => {
                kinds.insert(m["event"]["kind"].as_str().unwrap().to_string());
            }
            "state" => states += 1,
            other => panic!("unexpected message {other}"),
        }
    }
    assert!(seqs.windows(2).all(|w| w[1] - w[0] == 10), "decimated to every 10th step: {seqs:?}");
    assert!(references > 0, "the reference is in the stream during a run");
    assert!(states > 0 && kinds.contains("run_start"), "{kinds:?}");
    drop(ws);

    // runs: list, manifest, CSV, scores, the recording's files
    assert!(wait_for(Duration::from_secs(5), || h.status()["run"]["active"] == false));
    let runs = h.get("/api/v1/runs", None).json();
    assert!(runs.as_array().unwrap().iter().any(|m| m["run_id"] == run_id.as_str() && m["label"] == "http-1"));
    // the recorder closes the run's manifest after the loop has stopped it: wait for that, not a guess
    let manifest = || h.get(&format!("/api/v1/runs/{run_id}"), None).json();
    assert!(wait_for(Duration::from_secs(5), || manifest()["status"] == "completed"), "{}", manifest());
    let m = manifest();
    assert_eq!((m["status"].as_str(), m["samples"].as_u64()), (Some("completed"), Some(100)));
    let csv = h.get(&format!("/api/v1/runs/{run_id}/samples.csv"), None);
    assert_eq!((csv.status, csv.content_type.as_str()), (200, "text/csv"));
    assert!(csv.header("content-disposition").unwrap().contains(&format!("{run_id}.csv")));
    assert_eq!(csv.text().lines().count(), 101);
    let sc = h.get(&format!("/api/v1/runs/{run_id}/scores"), None).json();
    assert_eq!(sc["measured"]["samples"], 100);
    assert!(sc["truth"]["rmse_rad"].is_number());
    for (file, ct) in [("manifest.json", "application/json"), ("samples.csv", "text/csv"), ("events.jsonl", "application/jsonl")] {
        let r = h.get(&format!("/api/v1/runs/{run_id}/files/{file}"), None);
        assert_eq!((r.status, r.content_type.as_str()), (200, ct), "{file}");
        assert!(!r.body.is_empty());
    }
    for (path, status, code) in [
        (format!("/api/v1/runs/{run_id}/files/secret.key"), 404, "runs.not_found"),
        ("/api/v1/runs/no-such-run".into(), 404, "runs.not_found"),
        ("/api/v1/runs/no-such-run/samples.csv".into(), 404, "runs.not_found"),
        ("/api/v1/runs/no-such-run/scores".into(), 404, "runs.not_found"),
        ("/api/v1/runs/a.b/files/samples.csv".into(), 400, "runs.bad_id"),
        ("/api/v1/camera.jpg".into(), 404, "camera.none"),
        ("/api/v1/nothing-here".into(), 404, "http.not_found"),
        ("/api/v1/stream".into(), 400, "stream.not_websocket"),
        ("/api/v1/stream?rate_hz=fast".into(), 400, "stream.bad_rate"),
        ("/api/v1/stream?frame_hz=0".into(), 400, "stream.bad_frame"),
    ] {
        let r = h.get(&path, None);
        assert_eq!((r.status, r.json()["code"].as_str()), (status, Some(code)), "{path}");
    }

    // estop, stop, fault
    assert_eq!(h.cmd("run", br#"{"schema":1,"action":"start","duration_s":60}"#, None).status, 200);
    assert_eq!(h.cmd("run", br#"{"schema":1,"action":"stop"}"#, None).status, 200);
    assert!(wait_for(Duration::from_secs(5), || h.status()["run"]["active"] == false));
    assert_eq!(h.post_with("/api/v1/estop", b"", &[]).status, 200, "an estop needs no body and no content type");
    assert!(wait_for(Duration::from_secs(5), || h.status()["safety"]["code"] == "safety.estop"));
    assert_eq!(h.cmd("fault", br#"{"schema":1,"fault":"resume_backend"}"#, None).status, 200);

    // /metrics
    let m = h.get("/metrics", None);
    assert_eq!(m.status, 200);
    assert!(m.content_type.starts_with("text/plain"));
    let text = m.text();
    for name in [
        "fingerlab_loop_lateness_seconds_bucket{le=\"+Inf\"}",
        "fingerlab_loop_lateness_seconds_count",
        "fingerlab_loop_deadline_misses_total",
        "fingerlab_recorder_dropped_total",
        "fingerlab_telemetry_dropped_total",
        "fingerlab_safety_trips_total 1",
        "fingerlab_http_stream_clients",
        "fingerlab_http_stream_dropped_samples_total",
    ] {
        assert!(text.contains(name), "{name} missing from /metrics:\n{text}");
    }
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let (_, value) = line.rsplit_once(' ').unwrap();
        assert!(value.parse::<f64>().is_ok(), "not a sample line: {line}");
    }
    // the dashboard (or the page saying how to build it)
    let root = h.get("/", None);
    assert!(root.content_type.starts_with("text/html"), "{}", root.content_type);
}

#[test]
fn openapi_is_openapi_3_and_lists_every_route() {
    let server = ServerProc::start(20.0, "");
    let h = http(&server);
    let r = h.get("/api/v1/openapi.json", None);
    assert_eq!(r.status, 200);
    let doc = r.json();
    assert!(doc["openapi"].as_str().unwrap().starts_with("3."), "{}", doc["openapi"]);
    assert!(doc["info"]["title"].is_string() && doc["info"]["version"].is_string());
    assert_eq!(doc["components"]["securitySchemes"]["bearer"]["scheme"], "bearer");
    let mut listed = BTreeSet::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            assert!(op["responses"].as_object().is_some_and(|r| !r.is_empty()), "{method} {path} has no responses");
            listed.insert((method.clone(), path.clone()));
        }
    }
    let routes: BTreeSet<(String, String)> = ROUTES.iter().map(|(m, p, _, _)| (m.to_string(), p.to_string())).collect();
    assert_eq!(listed, routes, "the document and the router's routes differ");
    // every $ref resolves
    let text = r.text();
    for piece in text.split("\"$ref\": \"#/components/schemas/").skip(1) {
        let name = piece.split('"').next().unwrap();
        assert!(doc["components"]["schemas"][name].is_object(), "dangling $ref {name}");
    }
    // and every documented path is served: each answers what its route does
    // (a route missing from the router answers http.not_found or
    // http.method_not_allowed instead)
    for (method, path, status, code) in ROUTES {
        let concrete = path.replace("{name}", "staircase").replace("{id}", "x");
        let r = if method == "get" { h.get(&concrete, None) } else { h.cmd(path.trim_start_matches("/api/v1/"), b"{}", None) };
        let got = serde_json::from_slice::<Value>(&r.body).ok().and_then(|v| v["code"].as_str().map(str::to_string));
        assert_eq!((r.status, got.as_deref()), (status, code), "{method} {path}: {}", r.text());
    }
    // a read asked with POST, a command with GET: the JSON 405, not a bodiless one
    let r = h.cmd("status", b"{}", None);
    let got = serde_json::from_slice::<Value>(&r.body).ok().and_then(|v| v["code"].as_str().map(str::to_string));
    assert_eq!((r.status, got.as_deref()), (405, Some("http.method_not_allowed")), "{}", r.text());
    let r = h.get("/api/v1/gains", None);
    assert_eq!((r.status, r.json()["code"].clone()), (405, serde_json::json!("http.method_not_allowed")), "{}", r.text());
}

#[test]
fn every_write_over_http_needs_an_operator_token_and_no_token_is_logged() {
    let server = ServerProc::start(20.0, &tokens());
    let h = http(&server);
    let before = settable(&h.status());
    let writes: [(&str, &[u8]); 7] = [
        ("reference", b"t_s,angle_rad\n0,0.3\n"),
        ("gains", br#"{"schema":1,"kp":-0.5}"#),
        ("method", br#"{"schema":1,"method":"rcf"}"#),
        ("run", br#"{"schema":1,"action":"start"}"#),
        ("estop", b""),
        ("lease", br#"{"schema":1,"action":"acquire"}"#),
        ("fault", br#"{"schema":1,"fault":"resume_backend"}"#),
    ];
    for (name, payload) in writes {
        for (auth, status, code) in [
            (None, 401, "auth.missing_token"),
            (Some("Bearer wrong-token"), 401, "auth.bad_token"),
            (Some("Basic YWRhLXRva2Vu"), 401, "auth.bad_token"),
            (Some("Bearer vic-token"), 403, "auth.forbidden"),
        ] {
            let mut headers = vec![("content-type", fingerlab_tests::http::content_type_for(name, payload))];
            if let Some(a) = auth {
                headers.push(("authorization", a));
            }
            let r = h.post_with(&format!("/api/v1/{name}"), payload, &headers);
            assert_eq!((r.status, r.json()["code"].as_str()), (status, Some(code)), "{name} with {auth:?}");
            if status == 401 {
                assert_eq!(r.header("www-authenticate"), Some("Bearer"));
            }
            assert_eq!(settable(&h.status()), before, "{name} with {auth:?} changed the state");
        }
    }
    // who am I
    let who = |t: Option<&str>| h.get("/api/v1/session", t).json();
    assert_eq!((who(None)["role"].clone(), who(None)["tokens_required"].clone()), (Value::Null, Value::Bool(true)));
    assert_eq!(who(Some("vic-token"))["role"], "viewer");
    assert_eq!(who(Some("vic-token"))["can_write"], false);
    assert_eq!(who(Some("ada-token"))["client"], "ada");
    assert_eq!(who(Some("wrong"))["refusal"], "auth.bad_token");
    // reads stay open to a viewer, and the stream too
    assert_eq!(h.get("/api/v1/runs", Some("vic-token")).status, 200);
    let mut ws = stream(server.http_port, "");
    assert_eq!(next_json(&mut ws)["type"], "hello");
    // an operator writes and holds the lease, visible to all; another is refused, an admin takes over
    assert_eq!(h.cmd("gains", br#"{"schema":1,"kp":-0.5}"#, Some("ada-token")).status, 200);
    assert_eq!(h.status()["lease"]["holder"], "ada");
    let r = h.cmd("method", br#"{"schema":1,"method":"rcf"}"#, Some("bob-token"));
    assert_eq!((r.status, r.json()["code"].as_str()), (409, Some("lease.held")));
    let r = h.cmd("lease", br#"{"schema":1,"action":"take"}"#, Some("bob-token"));
    assert_eq!((r.status, r.json()["code"].as_str()), (403, Some("auth.forbidden")));
    assert_eq!(h.cmd("estop", b"", Some("bob-token")).status, 200, "an estop is always honoured");
    assert_eq!(h.cmd("lease", br#"{"schema":1,"action":"take"}"#, Some("root-token")).status, 200);
    assert_eq!(h.status()["lease"]["holder"], "root");
    assert_eq!(h.cmd("gains", br#"{"schema":1,"kp":-0.6}"#, Some("ada-token")).status, 409);
    // R5: no token text in anything the server printed
    drop(ws);
    let mut printed = server.banner.join("\n") + &server.log();
    while let Ok(line) = server.stdout.try_recv() {
        printed.push_str(&line);
    }
    for t in ["ada-token", "bob-token", "vic-token", "root-token", "wrong-token", "YWRhLXRva2Vu"] {
        assert!(!printed.contains(t), "token {t} appears in the server's output");
    }
}

#[test]
fn pages_of_other_sites_cannot_write_and_cors_is_closed_by_default() {
    let server = ServerProc::start(20.0, "");
    let h = http(&server);
    let before = settable(&h.status());
    let gains = br#"{"schema":1,"kp":-0.5}"#;
    let r = h.post_with("/api/v1/gains", gains, &[("content-type", "application/json"), ("origin", "https://evil.example")]);
    assert_eq!((r.status, r.json()["code"].as_str()), (403, Some("http.cross_origin")));
    assert_eq!(settable(&h.status()), before);
    let r = h.get_with("/api/v1/status", &[("origin", "https://evil.example")]);
    assert_eq!(r.header("access-control-allow-origin"), None, "no CORS without configured origins");
    // nor may its page open the stream (WebSockets are not covered by CORS)
    let r = h.get_with("/api/v1/stream", &[("origin", "https://evil.example")]);
    assert_eq!((r.status, r.json()["code"].as_str()), (403, Some("http.cross_origin")));
    // the server's own page may write
    let own = server.http_url();
    let r = h.post_with("/api/v1/gains", gains, &[("content-type", "application/json"), ("origin", &own)]);
    assert_eq!(r.status, 200, "{}", r.text());
    // a configured origin gets CORS headers and may write
    let tmp = tempfile::tempdir().unwrap();
    let other = ServerProc::start_with_http(
        &tmp.path().join("data"),
        tmp.path(),
        20.0,
        "",
        fingerlab_tests::free_port(),
        "cors_origins = [\"https://lab.example.org\"]\n",
    );
    let h2 = http(&other);
    let r = h2.get_with("/api/v1/status", &[("origin", "https://lab.example.org")]);
    assert_eq!(r.header("access-control-allow-origin"), Some("https://lab.example.org"));
    let r = h2.post_with("/api/v1/gains", gains, &[("content-type", "application/json"), ("origin", "https://lab.example.org")]);
    assert_eq!(r.status, 200, "{}", r.text());
}

#[test]
fn without_tokens_http_binds_loopback_only() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("c.toml");
    std::fs::write(&cfg, format!("data_dir = {:?}\n[http]\nlisten = \"0.0.0.0:0\"\n", tmp.path().join("d").display().to_string())).unwrap();
    let out = std::process::Command::new(binary("fingerlab-server")).arg("--config").arg(&cfg).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("loopback") && err.contains("http.listen"), "{err}");
}

/// A counter's value in `/metrics` text.
fn metric(text: &str, name: &str) -> Option<u64> {
    text.lines().find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.parse().ok())
}

#[test]
fn a_stream_client_that_stops_reading_loses_its_own_samples_and_holds_up_nobody() {
    // 1 024 samples of queue per client (8 192 by default): 2 s at 500 Hz, far
    // more than a reading client falls behind on a busy machine, far less than a stalled one
    let tmp = tempfile::tempdir().unwrap();
    let server = ServerProc::start_with_http(&tmp.path().join("data"), tmp.path(), 500.0, "", fingerlab_tests::free_port(), "stream_queue = 1024\n");
    let h = http(&server);
    // one client never reads: once its connection's (small) buffers are full,
    // the server's send to it waits and its queue overflows
    let mut stalled = stream_small_buffers(server.http_port, "rate_hz=500&frame_hz=50");
    assert_eq!(next_json(&mut stalled)["type"], "hello");
    // another takes every sample, reading all along
    let mut ws = stream(server.http_port, "rate_hz=500&frame_hz=50");
    assert_eq!(next_json(&mut ws)["type"], "hello");
    let stop = Arc::new(AtomicBool::new(false));
    let newest = Arc::new(AtomicU64::new(0));
    let reader = {
        let (stop, newest) = (stop.clone(), newest.clone());
        std::thread::spawn(move || {
            let (mut seqs, mut dropped) = (Vec::<u64>::new(), 0u64);
            while !stop.load(Ordering::Relaxed) {
                let m = next_json(&mut ws);
                if m["type"] == "telemetry" {
                    dropped += m["dropped"].as_u64().unwrap();
                    seqs.extend(m["seq"].as_array().unwrap().iter().map(|s| s.as_u64().unwrap()));
                    newest.store(seqs.last().copied().unwrap_or(0), Ordering::Relaxed);
                }
            }
            (seqs, dropped)
        })
    };
    let dropped = || metric(&h.get("/metrics", None).text(), "fingerlab_http_stream_dropped_samples_total").expect("the drop counter in /metrics");
    // traffic for every client, more than the kernel's buffers for the stalled
    // connection hold (they grow to a few megabytes): a refused command is an event
    // to every client, and a refusal names the unknown field it found, here 60 kB long
    let long_field = format!(r#"{{"schema":1,"{}":1}}"#, "x".repeat(60_000));
    for _ in 0..100 {
        let body = h.cmd("gains", long_field.as_bytes(), None).json();
        assert_eq!(body["code"], "gains.unknown_field");
        assert!(body["message"].as_str().unwrap().len() > 60_000, "the refusal (and its event) quotes the field");
    }
    // the server's send to the stalled client now waits; its queue overflows
    // once 1 024 more steps have come (a lag is counted when the client's turn
    // comes again, and the server gives up on a send after 10 s)
    let steps = h.status()["timing"]["steps"].as_u64().unwrap();
    assert!(wait_for(Duration::from_secs(30), || h.status()["timing"]["steps"].as_u64().unwrap() > steps + 1500));
    assert_eq!(dropped(), 0, "nothing is counted while the client's send waits");
    // reading at last, the stalled client is told what it lost, and so is /metrics
    let (mut told, deadline) = (0, std::time::Instant::now() + Duration::from_secs(30));
    while told == 0 {
        assert!(std::time::Instant::now() < deadline, "the stalled client was never told of a drop");
        told += next_json(&mut stalled)["dropped"].as_u64().unwrap_or(0);
    }
    assert!(wait_for(Duration::from_secs(5), || dropped() > 0), "the drop is not in /metrics");
    assert!(dropped() >= told);
    // meanwhile the reading client went on, and goes on past the drop
    assert!(
        wait_for(Duration::from_secs(60), || newest.load(Ordering::Relaxed) > steps + 2000),
        "the reading client stopped at step {}",
        newest.load(Ordering::Relaxed)
    );
    let metrics = h.get("/metrics", None).text();
    assert!(metrics.contains("fingerlab_http_stream_clients 2"), "both clients are still connected: {metrics}");
    stop.store(true, Ordering::Relaxed);
    let (seqs, reader_dropped) = reader.join().unwrap();
    println!("the stalled client lost {} samples; the reading one got {} in order, lost {reader_dropped}", dropped(), seqs.len());
    assert_eq!(reader_dropped, 0, "the reading client lost samples");
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "every loop step, in order");
    assert!(seqs.first().is_some_and(|f| *f < steps) && seqs.last().is_some_and(|l| *l > steps + 2000));
    let t = h.status()["timing"].clone();
    assert_eq!((t["telemetry_dropped"].as_u64(), t["recorder_dropped"].as_u64()), (Some(0), Some(0)), "the loop's own queues lost nothing: {t}");
    println!("the stalled client's next frames report {told} samples dropped");
}
