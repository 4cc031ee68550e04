//! The line ([`Queue`]): who waits for the lease, first first, and how
//! the `state` stream shows them.

use std::time::{Instant, SystemTime};

use fingerlab_proto::{QueueEntry, Role};

use super::{Booking, Lease, LeasePolicy};
use crate::auth::Caller;

/// One person in line.
#[derive(Debug, Clone)]
pub(super) struct Waiting {
    pub(super) who: Caller,
    pub(super) role: Role,
    pub(super) joined: SystemTime,
    pub(super) last_seen: Instant,
}

/// The line: who waits for the lease, first first, and the rig's bookings.
#[derive(Debug, Clone, Default)]
pub(in crate::handler) struct Queue {
    pub(super) waiting: Vec<Waiting>,
    pub(super) booked: Vec<Booking>,
    /// The last booking number given (numbers never repeat, so a stale cancel cannot hit another).
    pub(super) last_booking: u64,
}

impl Queue {
    pub(super) fn position(&self, caller: &Caller) -> Option<usize> {
        self.waiting.iter().position(|w| w.who.same_holder(caller))
    }

    /// Whether `caller` waits in line.
    pub(in crate::handler) fn contains(&self, caller: &Caller) -> bool {
        self.position(caller).is_some()
    }

    /// How many wait.
    pub(in crate::handler) fn len(&self) -> usize {
        self.waiting.len()
    }

    /// Whether nobody waits.
    #[cfg(test)]
    pub(super) fn is_empty(&self) -> bool {
        self.waiting.is_empty()
    }

    /// The first in line, unless it is `caller`.
    pub(super) fn ahead_of(&self, caller: &Caller) -> Option<&Waiting> {
        self.waiting.first().filter(|w| !w.who.same_holder(caller))
    }
}

impl LeasePolicy {
    /// The line as the `state` stream shows it, with each one's expected
    /// wait when the rig has turns.
    pub(in crate::handler) fn queue(&self, lease: Option<&Lease>, queue: &Queue, now: Instant, wall: SystemTime) -> Vec<QueueEntry> {
        let holder_left = self.live(lease, now).and_then(|l| l.turn_left_s(now)).unwrap_or(0.0);
        queue
            .waiting
            .iter()
            .enumerate()
            .map(|(k, w)| QueueEntry {
                position: k + 1,
                name: w.who.name.clone(),
                authenticated: w.who.token,
                description: w.who.describe(),
                waiting_s: wall.duration_since(w.joined).map_or(0.0, |d| d.as_secs_f64()),
                expected_wait_s: self.turns().then_some(holder_left + k as f64 * self.turn_s),
            })
            .collect()
    }
}
