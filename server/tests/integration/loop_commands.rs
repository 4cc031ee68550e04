//! Commands that arrive within one sample period are applied in order.

mod common;

use std::time::Duration;

use fingerlab_server::rt_loop::{self, LoopCmd, LoopEvent, StopReason};

#[test]
fn stop_then_start_in_one_period_runs_the_new_run() {
    let (parts, ends) = common::twin_loop(0.1);
    let (cmd_tx, ev_rx) = (ends.commands, ends.events);
    let looper = std::thread::spawn(move || drop(rt_loop::run(parts)));
    cmd_tx.send(LoopCmd::Start { run: 1, seed: 1, samples: 1000 }).unwrap();
    std::thread::sleep(Duration::from_millis(350));
    // both within one period
    cmd_tx.send(LoopCmd::Stop).unwrap();
    cmd_tx.send(LoopCmd::Start { run: 2, seed: 2, samples: 1000 }).unwrap();
    std::thread::sleep(Duration::from_millis(450));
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
