//! The line as it is kept on disk (`<data_dir>/lease-queue.json`, beside
//! the bookings), so that it survives a restart.

use std::time::{Instant, SystemTime};

use fingerlab_proto::{Interface, Role};
use serde::{Deserialize, Serialize};

use super::queue::Waiting;
use super::{Booking, Queue};
use crate::auth::Caller;

/// A place in line as it is kept on disk (`<data_dir>/lease-queue.json`), so
/// that the line survives a restart. Never a token: the name the token is
/// configured with, and whether one proved it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(in crate::handler) struct SavedPlace {
    name: String,
    authenticated: bool,
    client: Option<String>,
    interface: Interface,
    host: Option<String>,
    role: Role,
    joined_unix_ms: u64,
}

impl Queue {
    /// The places as they are kept on disk.
    pub(in crate::handler) fn saved(&self) -> Vec<SavedPlace> {
        self.waiting
            .iter()
            .map(|w| SavedPlace {
                name: w.who.name.clone(),
                authenticated: w.who.token,
                client: w.who.client.clone(),
                interface: w.who.interface,
                host: w.who.host.clone(),
                role: w.role,
                joined_unix_ms: w.joined.duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64),
            })
            .collect()
    }

    /// A line read back from disk: each place is kept for a timeout from `now`.
    pub(in crate::handler) fn restored(places: Vec<SavedPlace>, booked: Vec<Booking>, last_booking: u64, now: Instant) -> Self {
        let waiting = places
            .into_iter()
            .map(|p| Waiting {
                who: Caller {
                    name: p.name,
                    token: p.authenticated,
                    client: p.client,
                    interface: p.interface,
                    host: p.host,
                    role: Some(p.role),
                    refusal: None,
                    proven: None,
                },
                role: p.role,
                joined: SystemTime::UNIX_EPOCH + std::time::Duration::from_millis(p.joined_unix_ms),
                last_seen: now,
            })
            .collect();
        Self { waiting, booked, last_booking }
    }
}
