//! What time does to the lease: a new holding's turn, the lease handed on
//! to the next in line, and the tick that ends bookings and turns, gives
//! warnings and frees silent places.

use std::time::{Instant, SystemTime};

use fingerlab_proto::Role;

use super::{Lease, LeaseEvent, LeasePolicy, Queue, TurnEnd, ms, rfc3339};
use crate::auth::Caller;

impl LeasePolicy {
    /// A new holding: a turn of `turn_s` (turns on), at most to the end of
    /// the booking it is held in.
    pub(super) fn turn_for(&self, holder: Caller, role: Role, now: Instant, queue: &Queue, wall: SystemTime) -> Lease {
        let booking_left = queue.booking_at(wall).map(|b| std::time::Duration::from_millis(b.to_unix_ms.saturating_sub(ms(wall))));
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
    pub(super) fn next(&self, lease: &mut Option<Lease>, queue: &mut Queue, now: Instant, wall: SystemTime, events: &mut Vec<LeaseEvent>) {
        if lease.is_some() || queue.waiting.is_empty() {
            return;
        }
        let k = match queue.booking_at(wall) {
            Some(b) => match queue.waiting.iter().position(|w| w.who.name == b.name) {
                Some(k) => k,
                None => return,
            },
            None => 0,
        };
        let w = queue.waiting.remove(k);
        events.push(LeaseEvent::Granted { holder: w.who.describe(), name: w.who.name.clone() });
        *lease = Some(self.turn_for(w.who, w.role, now, queue, wall));
    }

    /// What time did (the handler calls it at 1 Hz, and before each
    /// command): bookings that ended or began, turns that ran out or went
    /// silent end, warnings fall due, silent places in line are freed, and a
    /// free lease goes to the next in line. Without turns and with nobody
    /// waiting, a lapsed lease stays its holder's to renew.
    pub(in crate::handler) fn tick(&self, lease: &mut Option<Lease>, queue: &mut Queue, now: Instant, wall: SystemTime) -> Vec<LeaseEvent> {
        let mut out = vec![];
        let gone: Vec<String> =
            queue.waiting.iter().filter(|w| now.saturating_duration_since(w.last_seen).as_secs_f64() >= self.timeout_s).map(|w| w.who.describe()).collect();
        queue.waiting.retain(|w| now.saturating_duration_since(w.last_seen).as_secs_f64() < self.timeout_s);
        out.extend(gone.into_iter().map(|who| LeaseEvent::LeftQueue { who }));
        // bookings over: the booked holding ends with them
        let t = ms(wall);
        for b in queue.booked.iter().filter(|b| b.to_unix_ms <= t) {
            out.push(LeaseEvent::BookingEnded { name: b.name.clone() });
            if let Some(l) = lease.as_ref().filter(|l| l.holder.name == b.name && l.role != Role::Admin) {
                out.push(LeaseEvent::TurnEnded { holder: l.holder.describe(), why: TurnEnd::BookingOver });
                *lease = None;
            }
        }
        queue.booked.retain(|b| b.to_unix_ms > t);
        // a booking on: announced once; whoever else holds the lease gives it up
        if let Some(b) = queue.booked.iter_mut().find(|b| b.from_unix_ms <= t && t < b.to_unix_ms && !b.began) {
            b.began = true;
            out.push(LeaseEvent::BookingBegan { name: b.name.clone(), until: rfc3339(b.to_unix_ms) });
        }
        if let Some(b) = queue.booking_at(wall) {
            if let Some(l) = lease.as_ref().filter(|l| l.holder.name != b.name && l.role != Role::Admin) {
                out.push(LeaseEvent::TurnEnded { holder: l.holder.describe(), why: TurnEnd::Booked(b.name.clone()) });
                *lease = None;
            }
        }
        if let Some(l) = lease.as_mut() {
            let left = l.turn_left_s(now);
            if left.is_some_and(|t| t <= 0.0) {
                out.push(LeaseEvent::TurnEnded { holder: l.holder.describe(), why: TurnEnd::TimeUp });
                *lease = None;
            } else if l.age_s(now) >= self.timeout_s && (self.turns() || !queue.waiting.is_empty()) {
                out.push(LeaseEvent::TurnEnded { holder: l.holder.describe(), why: TurnEnd::Silent });
                *lease = None;
            } else if let Some(left) = left {
                let mut due = self.warn_s;
                due.sort_by(|a, b| b.total_cmp(a));
                while l.warned < due.len() && left <= due[l.warned] {
                    out.push(LeaseEvent::Warning { holder: l.holder.describe(), left_s: due[l.warned] });
                    l.warned += 1;
                }
            }
        }
        self.next(lease, queue, now, wall, &mut out);
        out
    }
}
