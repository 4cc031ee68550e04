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
//! - **The line**: `queue` puts the caller in line (or gives the lease at
//!   once when it is free and nobody is ahead); a place is kept while its
//!   holder sends `queue` again within `lease.timeout_s`. While people
//!   wait, a free lease goes to the first of them only ([`LeasePolicy::tick`]
//!   hands it over); anyone else's write is refused with `lease.queued`.
//! - **Turns** (`lease.turn_s > 0`): a holding lasts at most `turn_s`;
//!   warnings at `warn_s` left; an admin extends or ends a turn. Each turn's
//!   end is reported ([`Happening::TurnEnded`]) so that the handler resets
//!   the rig before the next holder gets it.
//! - **Bookings** (`cmd/book`, admins): during a booking only its person
//!   (and admins) may hold the lease; whoever else holds it when the
//!   booking begins has their turn ended, the line waits (the booked person
//!   is let through from any place in it), and resumes when the booking ends
//!   (which also ends the booked person's holding).

use std::time::{Instant, SystemTime};

use fingerlab_proto::validate::LeaseCmd;
use fingerlab_proto::{Booking, Command, ErrorCode, Interface, LeaseState, ProtoError, QueueEntry, Role};
use serde::{Deserialize, Serialize};

use crate::auth::Caller;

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

/// One person in line.
#[derive(Debug, Clone)]
pub(super) struct Waiting {
    who: Caller,
    role: Role,
    joined: SystemTime,
    last_seen: Instant,
}

/// Who waits for the lease, first first, and the rig's bookings.
#[derive(Debug, Clone, Default)]
pub(super) struct Line {
    waiting: Vec<Waiting>,
    booked: Vec<Slot>,
    /// The last booking number given (numbers never repeat, so a stale cancel cannot hit another).
    last_booking: u64,
}

/// A booking as it is kept (`<data_dir>/lease-queue.json`, beside the line).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct Slot {
    id: u64,
    name: String,
    from_unix_ms: u64,
    to_unix_ms: u64,
    by: String,
    /// Whether its beginning was announced.
    #[serde(default)]
    began: bool,
}

/// Milliseconds since the Unix epoch.
fn ms(t: SystemTime) -> u64 {
    t.duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

fn rfc3339(unix_ms: u64) -> String {
    humantime::format_rfc3339_seconds(SystemTime::UNIX_EPOCH + std::time::Duration::from_millis(unix_ms)).to_string()
}

/// A place in line as it is kept on disk (`<data_dir>/lease-queue.json`), so
/// that the line survives a restart. Never a token: the name the token is
/// configured with, and whether one proved it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct SavedPlace {
    name: String,
    authenticated: bool,
    client: Option<String>,
    interface: Interface,
    host: Option<String>,
    role: Role,
    joined_unix_ms: u64,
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
pub(super) enum Happening {
    /// `holder`'s turn ended.
    TurnEnded { holder: String, why: TurnEnd },
    /// `holder` got the lease from the line.
    Granted { holder: String, name: String },
    /// `holder`'s turn ends in `left_s`.
    Warning { holder: String, left_s: f64 },
    /// `who` lost their place in line (no news within the timeout).
    LeftLine { who: String },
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

impl Line {
    fn position(&self, caller: &Caller) -> Option<usize> {
        self.waiting.iter().position(|w| w.who.same_holder(caller))
    }

    /// Whether `caller` waits in line.
    pub(super) fn contains(&self, caller: &Caller) -> bool {
        self.position(caller).is_some()
    }

    /// How many wait.
    pub(super) fn len(&self) -> usize {
        self.waiting.len()
    }

    /// Whether nobody waits.
    #[cfg(test)]
    pub(super) fn is_empty(&self) -> bool {
        self.waiting.is_empty()
    }

    /// The first in line, unless it is `caller`.
    fn ahead_of(&self, caller: &Caller) -> Option<&Waiting> {
        self.waiting.first().filter(|w| !w.who.same_holder(caller))
    }

    /// The booking on at `wall`.
    fn booking_at(&self, wall: SystemTime) -> Option<&Slot> {
        let t = ms(wall);
        self.booked.iter().find(|b| b.from_unix_ms <= t && t < b.to_unix_ms)
    }

    /// Books the rig for `name` from `from` to `to` (checked by
    /// `validate::book`): refused if it is over already or overlaps another.
    pub(super) fn book(&mut self, name: &str, from: SystemTime, to: SystemTime, by: &str, wall: SystemTime) -> Result<u64, ProtoError> {
        let (from, to) = (ms(from), ms(to));
        if to <= ms(wall) {
            return Err(refuse(ErrorCode::Invalid("book.in_the_past"), format!("the window ends at {}, which is past", rfc3339(to))).field("to"));
        }
        if let Some(b) = self.booked.iter().find(|b| b.from_unix_ms < to && from < b.to_unix_ms) {
            return Err(refuse(
                ErrorCode::BookOverlap,
                format!(
                    "the rig is booked for {} from {} to {} (booking {}): cancel it or choose another window",
                    b.name,
                    rfc3339(b.from_unix_ms),
                    rfc3339(b.to_unix_ms),
                    b.id
                ),
            ));
        }
        let id = self.last_booking.max(self.booked.iter().map(|b| b.id).max().unwrap_or(0)) + 1;
        self.last_booking = id;
        self.booked.push(Slot { id, name: name.into(), from_unix_ms: from, to_unix_ms: to, by: by.into(), began: false });
        self.booked.sort_by_key(|b| b.from_unix_ms);
        Ok(id)
    }

    /// Cancels booking `id`; its name.
    pub(super) fn cancel(&mut self, id: u64) -> Result<String, ProtoError> {
        let k = self.booked.iter().position(|b| b.id == id).ok_or_else(|| refuse(ErrorCode::BookNotFound, format!("there is no booking {id}")))?;
        Ok(self.booked.remove(k).name)
    }

    /// The bookings as the `state` stream shows them.
    pub(super) fn bookings(&self, wall: SystemTime) -> Vec<Booking> {
        let now = ms(wall);
        self.booked
            .iter()
            .map(|b| Booking {
                id: b.id,
                for_name: b.name.clone(),
                from: rfc3339(b.from_unix_ms),
                to: rfc3339(b.to_unix_ms),
                active: b.from_unix_ms <= now && now < b.to_unix_ms,
                by: b.by.clone(),
            })
            .collect()
    }

    /// The bookings as they are kept on disk.
    pub(super) fn saved_bookings(&self) -> Vec<Slot> {
        self.booked.clone()
    }

    /// The last booking number given (kept on disk beside the bookings).
    pub(super) fn last_booking(&self) -> u64 {
        self.last_booking
    }

    /// The places as they are kept on disk.
    pub(super) fn saved(&self) -> Vec<SavedPlace> {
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
    pub(super) fn restored(places: Vec<SavedPlace>, booked: Vec<Slot>, last_booking: u64, now: Instant) -> Self {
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

impl LeasePolicy {
    fn live<'a>(&self, lease: Option<&'a Lease>, now: Instant) -> Option<&'a Lease> {
        lease.filter(|l| l.age_s(now) < self.timeout_s)
    }

    fn turns(&self) -> bool {
        self.turn_s > 0.0
    }

    /// Whether `caller` (with `role`) may send `cmd` now, before the command
    /// is validated; `action` is the parsed action of a `cmd/lease`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn admit(
        &self,
        lease: Option<&Lease>,
        line: &Line,
        caller: &Caller,
        role: Role,
        cmd: Command,
        action: Option<LeaseCmd>,
        now: Instant,
        wall: SystemTime,
    ) -> Result<Admission, ProtoError> {
        let held_by_other = self.live(lease, now).filter(|l| !l.holder.same_holder(caller)).map(|l| (l.holder.describe(), self.timeout_s - l.age_s(now)));
        let may_take = role == Role::Admin || !self.tokens_required;
        let take = action == Some(LeaseCmd::Take) && may_take;
        match action {
            // the line is open to everyone who may write; a turn's length is an admin's
            Some(LeaseCmd::Queue | LeaseCmd::Leave) => return Ok(Admission { overrides: None, may_take }),
            Some(LeaseCmd::Extend { .. } | LeaseCmd::End) => {
                if role != Role::Admin && self.tokens_required {
                    return Err(refuse(ErrorCode::AuthForbidden, "extending or ending a turn needs an admin token"));
                }
                return Ok(Admission { overrides: None, may_take });
            }
            _ => {}
        }
        if let Some(b) = line.booking_at(wall)
            && cmd != Command::Estop
            && role != Role::Admin
            && caller.name != b.name
            && action != Some(LeaseCmd::Release)
        {
            return Err(refuse(
                ErrorCode::LeaseReserved,
                format!("the rig is booked for {} until {}: join the line (action \"queue\") for after the booking", b.name, rfc3339(b.to_unix_ms)),
            ));
        }
        if let Some((holder, left)) = &held_by_other {
            if cmd != Command::Estop && !take {
                if action == Some(LeaseCmd::Take) {
                    return Err(refuse(ErrorCode::AuthForbidden, "taking over the lease needs an admin token"));
                }
                let how = if self.tokens_required {
                    "join the line (cmd/lease with action \"queue\", `fingerlab lease <rig> queue --wait`), or ask an admin to take it over"
                } else {
                    "join the line (cmd/lease with action \"queue\"), or take it over yourself: cmd/lease with action \"take\" (`fingerlab lease <rig> take`)"
                };
                return Err(refuse(
                    ErrorCode::LeaseHeld,
                    format!("the control lease is held by {holder}; it expires in {left:.0} s without news from them: wait, {how}"),
                ));
            }
        } else if let Some(first) = line.ahead_of(caller)
            // during a booking the line waits: its person goes first
            && line.booking_at(wall).is_none()
            && self.live(lease, now).is_none()
            && cmd != Command::Estop
            && !take
            && action != Some(LeaseCmd::Release)
        {
            let n = line.waiting.len();
            let mine =
                line.position(caller).map(|p| format!("you are number {} in line", p + 1)).unwrap_or_else(|| "join the line with action \"queue\"".into());
            return Err(refuse(
                ErrorCode::LeaseQueued,
                format!("the control lease is free, but {} is next in line ({n} waiting): {mine}", first.who.describe()),
            ));
        }
        Ok(Admission { overrides: held_by_other.map(|(holder, _)| holder), may_take })
    }

    /// `cmd/lease` with `action`, once admitted. A release, the line's and
    /// the turn's actions take effect here (`happenings` get what the
    /// handler announces and acts on); taking or keeping the lease happens
    /// through [`LeasePolicy::grant`] when [`LeaseAction::holds`].
    #[allow(clippy::too_many_arguments)]
    pub(super) fn act(
        &self,
        lease: &mut Option<Lease>,
        line: &mut Line,
        caller: &Caller,
        role: Role,
        action: LeaseCmd,
        admission: &Admission,
        now: Instant,
        wall: SystemTime,
        happenings: &mut Vec<Happening>,
    ) -> Result<LeaseAction, ProtoError> {
        match action {
            LeaseCmd::Release => {
                if let Some(l) = lease.as_ref().filter(|l| l.holder.same_holder(caller)) {
                    happenings.push(Happening::TurnEnded { holder: l.holder.describe(), why: TurnEnd::Released });
                    *lease = None;
                    self.next(lease, line, now, wall, happenings);
                }
                return Ok(LeaseAction::Released);
            }
            LeaseCmd::Take if !admission.may_take => {
                return Err(refuse(ErrorCode::AuthForbidden, "taking over the lease needs an admin token"));
            }
            LeaseCmd::Take => {
                if let Some(l) = self.live(lease.as_ref(), now).filter(|l| !l.holder.same_holder(caller)) {
                    happenings.push(Happening::TurnEnded { holder: l.holder.describe(), why: TurnEnd::TakenOverBy(caller.describe()) });
                    *lease = None;
                }
                line.waiting.retain(|w| !w.who.same_holder(caller));
            }
            // an own lease that lapsed may still be renewed: nobody took it meanwhile
            LeaseCmd::Renew if lease.as_ref().is_none_or(|l| !l.holder.same_holder(caller)) => {
                return Err(refuse(ErrorCode::LeaseNotHeld, "you do not hold the lease; acquire it first"));
            }
            LeaseCmd::Queue => {
                if self.live(lease.as_ref(), now).is_some_and(|l| l.holder.same_holder(caller)) {
                    return Ok(LeaseAction::Held);
                }
                let free = self.live(lease.as_ref(), now).is_none();
                // during a booking only its person (or an admin) is given a free lease
                let booking = line.booking_at(wall).map(|b| b.name == caller.name || role == Role::Admin);
                let first = match booking {
                    Some(mine) => mine,
                    None => line.ahead_of(caller).is_none(),
                };
                if free && first {
                    line.waiting.retain(|w| !w.who.same_holder(caller));
                    return Ok(LeaseAction::Held);
                }
                return Ok(LeaseAction::Queued(match line.position(caller) {
                    Some(p) => {
                        line.waiting[p].last_seen = now;
                        p + 1
                    }
                    None => {
                        line.waiting.push(Waiting { who: caller.clone(), role, joined: wall, last_seen: now });
                        line.waiting.len()
                    }
                }));
            }
            LeaseCmd::Leave => {
                line.waiting.retain(|w| !w.who.same_holder(caller));
                return Ok(LeaseAction::Left);
            }
            LeaseCmd::Extend { seconds } => {
                let Some(l) = lease.as_mut().filter(|l| l.turn_ends.is_some()) else {
                    return Err(refuse(
                        ErrorCode::LeaseNoTurns,
                        if self.turns() {
                            "nobody holds a turn now: nothing to extend"
                        } else {
                            "this rig has no turns ([lease] turn_s = 0): nothing to extend"
                        },
                    ));
                };
                let ends = l.turn_ends.map(|e| e.max(now) + std::time::Duration::from_secs(u64::from(seconds)));
                l.turn_ends = ends;
                let left = l.turn_left_s(now).unwrap_or(0.0);
                // the warnings still ahead are given again
                l.warned = self.warn_s.iter().filter(|w| left <= **w).count();
                return Ok(LeaseAction::Extended);
            }
            LeaseCmd::End => {
                if let Some(l) = lease.take() {
                    happenings.push(Happening::TurnEnded { holder: l.holder.describe(), why: TurnEnd::EndedBy(caller.describe()) });
                }
                self.next(lease, line, now, wall, happenings);
                return Ok(LeaseAction::Ended);
            }
            LeaseCmd::Acquire | LeaseCmd::Renew => {}
        }
        Ok(if admission.overrides.is_some() { LeaseAction::TookOver } else { LeaseAction::Held })
    }

    /// After an accepted `cmd`: the caller holds (or renews) the lease,
    /// unless it was an emergency stop. A new holder begins a turn and
    /// leaves the line.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn grant(
        &self,
        lease: &mut Option<Lease>,
        line: &mut Line,
        cmd: Command,
        caller: &Caller,
        role: Role,
        now: Instant,
        wall: SystemTime,
        happenings: &mut Vec<Happening>,
    ) {
        if cmd == Command::Estop {
            return;
        }
        if let Some(l) = lease.as_mut().filter(|l| l.holder.same_holder(caller)) {
            l.last_seen = now;
            l.holder = caller.clone();
            return;
        }
        // a lapsed turn someone else takes before the tick ended it: it ends now
        if let Some(l) = lease.as_ref().filter(|_| self.turns()) {
            happenings.push(Happening::TurnEnded { holder: l.holder.describe(), why: TurnEnd::Silent });
        }
        line.waiting.retain(|w| !w.who.same_holder(caller));
        *lease = Some(self.turn_for(caller.clone(), role, now, line, wall));
    }

    /// A new holding: a turn of `turn_s` (turns on), at most to the end of
    /// the booking it is held in.
    fn turn_for(&self, holder: Caller, role: Role, now: Instant, line: &Line, wall: SystemTime) -> Lease {
        let booking_left = line.booking_at(wall).map(|b| std::time::Duration::from_millis(b.to_unix_ms.saturating_sub(ms(wall))));
        let turn = self.turns().then(|| std::time::Duration::from_secs_f64(self.turn_s));
        let length = match (turn, booking_left) {
            (Some(t), Some(b)) => Some(t.min(b)),
            (t, b) => t.or(b),
        };
        let turn_ends = length.map(|d| now + d);
        // warnings already inside a turn shorter than them are not given
        let warned = length.map_or(0, |d| self.warn_s.iter().filter(|w| **w >= d.as_secs_f64()).count());
        Lease { holder, role, last_seen: now, turn_ends, warned }
    }

    /// A free lease to the first in line, if anyone waits; during a booking,
    /// only to its person, from wherever they are in line.
    fn next(&self, lease: &mut Option<Lease>, line: &mut Line, now: Instant, wall: SystemTime, happenings: &mut Vec<Happening>) {
        if lease.is_some() || line.waiting.is_empty() {
            return;
        }
        let k = match line.booking_at(wall) {
            Some(b) => match line.waiting.iter().position(|w| w.who.name == b.name) {
                Some(k) => k,
                None => return,
            },
            None => 0,
        };
        let w = line.waiting.remove(k);
        happenings.push(Happening::Granted { holder: w.who.describe(), name: w.who.name.clone() });
        *lease = Some(self.turn_for(w.who, w.role, now, line, wall));
    }

    /// What time did (the handler calls it at 1 Hz, and before each
    /// command): bookings that ended or began, turns that ran out or went
    /// silent end, warnings fall due, silent places in line are freed, and a
    /// free lease goes to the next in line. Without turns and with nobody
    /// waiting, a lapsed lease stays its holder's to renew.
    pub(super) fn tick(&self, lease: &mut Option<Lease>, line: &mut Line, now: Instant, wall: SystemTime) -> Vec<Happening> {
        let mut out = vec![];
        let gone: Vec<String> =
            line.waiting.iter().filter(|w| now.saturating_duration_since(w.last_seen).as_secs_f64() >= self.timeout_s).map(|w| w.who.describe()).collect();
        line.waiting.retain(|w| now.saturating_duration_since(w.last_seen).as_secs_f64() < self.timeout_s);
        out.extend(gone.into_iter().map(|who| Happening::LeftLine { who }));
        // bookings over: the booked holding ends with them
        let t = ms(wall);
        for b in line.booked.iter().filter(|b| b.to_unix_ms <= t) {
            out.push(Happening::BookingEnded { name: b.name.clone() });
            if let Some(l) = lease.as_ref().filter(|l| l.holder.name == b.name && l.role != Role::Admin) {
                out.push(Happening::TurnEnded { holder: l.holder.describe(), why: TurnEnd::BookingOver });
                *lease = None;
            }
        }
        line.booked.retain(|b| b.to_unix_ms > t);
        // a booking on: announced once; whoever else holds the lease gives it up
        if let Some(b) = line.booked.iter_mut().find(|b| b.from_unix_ms <= t && t < b.to_unix_ms && !b.began) {
            b.began = true;
            out.push(Happening::BookingBegan { name: b.name.clone(), until: rfc3339(b.to_unix_ms) });
        }
        if let Some(b) = line.booking_at(wall) {
            if let Some(l) = lease.as_ref().filter(|l| l.holder.name != b.name && l.role != Role::Admin) {
                out.push(Happening::TurnEnded { holder: l.holder.describe(), why: TurnEnd::Booked(b.name.clone()) });
                *lease = None;
            }
        }
        if let Some(l) = lease.as_mut() {
            let left = l.turn_left_s(now);
            if left.is_some_and(|t| t <= 0.0) {
                out.push(Happening::TurnEnded { holder: l.holder.describe(), why: TurnEnd::TimeUp });
                *lease = None;
            } else if l.age_s(now) >= self.timeout_s && (self.turns() || !line.waiting.is_empty()) {
                out.push(Happening::TurnEnded { holder: l.holder.describe(), why: TurnEnd::Silent });
                *lease = None;
            } else if let Some(left) = left {
                let mut due = self.warn_s;
                due.sort_by(|a, b| b.total_cmp(a));
                while l.warned < due.len() && left <= due[l.warned] {
                    out.push(Happening::Warning { holder: l.holder.describe(), left_s: due[l.warned] });
                    l.warned += 1;
                }
            }
        }
        self.next(lease, line, now, wall, &mut out);
        out
    }

    /// The live lease as the `state` stream shows it.
    pub(super) fn state(&self, lease: Option<&Lease>, now: Instant) -> Option<LeaseState> {
        self.live(lease, now).map(|l| LeaseState {
            holder: l.holder.name.clone(),
            authenticated: l.holder.token,
            via: l.holder.interface,
            host: l.holder.host.clone(),
            description: l.holder.describe(),
            role: l.role.as_str().into(),
            expires_in_s: (self.timeout_s - l.age_s(now)).max(0.0),
            turn_left_s: l.turn_left_s(now),
        })
    }

    /// The line as the `state` stream shows it, with each one's expected
    /// wait when the rig has turns.
    pub(super) fn queue(&self, lease: Option<&Lease>, line: &Line, now: Instant, wall: SystemTime) -> Vec<QueueEntry> {
        let holder_left = self.live(lease, now).and_then(|l| l.turn_left_s(now)).unwrap_or(0.0);
        line.waiting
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

#[cfg(test)]
mod tests {
    use super::*;
    use fingerlab_proto::Interface;
    use std::time::Duration;

    const TOKENS: LeasePolicy = LeasePolicy { timeout_s: 10.0, tokens_required: true, turn_s: 0.0, warn_s: [300.0, 60.0] };
    const OPEN: LeasePolicy = LeasePolicy { timeout_s: 10.0, tokens_required: false, turn_s: 0.0, warn_s: [300.0, 60.0] };
    /// Turns of 100 s, warnings at 30 and 10 s left.
    const TURNS: LeasePolicy = LeasePolicy { timeout_s: 10.0, tokens_required: true, turn_s: 100.0, warn_s: [10.0, 30.0] };

    fn person(name: &str, role: Role) -> Caller {
        Caller { token: true, role: Some(role), ..Caller::internal(name) }
    }

    fn anonymous(name: &str, interface: Interface, host: &str) -> Caller {
        Caller { interface, host: Some(host.into()), ..Caller::internal(name) }
    }

    /// The lease and its line, changed as the handler changes them.
    #[derive(Default)]
    struct Rig {
        lease: Option<Lease>,
        line: Line,
        said: Vec<Happening>,
    }

    /// `caller` sends `cmd` (with `action` for cmd/lease) at `now`, and the rig changes as the handler would change it.
    fn send(p: &LeasePolicy, rig: &mut Rig, caller: &Caller, cmd: Command, action: Option<LeaseCmd>, now: Instant) -> Result<Option<LeaseAction>, ProtoError> {
        let role = caller.role.unwrap_or(Role::Viewer);
        let admission = p.admit(rig.lease.as_ref(), &rig.line, caller, role, cmd, action, now, SystemTime::now())?;
        let done = match action {
            Some(a) => Some(p.act(&mut rig.lease, &mut rig.line, caller, role, a, &admission, now, SystemTime::now(), &mut rig.said)?),
            None => None,
        };
        if done.is_none_or(LeaseAction::holds) {
            p.grant(&mut rig.lease, &mut rig.line, cmd, caller, role, now, SystemTime::now(), &mut rig.said);
        }
        Ok(done)
    }

    fn holder(p: &LeasePolicy, rig: &Rig, now: Instant) -> Option<String> {
        p.state(rig.lease.as_ref(), now).map(|s| s.holder)
    }

    #[test]
    fn a_lease_held_by_one_refuses_another() {
        let t0 = Instant::now();
        let (ada, bob) = (person("ada", Role::Operator), person("bob", Role::Operator));
        let mut rig = Rig::default();
        send(&TOKENS, &mut rig, &ada, Command::Gains, None, t0).unwrap();
        let e = send(&TOKENS, &mut rig, &bob, Command::Gains, None, t0 + Duration::from_secs(1)).unwrap_err();
        assert_eq!(e.code, ErrorCode::LeaseHeld);
        assert!(e.message.contains("held by ada via zenoh; it expires in 9 s"), "{}", e.message);
        assert!(e.message.contains("ask an admin"), "{}", e.message);
        assert_eq!(holder(&TOKENS, &rig, t0), Some("ada".into()));
    }

    #[test]
    fn the_same_holder_renews_by_writing() {
        let t0 = Instant::now();
        let ada = person("ada", Role::Operator);
        let mut rig = Rig::default();
        send(&TOKENS, &mut rig, &ada, Command::Gains, None, t0).unwrap();
        // the same token from another interface is the same holder
        let ada_http = Caller { interface: Interface::Http, ..ada.clone() };
        send(&TOKENS, &mut rig, &ada_http, Command::Method, None, t0 + Duration::from_secs(8)).unwrap();
        assert_eq!(send(&TOKENS, &mut rig, &ada, Command::Lease, Some(LeaseCmd::Renew), t0 + Duration::from_secs(16)).unwrap(), Some(LeaseAction::Held));
        let s = TOKENS.state(rig.lease.as_ref(), t0 + Duration::from_secs(17)).unwrap();
        assert_eq!((s.holder.as_str(), s.expires_in_s.round()), ("ada", 9.0));
    }

    #[test]
    fn without_a_token_the_holder_is_a_name_from_one_interface_and_host() {
        let t0 = Instant::now();
        let me = anonymous("root@vm", Interface::Zenoh, "vm");
        let mut rig = Rig::default();
        send(&TOKENS, &mut rig, &me, Command::Gains, None, t0).unwrap();
        for other in [anonymous("root@vm", Interface::Http, "vm"), anonymous("root@vm", Interface::Zenoh, "pc"), person("root@vm", Role::Operator)] {
            let e = TOKENS.admit(rig.lease.as_ref(), &rig.line, &other, Role::Operator, Command::Gains, None, t0, SystemTime::now()).unwrap_err();
            assert_eq!(e.code, ErrorCode::LeaseHeld, "{other:?}");
        }
        assert!(TOKENS.admit(rig.lease.as_ref(), &rig.line, &me, Role::Operator, Command::Gains, None, t0, SystemTime::now()).is_ok());
    }

    #[test]
    fn expiry_frees_the_lease() {
        let t0 = Instant::now();
        let (ada, bob) = (person("ada", Role::Operator), person("bob", Role::Operator));
        let mut rig = Rig::default();
        send(&TOKENS, &mut rig, &ada, Command::Gains, None, t0).unwrap();
        let later = t0 + Duration::from_secs(10);
        assert_eq!(holder(&TOKENS, &rig, later), None);
        assert_eq!(send(&TOKENS, &mut rig, &bob, Command::Lease, Some(LeaseCmd::Acquire), later).unwrap(), Some(LeaseAction::Held));
        assert_eq!(holder(&TOKENS, &rig, later), Some("bob".into()));
    }

    #[test]
    fn an_emergency_stop_passes_a_held_lease_and_takes_nothing() {
        let t0 = Instant::now();
        let (ada, bob) = (person("ada", Role::Operator), person("bob", Role::Operator));
        let mut rig = Rig::default();
        send(&TOKENS, &mut rig, &ada, Command::Gains, None, t0).unwrap();
        let a = TOKENS.admit(rig.lease.as_ref(), &rig.line, &bob, Role::Operator, Command::Estop, None, t0, SystemTime::now()).unwrap();
        assert_eq!(a.overrides.as_deref(), Some("ada via zenoh"));
        send(&TOKENS, &mut rig, &bob, Command::Estop, None, t0).unwrap();
        assert_eq!(holder(&TOKENS, &rig, t0), Some("ada".into()));
        // nor does an emergency stop on a free lease take it
        let mut free = Rig::default();
        send(&TOKENS, &mut free, &bob, Command::Estop, None, t0).unwrap();
        assert!(free.lease.is_none());
    }

    #[test]
    fn an_admin_takes_over_and_an_operator_may_not() {
        let t0 = Instant::now();
        let (ada, bob, root) = (person("ada", Role::Operator), person("bob", Role::Operator), person("root", Role::Admin));
        let mut rig = Rig::default();
        send(&TOKENS, &mut rig, &ada, Command::Gains, None, t0).unwrap();
        let e = send(&TOKENS, &mut rig, &bob, Command::Lease, Some(LeaseCmd::Take), t0).unwrap_err();
        assert_eq!((e.code, e.message.as_str()), (ErrorCode::AuthForbidden, "taking over the lease needs an admin token"));
        assert_eq!(send(&TOKENS, &mut rig, &root, Command::Lease, Some(LeaseCmd::Take), t0).unwrap(), Some(LeaseAction::TookOver));
        assert_eq!(holder(&TOKENS, &rig, t0), Some("root".into()));
        // an operator may not take even a free lease
        let mut free = Rig::default();
        let e = send(&TOKENS, &mut free, &bob, Command::Lease, Some(LeaseCmd::Take), t0).unwrap_err();
        assert_eq!(e.code, ErrorCode::AuthForbidden);
        assert!(free.lease.is_none());
    }

    #[test]
    fn without_tokens_anyone_takes_over() {
        let t0 = Instant::now();
        let (me, you) = (anonymous("me", Interface::Zenoh, "a"), anonymous("you", Interface::Http, "b"));
        let mut rig = Rig::default();
        send(&OPEN, &mut rig, &me, Command::Gains, None, t0).unwrap();
        let e = send(&OPEN, &mut rig, &you, Command::Gains, None, t0).unwrap_err();
        assert_eq!(e.code, ErrorCode::LeaseHeld);
        assert!(e.message.contains("take it over yourself"), "{}", e.message);
        assert_eq!(send(&OPEN, &mut rig, &you, Command::Lease, Some(LeaseCmd::Take), t0).unwrap(), Some(LeaseAction::TookOver));
        assert_eq!(holder(&OPEN, &rig, t0), Some("you".into()));
    }

    #[test]
    fn only_the_holder_releases() {
        let t0 = Instant::now();
        let (ada, bob) = (person("ada", Role::Operator), person("bob", Role::Operator));
        let mut rig = Rig::default();
        send(&TOKENS, &mut rig, &ada, Command::Gains, None, t0).unwrap();
        let e = send(&TOKENS, &mut rig, &bob, Command::Lease, Some(LeaseCmd::Release), t0).unwrap_err();
        assert_eq!(e.code, ErrorCode::LeaseHeld);
        assert_eq!(holder(&TOKENS, &rig, t0), Some("ada".into()));
        assert_eq!(send(&TOKENS, &mut rig, &ada, Command::Lease, Some(LeaseCmd::Release), t0).unwrap(), Some(LeaseAction::Released));
        assert!(rig.lease.is_none());
        // a release of a free lease is accepted and changes nothing
        assert_eq!(send(&TOKENS, &mut rig, &bob, Command::Lease, Some(LeaseCmd::Release), t0).unwrap(), Some(LeaseAction::Released));
        assert!(rig.lease.is_none());
    }

    #[test]
    fn renewing_needs_the_lease() {
        let t0 = Instant::now();
        let (ada, bob) = (person("ada", Role::Operator), person("bob", Role::Operator));
        let mut rig = Rig::default();
        let e = send(&TOKENS, &mut rig, &ada, Command::Lease, Some(LeaseCmd::Renew), t0).unwrap_err();
        assert_eq!(e.code, ErrorCode::LeaseNotHeld);
        send(&TOKENS, &mut rig, &ada, Command::Lease, Some(LeaseCmd::Acquire), t0).unwrap();
        // after expiry bob may act, but not renew what he never held
        let later = t0 + Duration::from_secs(11);
        let e = send(&TOKENS, &mut rig, &bob, Command::Lease, Some(LeaseCmd::Renew), later).unwrap_err();
        assert_eq!(e.code, ErrorCode::LeaseNotHeld);
        // ada's lapsed lease is still hers to renew while nobody took it
        assert_eq!(send(&TOKENS, &mut rig, &ada, Command::Lease, Some(LeaseCmd::Renew), later).unwrap(), Some(LeaseAction::Held));
    }

    fn names(p: &LeasePolicy, rig: &Rig, now: Instant) -> Vec<String> {
        p.queue(rig.lease.as_ref(), &rig.line, now, SystemTime::now()).into_iter().map(|q| q.name).collect()
    }

    #[test]
    fn a_busy_rig_puts_callers_in_line_and_a_release_hands_the_lease_to_the_first() {
        let t0 = Instant::now();
        let (ada, bob, cyd) = (person("ada", Role::Operator), person("bob", Role::Operator), person("cyd", Role::Operator));
        let mut rig = Rig::default();
        send(&TOKENS, &mut rig, &ada, Command::Gains, None, t0).unwrap();
        assert_eq!(send(&TOKENS, &mut rig, &bob, Command::Lease, Some(LeaseCmd::Queue), t0).unwrap(), Some(LeaseAction::Queued(1)));
        assert_eq!(send(&TOKENS, &mut rig, &cyd, Command::Lease, Some(LeaseCmd::Queue), t0).unwrap(), Some(LeaseAction::Queued(2)));
        // asking again keeps the place
        assert_eq!(send(&TOKENS, &mut rig, &bob, Command::Lease, Some(LeaseCmd::Queue), t0).unwrap(), Some(LeaseAction::Queued(1)));
        assert_eq!(names(&TOKENS, &rig, t0), ["bob", "cyd"]);
        // in line is not holding: writes are still refused
        assert_eq!(send(&TOKENS, &mut rig, &bob, Command::Gains, None, t0).unwrap_err().code, ErrorCode::LeaseHeld);
        send(&TOKENS, &mut rig, &ada, Command::Lease, Some(LeaseCmd::Release), t0).unwrap();
        assert_eq!(holder(&TOKENS, &rig, t0), Some("bob".into()));
        assert_eq!(names(&TOKENS, &rig, t0), ["cyd"]);
        assert!(rig.said.contains(&Happening::TurnEnded { holder: "ada via zenoh".into(), why: TurnEnd::Released }), "{:?}", rig.said);
        assert!(rig.said.contains(&Happening::Granted { holder: "bob via zenoh".into(), name: "bob".into() }), "{:?}", rig.said);
        // cyd leaves; the line is empty
        assert_eq!(send(&TOKENS, &mut rig, &cyd, Command::Lease, Some(LeaseCmd::Leave), t0).unwrap(), Some(LeaseAction::Left));
        assert!(rig.line.is_empty());
    }

    #[test]
    fn a_free_lease_waits_for_the_first_in_line_and_a_silent_place_is_freed() {
        let t0 = Instant::now();
        let (ada, bob, cyd) = (person("ada", Role::Operator), person("bob", Role::Operator), person("cyd", Role::Operator));
        let mut rig = Rig::default();
        send(&TOKENS, &mut rig, &ada, Command::Gains, None, t0).unwrap();
        send(&TOKENS, &mut rig, &bob, Command::Lease, Some(LeaseCmd::Queue), t0).unwrap();
        let t1 = t0 + Duration::from_secs(5);
        send(&TOKENS, &mut rig, &cyd, Command::Lease, Some(LeaseCmd::Queue), t1).unwrap();
        // ada goes silent: at the tick after her timeout bob is given the lease, cyd stays in line
        let t2 = t0 + Duration::from_secs(10);
        let said = TOKENS.tick(&mut rig.lease, &mut rig.line, t2, SystemTime::now());
        assert_eq!(
            said,
            [
                Happening::LeftLine { who: "bob via zenoh".into() },
                Happening::TurnEnded { holder: "ada via zenoh".into(), why: TurnEnd::Silent },
                Happening::Granted { holder: "cyd via zenoh".into(), name: "cyd".into() }
            ],
            "bob sent nothing for 10 s either: his place is freed, so cyd is next"
        );
        assert_eq!(holder(&TOKENS, &rig, t2), Some("cyd".into()));
        // while someone waits, a free lease is theirs: another's write is refused with lease.queued
        let mut rig = Rig::default();
        send(&TOKENS, &mut rig, &ada, Command::Gains, None, t0).unwrap();
        send(&TOKENS, &mut rig, &bob, Command::Lease, Some(LeaseCmd::Queue), t0 + Duration::from_secs(9)).unwrap();
        let t3 = t0 + Duration::from_secs(10);
        let e = send(&TOKENS, &mut rig, &cyd, Command::Gains, None, t3).unwrap_err();
        assert_eq!(e.code, ErrorCode::LeaseQueued);
        assert!(e.message.contains("bob via zenoh is next in line (1 waiting)"), "{}", e.message);
        // bob writes before the tick: he holds it and leaves the line
        send(&TOKENS, &mut rig, &bob, Command::Gains, None, t3).unwrap();
        assert_eq!(holder(&TOKENS, &rig, t3), Some("bob".into()));
        assert!(rig.line.is_empty());
        // an emergency stop passes a line too
        send(&TOKENS, &mut rig, &cyd, Command::Lease, Some(LeaseCmd::Queue), t3).unwrap();
        assert!(send(&TOKENS, &mut rig, &ada, Command::Estop, None, t3 + Duration::from_secs(20)).is_ok());
    }

    #[test]
    fn without_turns_and_nobody_waiting_a_lapsed_lease_stays_renewable() {
        let t0 = Instant::now();
        let ada = person("ada", Role::Operator);
        let mut rig = Rig::default();
        send(&TOKENS, &mut rig, &ada, Command::Gains, None, t0).unwrap();
        assert!(TOKENS.tick(&mut rig.lease, &mut rig.line, t0 + Duration::from_secs(30), SystemTime::now()).is_empty());
        assert_eq!(send(&TOKENS, &mut rig, &ada, Command::Lease, Some(LeaseCmd::Renew), t0 + Duration::from_secs(31)).unwrap(), Some(LeaseAction::Held));
    }

    #[test]
    fn a_turn_warns_twice_then_ends_and_the_next_begins_a_whole_turn() {
        let t0 = Instant::now();
        let (ada, bob) = (person("ada", Role::Operator), person("bob", Role::Operator));
        let mut rig = Rig::default();
        let at = |s: u64| t0 + Duration::from_secs(s);
        send(&TURNS, &mut rig, &ada, Command::Gains, None, t0).unwrap();
        send(&TURNS, &mut rig, &bob, Command::Lease, Some(LeaseCmd::Queue), t0).unwrap();
        assert_eq!(TURNS.state(rig.lease.as_ref(), t0).unwrap().turn_left_s, Some(100.0));
        let q = TURNS.queue(rig.lease.as_ref(), &rig.line, at(5), SystemTime::now());
        assert_eq!(q[0].expected_wait_s, Some(95.0));
        let mut said = vec![];
        for s in (1..=100).step_by(1) {
            // both keep in touch
            send(&TURNS, &mut rig, &ada, Command::Lease, Some(LeaseCmd::Renew), at(s)).unwrap();
            send(&TURNS, &mut rig, &bob, Command::Lease, Some(LeaseCmd::Queue), at(s)).ok();
            said.extend(TURNS.tick(&mut rig.lease, &mut rig.line, at(s), SystemTime::now()));
        }
        assert_eq!(
            said,
            [
                Happening::Warning { holder: "ada via zenoh".into(), left_s: 30.0 },
                Happening::Warning { holder: "ada via zenoh".into(), left_s: 10.0 },
                Happening::TurnEnded { holder: "ada via zenoh".into(), why: TurnEnd::TimeUp },
                Happening::Granted { holder: "bob via zenoh".into(), name: "bob".into() },
            ]
        );
        assert_eq!(TURNS.state(rig.lease.as_ref(), at(100)).unwrap().turn_left_s, Some(100.0));
        // ada's writes are now refused: the turn is bob's
        assert_eq!(send(&TURNS, &mut rig, &ada, Command::Gains, None, at(101)).unwrap_err().code, ErrorCode::LeaseHeld);
    }

    #[test]
    fn an_admin_extends_and_ends_a_turn_and_an_operator_may_not() {
        let t0 = Instant::now();
        let (ada, bob, root) = (person("ada", Role::Operator), person("bob", Role::Operator), person("root", Role::Admin));
        let mut rig = Rig::default();
        send(&TURNS, &mut rig, &ada, Command::Gains, None, t0).unwrap();
        send(&TURNS, &mut rig, &bob, Command::Lease, Some(LeaseCmd::Queue), t0).unwrap();
        let e = send(&TURNS, &mut rig, &ada, Command::Lease, Some(LeaseCmd::Extend { seconds: 60 }), t0).unwrap_err();
        assert_eq!(e.code, ErrorCode::AuthForbidden);
        let t1 = t0 + Duration::from_secs(95);
        let mut said = vec![];
        for s in 1..=95 {
            let at = t0 + Duration::from_secs(s);
            send(&TURNS, &mut rig, &ada, Command::Lease, Some(LeaseCmd::Renew), at).unwrap();
            send(&TURNS, &mut rig, &bob, Command::Lease, Some(LeaseCmd::Queue), at).unwrap();
            said.extend(TURNS.tick(&mut rig.lease, &mut rig.line, at, SystemTime::now()));
        }
        assert_eq!(said.len(), 2, "both warnings: {said:?}");
        assert_eq!(send(&TURNS, &mut rig, &root, Command::Lease, Some(LeaseCmd::Extend { seconds: 60 }), t1).unwrap(), Some(LeaseAction::Extended));
        // the admin did not take the lease by extending it
        assert_eq!(holder(&TURNS, &rig, t1), Some("ada".into()));
        assert_eq!(TURNS.state(rig.lease.as_ref(), t1).unwrap().turn_left_s, Some(65.0));
        // 65 s left: the 30 s and 10 s warnings are due again
        let mut said = vec![];
        for s in 96..=130 {
            let at = t0 + Duration::from_secs(s);
            send(&TURNS, &mut rig, &ada, Command::Lease, Some(LeaseCmd::Renew), at).unwrap();
            send(&TURNS, &mut rig, &bob, Command::Lease, Some(LeaseCmd::Queue), at).unwrap();
            said.extend(TURNS.tick(&mut rig.lease, &mut rig.line, at, SystemTime::now()));
        }
        assert_eq!(said, [Happening::Warning { holder: "ada via zenoh".into(), left_s: 30.0 }]);
        rig.said.clear();
        assert_eq!(send(&TURNS, &mut rig, &root, Command::Lease, Some(LeaseCmd::End), t0 + Duration::from_secs(131)).unwrap(), Some(LeaseAction::Ended));
        assert_eq!(
            rig.said,
            [
                Happening::TurnEnded { holder: "ada via zenoh".into(), why: TurnEnd::EndedBy("root via zenoh".into()) },
                Happening::Granted { holder: "bob via zenoh".into(), name: "bob".into() }
            ]
        );
        // without turns there is nothing to extend
        let mut plain = Rig::default();
        send(&TOKENS, &mut plain, &ada, Command::Gains, None, t0).unwrap();
        assert_eq!(send(&TOKENS, &mut plain, &root, Command::Lease, Some(LeaseCmd::Extend { seconds: 5 }), t0).unwrap_err().code, ErrorCode::LeaseNoTurns);
    }

    #[test]
    fn the_line_kept_on_disk_reads_back_as_the_same_people_in_the_same_order() {
        let t0 = Instant::now();
        let mut rig = Rig::default();
        let ada = Caller { client: Some("lab-pc".into()), host: Some("10.0.0.7".into()), interface: Interface::Http, ..person("ada", Role::Operator) };
        let anon = anonymous("me", Interface::Zenoh, "vm");
        send(&TOKENS, &mut rig, &person("root", Role::Admin), Command::Gains, None, t0).unwrap();
        send(&TOKENS, &mut rig, &ada, Command::Lease, Some(LeaseCmd::Queue), t0).unwrap();
        send(&TOKENS, &mut rig, &anon, Command::Lease, Some(LeaseCmd::Queue), t0).unwrap();
        let saved = rig.line.saved();
        let text = serde_json::to_string(&saved).unwrap();
        let back = Line::restored(serde_json::from_str(&text).unwrap(), vec![], 0, t0);
        assert_eq!(back.saved(), saved);
        assert_eq!(back.position(&ada), Some(0));
        assert_eq!(back.position(&anon), Some(1));
        assert!(!text.contains("token\""), "{text}");
    }

    #[test]
    fn a_booking_keeps_the_lease_for_its_person_and_the_line_resumes_after_it() {
        let (t0, w0) = (Instant::now(), SystemTime::now());
        let at = |k: u64| (t0 + Duration::from_secs(k), w0 + Duration::from_secs(k));
        let (ada, bob, cyd, root) = (person("ada", Role::Operator), person("bob", Role::Operator), person("cyd", Role::Operator), person("root", Role::Admin));
        let mut rig = Rig::default();
        let id = rig.line.book("cyd", w0 + Duration::from_secs(10), w0 + Duration::from_secs(20), "root via zenoh", w0).unwrap();
        // overlapping, or over already: refused
        assert_eq!(rig.line.book("ada", w0 + Duration::from_secs(15), w0 + Duration::from_secs(30), "root", w0).unwrap_err().code, ErrorCode::BookOverlap);
        assert_eq!(
            rig.line.book("ada", w0 - Duration::from_secs(30), w0 - Duration::from_secs(20), "root", w0).unwrap_err().code,
            ErrorCode::Invalid("book.in_the_past")
        );
        let mut said = vec![];
        // ada holds before the booking, bob waits
        let (n, w) = at(0);
        let act = |rig: &mut Rig, who: &Caller, cmd: Command, action: Option<LeaseCmd>, (n, w): (Instant, SystemTime)| {
            let role = who.role.unwrap();
            let a = TURNS.admit(rig.lease.as_ref(), &rig.line, who, role, cmd, action, n, w)?;
            let done = match action {
                Some(x) => Some(TURNS.act(&mut rig.lease, &mut rig.line, who, role, x, &a, n, w, &mut rig.said)?),
                None => None,
            };
            if done.is_none_or(LeaseAction::holds) {
                TURNS.grant(&mut rig.lease, &mut rig.line, cmd, who, role, n, w, &mut rig.said);
            }
            Ok::<_, ProtoError>(done)
        };
        act(&mut rig, &ada, Command::Gains, None, (n, w)).unwrap();
        act(&mut rig, &bob, Command::Lease, Some(LeaseCmd::Queue), (n, w)).unwrap();
        for k in 1..=10 {
            let (n, w) = at(k);
            act(&mut rig, &ada, Command::Lease, Some(LeaseCmd::Renew), (n, w)).ok();
            act(&mut rig, &bob, Command::Lease, Some(LeaseCmd::Queue), (n, w)).unwrap();
            said.extend(TURNS.tick(&mut rig.lease, &mut rig.line, n, w));
        }
        // at 10 s the booking begins: ada's turn ends, bob is not given the lease
        assert_eq!(
            said,
            [
                Happening::BookingBegan { name: "cyd".into(), until: rfc3339(ms(w0 + Duration::from_secs(20))) },
                Happening::TurnEnded { holder: "ada via zenoh".into(), why: TurnEnd::Booked("cyd".into()) },
            ]
        );
        assert!(rig.lease.is_none());
        let e = act(&mut rig, &bob, Command::Gains, None, at(11)).unwrap_err();
        assert_eq!(e.code, ErrorCode::LeaseReserved);
        assert!(e.message.contains("booked for cyd until"), "{}", e.message);
        // an admin may; an emergency stop passes
        let (n, w) = at(11);
        assert!(TURNS.admit(rig.lease.as_ref(), &rig.line, &root, Role::Admin, Command::Gains, None, n, w).is_ok());
        assert!(act(&mut rig, &ada, Command::Estop, None, at(11)).is_ok());
        // cyd takes it: a holding to the end of the booking (shorter than a turn)
        act(&mut rig, &cyd, Command::Gains, None, at(11)).unwrap();
        assert_eq!(TURNS.state(rig.lease.as_ref(), at(11).0).unwrap().turn_left_s, Some(9.0));
        said.clear();
        for k in 12..=20 {
            let (n, w) = at(k);
            act(&mut rig, &cyd, Command::Lease, Some(LeaseCmd::Renew), (n, w)).ok();
            act(&mut rig, &bob, Command::Lease, Some(LeaseCmd::Queue), (n, w)).unwrap();
            said.extend(TURNS.tick(&mut rig.lease, &mut rig.line, n, w));
        }
        // the booking ends: cyd's holding with it, and bob (first in line) is next
        assert!(said.contains(&Happening::BookingEnded { name: "cyd".into() }), "{said:?}");
        assert!(said.contains(&Happening::Granted { holder: "bob via zenoh".into(), name: "bob".into() }), "{said:?}");
        assert_eq!(holder(&TURNS, &rig, at(20).0), Some("bob".into()));
        assert!(rig.line.bookings(at(20).1).is_empty());
        // cancelling
        let id2 = rig.line.book("ada", w0 + Duration::from_secs(100), w0 + Duration::from_secs(200), "root", w0).unwrap();
        assert!(id2 > id);
        assert_eq!(rig.line.bookings(w0)[0].for_name, "ada");
        assert_eq!(rig.line.cancel(id2).unwrap(), "ada");
        assert_eq!(rig.line.cancel(id2).unwrap_err().code, ErrorCode::BookNotFound);
    }
}
