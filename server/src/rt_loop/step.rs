//! One loop step as a plain function of the loop's state (docs/ARCHITECTURE.md: data
//! flows one way — measure, decide, act, hand on): the commands that arrived
//! are applied between samples, then the backend is read, the angle taken
//! from the measurement source, the controller (or 0 kPa when no run is
//! active and safe) decides, the supervisor clamps, the backend acts. No
//! clock, no thread, no channel: the thread around it keeps time and moves
//! data, and tests drive it step by step.

use fingerlab_control::sim::Sample;
use fingerlab_control::{Controller, Trajectory};
use fingerlab_proto::validate::FaultCmd;

use super::{LoopCmd, LoopEvent, StopReason};
use crate::backend::{Backend, MeasurementSource};
use crate::supervisor::{Supervisor, Wake};
use crate::telemetry::Telemetry;
use crate::trip::Trip;

struct ActiveRun {
    run: u64,
    samples: u64,
    planned: u64,
}

/// What a step gives back to the thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    /// The step's telemetry (for the hub).
    pub telemetry: Telemetry,
    /// The angle was missing and the last one held.
    pub measurement_held: bool,
    /// A shutdown was asked: the finger is vented, the loop ends.
    pub shutdown: bool,
    /// Fault injection: overrun the deadline for this many steps.
    pub overrun: u32,
}

/// What [`LoopState::into_parts`] hands back for teardown.
pub type LoopParts = (Box<dyn Backend>, Box<dyn MeasurementSource>, Controller, Box<Trajectory>, Supervisor);

/// Everything the loop decides with, between steps.
pub struct LoopState {
    backend: Box<dyn Backend>,
    source: Box<dyn MeasurementSource>,
    controller: Controller,
    trajectory: Box<Trajectory>,
    supervisor: Supervisor,
    dt: f64,
    active: Option<ActiveRun>,
    u_prev: f64,
    y_last: Option<f64>,
    /// The measurement fault shown as degraded (idle at 0 kPa), until an angle comes again.
    degraded: Option<Trip>,
}

impl LoopState {
    /// A loop of period `dt_s` holding 0 kPa, no run active.
    pub fn new(
        backend: Box<dyn Backend>,
        source: Box<dyn MeasurementSource>,
        controller: Controller,
        trajectory: Box<Trajectory>,
        supervisor: Supervisor,
        dt_s: f64,
    ) -> Self {
        Self { backend, source, controller, trajectory, supervisor, dt: dt_s, active: None, u_prev: 0.0, y_last: None, degraded: None }
    }

    /// The deadline watchdog's stale-command limit (fault injection overruns past it).
    pub fn max_stale(&self) -> std::time::Duration {
        self.supervisor.max_stale()
    }

    /// The parts back, for teardown outside the loop.
    pub fn into_parts(self) -> LoopParts {
        (self.backend, self.source, self.controller, self.trajectory, self.supervisor)
    }

    /// Loop step `seq`: `wake` says whether the thread woke a period or more
    /// late and how long the command in force was held (a `bool`: missed or not);
    /// `commands` are those that arrived since the last step (applied in
    /// order, between samples); events go to `events` as they happen.
    pub fn step(&mut self, seq: u64, wake: impl Into<Wake>, commands: impl IntoIterator<Item = LoopCmd>, events: &mut impl FnMut(LoopEvent)) -> StepOutput {
        // 1. commands, between samples
        let mut trip: Option<Trip> = self.supervisor.deadline(wake);
        let mut stop: Option<StopReason> = None;
        let mut shutdown = false;
        let mut overrun = 0;
        for cmd in commands {
            match cmd {
                LoopCmd::SetReference(new) => {
                    let old = std::mem::replace(&mut self.trajectory, new);
                    events(LoopEvent::ReferenceInstalled { old, seq });
                }
                LoopCmd::SetGains(g) => {
                    self.controller.set_gains(g);
                    events(LoopEvent::GainsChanged { seq });
                }
                LoopCmd::SetMethod(m) => {
                    self.controller.set_method(m);
                    events(LoopEvent::MethodSwitched { method: m, seq });
                }
                LoopCmd::Start { run, seed, samples } => {
                    if let Some(a) = self.active.take() {
                        events(LoopEvent::RunStopped { run: a.run, seq, samples: a.samples, reason: StopReason::Stopped });
                    }
                    // a stop queued before this start was for the run just ended
                    // (an emergency stop is not cleared: safety wins)
                    stop = None;
                    self.backend.begin_run(seed);
                    self.controller.reset();
                    self.supervisor.rearm();
                    self.u_prev = 0.0;
                    self.active = Some(ActiveRun { run, samples: 0, planned: samples });
                    events(LoopEvent::RunStarted { run, seq });
                }
                LoopCmd::Stop => stop = Some(StopReason::Stopped),
                LoopCmd::Estop => trip = Some(Trip::Estop),
                LoopCmd::Fault(FaultCmd::StallBackend) => self.backend.set_stalled(true),
                LoopCmd::Fault(FaultCmd::ResumeBackend) => self.backend.set_stalled(false),
                LoopCmd::Fault(FaultCmd::Overrun { samples }) => overrun = samples,
                LoopCmd::Shutdown => shutdown = true,
            }
        }

        // 2. measure
        let reading = self.backend.read();
        let answered = reading.is_ok();
        if let Some(t) = self.supervisor.backend_result(reading.as_ref().map(|_| ()).map_err(|e| *e)) {
            trip = trip.or(Some(t));
        }
        let reading = reading.unwrap_or_default();
        let measured = self.source.angle(&reading);
        // the measurement watchdog arms once the source has delivered (a
        // camera's first frame: a start is not a fault) or a run is active
        let armed = self.source.delivered() || self.active.is_some();
        if answered && armed && self.supervisor.measurement(measured.is_some()).is_some() {
            let cause = self.source.missing_trip();
            // idle at 0 kPa nothing depends on the angle: degraded, not tripped
            if self.active.is_some() || self.u_prev != 0.0 {
                trip = trip.or(Some(cause));
            } else if self.degraded.is_none() {
                self.degraded = Some(cause);
                events(LoopEvent::Degraded { cause, seq });
            }
        }
        if measured.is_some()
            && let Some(cause) = self.degraded.take()
        {
            events(LoopEvent::Recovered { cause, seq });
        }
        // a missing angle (a dropped frame) is held until the supervisor
        // trips, so that one lost frame does not jolt the finger
        let measurement_held = measured.is_none() && self.y_last.is_some();
        if measured.is_some() {
            self.y_last = measured;
        }
        let y = measured.or(self.y_last);

        // 3. decide: the controller while a run is active and safe, else 0 kPa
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
        let u = match (&mut self.active, y) {
            (Some(a), Some(y)) if !safe => {
                let t_run = a.samples as f64 * self.dt;
                let r = self.trajectory.sample(t_run);
                let (lo, hi) = self.supervisor.limits(self.u_prev);
                let out = self.controller.step_within(r, y, lo, hi);
                sample.t_s = t_run;
                sample.seq = a.samples;
                sample.reference_rad = r;
                sample.nominal_rad = out.y_a_rad;
                sample.error_rad = out.x_e_rad;
                sample.f_rad = out.f_rad;
                sample.r_a_rad = out.r_a_rad;
                run_tag = Some(a.run);
                self.supervisor.clamp(out.u_pa, self.u_prev)
            }
            _ => 0.0,
        };
        sample.command_pa = u;

        // 4. act
        let _ = self.backend.apply(u);
        self.u_prev = u;
        let telemetry =
            Telemetry { seq, t_s: seq as f64 * self.dt, run: run_tag, sample, has_pressure: reading.pressure_pa.is_some(), has_truth: reading.truth.is_some() };
        if let (Some(_), Some(a)) = (run_tag, self.active.as_mut()) {
            a.samples += 1;
            if a.samples >= a.planned {
                stop = stop.or(Some(StopReason::Completed));
            }
        }

        // 5. the run ends: completed, stopped, tripped or shut down
        if let Some(t) = trip {
            // what was held is not evidence for the next run
            self.y_last = None;
            events(LoopEvent::Tripped { trip: t, seq });
        }
        let reason = trip.map(StopReason::Tripped).or(stop).or(shutdown.then_some(StopReason::Shutdown));
        if let (Some(reason), Some(a)) = (reason, self.active.as_ref()) {
            events(LoopEvent::RunStopped { run: a.run, seq, samples: a.samples, reason });
            self.active = None;
        }
        if shutdown {
            // vent: 0 kPa was applied this step; say it once more
            let _ = self.backend.apply(0.0);
        }
        StepOutput { telemetry, measurement_held, shutdown, overrun }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fingerlab_control::{ControllerConfig, Method, TwinParams};

    use crate::backend::{BackendAngle, TwinBackend};

    fn state(dt: f64) -> LoopState {
        let mut cfg = ControllerConfig::paper(Method::Proposed);
        cfg.dt_s = dt;
        LoopState::new(
            Box::new(TwinBackend::new(&TwinParams::default(), dt, 1, true).unwrap()),
            Box::new(BackendAngle),
            Controller::new(&cfg).unwrap(),
            Box::new(Trajectory::staircase()),
            Supervisor::new(60e3, 1e6, dt, 3, 3),
            dt,
        )
    }

    /// Steps `n` times with no commands; the outputs and the events.
    fn steps(s: &mut LoopState, from: u64, n: u64) -> (Vec<StepOutput>, Vec<LoopEvent>) {
        let mut events = vec![];
        let outs = (from..from + n).map(|k| s.step(k, false, [], &mut |e| events.push(e))).collect();
        (outs, events)
    }

    #[test]
    fn idle_it_holds_zero_and_a_run_follows_the_controller_to_its_planned_end() {
        let mut s = state(0.1);
        let (idle, ev) = steps(&mut s, 0, 3);
        assert!(ev.is_empty() && idle.iter().all(|o| o.telemetry.sample.command_pa == 0.0 && o.telemetry.run.is_none()));
        let mut ev = vec![];
        let first = s.step(3, false, [LoopCmd::Start { run: 7, seed: 1, samples: 5 }], &mut |e| ev.push(e));
        assert!(matches!(ev[..], [LoopEvent::RunStarted { run: 7, seq: 3 }]));
        assert_eq!((first.telemetry.run, first.telemetry.sample.seq), (Some(7), 0));
        assert!(first.telemetry.sample.command_pa > 0.0, "the controller commands pressure for 0.5 rad");
        let (rest, ev) = steps(&mut s, 4, 5);
        // the 5th sample of the run completes it; the step after is idle again
        assert_eq!(rest.iter().filter(|o| o.telemetry.run == Some(7)).count(), 4);
        assert!(matches!(ev[..], [LoopEvent::RunStopped { run: 7, samples: 5, reason: StopReason::Completed, .. }]), "{ev:?}");
        assert_eq!(rest[4].telemetry.sample.command_pa, 0.0);
    }

    #[test]
    fn an_emergency_stop_zeroes_the_command_of_the_step_that_takes_it() {
        let mut s = state(0.1);
        let mut ev = vec![];
        s.step(0, false, [LoopCmd::Start { run: 1, seed: 1, samples: 100 }], &mut |e| ev.push(e));
        steps(&mut s, 1, 5);
        ev.clear();
        let o = s.step(6, false, [LoopCmd::Estop], &mut |e| ev.push(e));
        assert_eq!((o.telemetry.sample.command_pa, o.telemetry.run), (0.0, None));
        assert!(
            matches!(ev[..], [LoopEvent::Tripped { trip: Trip::Estop, seq: 6 }, LoopEvent::RunStopped { reason: StopReason::Tripped(Trip::Estop), .. }]),
            "{ev:?}"
        );
    }

    #[test]
    fn missed_deadlines_trip_within_their_limit_and_a_stop_then_start_in_one_step_runs_the_new_run() {
        let mut s = state(0.1);
        let mut ev = vec![];
        s.step(0, false, [LoopCmd::Start { run: 1, seed: 1, samples: 100 }], &mut |e| ev.push(e));
        ev.clear();
        let outs: Vec<_> = (1..=3).map(|k| s.step(k, true, [], &mut |e| ev.push(e))).collect();
        assert!(ev.iter().any(|e| matches!(e, LoopEvent::Tripped { trip: Trip::DeadlineMissed, .. })), "{ev:?}");
        assert_eq!(outs.last().unwrap().telemetry.sample.command_pa, 0.0);
        ev.clear();
        let o = s.step(4, false, [LoopCmd::Start { run: 2, seed: 1, samples: 10 }, LoopCmd::Stop, LoopCmd::Start { run: 3, seed: 1, samples: 10 }], &mut |e| {
            ev.push(e)
        });
        assert_eq!(o.telemetry.run, Some(3));
        assert!(
            matches!(ev[..], [LoopEvent::RunStarted { run: 2, .. }, LoopEvent::RunStopped { run: 2, samples: 0, .. }, LoopEvent::RunStarted { run: 3, .. }]),
            "{ev:?}"
        );
    }

    /// A camera-like source: nothing until `from`, angles until `until`, then nothing.
    struct Frames {
        k: u64,
        from: u64,
        until: u64,
    }

    impl MeasurementSource for Frames {
        fn angle(&mut self, _: &crate::backend::Reading) -> Option<f64> {
            self.k += 1;
            (self.from..self.until).contains(&self.k).then_some(0.1)
        }
        fn missing_trip(&self) -> Trip {
            Trip::CameraStale
        }
        fn delivered(&self) -> bool {
            self.k >= self.from
        }
    }

    fn camera_state(from: u64, until: u64) -> LoopState {
        let mut s = state(0.1);
        s.source = Box::new(Frames { k: 0, from, until });
        s
    }

    #[test]
    fn a_late_first_frame_does_not_trip_and_an_idle_hiccup_degrades_but_a_run_trips() {
        // no frame for 20 steps (a slow start), frames until step 30, then none
        let mut s = camera_state(21, 31);
        let (_, ev) = steps(&mut s, 0, 20);
        assert!(ev.is_empty(), "a start without frames: {ev:?}");
        let (_, ev) = steps(&mut s, 20, 20);
        assert!(matches!(ev[..], [LoopEvent::Degraded { cause: Trip::CameraStale, .. }]), "idle at 0 kPa: degraded, not tripped: {ev:?}");
        // back: recovered
        let mut s = camera_state(1, 11);
        steps(&mut s, 0, 15);
        let mut ev = vec![];
        s.step(15, false, [LoopCmd::Start { run: 1, seed: 1, samples: 100 }], &mut |e| ev.push(e));
        // during a run the same loss trips within 3 periods
        let (_, ev) = steps(&mut s, 16, 3);
        assert!(ev.iter().any(|e| matches!(e, LoopEvent::Tripped { trip: Trip::CameraStale, .. })), "{ev:?}");
        let mut s = camera_state(1, 5);
        let (_, ev) = steps(&mut s, 0, 10);
        assert!(matches!(ev[..], [LoopEvent::Degraded { .. }]), "{ev:?}");
        s.source = Box::new(Frames { k: 0, from: 1, until: 100 });
        let (_, ev) = steps(&mut s, 10, 1);
        assert!(matches!(ev[..], [LoopEvent::Recovered { cause: Trip::CameraStale, .. }]), "{ev:?}");
    }

    #[test]
    fn a_stalled_backend_trips_after_three_silent_periods_and_shutdown_vents() {
        let mut s = state(0.1);
        let mut ev = vec![];
        s.step(0, false, [LoopCmd::Start { run: 1, seed: 1, samples: 100 }, LoopCmd::Fault(FaultCmd::StallBackend)], &mut |e| ev.push(e));
        steps(&mut s, 1, 1);
        let (_, ev) = steps(&mut s, 2, 1);
        assert!(ev.iter().any(|e| matches!(e, LoopEvent::Tripped { trip: Trip::BackendSilent, seq: 2 })), "{ev:?}");
        let o = s.step(3, false, [LoopCmd::Fault(FaultCmd::ResumeBackend), LoopCmd::Shutdown], &mut |_| {});
        assert!(o.shutdown);
        assert_eq!(o.telemetry.sample.command_pa, 0.0);
    }
}
