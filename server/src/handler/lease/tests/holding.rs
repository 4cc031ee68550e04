//! Holding the lease, renewing, taking over and releasing it.

use super::*;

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

#[test]
fn without_turns_and_nobody_waiting_a_lapsed_lease_stays_renewable() {
    let t0 = Instant::now();
    let ada = person("ada", Role::Operator);
    let mut rig = Rig::default();
    send(&TOKENS, &mut rig, &ada, Command::Gains, None, t0).unwrap();
    assert!(TOKENS.tick(&mut rig.lease, &mut rig.line, t0 + Duration::from_secs(30), SystemTime::now()).is_empty());
    assert_eq!(send(&TOKENS, &mut rig, &ada, Command::Lease, Some(LeaseCmd::Renew), t0 + Duration::from_secs(31)).unwrap(), Some(LeaseAction::Held));
}
