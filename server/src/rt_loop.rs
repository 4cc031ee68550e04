//! The control loop on its own OS thread (system.md, Processes).
//!
//! Absolute deadlines `start + k period`: sleep until shortly before, spin the
//! rest. Each step: drain commands (swaps happen here, between samples),
//! measure, decide, act, hand the sample on. The loop talks to the rest only
//! through bounded lock-free channels and atomics: it never waits on a lock,
//! the network or the disk, and it allocates nothing per step (an old
//! trajectory is handed back to be freed elsewhere).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, TrySendError};
use fingerlab_control::sim::Sample;
use fingerlab_control::{Controller, Gains, Method, Trajectory};
use fingerlab_proto::validate::FaultCmd;

use crate::backend::{Backend, MeasurementSource};
use crate::histogram::LatencyHistogram;
use crate::supervisor::{Supervisor, Trip};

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
        message: String,
    },
    /// The loop vented and ended.
    Ended {
        /// Loop step.
        seq: u64,
    },
}

/// A second reader of the telemetry, called by the zenoh publisher thread for
/// every step after it is published (the HTTP stream); it must not block.
pub type TelemetryTap = Arc<dyn Fn(&Telemetry) + Send + Sync>;

/// One loop step as it leaves the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    /// Loop step since start.
    pub seq: u64,
    /// `seq * dt` (s).
    pub t_s: f64,
    /// Run number, if a run is active.
    pub run: Option<u64>,
    /// The sample; `t_s` and `seq` inside are run-relative, as in `fingerlab sim`.
    pub sample: Sample,
    /// Whether the backend measures pressure.
    pub has_pressure: bool,
    /// Whether `sample` holds twin truth.
    pub has_truth: bool,
}

/// Counters the loop shares with readers (atomics only).
#[derive(Debug, Default)]
pub struct LoopShared {
    /// Loop steps done.
    pub steps: AtomicU64,
    /// Deadlines missed.
    pub deadline_misses: AtomicU64,
    /// Samples the telemetry queue could not take.
    pub telemetry_dropped: AtomicU64,
    /// Samples run on a held angle (the measurement missing, not yet tripped).
    pub measurements_held: AtomicU64,
    /// Samples the recorder queue could not take.
    pub recorder_dropped: AtomicU64,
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
#[derive(Debug, Clone)]
pub struct LoopOutputs {
    /// Every step, to the publisher.
    pub telemetry: Sender<Telemetry>,
    /// Run steps, to the recorder.
    pub record: Sender<(u64, Sample)>,
    /// Events.
    pub events: Sender<LoopEvent>,
}

/// Everything the loop owns.
pub struct LoopParts {
    /// The plant.
    pub backend: Box<dyn Backend>,
    /// Where y comes from.
    pub source: Box<dyn MeasurementSource>,
    /// The controller of control.md section 5.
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

struct ActiveRun {
    run: u64,
    samples: u64,
    planned: u64,
}

/// Starts the loop thread; `priority` > 0 asks for SCHED_FIFO, `cpu` pins it.
pub fn spawn(parts: LoopParts, priority: i32, cpu: Option<usize>) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new().name("fingerlab-loop".into()).spawn(move || {
        let message = crate::rt::apply(priority, cpu);
        let _ = parts.outputs.events.try_send(LoopEvent::Scheduling { message });
        drop(run(parts));
    })
}

fn send_event(parts: &LoopParts, ev: LoopEvent) {
    if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = parts.outputs.events.try_send(ev) {
        parts.shared.events_dropped.fetch_add(1, Ordering::Relaxed);
    }
}

/// The loop itself, on the calling thread, until [`LoopCmd::Shutdown`]. It
/// hands its parts back, so that even their teardown happens outside it.
pub fn run(mut parts: LoopParts) -> LoopParts {
    let dt = parts.period.as_secs_f64();
    let period_ns = parts.period.as_nanos() as u64;
    let start = Instant::now();
    let mut k: u64 = 0; // deadline index
    let mut seq: u64 = 0; // step counter
    let mut active: Option<ActiveRun> = None;
    let mut u_prev = 0.0f64;
    let mut y_last: Option<f64> = None;
    let mut overrun = 0u32;
    parts.shared.running.store(true, Ordering::Release);
    loop {
        // 1. wait for the deadline: sleep, then spin the last stretch
        let deadline = start + Duration::from_nanos(period_ns.saturating_mul(k));
        let now = Instant::now();
        if deadline > now + parts.spin {
            std::thread::sleep(deadline - now - parts.spin);
        }
        while Instant::now() < deadline {
            std::hint::spin_loop();
        }
        let woke = Instant::now();
        let late = woke.saturating_duration_since(deadline);
        parts.shared.lateness.record(late.as_micros() as u64);
        let missed = late >= parts.period;
        if missed {
            let skipped = (late.as_nanos() / parts.period.as_nanos().max(1)) as u64;
            parts.shared.deadline_misses.fetch_add(skipped, Ordering::Relaxed);
            k += skipped;
        }
        k += 1;

        // 2. commands, between samples
        let mut trip: Option<Trip> = parts.supervisor.deadline(missed);
        let mut stop: Option<StopReason> = None;
        let mut shutdown = false;
        while let Ok(cmd) = parts.commands.try_recv() {
            match cmd {
                LoopCmd::SetReference(new) => {
                    let old = std::mem::replace(&mut parts.trajectory, new);
                    send_event(&parts, LoopEvent::ReferenceInstalled { old, seq });
                }
                LoopCmd::SetGains(g) => {
                    parts.controller.set_gains(g);
                    send_event(&parts, LoopEvent::GainsChanged { seq });
                }
                LoopCmd::SetMethod(m) => {
                    parts.controller.set_method(m);
                    send_event(&parts, LoopEvent::MethodSwitched { method: m, seq });
                }
                LoopCmd::Start { run, seed, samples } => {
                    if let Some(a) = active.take() {
                        send_event(&parts, LoopEvent::RunStopped { run: a.run, seq, samples: a.samples, reason: StopReason::Stopped });
                    }
                    // a stop queued before this start was for the run just ended
                    // (an emergency stop is not cleared: safety wins)
                    stop = None;
                    parts.backend.begin_run(seed);
                    parts.controller.reset();
                    parts.supervisor.rearm();
                    u_prev = 0.0;
                    active = Some(ActiveRun { run, samples: 0, planned: samples });
                    send_event(&parts, LoopEvent::RunStarted { run, seq });
                }
                LoopCmd::Stop => stop = Some(StopReason::Stopped),
                LoopCmd::Estop => trip = Some(Trip::Estop),
                LoopCmd::Fault(FaultCmd::StallBackend) => parts.backend.set_stalled(true),
                LoopCmd::Fault(FaultCmd::ResumeBackend) => parts.backend.set_stalled(false),
                LoopCmd::Fault(FaultCmd::Overrun { samples }) => overrun = samples,
                LoopCmd::Shutdown => shutdown = true,
            }
        }

        // 3. measure
        let reading = parts.backend.read();
        let answered = reading.is_ok();
        if let Some(t) = parts.supervisor.backend_result(reading.as_ref().map(|_| ()).map_err(|e| *e)) {
            trip = trip.or(Some(t));
        }
        let reading = reading.unwrap_or_default();
        let measured = parts.source.angle(&reading);
        if answered && parts.supervisor.measurement(measured.is_some()).is_some() {
            trip = trip.or(Some(parts.source.missing_trip()));
        }
        // a missing angle (a dropped frame) is held until the supervisor
        // trips, so that one lost frame does not jolt the finger
        if measured.is_some() {
            y_last = measured;
        } else if y_last.is_some() {
            parts.shared.measurements_held.fetch_add(1, Ordering::Relaxed);
        }
        let y = measured.or(y_last);

        // 4. decide: the controller while a run is active and safe, else 0 kPa
        let mut sample = Sample { angle_rad: y.unwrap_or(f64::NAN), ..Sample::default() };
        if let Some(t) = reading.truth {
            sample.pressure_pa = t.p_pa;
            sample.true_angle_rad = t.theta_rad;
            sample.disturbance_rad = t.disturbance_rad;
        } else if let Some(p) = reading.pressure_pa {
            sample.pressure_pa = p;
        }
        let safe = trip.is_some() || stop.is_some() || shutdown;
        let mut run_tag = None;
        let u = match (&mut active, y) {
            (Some(a), Some(y)) if !safe => {
                let t_run = a.samples as f64 * dt;
                let r = parts.trajectory.sample(t_run);
                let (lo, hi) = parts.supervisor.limits(u_prev);
                let out = parts.controller.step_within(r, y, lo, hi);
                sample.t_s = t_run;
                sample.seq = a.samples;
                sample.reference_rad = r;
                sample.nominal_rad = out.y_a_rad;
                sample.error_rad = out.x_e_rad;
                sample.f_rad = out.f_rad;
                sample.r_a_rad = out.r_a_rad;
                run_tag = Some(a.run);
                parts.supervisor.clamp(out.u_pa, u_prev)
            }
            _ => 0.0,
        };
        sample.command_pa = u;

        // 5. act
        let _ = parts.backend.apply(u);
        u_prev = u;
        parts.shared.last_command_bits.store(u.to_bits(), Ordering::Relaxed);

        // 6. hand the sample on (never blocks; a full queue is counted)
        let tel = Telemetry {
            seq,
            t_s: seq as f64 * dt,
            run: run_tag,
            sample,
            has_pressure: reading.pressure_pa.is_some(),
            has_truth: reading.truth.is_some(),
        };
        if parts.outputs.telemetry.try_send(tel).is_err() {
            parts.shared.telemetry_dropped.fetch_add(1, Ordering::Relaxed);
        }
        if let (Some(run), Some(a)) = (run_tag, active.as_mut()) {
            if parts.outputs.record.try_send((run, sample)).is_err() {
                parts.shared.recorder_dropped.fetch_add(1, Ordering::Relaxed);
            }
            a.samples += 1;
            if a.samples >= a.planned {
                stop = stop.or(Some(StopReason::Completed));
            }
        }

        // 7. the run ends: completed, stopped, tripped or shut down
        if let Some(t) = trip {
            // what was held is not evidence for the next run
            y_last = None;
            send_event(&parts, LoopEvent::Tripped { trip: t, seq });
        }
        let reason = trip.map(StopReason::Tripped).or(stop).or(shutdown.then_some(StopReason::Shutdown));
        if let (Some(reason), Some(a)) = (reason, active.as_ref()) {
            send_event(&parts, LoopEvent::RunStopped { run: a.run, seq, samples: a.samples, reason });
            active = None;
        }
        parts.shared.steps.fetch_add(1, Ordering::Relaxed);
        seq += 1;
        if shutdown {
            // vent: 0 kPa was applied this step
            let _ = parts.backend.apply(0.0);
            send_event(&parts, LoopEvent::Ended { seq });
            parts.shared.running.store(false, Ordering::Release);
            return parts;
        }
        if overrun > 0 {
            overrun -= 1;
            let until = Instant::now() + parts.period * 2 + parts.period / 2;
            while Instant::now() < until {
                std::hint::spin_loop();
            }
        }
    }
}
