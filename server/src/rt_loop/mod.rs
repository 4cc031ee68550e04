//! The control loop on its own OS thread (docs/ARCHITECTURE.md, Processes).
//!
//! The thread only keeps time and moves data: absolute deadlines
//! `start + k period` (sleep until shortly before, spin the rest), the
//! commands that arrived, one [`LoopState::step`] (commands applied between
//! samples, then measure, decide, act — [`step`]), the step's telemetry to the
//! [`TelemetryHub`], its events to the handler. It never waits on a lock, the
//! network or the disk, and it allocates nothing per step (an old trajectory
//! is handed back to be freed elsewhere).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, TrySendError};
use fingerlab_control::{Controller, Gains, Method, Trajectory};
use fingerlab_proto::validate::FaultCmd;

pub mod step;

pub use step::{LoopState, StepOutput};

use crate::backend::{Backend, MeasurementSource};
use crate::histogram::LatencyHistogram;
use crate::supervisor::{Supervisor, Wake};
pub use crate::telemetry::Telemetry;
use crate::telemetry::TelemetryHub;
use crate::trip::Trip;

/// Commands into the loop; applied between samples.
#[derive(Debug)]
pub enum LoopCmd {
    /// Install a new reference (the old one comes back in [`LoopEvent::ReferenceInstalled`]).
    SetReference(Box<Trajectory>),
    /// New gains (already validated).
    SetGains(Gains),
    /// New method.
    SetMethod(Method),
    /// Start run number `run` for `samples` samples, the twin seeded with `seed`.
    Start {
        /// Run number.
        run: u64,
        /// Twin seed.
        seed: u64,
        /// Planned samples.
        samples: u64,
    },
    /// Stop the run (operator).
    Stop,
    /// Emergency stop.
    Estop,
    /// Fault injection (tests).
    Fault(FaultCmd),
    /// Vent and end the loop.
    Shutdown,
}

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// It ran its planned length.
    Completed,
    /// An operator stopped it.
    Stopped,
    /// The safety supervisor tripped.
    Tripped(Trip),
    /// The server is shutting down.
    Shutdown,
}

impl StopReason {
    /// Stable code.
    pub fn code(self) -> &'static str {
        match self {
            Self::Completed => "run.completed",
            Self::Stopped => "run.stopped",
            Self::Tripped(t) => t.code(),
            Self::Shutdown => "run.shutdown",
        }
    }
}

/// What the loop reports (off the hot path, rare).
#[derive(Debug)]
pub enum LoopEvent {
    /// A run began at loop step `seq`.
    RunStarted {
        /// Run number.
        run: u64,
        /// Loop step.
        seq: u64,
    },
    /// A run ended.
    RunStopped {
        /// Run number.
        run: u64,
        /// Loop step.
        seq: u64,
        /// Samples the run produced.
        samples: u64,
        /// Why.
        reason: StopReason,
    },
    /// The safe state was entered.
    Tripped {
        /// Why.
        trip: Trip,
        /// Loop step.
        seq: u64,
    },
    /// Idle at 0 kPa, the measurement went missing (a camera hiccup): shown
    /// as degraded, not tripped; a run cannot start until it is back.
    Degraded {
        /// What would have tripped during a run.
        cause: Trip,
        /// Loop step.
        seq: u64,
    },
    /// The measurement that degraded the rig is back.
    Recovered {
        /// What it was.
        cause: Trip,
        /// Loop step.
        seq: u64,
    },
    /// The method changed.
    MethodSwitched {
        /// New method.
        method: Method,
        /// Loop step.
        seq: u64,
    },
    /// The gains changed.
    GainsChanged {
        /// Loop step.
        seq: u64,
    },
    /// A new reference is in use; the old one is to be freed off the loop.
    ReferenceInstalled {
        /// The reference it replaced.
        old: Box<Trajectory>,
        /// Loop step.
        seq: u64,
    },
    /// Real-time scheduling as the OS allowed it.
    Scheduling {
        /// What happened.
        scheduling: crate::rt::Scheduling,
    },
    /// The loop vented and ended.
    Ended {
        /// Loop step.
        seq: u64,
    },
}

/// Counters the loop shares with readers (atomics only).
#[derive(Debug, Default)]
pub struct LoopShared {
    /// Loop steps done.
    pub steps: AtomicU64,
    /// Deadlines missed.
    pub deadline_misses: AtomicU64,
    /// Samples the telemetry queue could not take.
    pub telemetry_dropped: Arc<AtomicU64>,
    /// Samples run on a held angle (the measurement missing, not yet tripped).
    pub measurements_held: AtomicU64,
    /// Samples the recorder queue could not take.
    pub recorder_dropped: Arc<AtomicU64>,
    /// Events the event queue could not take.
    pub events_dropped: AtomicU64,
    /// Wake-up lateness (us).
    pub lateness: LatencyHistogram,
    /// The last applied command (Pa, as f64 bits).
    pub last_command_bits: AtomicU64,
    /// Set while the loop runs.
    pub running: AtomicBool,
}

/// The loop's outputs.
#[derive(Debug)]
pub struct LoopOutputs {
    /// Every step, to its subscribers (zenoh, the HTTP stream, the recorder).
    pub telemetry: TelemetryHub,
    /// Events, to the handler.
    pub events: Sender<LoopEvent>,
}

/// Everything the loop owns.
pub struct LoopParts {
    /// The plant.
    pub backend: Box<dyn Backend>,
    /// Where y comes from.
    pub source: Box<dyn MeasurementSource>,
    /// The controller of docs/MODEL.md §5.
    pub controller: Controller,
    /// The installed reference.
    pub trajectory: Box<Trajectory>,
    /// Safety.
    pub supervisor: Supervisor,
    /// Period.
    pub period: Duration,
    /// Spin this long before each deadline.
    pub spin: Duration,
    /// Commands in.
    pub commands: Receiver<LoopCmd>,
    /// Outputs.
    pub outputs: LoopOutputs,
    /// Shared counters.
    pub shared: Arc<LoopShared>,
}

/// Starts the loop thread scheduled as `priority` asks (`crate::rt`), pinned to `cpu` if given.
pub fn spawn(parts: LoopParts, priority: crate::rt::Priority, cpu: Option<usize>) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new().name("fingerlab-loop".into()).spawn(move || {
        let scheduling = crate::rt::apply_policy(priority, cpu);
        let _ = parts.outputs.events.try_send(LoopEvent::Scheduling { scheduling });
        drop(run(parts));
    })
}

fn send_event(events: &Sender<LoopEvent>, shared: &LoopShared, ev: LoopEvent) {
    if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = events.try_send(ev) {
        shared.events_dropped.fetch_add(1, Ordering::Relaxed);
    }
}

/// The events one step may hold back until its sample is queued.
const PENDING_EVENTS: usize = 16;

/// The loop itself, on the calling thread, until [`LoopCmd::Shutdown`]. It
/// hands its parts back, so that even their teardown happens outside it.
pub fn run(parts: LoopParts) -> LoopParts {
    let LoopParts { backend, source, controller, trajectory, supervisor, period, spin, commands, outputs, shared } = parts;
    let mut state = LoopState::new(backend, source, controller, trajectory, supervisor, period.as_secs_f64());
    let period_ns = period.as_nanos() as u64;
    let start = Instant::now();
    let mut k: u64 = 0; // deadline index
    let mut seq: u64 = 0; // step counter
    let mut overrun = 0u32;
    // when the previous step ran: the command it applied is held since
    let mut previous = start;
    // a step's events wait until its sample is queued, so that a run's stop
    // reaches the handler (and from it the recorder) only after the run's
    // last sample, which the same step produced (telemetry.rs). On the
    // stack, never allocated: a step has far fewer events than this holds
    // (were there more, the rest would be sent at once).
    let mut pending: [Option<LoopEvent>; PENDING_EVENTS] = [const { None }; PENDING_EVENTS];
    let mut held = 0usize;
    shared.running.store(true, Ordering::Release);
    loop {
        // wait for the deadline: sleep, then spin the last stretch
        let deadline = start + Duration::from_nanos(period_ns.saturating_mul(k));
        crate::rt::sleep_then_spin(deadline, spin);
        let woke = Instant::now();
        let late = woke.saturating_duration_since(deadline);
        shared.lateness.record(late.as_micros() as u64);
        let missed = late >= period;
        let wake = Wake { missed, held: Some(woke.saturating_duration_since(previous)) };
        previous = woke;
        if missed {
            let skipped = (late.as_nanos() / period.as_nanos().max(1)) as u64;
            shared.deadline_misses.fetch_add(skipped, Ordering::Relaxed);
            k += skipped;
        }
        k += 1;

        // one step: the commands that came, then measure, decide, act
        let out = state.step(seq, wake, std::iter::from_fn(|| commands.try_recv().ok()), &mut |ev| {
            if held < PENDING_EVENTS {
                pending[held] = Some(ev);
                held += 1;
            } else {
                send_event(&outputs.events, &shared, ev);
            }
        });
        if out.measurement_held {
            shared.measurements_held.fetch_add(1, Ordering::Relaxed);
        }
        shared.last_command_bits.store(out.telemetry.sample.command_pa.to_bits(), Ordering::Relaxed);
        // hand the sample on (never blocks; a full queue is counted by the hub)
        outputs.telemetry.publish(&out.telemetry);
        for ev in pending[..held].iter_mut().filter_map(Option::take) {
            send_event(&outputs.events, &shared, ev);
        }
        held = 0;
        shared.steps.fetch_add(1, Ordering::Relaxed);
        seq += 1;
        if out.shutdown {
            send_event(&outputs.events, &shared, LoopEvent::Ended { seq });
            shared.running.store(false, Ordering::Release);
            let (backend, source, controller, trajectory, supervisor) = state.into_parts();
            return LoopParts { backend, source, controller, trajectory, supervisor, period, spin, commands, outputs, shared };
        }
        // fault injection: overrun the deadline for a number of steps, each
        // one past the stale-command limit and 3 periods more (a fault on its own)
        overrun = overrun.max(out.overrun);
        if overrun > 0 {
            overrun -= 1;
            let until = Instant::now() + state.max_stale() + period * 3 + period / 2;
            while Instant::now() < until {
                std::hint::spin_loop();
            }
        }
    }
}
