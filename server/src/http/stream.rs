//! The WebSocket stream `/api/v1/stream` (docs/ARCHITECTURE.md, HTTP interface): the
//! angle/pressure streams decimated to what each client asks for, plus state
//! and events.
//!
//! The zenoh publisher thread hands every loop step to [`StreamHub::sample`],
//! which never blocks: a bounded ring per client (tokio broadcast); a client
//! that falls behind loses its oldest samples, counted per client (in the
//! next frame's `dropped`) and in total (`/metrics`). The loop itself never
//! sees a client.
//!
//! Messages (JSON text):
//! - `{"type":"hello", "rate_hz", "frame_hz", "every", "loop_rate_hz", "status"}` once;
//! - `{"type":"telemetry", "dropped", "seq":[..], "t_s":[..], "run":[..], "reference_rad":[..], "angle_rad":[..],
//!   "error_rad":[..], "true_angle_rad":[..], "command_kpa":[..], "pressure_kpa":[..]}` at `frame_hz`
//!   (columns, `null` where a value is absent, e.g. the reference outside a run);
//! - `{"type":"state", "state"}` on change and at 1 Hz; `{"type":"event", "event"}`.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use axum::extract::ws::{Message, WebSocket};
use fingerlab_proto::ErrorCode;
use fingerlab_proto::{AngleMsg, EventMsg, PressureMsg, ProtoError, StateMsg};
use serde::{Deserialize, Serialize};
use tokio::sync::broadcast::{self, error::RecvError};

use super::AppState;
use crate::handler::Outlet;
use crate::telemetry::Telemetry;

/// Default samples per second of a client that names none.
pub const DEFAULT_RATE_HZ: f64 = 50.0;
/// Default frames per second.
pub const DEFAULT_FRAME_HZ: f64 = 20.0;
/// A client whose socket takes longer than this for one message is dropped.
const SEND_TIMEOUT: Duration = Duration::from_secs(10);

/// Fan-out of telemetry, state and events to every stream client.
pub struct StreamHub {
    telemetry: broadcast::Sender<Telemetry>,
    messages: broadcast::Sender<Arc<str>>,
    /// Clients connected now.
    pub clients: AtomicU64,
    /// Clients connected since start.
    pub connections: AtomicU64,
    /// Samples dropped for clients that fell behind (all clients).
    pub dropped: AtomicU64,
}

impl StreamHub {
    /// A hub with `queue` samples of room per client.
    pub fn new(queue: usize) -> Self {
        Self {
            telemetry: broadcast::channel(queue).0,
            messages: broadcast::channel(1024).0,
            clients: AtomicU64::new(0),
            connections: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
        }
    }

    /// One loop step (never blocks; nobody listening is fine).
    pub fn sample(&self, t: &Telemetry) {
        if self.telemetry.receiver_count() > 0 {
            let _ = self.telemetry.send(*t);
        }
    }

    fn message(&self, v: serde_json::Value) {
        if self.messages.receiver_count() > 0 {
            let _ = self.messages.send(Arc::from(v.to_string()));
        }
    }
}

impl Outlet for StreamHub {
    fn event(&self, event: &EventMsg) {
        self.message(serde_json::json!({"type": "event", "event": event}));
    }
    fn state(&self, state: &StateMsg) {
        self.message(serde_json::json!({"type": "state", "state": state}));
    }
}

/// Query parameters of `/api/v1/stream` (numbers, read as text so that a bad one gets a code).
#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct StreamParams {
    /// Samples per second wanted (decimated from the loop rate), 0 < rate_hz; above the loop rate means every sample. Default 50.
    #[param(value_type = Option<f64>)]
    pub rate_hz: Option<String>,
    /// Messages per second carrying them, 1 to 100. Default 20.
    #[param(value_type = Option<f64>)]
    pub frame_hz: Option<String>,
}

/// A client's checked parameters.
#[derive(Debug, Clone, Copy)]
pub struct Stream {
    /// Keep every `every`-th loop step.
    pub every: u64,
    /// Samples per second it gets.
    pub rate_hz: f64,
    /// Frames per second.
    pub frame_hz: f64,
}

fn positive(name: &str, v: Option<&str>, default: f64, max: f64) -> Result<f64, ProtoError> {
    let Some(text) = v else { return Ok(default) };
    match text.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 && x <= max => Ok(x),
        _ => Err(ProtoError::new(
            if name == "frame_hz" { ErrorCode::StreamBadFrame } else { ErrorCode::StreamBadRate },
            format!("{name} = '{text}' must be a number in (0, {max}]"),
        )
        .field(name)),
    }
}

impl StreamParams {
    /// Checks them against the loop rate.
    pub fn check(&self, loop_rate_hz: f64) -> Result<Stream, ProtoError> {
        let rate = positive("rate_hz", self.rate_hz.as_deref(), DEFAULT_RATE_HZ, 1e6)?.min(loop_rate_hz);
        let frame_hz = positive("frame_hz", self.frame_hz.as_deref(), DEFAULT_FRAME_HZ, 100.0)?;
        let every = (loop_rate_hz / rate).round().max(1.0) as u64;
        Ok(Stream { every, rate_hz: loop_rate_hz / every as f64, frame_hz })
    }
}

/// One frame of telemetry, in columns (the gateway's stream sends the same).
#[derive(Debug, Default, Serialize)]
pub(crate) struct Frame {
    r#type: &'static str,
    /// Samples lost since the last frame.
    pub(crate) dropped: u64,
    seq: Vec<u64>,
    t_s: Vec<f64>,
    run: Vec<Option<u64>>,
    reference_rad: Vec<Option<f64>>,
    angle_rad: Vec<f64>,
    error_rad: Vec<Option<f64>>,
    true_angle_rad: Vec<Option<f64>>,
    command_kpa: Vec<f64>,
    pressure_kpa: Vec<Option<f64>>,
}

impl Frame {
    fn push(&mut self, t: &Telemetry) {
        let (a, p) = t.messages();
        self.push_msgs(&a, &p);
    }

    /// One loop step as its `angle` and `pressure` messages.
    pub(crate) fn push_msgs(&mut self, a: &AngleMsg, p: &PressureMsg) {
        self.seq.push(a.seq);
        self.t_s.push(a.t_s);
        self.run.push(a.run);
        self.reference_rad.push(a.reference_rad);
        self.angle_rad.push(a.angle_rad);
        self.error_rad.push(a.error_rad);
        self.true_angle_rad.push(a.true_angle_rad);
        self.command_kpa.push(p.command_kpa);
        self.pressure_kpa.push(p.pressure_kpa);
    }

    /// Whether there is anything to send.
    pub(crate) fn is_due(&self) -> bool {
        !self.seq.is_empty() || self.dropped > 0
    }

    /// The frame's text; the frame is empty again.
    pub(crate) fn take(&mut self) -> String {
        let f = std::mem::take(self);
        serde_json::to_string(&Frame { r#type: "telemetry", ..f }).unwrap_or_default()
    }
}

struct Connected<'a>(&'a StreamHub);

impl Drop for Connected<'_> {
    fn drop(&mut self) {
        self.0.clients.fetch_sub(1, Ordering::Relaxed);
    }
}

/// Sends one message; false when the client is gone or too slow ([`SEND_TIMEOUT`]).
pub(crate) async fn send(socket: &mut WebSocket, text: String) -> bool {
    matches!(tokio::time::timeout(SEND_TIMEOUT, socket.send(Message::Text(text.into()))).await, Ok(Ok(())))
}

/// Serves one client until it goes.
pub async fn client(mut socket: WebSocket, app: AppState, p: Stream) {
    let hub = &app.hub;
    let mut telemetry = hub.telemetry.subscribe();
    let mut msgs = hub.messages.subscribe();
    hub.clients.fetch_add(1, Ordering::Relaxed);
    hub.connections.fetch_add(1, Ordering::Relaxed);
    let _connected = Connected(hub);
    let hello = serde_json::json!({
        "type": "hello", "rate_hz": p.rate_hz, "frame_hz": p.frame_hz, "every": p.every,
        "loop_rate_hz": app.config.rate_hz, "status": app.handler.status(),
    });
    if !send(&mut socket, hello.to_string()).await {
        return;
    }
    let mut frame = Frame::default();
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / p.frame_hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            r = telemetry.recv() => match r {
                Ok(t) => if t.seq % p.every == 0 { frame.push(&t) },
                Err(RecvError::Lagged(n)) => {
                    frame.dropped += n;
                    hub.dropped.fetch_add(n, Ordering::Relaxed);
                }
                Err(RecvError::Closed) => break,
            },
            m = msgs.recv() => match m {
                Ok(text) => if !send(&mut socket, text.to_string()).await { break },
                Err(RecvError::Lagged(_)) => {}
                Err(RecvError::Closed) => break,
            },
            _ = tick.tick() => {
                if frame.is_due() {
                    let text = frame.take();
                    if !send(&mut socket, text).await { break }
                }
            }
            incoming = socket.recv() => match incoming {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => break,
                Some(Ok(_)) => {}
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_from_the_rate_asked() {
        let p = |r: Option<&str>, f: Option<&str>| StreamParams { rate_hz: r.map(Into::into), frame_hz: f.map(Into::into) };
        let s = p(None, None).check(1000.0).unwrap();
        assert_eq!((s.every, s.rate_hz, s.frame_hz), (20, 50.0, 20.0));
        assert_eq!(p(Some("5000"), None).check(1000.0).unwrap().every, 1);
        assert_eq!(p(Some("1000"), None).check(10.0).unwrap().every, 1);
        assert_eq!(p(Some("abc"), None).check(1000.0).unwrap_err().code, "stream.bad_rate");
        assert_eq!(p(Some("0"), None).check(1000.0).unwrap_err().code, "stream.bad_rate");
        assert_eq!(p(None, Some("1000")).check(1000.0).unwrap_err().code, "stream.bad_frame");
    }
}
