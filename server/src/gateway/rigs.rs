//! The gateway's zenoh side: which rigs are alive (their liveliness tokens),
//! their reads, and their commands with a command proof, taking only the
//! reply the rig proved ([`fingerlab_proto::sign::ReplyPick`], as the CLI does).

use std::time::{Duration, Instant};

use fingerlab_proto::retry::ReadRetry;
use fingerlab_proto::sign::{CommandProof, Key, NoProvenReply, ReplyPick, now_ms};
use fingerlab_proto::{ErrorCode, Keys, ProtoError, RigId};
use zenoh::query::{ConsolidationMode, QueryTarget};

/// The rigs as the gateway reaches them.
pub struct Rigs {
    session: zenoh::Session,
    timeout: Duration,
    /// The host its commands name.
    host: String,
}

/// A rig's keys from an id that came in a URL.
pub fn keys(rig: &str) -> Result<Keys, ProtoError> {
    RigId::new(rig).map(|r| Keys::new(&r))
}

impl Rigs {
    /// Over `session`, waiting `timeout` for each answer; commands carry `host`.
    pub fn new(session: zenoh::Session, timeout: Duration, host: String) -> Self {
        Self { session, timeout, host }
    }

    /// The zenoh session (the stream subscribes with it).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    fn unreachable(&self, key: &str) -> ProtoError {
        ProtoError::new(
            ErrorCode::RigUnreachable,
            format!("no reply from {key} within {:.0} s: the rig is not running or not reachable", self.timeout.as_secs_f64()),
        )
    }

    /// The ids of the rigs alive now, sorted.
    pub async fn alive(&self) -> Result<Vec<String>, ProtoError> {
        let replies = self
            .session
            .liveliness()
            .get(Keys::all_alive())
            .timeout(self.timeout.min(Duration::from_secs(3)))
            .await
            .map_err(|e| ProtoError::new(ErrorCode::RigUnreachable, format!("the lab network cannot be asked for its rigs: {e}")))?;
        let mut rigs = Vec::new();
        while let Ok(reply) = replies.recv_async().await {
            if let Ok(sample) = reply.into_result() {
                // a key that is not fingerlab/<valid rig id>/alive is not a rig
                if let Some(rig) = sample.key_expr().as_str().split('/').nth(1).filter(|r| RigId::new(r).is_ok()) {
                    rigs.push(rig.to_string());
                }
            }
        }
        rigs.sort();
        rigs.dedup();
        Ok(rigs)
    }

    /// A read (`status`, `limits`, `runs/...`): the payload of the first
    /// reply, asked again while its queries end at once with no reply
    /// (`fingerlab_proto::retry`).
    pub async fn read(&self, key: &str) -> Result<Vec<u8>, ProtoError> {
        let retry = ReadRetry::new(self.timeout);
        loop {
            let asked = Instant::now();
            let replies = self.session.get(key).timeout(self.timeout).await.map_err(|_| self.unreachable(key))?;
            match replies.recv_async().await {
                Ok(reply) => {
                    return match reply.into_result() {
                        Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
                        Err(e) => {
                            Err(ProtoError::new(ErrorCode::RigBadReply, format!("{key}: an error reply: {}", String::from_utf8_lossy(&e.payload().to_bytes()))))
                        }
                    };
                }
                Err(_) => tokio::time::sleep(retry.again(asked).ok_or_else(|| self.unreachable(key))?).await,
            }
        }
    }

    /// A command (or the `session` query) from `client` with `token`: sent
    /// with a proof made from the token (which itself is not sent), to every
    /// queryable on `key`; the reply the rig proved is returned. Without a
    /// token, `{client, host}` is all it carries (a rig without tokens).
    pub async fn proven(&self, key: &str, payload: Vec<u8>, token: Option<&str>, client: &str) -> Result<Vec<u8>, ProtoError> {
        let Some(token) = token else {
            let attachment = serde_json::json!({ "client": client, "host": self.host }).to_string();
            let replies = self.session.get(key).payload(payload).attachment(attachment).timeout(self.timeout).await.map_err(|_| self.unreachable(key))?;
            return match replies.recv_async().await.map(|r| r.into_result()) {
                Ok(Ok(sample)) => Ok(sample.payload().to_bytes().into_owned()),
                Ok(Err(_)) => Err(ProtoError::new(ErrorCode::RigBadReply, format!("{key}: an error reply"))),
                Err(_) => Err(self.unreachable(key)),
            };
        };
        let key_of = Key::of_token(token);
        let mut nonce = [0u8; 16];
        getrandom::fill(&mut nonce).map_err(|e| ProtoError::new(ErrorCode::ServerBusy, format!("no random bytes for the command's nonce: {e}")))?;
        let proof = CommandProof::sign(&key_of, key, client, Some(&self.host), now_ms(), &nonce, &payload);
        let mut pick = ReplyPick::new(key_of, key, &proof.nonce);
        let replies = self
            .session
            .get(key)
            .payload(payload)
            .attachment(proof.to_json())
            .target(QueryTarget::All)
            .consolidation(ConsolidationMode::None)
            .timeout(self.timeout)
            .await
            .map_err(|_| self.unreachable(key))?;
        while let Ok(reply) = replies.recv_async().await {
            match reply.into_result() {
                Ok(sample) => {
                    let attachment = sample.attachment().map(|a| a.to_bytes().into_owned());
                    if let Some(body) = pick.offer(sample.payload().to_bytes().into_owned(), attachment.as_deref()) {
                        return Ok(body);
                    }
                }
                Err(_) => pick.offer_error(),
            }
        }
        match pick.finish() {
            NoProvenReply::AuthRefusal(body) => Ok(body),
            NoProvenReply::Unproven(n) => Err(ProtoError::new(
                ErrorCode::RigUnprovenReply,
                format!(
                    "{key}: {n} repl{} came, none proven by the rig with this token's key: a peer that is not the rig answered, or the token is not this rig's",
                    if n == 1 { "y" } else { "ies" }
                ),
            )),
            NoProvenReply::NoReply => Err(self.unreachable(key)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Rigs;
    use std::time::{Duration, Instant};
    use zenoh::Wait;

    /// A zenoh session of its own: a query on it with no queryable declared
    /// ends at once with no reply, as the router's does in eclipse-zenoh/zenoh#2767.
    fn alone() -> zenoh::Session {
        let mut c = zenoh::Config::default();
        for (k, v) in [("mode", r#""peer""#), ("scouting/multicast/enabled", "false"), ("listen/endpoints", "[]")] {
            c.insert_json5(k, v).unwrap();
        }
        zenoh::open(c).wait().unwrap()
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_read_asks_again_when_its_query_ends_at_once_with_no_reply() {
        let session = alone();
        let rigs = Rigs::new(session.clone(), Duration::from_secs(10), "gw".into());
        let key = "fingerlab/late/status";
        let late = tokio::spawn(async move {
            tokio::time::sleep(Duration::from_millis(500)).await;
            session.declare_queryable(key).callback(|q| q.reply(q.key_expr().clone(), "answered").wait().unwrap()).background().await.unwrap();
        });
        let asked = Instant::now();
        let got = rigs.read(key).await;
        late.await.unwrap();
        assert_eq!(got.map_err(|e| e.message).unwrap(), b"answered", "the read gave up before the queryable came");
        assert!(asked.elapsed() >= Duration::from_millis(500));
        // nobody to answer: unreachable after the retries, not after the 10 s timeout
        let asked = Instant::now();
        let e = rigs.read("fingerlab/nobody/status").await.unwrap_err();
        assert_eq!(e.code.to_string(), "rig.unreachable", "{}", e.message);
        assert!(asked.elapsed() < Duration::from_secs(5), "{:?}", asked.elapsed());
    }
}
