//! The lease's decisions on each command: whether a write is let through,
//! what `cmd/lease` does, and who holds the lease after an accepted write.

use std::time::{Instant, SystemTime};

use fingerlab_proto::validate::LeaseCmd;
use fingerlab_proto::{Command, ErrorCode, LeaseState, ProtoError, Role};

use super::queue::Waiting;
use super::{Admission, Lease, LeaseAction, LeaseEvent, LeasePolicy, Queue, TurnEnd, refuse, rfc3339};
use crate::auth::Caller;

impl LeasePolicy {
    /// Whether `caller` (with `role`) may send `cmd` now, before the command
    /// is validated; `action` is the parsed action of a `cmd/lease`.
    #[allow(clippy::too_many_arguments)]
    pub(in crate::handler) fn admit(
        &self,
        lease: Option<&Lease>,
        queue: &Queue,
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
        if let Some(b) = queue.booking_at(wall)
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
        } else if let Some(first) = queue.ahead_of(caller)
            // during a booking the line waits: its person goes first
            && queue.booking_at(wall).is_none()
            && self.live(lease, now).is_none()
            && cmd != Command::Estop
            && !take
            && action != Some(LeaseCmd::Release)
        {
            let n = queue.waiting.len();
            let mine =
                queue.position(caller).map(|p| format!("you are number {} in line", p + 1)).unwrap_or_else(|| "join the line with action \"queue\"".into());
            return Err(refuse(
                ErrorCode::LeaseQueued,
                format!("the control lease is free, but {} is next in line ({n} waiting): {mine}", first.who.describe()),
            ));
        }
        Ok(Admission { overrides: held_by_other.map(|(holder, _)| holder), may_take })
    }

    /// `cmd/lease` with `action`, once admitted. A release, the line's and
    /// the turn's actions take effect here (`events` get what the
    /// handler announces and acts on); taking or keeping the lease happens
    /// through [`LeasePolicy::grant`] when [`LeaseAction::holds`].
    #[allow(clippy::too_many_arguments)]
    pub(in crate::handler) fn act(
        &self,
        lease: &mut Option<Lease>,
        queue: &mut Queue,
        caller: &Caller,
        role: Role,
        action: LeaseCmd,
        admission: &Admission,
        now: Instant,
        wall: SystemTime,
        events: &mut Vec<LeaseEvent>,
    ) -> Result<LeaseAction, ProtoError> {
        match action {
            LeaseCmd::Release => {
                if let Some(l) = lease.as_ref().filter(|l| l.holder.same_holder(caller)) {
                    events.push(LeaseEvent::TurnEnded { holder: l.holder.describe(), why: TurnEnd::Released });
                    *lease = None;
                    self.next(lease, queue, now, wall, events);
                }
                return Ok(LeaseAction::Released);
            }
            LeaseCmd::Take if !admission.may_take => {
                return Err(refuse(ErrorCode::AuthForbidden, "taking over the lease needs an admin token"));
            }
            LeaseCmd::Take => {
                if let Some(l) = self.live(lease.as_ref(), now).filter(|l| !l.holder.same_holder(caller)) {
                    events.push(LeaseEvent::TurnEnded { holder: l.holder.describe(), why: TurnEnd::TakenOverBy(caller.describe()) });
                    *lease = None;
                }
                queue.waiting.retain(|w| !w.who.same_holder(caller));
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
                let booking = queue.booking_at(wall).map(|b| b.name == caller.name || role == Role::Admin);
                let first = match booking {
                    Some(mine) => mine,
                    None => queue.ahead_of(caller).is_none(),
                };
                if free && first {
                    queue.waiting.retain(|w| !w.who.same_holder(caller));
                    return Ok(LeaseAction::Held);
                }
                return Ok(LeaseAction::Queued(match queue.position(caller) {
                    Some(p) => {
                        queue.waiting[p].last_seen = now;
                        p + 1
                    }
                    None => {
                        queue.waiting.push(Waiting { who: caller.clone(), role, joined: wall, last_seen: now });
                        queue.waiting.len()
                    }
                }));
            }
            LeaseCmd::Leave => {
                queue.waiting.retain(|w| !w.who.same_holder(caller));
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
                    events.push(LeaseEvent::TurnEnded { holder: l.holder.describe(), why: TurnEnd::EndedBy(caller.describe()) });
                }
                self.next(lease, queue, now, wall, events);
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
    pub(in crate::handler) fn grant(
        &self,
        lease: &mut Option<Lease>,
        queue: &mut Queue,
        cmd: Command,
        caller: &Caller,
        role: Role,
        now: Instant,
        wall: SystemTime,
        events: &mut Vec<LeaseEvent>,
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
            events.push(LeaseEvent::TurnEnded { holder: l.holder.describe(), why: TurnEnd::Silent });
        }
        queue.waiting.retain(|w| !w.who.same_holder(caller));
        *lease = Some(self.turn_for(caller.clone(), role, now, queue, wall));
    }

    /// The live lease as the `state` stream shows it.
    pub(in crate::handler) fn state(&self, lease: Option<&Lease>, now: Instant) -> Option<LeaseState> {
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
}
