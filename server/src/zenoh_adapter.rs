//! The zenoh adapter (docs/ARCHITECTURE.md, zenoh interface): publishers for `angle`,
//! `pressure`, `state`, `events`; queryables for the commands, `status`,
//! `limits`, `session`, `runs/**`, `snapshots/**` and `audit`; the liveliness token. A thin shell around [`Handler`].
//!
//! Queries are handed from zenoh's callback to a worker thread, so a slow
//! command (a million-point reference) never holds up zenoh's own threads.

use fingerlab_proto::ErrorCode;
use std::sync::Arc;
use std::sync::atomic::AtomicU64;
use std::thread::JoinHandle;

use crossbeam_channel::Receiver;
use fingerlab_proto::{EventMsg, Interface, Keys, ProtoError, Reply, StateMsg};
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::query::{Query, Queryable};

use fingerlab_proto::sign::ReplyProof;

use crate::auth::zenoh_credentials;
use crate::config::ZenohConfig;
use crate::handler::{Command, Handler, Outlet};
use crate::telemetry::Telemetry;

/// A zenoh config for our settings: mode, explicit endpoints, multicast scouting as configured.
pub fn zenoh_config(cfg: &ZenohConfig) -> anyhow::Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", &json(&cfg.mode)).map_err(|e| anyhow::anyhow!("zenoh mode: {e}"))?;
    c.insert_json5("listen/endpoints", &json(&cfg.listen)).map_err(|e| anyhow::anyhow!("zenoh listen: {e}"))?;
    c.insert_json5("connect/endpoints", &json(&cfg.connect)).map_err(|e| anyhow::anyhow!("zenoh connect: {e}"))?;
    c.insert_json5("scouting/multicast/enabled", &json(&cfg.multicast_scouting)).map_err(|e| anyhow::anyhow!("zenoh scouting: {e}"))?;
    if let Some(t) = &cfg.tls {
        // the same identity whether this server listens (peer) or connects (client)
        let path = |p: &std::path::Path| json(&p.display().to_string());
        for (key, value) in [
            ("root_ca_certificate", path(&t.ca)),
            ("listen_certificate", path(&t.cert)),
            ("listen_private_key", path(&t.key)),
            ("connect_certificate", path(&t.cert)),
            ("connect_private_key", path(&t.key)),
            ("enable_mtls", "true".into()),
            ("verify_name_on_connect", "true".into()),
        ] {
            c.insert_json5(&format!("transport/link/tls/{key}"), &value).map_err(|e| anyhow::anyhow!("zenoh tls {key}: {e}"))?;
        }
    }
    Ok(c)
}

fn json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

struct ZenohOutlet {
    state: Publisher<'static>,
    events: Publisher<'static>,
}

impl Outlet for ZenohOutlet {
    fn event(&self, event: &EventMsg) {
        if let Ok(b) = serde_json::to_vec(event) {
            let _ = self.events.put(b).wait();
        }
    }
    fn state(&self, state: &StateMsg) {
        if let Ok(b) = serde_json::to_vec(state) {
            let _ = self.state.put(b).wait();
        }
    }
}

/// What keeps the adapter alive; dropping it undeclares everything.
pub struct ZenohAdapter {
    /// The session.
    pub session: zenoh::Session,
    _queryables: Vec<Queryable<()>>,
    _token: LivelinessToken,
    publisher: Option<JoinHandle<()>>,
    worker: Option<JoinHandle<()>>,
}

/// A query waiting for the worker.
enum Job {
    /// A write (`cmd/*`), proven by the caller, answered with a proof.
    Command(Command, Query),
    /// A read.
    Read(Read, Query),
}

impl Job {
    fn into_query(self) -> Query {
        match self {
            Job::Command(_, q) | Job::Read(_, q) => q,
        }
    }
}

/// The reads of docs/ZENOH.md.
#[derive(Debug, Clone, Copy)]
enum Read {
    Status,
    Limits,
    /// Who the caller is: proven like a command when it carries a proof.
    Session,
    Runs,
    Snapshots,
    /// The audit log: proven like a command, admins only.
    Audit,
}

fn publisher(session: &zenoh::Session, key: String) -> anyhow::Result<Publisher<'static>> {
    session
        .declare_publisher(key)
        .encoding(Encoding::APPLICATION_JSON)
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh publisher: {e}"))
}

impl ZenohAdapter {
    /// Opens the session and declares every key of the rig.
    /// A step whose `angle` or `pressure` zenoh does not take counts in `dropped`.
    pub fn start(cfg: &ZenohConfig, keys: Keys, handler: Arc<Handler>, telemetry: Receiver<Telemetry>, dropped: Arc<AtomicU64>) -> anyhow::Result<Self> {
        let session = zenoh::open(zenoh_config(cfg)?).wait().map_err(|e| anyhow::anyhow!("cannot open the zenoh session: {e}"))?;
        let outlet = ZenohOutlet { state: publisher(&session, keys.state())?, events: publisher(&session, keys.events())? };
        handler.add_outlet(Arc::new(outlet));

        let (job_tx, job_rx) = crossbeam_channel::bounded::<Job>(256);
        let mut queryables = Vec::new();
        for cmd in Command::ALL {
            let key = cmd.key(&keys);
            let tx = job_tx.clone();
            let q = session
                .declare_queryable(key)
                .callback(move |query| {
                    if let Err(e) = tx.try_send(Job::Command(cmd, query)) {
                        reply_busy(&e.into_inner().into_query());
                    }
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh queryable: {e}"))?;
            queryables.push(q);
        }
        for (key, read) in [
            (keys.status(), Read::Status),
            (keys.limits(), Read::Limits),
            (keys.session(), Read::Session),
            (keys.runs_all(), Read::Runs),
            (keys.snapshots_all(), Read::Snapshots),
            (keys.audit(), Read::Audit),
        ] {
            let tx = job_tx.clone();
            let q = session
                .declare_queryable(key)
                .callback(move |query| {
                    if let Err(e) = tx.try_send(Job::Read(read, query)) {
                        reply_busy(&e.into_inner().into_query());
                    }
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh queryable: {e}"))?;
            queryables.push(q);
        }
        drop(job_tx);
        let token = session.liveliness().declare_token(keys.alive()).wait().map_err(|e| anyhow::anyhow!("zenoh liveliness: {e}"))?;

        let runs_prefix = keys.runs();
        let snapshots_prefix = keys.snapshots();
        let h = handler.clone();
        let rig_keys = keys.clone();
        let worker = std::thread::Builder::new().name("zenoh-commands".into()).spawn(move || {
            for job in job_rx {
                match job {
                    Job::Command(cmd, query) => {
                        let payload = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                        let attachment = query.attachment().map(|a| a.to_bytes().into_owned());
                        // a proof covers this rig's own key of the command, never a wildcard the query used
                        let key = cmd.key(&rig_keys);
                        let caller = h.caller(&zenoh_credentials(attachment.as_deref()), Interface::Zenoh, Some((&key, &payload)));
                        let reply = h.command(cmd, &payload, &caller).to_json();
                        reply_proven(&query, &key, reply, caller.proven.as_ref());
                    }
                    Job::Read(Read::Status, query) => {
                        let reply = Reply::accepted(serde_json::to_value(h.status()).ok());
                        send_reply(&query, &reply);
                    }
                    Job::Read(Read::Limits, query) => send_reply(&query, &Reply::accepted(serde_json::to_value(h.limits()).ok())),
                    Job::Read(Read::Session, query) => {
                        let payload = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                        let attachment = query.attachment().map(|a| a.to_bytes().into_owned());
                        let key = rig_keys.session();
                        let caller = h.caller(&zenoh_credentials(attachment.as_deref()), Interface::Zenoh, Some((&key, &payload)));
                        let proven = caller.proven.clone();
                        let reply = Reply::accepted(serde_json::to_value(h.session_info(caller)).ok()).to_json();
                        reply_proven(&query, &key, reply, proven.as_ref());
                    }
                    Job::Read(Read::Audit, query) => {
                        let payload = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                        let attachment = query.attachment().map(|a| a.to_bytes().into_owned());
                        let key = rig_keys.audit();
                        let caller = h.caller(&zenoh_credentials(attachment.as_deref()), Interface::Zenoh, Some((&key, &payload)));
                        let reply = match h.audit_query(&caller, crate::audit::AuditQuery::parse(&payload), payload.len()) {
                            Ok(lines) => Reply::accepted(serde_json::to_value(lines).ok()),
                            Err(e) => Reply::rejected(&e),
                        };
                        reply_proven(&query, &key, reply.to_json(), caller.proven.as_ref());
                    }
                    Job::Read(read @ (Read::Runs | Read::Snapshots), query) => {
                        let key = query.key_expr().as_str().to_string();
                        let prefix = if matches!(read, Read::Runs) { &runs_prefix } else { &snapshots_prefix };
                        let rest = key.strip_prefix(prefix.as_str()).unwrap_or("").trim_start_matches('/').to_string();
                        let answer = if matches!(read, Read::Runs) { h.runs_query(&rest) } else { h.snapshots_query(&rest) };
                        match answer {
                            Ok((_, Some(csv))) => {
                                let _ = query.reply(query.key_expr().clone(), csv).encoding(Encoding::TEXT_CSV).wait();
                            }
                            Ok((data, None)) => send_reply(&query, &Reply::accepted(Some(data))),
                            Err(e) => send_reply(&query, &Reply::rejected(&e)),
                        }
                    }
                }
            }
        })?;

        let angle = publisher(&session, keys.angle())?;
        let pressure = publisher(&session, keys.pressure())?;
        let publisher = std::thread::Builder::new().name("zenoh-telemetry".into()).spawn(move || {
            // a sample zenoh would not take is a sample the server dropped: counted, and said once
            let mut said = false;
            let mut failed = |what: &str, e: &dyn std::fmt::Display| {
                dropped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if !std::mem::replace(&mut said, true) {
                    tracing::warn!("zenoh did not take a sample of {what}: {e} (counted in telemetry_dropped)");
                }
            };
            for t in telemetry {
                let (a, p) = t.messages();
                if let Err(e) = serde_json::to_vec(&a).map_err(|e| e.to_string()).and_then(|b| angle.put(b).wait().map_err(|e| e.to_string())) {
                    failed("angle", &e);
                }
                if let Err(e) = serde_json::to_vec(&p).map_err(|e| e.to_string()).and_then(|b| pressure.put(b).wait().map_err(|e| e.to_string())) {
                    failed("pressure", &e);
                }
            }
        })?;
        Ok(Self { session, _queryables: queryables, _token: token, publisher: Some(publisher), worker: Some(worker) })
    }

    /// Waits for the publisher to send what the loop produced, then closes the session.
    pub fn close(mut self) {
        if let Some(p) = self.publisher.take() {
            let _ = p.join();
        }
        self._queryables.clear();
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
        let _ = self.session.close().wait();
    }
}

/// A reply proven with the key the query was (a client takes no other), when it was proven.
fn reply_proven(query: &Query, key: &str, reply: String, proven: Option<&(fingerlab_proto::sign::Key, String)>) {
    let proof = proven.map(|(k, nonce)| ReplyProof::sign(k, key, nonce, reply.as_bytes()).to_json());
    let mut r = query.reply(query.key_expr().clone(), reply).encoding(Encoding::APPLICATION_JSON);
    if let Some(p) = proof {
        r = r.attachment(p);
    }
    let _ = r.wait();
}

fn send_reply(query: &Query, reply: &Reply) {
    let _ = query.reply(query.key_expr().clone(), reply.to_json()).encoding(Encoding::APPLICATION_JSON).wait();
}

fn reply_busy(query: &Query) {
    send_reply(query, &Reply::rejected(&ProtoError::new(ErrorCode::ServerBusy, "too many queries waiting; try again")));
}
