//! Talking to a rig over zenoh: one client session to an explicit endpoint
//! (multicast scouting off), commands as queries with the token in the
//! attachment, replies mapped to exit codes.
//!
//! The token comes from `--token` or `FINGERLAB_TOKEN`; it is sent only in
//! the attachment and never printed.

use std::time::Duration;

use clap::Args;
use fingerlab_proto::{Keys, RigId};
use serde_json::Value;
use zenoh::Wait;

use crate::failure::{Exit, Failure};

/// How to reach rigs.
#[derive(Debug, Clone, Args)]
pub struct RemoteArgs {
    /// zenoh endpoint of a rig or router.
    #[arg(long, env = "FINGERLAB_CONNECT", value_name = "ENDPOINT", default_value = "tcp/127.0.0.1:7447")]
    pub connect: String,
    /// Access token (or FINGERLAB_TOKEN); sent in the query attachment, never printed.
    #[arg(long, env = "FINGERLAB_TOKEN", hide_env_values = true, value_name = "TOKEN")]
    pub token: Option<String>,
    /// Name shown as the control lease holder [default: user@host].
    #[arg(long, env = "FINGERLAB_CLIENT", value_name = "NAME")]
    pub client: Option<String>,
    /// Seconds to wait for a reply.
    #[arg(long, value_name = "S", default_value_t = 10.0)]
    pub timeout: f64,
}

/// A connected client.
pub struct Remote {
    /// The zenoh session.
    pub session: zenoh::Session,
    attachment: String,
    timeout: Duration,
    endpoint: String,
}

fn default_client() -> String {
    let user = std::env::var("USER").unwrap_or_else(|_| "user".into());
    let host = std::fs::read_to_string("/etc/hostname").map(|h| h.trim().to_string()).unwrap_or_else(|_| "host".into());
    format!("{user}@{host}")
}

/// Checks a rig id.
pub fn rig(id: &str) -> Result<Keys, Failure> {
    RigId::new(id).map(|r| Keys::new(&r)).map_err(|e| Failure::refused(&e.code, e.message))
}

impl Remote {
    /// Opens a client session to `args.connect`.
    pub fn connect(args: &RemoteArgs) -> Result<Self, Failure> {
        let unreachable = |e: String| Failure::new(Exit::Unreachable, "rig.unreachable", format!("cannot reach {}: {e}", args.connect));
        let mut c = zenoh::Config::default();
        c.insert_json5("mode", "\"client\"").map_err(|e| unreachable(e.to_string()))?;
        c.insert_json5("connect/endpoints", &serde_json::to_string(&[&args.connect]).unwrap_or_default())
            .map_err(|e| unreachable(format!("bad endpoint: {e}")))?;
        c.insert_json5("scouting/multicast/enabled", "false").map_err(|e| unreachable(e.to_string()))?;
        let session = zenoh::open(c).wait().map_err(|e| unreachable(e.to_string()))?;
        let client = args.client.clone().unwrap_or_else(default_client);
        let mut att = serde_json::json!({ "client": client });
        if let Some(t) = &args.token {
            att["token"] = Value::String(t.clone());
        }
        if !(args.timeout.is_finite() && args.timeout > 0.0) {
            return Err(Failure::refused("config.timeout_out_of_range", "--timeout must be > 0 s"));
        }
        Ok(Self { session, attachment: att.to_string(), timeout: Duration::from_secs_f64(args.timeout), endpoint: args.connect.clone() })
    }

    /// Sends a query and returns the payload of the first reply.
    pub fn get_raw(&self, key: &str, payload: Option<Vec<u8>>, with_token: bool) -> Result<Vec<u8>, Failure> {
        let mut get = self.session.get(key).timeout(self.timeout);
        if let Some(p) = payload {
            get = get.payload(p);
        }
        if with_token {
            get = get.attachment(self.attachment.clone().into_bytes());
        }
        let no_reply = || Failure::new(Exit::Unreachable, "rig.unreachable", format!("no reply from {key} via {} (is the rig running?)", self.endpoint));
        let replies = get.wait().map_err(|_| no_reply())?;
        let reply = replies.recv().ok().ok_or_else(no_reply)?;
        match reply.into_result() {
            Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
            Err(e) => Err(Failure::new(Exit::Internal, "rig.error_reply", format!("{key}: {}", String::from_utf8_lossy(&e.payload().to_bytes())))),
        }
    }

    /// Sends a query and returns the reply's `data`, or the rig's refusal as a [`Failure`].
    pub fn query(&self, key: &str, payload: Option<Vec<u8>>, with_token: bool) -> Result<Value, Failure> {
        let bytes = self.get_raw(key, payload, with_token)?;
        let v: Value = serde_json::from_slice(&bytes)
            .map_err(|e| Failure::new(Exit::Internal, "rig.bad_reply", format!("{key}: the reply is not JSON: {e}")))?;
        if v["ok"] == true {
            return Ok(v["data"].clone());
        }
        let code = v["code"].as_str().unwrap_or("rig.refused");
        let message = v["message"].as_str().unwrap_or("refused").to_string();
        let exit = if code.starts_with("auth.") || code.starts_with("lease.") { Exit::Auth } else { Exit::Refused };
        let at = v["field"].as_str().map(|f| format!(" ({f})")).unwrap_or_default();
        Err(Failure::new(exit, code, format!("{key}: {message}{at}")))
    }

    /// A write command `cmd/<name>` to `keys`'s rig.
    pub fn command(&self, keys: &Keys, name: &str, payload: Vec<u8>) -> Result<Value, Failure> {
        let key = match name {
            "reference" => keys.cmd_reference(),
            "gains" => keys.cmd_gains(),
            "method" => keys.cmd_method(),
            "run" => keys.cmd_run(),
            "estop" => keys.cmd_estop(),
            "lease" => keys.cmd_lease(),
            _ => keys.cmd_fault(),
        };
        self.query(&key, Some(payload), true)
    }

    /// The rig's status.
    pub fn status(&self, keys: &Keys) -> Result<Value, Failure> {
        self.query(&keys.status(), None, false)
    }

    /// The rig ids alive on the network (liveliness tokens).
    pub fn rigs(&self) -> Result<Vec<String>, Failure> {
        let replies = self
            .session
            .liveliness()
            .get(Keys::all_alive())
            .timeout(self.timeout.min(Duration::from_secs(3)))
            .wait()
            .map_err(|e| Failure::new(Exit::Unreachable, "rig.unreachable", e.to_string()))?;
        let mut rigs: Vec<String> = replies
            .iter()
            .filter_map(|r| r.into_result().ok())
            .filter_map(|s| s.key_expr().as_str().split('/').nth(1).map(str::to_string))
            .collect();
        rigs.sort();
        rigs.dedup();
        Ok(rigs)
    }
}
