//! The control lease as plain decisions (docs/ARCHITECTURE.md, Control lease): who may
//! write now, given the caller, the lease as it stands and the time. No
//! locks, threads or clocks here: the handler passes `now` in.
//!
//! - A live lease (news from its holder within `lease.timeout_s`) held by
//!   someone else refuses every write with `lease.held`, except an
//!   emergency stop (always honoured) and a take-over by one who may take it.
//! - Who may take over: an admin; without tokens, anyone (every caller is a
//!   local operator of equal standing).
//! - The same holder ([`Caller::same_holder`]: one token from any interface,
//!   or without a token the same name, interface and host) renews by writing.
//! - Every accepted write but an emergency stop (and a release) leaves the
//!   caller holding the lease.

use std::time::Instant;

use fingerlab_proto::validate::LeaseCmd;
use fingerlab_proto::{Command, ErrorCode, LeaseState, ProtoError, Role};

use crate::auth::Caller;

/// Who holds the lease and when they were last heard of.
#[derive(Debug, Clone)]
pub(super) struct Lease {
    holder: Caller,
    role: Role,
    last_seen: Instant,
}

/// The rules the lease is decided by.
#[derive(Debug, Clone, Copy)]
pub(super) struct LeasePolicy {
    /// Without news for this long (s), a lease is free again.
    pub(super) timeout_s: f64,
    /// Whether writes need tokens (without, any caller may take over).
    pub(super) tokens_required: bool,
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
}

fn refuse(code: ErrorCode, message: impl Into<String>) -> ProtoError {
    ProtoError::new(code, message)
}

impl Lease {
    /// Seconds since the holder was last heard of.
    fn age_s(&self, now: Instant) -> f64 {
        now.saturating_duration_since(self.last_seen).as_secs_f64()
    }
}

impl LeasePolicy {
    fn live<'a>(&self, lease: Option<&'a Lease>, now: Instant) -> Option<&'a Lease> {
        lease.filter(|l| l.age_s(now) < self.timeout_s)
    }

    /// Whether `caller` (with `role`) may send `cmd` now, before the command
    /// is validated; `action` is the parsed action of a `cmd/lease`.
    pub(super) fn admit(
        &self,
        lease: Option<&Lease>,
        caller: &Caller,
        role: Role,
        cmd: Command,
        action: Option<LeaseCmd>,
        now: Instant,
    ) -> Result<Admission, ProtoError> {
        let held_by_other = self.live(lease, now).filter(|l| !l.holder.same_holder(caller)).map(|l| (l.holder.describe(), self.timeout_s - l.age_s(now)));
        let may_take = role == Role::Admin || !self.tokens_required;
        let take = action == Some(LeaseCmd::Take) && may_take;
        if let Some((holder, left)) = &held_by_other {
            if cmd != Command::Estop && !take {
                if action == Some(LeaseCmd::Take) {
                    return Err(refuse(ErrorCode::AuthForbidden, "taking over the lease needs an admin token"));
                }
                let how = if self.tokens_required {
                    "or ask an admin to take it over (cmd/lease with action \"take\")"
                } else {
                    "or take it over yourself: cmd/lease with action \"take\" (`fingerlab lease <rig> take`)"
                };
                return Err(refuse(
                    ErrorCode::LeaseHeld,
                    format!("the control lease is held by {holder}; it expires in {left:.0} s without news from them: wait, {how}"),
                ));
            }
        }
        Ok(Admission { overrides: held_by_other.map(|(holder, _)| holder), may_take })
    }

    /// `cmd/lease` with `action`, once admitted. A release takes effect here;
    /// the other actions leave the caller holding the lease through [`LeasePolicy::grant`].
    pub(super) fn act(&self, lease: &mut Option<Lease>, caller: &Caller, action: LeaseCmd, admission: &Admission) -> Result<LeaseAction, ProtoError> {
        match action {
            LeaseCmd::Release => {
                if lease.as_ref().is_some_and(|l| l.holder.same_holder(caller)) {
                    *lease = None;
                }
                return Ok(LeaseAction::Released);
            }
            LeaseCmd::Take if !admission.may_take => {
                return Err(refuse(ErrorCode::AuthForbidden, "taking over the lease needs an admin token"));
            }
            // an own lease that lapsed may still be renewed: nobody took it meanwhile
            LeaseCmd::Renew if lease.as_ref().is_none_or(|l| !l.holder.same_holder(caller)) => {
                return Err(refuse(ErrorCode::LeaseNotHeld, "you do not hold the lease; acquire it first"));
            }
            _ => {}
        }
        Ok(if admission.overrides.is_some() { LeaseAction::TookOver } else { LeaseAction::Held })
    }

    /// After an accepted `cmd`: the caller holds (or renews) the lease, unless it was an emergency stop.
    pub(super) fn grant(&self, lease: &mut Option<Lease>, cmd: Command, caller: &Caller, role: Role, now: Instant) {
        if cmd != Command::Estop {
            *lease = Some(Lease { holder: caller.clone(), role, last_seen: now });
        }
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
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fingerlab_proto::Interface;
    use std::time::Duration;

    const TOKENS: LeasePolicy = LeasePolicy { timeout_s: 10.0, tokens_required: true };
    const OPEN: LeasePolicy = LeasePolicy { timeout_s: 10.0, tokens_required: false };

    fn person(name: &str, role: Role) -> Caller {
        Caller { token: true, role: Some(role), ..Caller::internal(name) }
    }

    fn anonymous(name: &str, interface: Interface, host: &str) -> Caller {
        Caller { interface, host: Some(host.into()), ..Caller::internal(name) }
    }

    /// `caller` sends `cmd` (with `action` for cmd/lease) at `now`, and the lease changes as the handler would change it.
    fn send(
        p: &LeasePolicy,
        lease: &mut Option<Lease>,
        caller: &Caller,
        cmd: Command,
        action: Option<LeaseCmd>,
        now: Instant,
    ) -> Result<Option<LeaseAction>, ProtoError> {
        let role = caller.role.unwrap_or(Role::Viewer);
        let admission = p.admit(lease.as_ref(), caller, role, cmd, action, now)?;
        let done = match action {
            Some(a) => Some(p.act(lease, caller, a, &admission)?),
            None => None,
        };
        if done != Some(LeaseAction::Released) {
            p.grant(lease, cmd, caller, role, now);
        }
        Ok(done)
    }

    fn holder(p: &LeasePolicy, lease: &Option<Lease>, now: Instant) -> Option<String> {
        p.state(lease.as_ref(), now).map(|s| s.holder)
    }

    #[test]
    fn a_lease_held_by_one_refuses_another() {
        let t0 = Instant::now();
        let (ada, bob) = (person("ada", Role::Operator), person("bob", Role::Operator));
        let mut lease = None;
        send(&TOKENS, &mut lease, &ada, Command::Gains, None, t0).unwrap();
        let e = send(&TOKENS, &mut lease, &bob, Command::Gains, None, t0 + Duration::from_secs(1)).unwrap_err();
        assert_eq!(e.code, ErrorCode::LeaseHeld);
        assert!(e.message.contains("held by ada via zenoh; it expires in 9 s"), "{}", e.message);
        assert!(e.message.contains("ask an admin"), "{}", e.message);
        assert_eq!(holder(&TOKENS, &lease, t0), Some("ada".into()));
    }

    #[test]
    fn the_same_holder_renews_by_writing() {
        let t0 = Instant::now();
        let ada = person("ada", Role::Operator);
        let mut lease = None;
        send(&TOKENS, &mut lease, &ada, Command::Gains, None, t0).unwrap();
        // the same token from another interface is the same holder
        let ada_http = Caller { interface: Interface::Http, ..ada.clone() };
        send(&TOKENS, &mut lease, &ada_http, Command::Method, None, t0 + Duration::from_secs(8)).unwrap();
        assert_eq!(send(&TOKENS, &mut lease, &ada, Command::Lease, Some(LeaseCmd::Renew), t0 + Duration::from_secs(16)).unwrap(), Some(LeaseAction::Held));
        let s = TOKENS.state(lease.as_ref(), t0 + Duration::from_secs(17)).unwrap();
        assert_eq!((s.holder.as_str(), s.expires_in_s.round()), ("ada", 9.0));
    }

    #[test]
    fn without_a_token_the_holder_is_a_name_from_one_interface_and_host() {
        let t0 = Instant::now();
        let me = anonymous("root@vm", Interface::Zenoh, "vm");
        let mut lease = None;
        send(&TOKENS, &mut lease, &me, Command::Gains, None, t0).unwrap();
        for other in [anonymous("root@vm", Interface::Http, "vm"), anonymous("root@vm", Interface::Zenoh, "pc"), person("root@vm", Role::Operator)] {
            let e = TOKENS.admit(lease.as_ref(), &other, Role::Operator, Command::Gains, None, t0).unwrap_err();
            assert_eq!(e.code, ErrorCode::LeaseHeld, "{other:?}");
        }
        assert!(TOKENS.admit(lease.as_ref(), &me, Role::Operator, Command::Gains, None, t0).is_ok());
    }

    #[test]
    fn expiry_frees_the_lease() {
        let t0 = Instant::now();
        let (ada, bob) = (person("ada", Role::Operator), person("bob", Role::Operator));
        let mut lease = None;
        send(&TOKENS, &mut lease, &ada, Command::Gains, None, t0).unwrap();
        let later = t0 + Duration::from_secs(10);
        assert_eq!(holder(&TOKENS, &lease, later), None);
        assert_eq!(send(&TOKENS, &mut lease, &bob, Command::Lease, Some(LeaseCmd::Acquire), later).unwrap(), Some(LeaseAction::Held));
        assert_eq!(holder(&TOKENS, &lease, later), Some("bob".into()));
    }

    #[test]
    fn an_emergency_stop_passes_a_held_lease_and_takes_nothing() {
        let t0 = Instant::now();
        let (ada, bob) = (person("ada", Role::Operator), person("bob", Role::Operator));
        let mut lease = None;
        send(&TOKENS, &mut lease, &ada, Command::Gains, None, t0).unwrap();
        let a = TOKENS.admit(lease.as_ref(), &bob, Role::Operator, Command::Estop, None, t0).unwrap();
        assert_eq!(a.overrides.as_deref(), Some("ada via zenoh"));
        send(&TOKENS, &mut lease, &bob, Command::Estop, None, t0).unwrap();
        assert_eq!(holder(&TOKENS, &lease, t0), Some("ada".into()));
        // nor does an emergency stop on a free lease take it
        let mut free = None;
        send(&TOKENS, &mut free, &bob, Command::Estop, None, t0).unwrap();
        assert!(free.is_none());
    }

    #[test]
    fn an_admin_takes_over_and_an_operator_may_not() {
        let t0 = Instant::now();
        let (ada, bob, root) = (person("ada", Role::Operator), person("bob", Role::Operator), person("root", Role::Admin));
        let mut lease = None;
        send(&TOKENS, &mut lease, &ada, Command::Gains, None, t0).unwrap();
        let e = send(&TOKENS, &mut lease, &bob, Command::Lease, Some(LeaseCmd::Take), t0).unwrap_err();
        assert_eq!((e.code, e.message.as_str()), (ErrorCode::AuthForbidden, "taking over the lease needs an admin token"));
        assert_eq!(send(&TOKENS, &mut lease, &root, Command::Lease, Some(LeaseCmd::Take), t0).unwrap(), Some(LeaseAction::TookOver));
        assert_eq!(holder(&TOKENS, &lease, t0), Some("root".into()));
        // an operator may not take even a free lease
        let mut free = None;
        let e = send(&TOKENS, &mut free, &bob, Command::Lease, Some(LeaseCmd::Take), t0).unwrap_err();
        assert_eq!(e.code, ErrorCode::AuthForbidden);
        assert!(free.is_none());
    }

    #[test]
    fn without_tokens_anyone_takes_over() {
        let t0 = Instant::now();
        let (me, you) = (anonymous("me", Interface::Zenoh, "a"), anonymous("you", Interface::Http, "b"));
        let mut lease = None;
        send(&OPEN, &mut lease, &me, Command::Gains, None, t0).unwrap();
        let e = send(&OPEN, &mut lease, &you, Command::Gains, None, t0).unwrap_err();
        assert_eq!(e.code, ErrorCode::LeaseHeld);
        assert!(e.message.contains("take it over yourself"), "{}", e.message);
        assert_eq!(send(&OPEN, &mut lease, &you, Command::Lease, Some(LeaseCmd::Take), t0).unwrap(), Some(LeaseAction::TookOver));
        assert_eq!(holder(&OPEN, &lease, t0), Some("you".into()));
    }

    #[test]
    fn only_the_holder_releases() {
        let t0 = Instant::now();
        let (ada, bob) = (person("ada", Role::Operator), person("bob", Role::Operator));
        let mut lease = None;
        send(&TOKENS, &mut lease, &ada, Command::Gains, None, t0).unwrap();
        let e = send(&TOKENS, &mut lease, &bob, Command::Lease, Some(LeaseCmd::Release), t0).unwrap_err();
        assert_eq!(e.code, ErrorCode::LeaseHeld);
        assert_eq!(holder(&TOKENS, &lease, t0), Some("ada".into()));
        assert_eq!(send(&TOKENS, &mut lease, &ada, Command::Lease, Some(LeaseCmd::Release), t0).unwrap(), Some(LeaseAction::Released));
        assert!(lease.is_none());
        // a release of a free lease is accepted and changes nothing
        assert_eq!(send(&TOKENS, &mut lease, &bob, Command::Lease, Some(LeaseCmd::Release), t0).unwrap(), Some(LeaseAction::Released));
        assert!(lease.is_none());
    }

    #[test]
    fn renewing_needs_the_lease() {
        let t0 = Instant::now();
        let (ada, bob) = (person("ada", Role::Operator), person("bob", Role::Operator));
        let mut lease = None;
        let e = send(&TOKENS, &mut lease, &ada, Command::Lease, Some(LeaseCmd::Renew), t0).unwrap_err();
        assert_eq!(e.code, ErrorCode::LeaseNotHeld);
        send(&TOKENS, &mut lease, &ada, Command::Lease, Some(LeaseCmd::Acquire), t0).unwrap();
        // after expiry bob may act, but not renew what he never held
        let later = t0 + Duration::from_secs(11);
        let e = send(&TOKENS, &mut lease, &bob, Command::Lease, Some(LeaseCmd::Renew), later).unwrap_err();
        assert_eq!(e.code, ErrorCode::LeaseNotHeld);
        // ada's lapsed lease is still hers to renew while nobody took it
        assert_eq!(send(&TOKENS, &mut lease, &ada, Command::Lease, Some(LeaseCmd::Renew), later).unwrap(), Some(LeaseAction::Held));
    }
}
