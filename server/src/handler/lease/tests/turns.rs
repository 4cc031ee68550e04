//! Turns: their warnings and end, and an admin extending or ending one.

use super::*;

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
            LeaseEvent::Warning { holder: "ada via zenoh".into(), left_s: 30.0 },
            LeaseEvent::Warning { holder: "ada via zenoh".into(), left_s: 10.0 },
            LeaseEvent::TurnEnded { holder: "ada via zenoh".into(), why: TurnEnd::TimeUp },
            LeaseEvent::Granted { holder: "bob via zenoh".into(), name: "bob".into() },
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
    assert_eq!(said, [LeaseEvent::Warning { holder: "ada via zenoh".into(), left_s: 30.0 }]);
    rig.said.clear();
    assert_eq!(send(&TURNS, &mut rig, &root, Command::Lease, Some(LeaseCmd::End), t0 + Duration::from_secs(131)).unwrap(), Some(LeaseAction::Ended));
    assert_eq!(
        rig.said,
        [
            LeaseEvent::TurnEnded { holder: "ada via zenoh".into(), why: TurnEnd::EndedBy("root via zenoh".into()) },
            LeaseEvent::Granted { holder: "bob via zenoh".into(), name: "bob".into() }
        ]
    );
    // without turns there is nothing to extend
    let mut plain = Rig::default();
    send(&TOKENS, &mut plain, &ada, Command::Gains, None, t0).unwrap();
    assert_eq!(send(&TOKENS, &mut plain, &root, Command::Lease, Some(LeaseCmd::Extend { seconds: 5 }), t0).unwrap_err().code, ErrorCode::LeaseNoTurns);
}
