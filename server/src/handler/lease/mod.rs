//! The control lease, its line and its turns as plain decisions
//! (docs/ARCHITECTURE.md, Control lease): who may write now, given the
//! caller, the lease as it stands, who waits, and the time. No locks,
//! threads or clocks here: the handler passes `now` in.
//!
//! - A live lease (news from its holder within `lease.timeout_s`) held by
//!   someone else refuses every write with `lease.held`, except an
//!   emergency stop (always honoured), a take-over by one who may take it,
//!   and joining or leaving the line.
//! - Who may take over: an admin; without tokens, anyone (every caller is a
//!   local operator of equal standing).
//! - The same holder ([`Caller::same_holder`]: one token from any interface,
//!   or without a token the same name, interface and host) renews by writing.
//! - Every accepted write but an emergency stop (and the lease's own
//!   release, line and turn actions) leaves the caller holding the lease.
//! - **The line** ([`Queue`]): `queue` puts the caller in line (or gives the lease at
//!   once when it is free and nobody is ahead); a place is kept while its
//!   holder sends `queue` again within `lease.timeout_s`. While people
//!   wait, a free lease goes to the first of them only ([`LeasePolicy::tick`]
//!   hands it over); anyone else's write is refused with `lease.queued`.
//! - **Turns** (`lease.turn_s > 0`): a holding lasts at most `turn_s`;
//!   warnings at `warn_s` left; an admin extends or ends a turn. Each turn's
//!   end is reported ([`LeaseEvent::TurnEnded`]) so that the handler resets
//!   the rig before the next holder gets it.
//! - **Bookings** ([`Booking`], `cmd/book`, admins): during a booking only its person
//!   (and admins) may hold the lease; whoever else holds it when the
//!   booking begins has their turn ended, the line waits (the booked person
//!   is let through from any place in it), and resumes when the booking ends
//!   (which also ends the booked person's holding).
//!
//! Where each part lives: this file has the lease and the words the
//! decisions are told in; `policy` admits a write, carries out `cmd/lease`
//! and grants the lease; `queue` the line ([`Queue`]); `turns` what time does (turns,
//! warnings, handing the lease on); `bookings` the bookings; `disk` the
//! line as `<data_dir>/lease-queue.json` keeps it.

mod bookings;
mod disk;
mod policy;
mod queue;
mod turns;

use std::time::{Instant, SystemTime};

use fingerlab_proto::{ErrorCode, ProtoError, Role};

use crate::auth::Caller;

pub(super) use bookings::Booking;
pub(super) use disk::SavedPlace;
pub(super) use queue::Queue;

/// Who holds the lease, when they were last heard of, and their turn.
#[derive(Debug, Clone)]
pub(super) struct Lease {
    holder: Caller,
    role: Role,
    last_seen: Instant,
    /// When this turn ends (a rig with turns).
    turn_ends: Option<Instant>,
    /// How many of the policy's warnings were given in this turn.
    warned: usize,
}

/// Milliseconds since the Unix epoch.
fn ms(t: SystemTime) -> u64 {
    t.duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

fn rfc3339(unix_ms: u64) -> String {
    humantime::format_rfc3339_seconds(SystemTime::UNIX_EPOCH + std::time::Duration::from_millis(unix_ms)).to_string()
}

/// The rules the lease is decided by.
#[derive(Debug, Clone, Copy)]
pub(super) struct LeasePolicy {
    /// Without news for this long (s), a lease (or a place in line) is free again.
    pub(super) timeout_s: f64,
    /// Whether writes need tokens (without, any caller may take over).
    pub(super) tokens_required: bool,
    /// The length of a turn (s); 0: no turns.
    pub(super) turn_s: f64,
    /// Warnings at these many seconds left of a turn, in any order.
    pub(super) warn_s: [f64; 2],
}

/// A write the lease lets through.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct Admission {
    /// The live lease of someone else this write overrides (an emergency
    /// stop, or a take-over), described for events.
    pub(super) overrides: Option<String>,
    /// Whether the caller may take the lease over.
    may_take: bool,
}

/// What `cmd/lease` did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum LeaseAction {
    /// The lease is given up (if the caller held it; a release by anyone else changes nothing).
    Released,
    /// The caller takes (or keeps) a free or own lease.
    Held,
    /// The caller took over someone else's live lease.
    TookOver,
    /// The caller waits in line at this position (1: next).
    Queued(usize),
    /// The caller left the line (or was not in it).
    Left,
    /// The turn was lengthened by an admin.
    Extended,
    /// The turn was ended by an admin.
    Ended,
}

impl LeaseAction {
    /// Whether the caller holds the lease after it (so the handler grants or renews it).
    pub(super) fn holds(self) -> bool {
        matches!(self, Self::Held | Self::TookOver)
    }
}

/// Why a turn ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) enum TurnEnd {
    /// Its holder gave the lease up.
    Released,
    /// No news from its holder within the timeout.
    Silent,
    /// Its time ran out.
    TimeUp,
    /// An admin ended it (described).
    EndedBy(String),
    /// Someone took the lease over (described).
    TakenOverBy(String),
    /// A booking for someone else began (their name).
    Booked(String),
    /// The holder's booking ended.
    BookingOver,
}

/// What the lease's time did, for the handler to announce and act on.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum LeaseEvent {
    /// `holder`'s turn ended.
    TurnEnded { holder: String, why: TurnEnd },
    /// `holder` got the lease from the line.
    Granted { holder: String, name: String },
    /// `holder`'s turn ends in `left_s`.
    Warning { holder: String, left_s: f64 },
    /// `who` lost their place in line (no news within the timeout).
    LeftQueue { who: String },
    /// The booking for `name` began.
    BookingBegan { name: String, until: String },
    /// The booking for `name` ended.
    BookingEnded { name: String },
}

fn refuse(code: ErrorCode, message: impl Into<String>) -> ProtoError {
    ProtoError::new(code, message)
}

impl Lease {
    /// Seconds since the holder was last heard of.
    fn age_s(&self, now: Instant) -> f64 {
        now.saturating_duration_since(self.last_seen).as_secs_f64()
    }

    /// Seconds left of the turn, if turns are on.
    fn turn_left_s(&self, now: Instant) -> Option<f64> {
        self.turn_ends.map(|e| e.saturating_duration_since(now).as_secs_f64())
    }
}

impl LeasePolicy {
    fn live<'a>(&self, lease: Option<&'a Lease>, now: Instant) -> Option<&'a Lease> {
        lease.filter(|l| l.age_s(now) < self.timeout_s)
    }

    fn turns(&self) -> bool {
        self.turn_s > 0.0
    }
}

#[cfg(test)]
mod tests;
