//! The WebSocket stream through the gateway: the same messages as a rig
//! server's `/api/v1/stream` (server/src/http/stream.rs), made from the rig's
//! zenoh streams, subscribed for as long as the socket is open. `angle` and
//! `pressure` of one loop step are joined by `seq`; `state` and `events` are
//! passed on once they parse as the messages of docs/ZENOH.md (anything else
//! from the network is dropped, never shown).
//!
//! zenoh's callbacks never wait for the socket: they hand samples to a
//! bounded queue; a client that falls behind loses the oldest, counted in
//! the next frame's `dropped`.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use axum::extract::ws::{Message, WebSocket};
use fingerlab_proto::{AngleMsg, EventMsg, Keys, PressureMsg, StateMsg, StatusMsg};

use super::routes::Gw;
use crate::http::stream::{Frame, Stream, send};

/// Room for samples between zenoh and the socket (2 s at 1 kHz, two messages a step).
const QUEUE: usize = 4096;

enum In {
    Angle(Vec<u8>),
    Pressure(Vec<u8>),
    State(Vec<u8>),
    Event(Vec<u8>),
}

/// How a payload of one of the rig's streams enters the client's queue.
type Wrap = fn(Vec<u8>) -> In;

/// Serves one client until it goes (or the rig's streams cannot be subscribed).
pub async fn client(mut socket: WebSocket, gw: Arc<Gw>, keys: Keys, status: StatusMsg, p: Stream) {
    let (tx, mut rx) = tokio::sync::mpsc::channel::<In>(QUEUE);
    let lost = Arc::new(AtomicU64::new(0));
    let mut subscribers = Vec::new();
    let streams: [(String, Wrap); 4] = [(keys.angle(), In::Angle), (keys.pressure(), In::Pressure), (keys.state(), In::State), (keys.events(), In::Event)];
    for (key, wrap) in streams {
        let (tx, lost) = (tx.clone(), lost.clone());
        let sub = gw
            .rigs
            .session()
            .declare_subscriber(key)
            .callback(move |sample| {
                if tx.try_send(wrap(sample.payload().to_bytes().into_owned())).is_err() {
                    lost.fetch_add(1, Ordering::Relaxed);
                }
            })
            .await;
        match sub {
            Ok(s) => subscribers.push(s),
            Err(e) => {
                tracing::warn!("gateway stream: cannot subscribe: {e}");
                return;
            }
        }
    }
    drop(tx);
    let hello = serde_json::json!({
        "type": "hello", "rate_hz": p.rate_hz, "frame_hz": p.frame_hz, "every": p.every,
        "loop_rate_hz": status.state.timing.rate_hz, "status": status,
    });
    if !send(&mut socket, hello.to_string()).await {
        return;
    }
    let mut frame = Frame::default();
    let mut pending: Option<AngleMsg> = None;
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / p.frame_hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            m = rx.recv() => match m {
                Some(In::Angle(b)) => pending = serde_json::from_slice::<AngleMsg>(&b).ok(),
                Some(In::Pressure(b)) => {
                    let Ok(pr) = serde_json::from_slice::<PressureMsg>(&b) else { continue };
                    if let Some(a) = pending.take_if(|a| a.seq == pr.seq)
                        && a.seq % p.every == 0
                    {
                        frame.push_msgs(&a, &pr);
                    }
                }
                Some(In::State(b)) => {
                    if let Ok(state) = serde_json::from_slice::<StateMsg>(&b)
                        && !send(&mut socket, serde_json::json!({"type": "state", "state": state}).to_string()).await
                    {
                        break;
                    }
                }
                Some(In::Event(b)) => {
                    if let Ok(event) = serde_json::from_slice::<EventMsg>(&b)
                        && !send(&mut socket, serde_json::json!({"type": "event", "event": event}).to_string()).await
                    {
                        break;
                    }
                }
                None => break,
            },
            _ = tick.tick() => {
                frame.dropped += lost.swap(0, Ordering::Relaxed);
                if frame.is_due() && !send(&mut socket, frame.take()).await {
                    break;
                }
            }
            incoming = socket.recv() => match incoming {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => break,
                Some(Ok(_)) => {}
            },
        }
    }
    drop(subscribers);
}
