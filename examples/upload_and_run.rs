//! A page of Rust: talk to a fingerlab rig over zenoh with nothing but the
//! `zenoh` crate and JSON. Upload a staircase, start a run, print the angles.
//!
//!     cargo run -p fingerlab-examples --bin upload_and_run -- tcp/127.0.0.1:7447 twin
//!
//! Arguments: the rig's zenoh endpoint and its rig id (defaults as shown).

use std::time::Duration;

use zenoh::Wait;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error + Send + Sync>>;

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let endpoint = args.next().unwrap_or_else(|| "tcp/127.0.0.1:7447".into());
    let rig = args.next().unwrap_or_else(|| "twin".into());

    // a client session to the rig's endpoint, no multicast discovery
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", "\"client\"")?;
    config.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))?;
    config.insert_json5("scouting/multicast/enabled", "false")?;
    let session = zenoh::open(config).wait()?;

    // commands are queries; the reply says {"ok": true, ...} or gives a code and a sentence
    let command = |name: &str, payload: String| -> Result<serde_json::Value> {
        let replies = session.get(format!("fingerlab/{rig}/cmd/{name}")).payload(payload).timeout(Duration::from_secs(10)).wait()?;
        let reply = replies.recv()?.into_result().map_err(|e| format!("{e:?}"))?;
        let v: serde_json::Value = serde_json::from_slice(&reply.payload().to_bytes())?;
        if v["ok"] != true {
            return Err(format!("cmd/{name} refused: {} ({})", v["message"], v["code"]).into());
        }
        Ok(v)
    };

    // a 3 s staircase: 0.4, 0.8, 1.2 rad
    let staircase = "t_s,angle_rad\n0,0.4\n0.99,0.4\n1,0.8\n1.99,0.8\n2,1.2\n3,1.2\n".to_string();
    command("reference", staircase)?;
    let angles = session.declare_subscriber(format!("fingerlab/{rig}/angle")).wait()?;
    let started = command("run", r#"{"schema":1,"action":"start","label":"rust example"}"#.into())?;
    let run = started["data"]["run"].as_u64();
    let planned = started["data"]["planned_samples"].as_u64().unwrap_or(0);
    println!("run {} started, {planned} samples", started["data"]["run_id"]);

    let mut seen = 0;
    while seen < planned {
        let sample = angles.recv_timeout(Duration::from_secs(10))?.ok_or("no angle for 10 s")?;
        let v: serde_json::Value = serde_json::from_slice(&sample.payload().to_bytes())?;
        if v["run"].as_u64() == run {
            seen += 1;
            println!("t {:6.2} s  reference {:.3} rad  angle {:.3} rad", v["run_t_s"], v["reference_rad"], v["angle_rad"]);
        }
    }
    println!("done: {seen} samples");
    Ok(())
}
