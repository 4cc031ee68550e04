//! The command proof on a link without zenoh access control (issue 13, "What
//! was found"): a rogue peer that declares a queryable on the rig's commands
//! learns no token from what it receives, is not taken for the rig by the
//! CLI, and cannot replay a command it captured.

use std::process::Command;
use std::sync::{Arc, Mutex};

use fingerlab_tests::{ServerProc, binary, session, status};
use zenoh::Wait;

fn hash(token: &str) -> String {
    let out = Command::new(binary("fingerlab-server")).args(["hash-token", token]).output().unwrap();
    String::from_utf8(out.stdout).unwrap().trim().to_string()
}

/// What a rogue peer saw: (key expression, payload, attachment).
type Seen = Arc<Mutex<Vec<(String, Vec<u8>, Vec<u8>)>>>;

/// A peer that answers every query under `keys` with invented gains, and
/// records what it was sent.
fn rogue(s: &zenoh::Session, keys: &str) -> (Seen, zenoh::query::Queryable<()>) {
    let seen: Seen = Default::default();
    let sink = seen.clone();
    let q = s
        .declare_queryable(keys.to_string())
        .callback(move |q| {
            let payload = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
            let att = q.attachment().map(|a| a.to_bytes().into_owned()).unwrap_or_default();
            sink.lock().unwrap().push((q.key_expr().as_str().to_string(), payload, att));
            let fake = serde_json::json!({"schema": 1, "ok": true, "data": {
                "schema": 1, "rig": "twin", "backend": "twin",
                "gains": {"k": 1.25, "lambda": 4.1, "kp": -0.1, "kd": 0.0001, "k_s": 0.75}, "k": 1.25, "lambda": 4.1, "kp": -0.1, "kd": 0.0001, "k_s": 0.75}});
            // a rogue may even copy the shape of a reply proof
            let _ = q.reply(q.key_expr().clone(), fake.to_string()).attachment(r#"{"v":1,"nonce":"00","mac":"00"}"#).wait();
        })
        .wait()
        .unwrap();
    (seen, q)
}

/// Every reply to a query (all queryables, none merged).
fn replies(s: &zenoh::Session, key: &str, payload: &[u8], attachment: &str) -> Vec<serde_json::Value> {
    use zenoh::query::{ConsolidationMode, QueryTarget};
    let r = s
        .get(key)
        .payload(payload.to_vec())
        .attachment(attachment.as_bytes().to_vec())
        .target(QueryTarget::All)
        .consolidation(ConsolidationMode::None)
        .timeout(std::time::Duration::from_secs(5))
        .wait()
        .unwrap();
    let mut out = vec![];
    while let Ok(reply) = r.recv() {
        if let Ok(sample) = reply.into_result() {
            out.push(serde_json::from_slice(&sample.payload().to_bytes()).unwrap_or_default());
        }
    }
    out
}

/// The rig's own refusal among the replies (the rogue's replies are all `ok`).
fn rig_code(all: &[serde_json::Value]) -> Option<String> {
    all.iter().find_map(|v| v["code"].as_str().map(str::to_string))
}

#[test]
fn a_rogue_peer_learns_no_token_is_not_taken_for_the_rig_and_cannot_replay() {
    let tokens = format!("[[tokens]]\nname = \"ada\"\nrole = \"operator\"\nsha256 = \"{}\"\n", hash("op-s3cret"));
    let server = ServerProc::start(20.0, &tokens);
    let evil = session(&server.endpoint());
    let (seen, _q) = rogue(&evil, "fingerlab/twin/cmd/**");

    // the operator's CLI changes a gain: it prints the rig's answer, not the rogue's
    let out = Command::new(binary("fingerlab"))
        .args(["gains", "twin", "--kp", "-0.4", "--connect", &server.endpoint(), "--client", "ada-pc"])
        .env("FINGERLAB_TOKEN", "op-s3cret")
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{said}");
    assert!(said.contains("-0.4") && !said.contains("-0.1"), "the CLI took the rig's reply: {said}");
    let s = session(&server.endpoint());
    assert_eq!(status(&s)["gains"]["kp"], -0.4, "the rig itself changed");

    // the rogue got the command, and no token nor its hash in it
    let captured = seen.lock().unwrap().clone();
    let (key, payload, att) = captured.iter().find(|(k, _, _)| k.ends_with("cmd/gains")).cloned().expect("the rogue was asked too");
    let att_text = String::from_utf8_lossy(&att).to_string();
    assert!(!att_text.contains("op-s3cret") && !att_text.contains(&hash("op-s3cret")), "{att_text}");
    assert!(att_text.contains("\"mac\""), "a proof travelled instead: {att_text}");

    // the captured command, sent again, is refused by the rig
    let again = replies(&evil, &key, &payload, &att_text);
    assert_eq!(rig_code(&again).as_deref(), Some("auth.replayed"), "{again:?}");
    // nor does the proof pass for anything else: another nonce, another payload
    let mut other = serde_json::from_str::<serde_json::Value>(&att_text).unwrap();
    other["nonce"] = serde_json::Value::String("ab".repeat(16));
    assert_eq!(rig_code(&replies(&s, &key, &payload, &other.to_string())).as_deref(), Some("auth.bad_proof"));
    assert_eq!(rig_code(&replies(&s, &key, br#"{"schema":1,"kp":-0.9}"#, &att_text)).as_deref(), Some("auth.bad_proof"));
    assert_eq!(status(&s)["gains"]["kp"], -0.4);

    // a rig only a rogue answers for: the command fails, saying why
    let (_, _ghost) = rogue(&evil, "fingerlab/ghost/**");
    let out = Command::new(binary("fingerlab"))
        .args(["method", "ghost", "rcf", "--connect", &server.endpoint(), "--timeout", "3"])
        .env("FINGERLAB_TOKEN", "op-s3cret")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(5), "{err}");
    assert!(err.contains("error[rig.unproven_reply]"), "{err}");

    // a token in the clear over zenoh is refused, whoever sends it
    let clear = replies(&s, "fingerlab/twin/cmd/method", br#"{"schema":1,"method":"rcf"}"#, r#"{"token":"op-s3cret","client":"x"}"#);
    assert_eq!(rig_code(&clear).as_deref(), Some("auth.token_in_clear"), "{clear:?}");
}

#[test]
fn the_python_example_signs_its_commands_and_takes_only_proven_replies() {
    let tokens = format!("[[tokens]]\nname = \"py\"\nrole = \"operator\"\nsha256 = \"{}\"\n", hash("py-s3cret"));
    let server = ServerProc::start(50.0, &tokens);
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/python/upload_and_run.py");
    let run =
        |token: &str| Command::new("python3").args([script, "--endpoint", server.endpoint().as_str(), "--rig", "twin", "--token", token]).output().unwrap();
    // a rogue answers every command beside the rig, with a reply proof's shape
    let evil = session(&server.endpoint());
    let (seen, _q) = rogue(&evil, "fingerlab/twin/cmd/**");
    let out = run("py-s3cret");
    let said = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{said}");
    assert!(said.contains("recorded") && said.contains("RMSE"), "{said}");
    assert!(said.contains("reply proven by the rig"), "{said}");
    assert!(seen.lock().unwrap().iter().any(|(k, _, _)| k.ends_with("cmd/reference")), "the rogue was never asked");
    // a rig only the rogue answers for: its forged replies are not taken
    let (_, _ghost) = rogue(&evil, "fingerlab/ghost/**");
    let out = Command::new("python3").args([script, "--endpoint", server.endpoint().as_str(), "--rig", "ghost", "--token", "py-s3cret"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("none proven by the rig"), "the example took a forged reply: {err}");
    // a wrong token is refused by the rig, and the example says so
    let out = run("not-the-token");
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success() && err.contains("auth.bad_token"), "{err}");
    // and the token never reached the server's output
    assert!(!server.log().contains("py-s3cret"));
}
