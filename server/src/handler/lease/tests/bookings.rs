//! Bookings: the lease kept for the booked person, and the line resuming after.

use super::*;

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
            LeaseEvent::BookingBegan { name: "cyd".into(), until: rfc3339(ms(w0 + Duration::from_secs(20))) },
            LeaseEvent::TurnEnded { holder: "ada via zenoh".into(), why: TurnEnd::Booked("cyd".into()) },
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
    assert!(said.contains(&LeaseEvent::BookingEnded { name: "cyd".into() }), "{said:?}");
    assert!(said.contains(&LeaseEvent::Granted { holder: "bob via zenoh".into(), name: "bob".into() }), "{said:?}");
    assert_eq!(holder(&TURNS, &rig, at(20).0), Some("bob".into()));
    assert!(rig.line.bookings(at(20).1).is_empty());
    // cancelling
    let id2 = rig.line.book("ada", w0 + Duration::from_secs(100), w0 + Duration::from_secs(200), "root", w0).unwrap();
    assert!(id2 > id);
    assert_eq!(rig.line.bookings(w0)[0].for_name, "ada");
    assert_eq!(rig.line.cancel(id2).unwrap(), "ada");
    assert_eq!(rig.line.cancel(id2).unwrap_err().code, ErrorCode::BookNotFound);
}
