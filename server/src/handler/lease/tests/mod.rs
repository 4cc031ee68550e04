//! The lease's rules, shown by a rig changed as the handler changes it:
//! holding and taking over (`holding`), the line (`queue`), turns
//! (`turns`) and bookings (`bookings`). Test modules: `#[cfg(test)] mod
//! tests` in lease/mod.rs.

use super::*;
use fingerlab_proto::validate::LeaseCmd;
use fingerlab_proto::{Command, Interface};
use std::time::Duration;

mod bookings;
mod holding;
mod queue;
mod turns;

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
    line: Queue,
    said: Vec<LeaseEvent>,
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
