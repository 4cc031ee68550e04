//! Commands that arrive within one sample period are applied in order.

use crate::common;

use std::time::{Duration, Instant};

use fingerlab_server::rt_loop::{self, LoopCmd, LoopEvent, StopReason};

/// Receives telemetry until `n` steps of run `run` came (or 10 s pass).
fn steps_of(telemetry: &crossbeam_channel::Receiver<fingerlab_server::telemetry::Telemetry>, run: u64, n: usize) -> bool {
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut got = 0;
    while got < n {
        let Some(left) = deadline.checked_duration_since(Instant::now()) else { return false };
        match telemetry.recv_timeout(left) {
            Ok(t) if t.run == Some(run) => got += 1,
            Ok(_) => {}
            Err(_) => return false,
        }
    }
    true
}

#[test]
fn stop_then_start_in_one_period_runs_the_new_run() {
    let (parts, ends) = common::twin_loop(0.1);
    let (cmd_tx, ev_rx) = (ends.commands, ends.events);
    let looper = std::thread::spawn(move || drop(rt_loop::run(parts)));
    cmd_tx.send(LoopCmd::Start { run: 1, seed: 1, samples: 1000 }).unwrap();
    assert!(steps_of(&ends.telemetry, 1, 3), "run 1 did not run");
    // both within one period
    cmd_tx.send(LoopCmd::Stop).unwrap();
    cmd_tx.send(LoopCmd::Start { run: 2, seed: 2, samples: 1000 }).unwrap();
    assert!(steps_of(&ends.telemetry, 2, 3), "run 2 did not run");
    cmd_tx.send(LoopCmd::Shutdown).unwrap();
    looper.join().unwrap();
    let stops: Vec<(u64, StopReason)> = ev_rx
        .try_iter()
        .filter_map(|e| match e {
            LoopEvent::RunStopped { run, reason, .. } => Some((run, reason)),
            _ => None,
        })
        .collect();
    assert_eq!(stops, vec![(1, StopReason::Stopped), (2, StopReason::Shutdown)], "run 2 must run until shutdown");
}
