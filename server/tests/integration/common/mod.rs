//! A loop on the twin, its channels kept by the test.
#![allow(dead_code)] // not every test uses every part

use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender};
use fingerlab_control::{Controller, ControllerConfig, Method, Trajectory, TwinParams};
use fingerlab_server::backend::{BackendAngle, TwinBackend};
use fingerlab_server::rt_loop::{LoopCmd, LoopEvent, LoopOutputs, LoopParts, LoopShared, Telemetry};
use fingerlab_server::supervisor::Supervisor;
use fingerlab_server::telemetry::{Steps, TelemetryHub};

/// The test's ends of the loop's channels.
pub struct Ends {
    pub commands: Sender<LoopCmd>,
    pub telemetry: Receiver<Telemetry>,
    /// The steps of runs (what the recorder gets).
    pub record: Receiver<Telemetry>,
    pub events: Receiver<LoopEvent>,
}

/// Loop parts at period `dt` (s) on the default twin, and the test's ends.
pub fn twin_loop(dt: f64) -> (LoopParts, Ends) {
    let (cmd_tx, cmd_rx) = crossbeam_channel::bounded(64);
    let mut hub = TelemetryHub::new();
    let tel_rx = hub.subscribe(Steps::All, 100_000, Default::default());
    let rec_rx = hub.subscribe(Steps::InRun, 100_000, Default::default());
    let (ev_tx, ev_rx) = crossbeam_channel::bounded(1000);
    let mut cfg = ControllerConfig::paper(Method::Proposed);
    cfg.dt_s = dt;
    let parts = LoopParts {
        backend: Box::new(TwinBackend::new(&TwinParams::default(), dt, 1, true).unwrap()),
        source: Box::new(BackendAngle),
        controller: Controller::new(&cfg).unwrap(),
        trajectory: Box::new(Trajectory::staircase()),
        supervisor: Supervisor::new(60e3, 1e6, dt, 3, 3),
        period: Duration::from_secs_f64(dt),
        spin: Duration::from_micros(200),
        commands: cmd_rx,
        outputs: LoopOutputs { telemetry: hub, events: ev_tx },
        shared: Arc::new(LoopShared::default()),
    };
    (parts, Ends { commands: cmd_tx, telemetry: tel_rx, record: rec_rx, events: ev_rx })
}
