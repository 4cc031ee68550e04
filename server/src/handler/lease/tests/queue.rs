//! The line: joining, leaving, the lease handed to the first, and the line kept on disk.

use super::*;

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
    assert!(rig.said.contains(&LeaseEvent::TurnEnded { holder: "ada via zenoh".into(), why: TurnEnd::Released }), "{:?}", rig.said);
    assert!(rig.said.contains(&LeaseEvent::Granted { holder: "bob via zenoh".into(), name: "bob".into() }), "{:?}", rig.said);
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
            LeaseEvent::LeftQueue { who: "bob via zenoh".into() },
            LeaseEvent::TurnEnded { holder: "ada via zenoh".into(), why: TurnEnd::Silent },
            LeaseEvent::Granted { holder: "cyd via zenoh".into(), name: "cyd".into() }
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
    let back = Queue::restored(serde_json::from_str(&text).unwrap(), vec![], 0, t0);
    assert_eq!(back.saved(), saved);
    assert_eq!(back.position(&ada), Some(0));
    assert_eq!(back.position(&anon), Some(1));
    assert!(!text.contains("token\""), "{text}");
}
