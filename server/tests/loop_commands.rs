//! Commands that arrive within one sample period are applied in order.

use std::sync::Arc;
use std::time::Duration;

use fingerlab_control::{Controller, ControllerConfig, Method, Trajectory, TwinParams};
use fingerlab_server::backend::{BackendAngle, TwinBackend};
use fingerlab_server::rt_loop::{self, LoopCmd, LoopEvent, LoopOutputs, LoopParts, LoopShared, StopReason};
use fingerlab_server::supervisor::Supervisor;

#[test]
fn stop_then_start_in_one_period_runs_the_new_run() {
    let dt = 0.1;
    let (cmd_tx, cmd_rx) = crossbeam_channel::bounded(64);
    let (tel_tx, _tel_rx) = crossbeam_channel::bounded(10_000);
    let (rec_tx, _rec_rx) = crossbeam_channel::bounded(10_000);
    let (ev_tx, ev_rx) = crossbeam_channel::bounded(1000);
    let parts = LoopParts {
        backend: Box::new(TwinBackend::new(&TwinParams::default(), dt, 1, true).unwrap()),
        source: Box::new(BackendAngle),
        controller: Controller::new(&ControllerConfig::paper(Method::Proposed)).unwrap(),
        trajectory: Box::new(Trajectory::staircase()),
        supervisor: Supervisor::new(60e3, 1e6, dt, 3, 3),
        period: Duration::from_secs_f64(dt),
        spin: Duration::from_micros(200),
        commands: cmd_rx,
        outputs: LoopOutputs { telemetry: tel_tx, record: rec_tx, events: ev_tx },
        shared: Arc::new(LoopShared::default()),
    };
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
