//! The handler's book of runs: which run is current, which one is ending,
//! the next run number, and the plan of a new run (its length and sample
//! count). Plain state changes with no I/O: the handler sends to the loop
//! and the recorder, and tells the book what it sent.
//!
//! A stop (or emergency stop) is not confirmed until the loop reports the
//! run stopped; meanwhile a new run may start at once (the loop takes
//! commands in order), and the stopping run is kept as *ending* until its
//! report arrives, so that its events and counters still find it.

use std::time::SystemTime;

use fingerlab_proto::validate::MAX_RUN_S;
use fingerlab_proto::{ErrorCode, ProtoError, RunState};

use crate::rt_loop::StopReason;

/// A run the loop was told to start.
#[derive(Debug, Clone, PartialEq, Eq)]
struct BookedRun {
    number: u64,
    id: String,
    /// The recorder's dropped-sample count when it started.
    dropped_at_start: u64,
}

/// What the book knew of a run the loop reports stopped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct StoppedRun {
    /// Its id (empty if the book never knew it).
    pub(super) id: String,
    /// The recorder's dropped-sample count when it started.
    pub(super) dropped_at_start: u64,
}

/// A new run's length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Plan {
    /// Its length (s).
    pub(super) duration_s: f64,
    /// Samples it will have at the loop's period.
    pub(super) samples: u64,
}

/// The current run, the one ending, and the next number.
#[derive(Debug)]
pub(super) struct RunBook {
    run: RunState,
    /// A stop (or emergency stop) was sent for the current run; the loop has not confirmed yet.
    stopping: bool,
    current: Option<BookedRun>,
    /// A run asked to stop and already replaced by a new one, until the loop confirms.
    ending: Option<BookedRun>,
    next_run: u64,
}

impl Default for RunBook {
    fn default() -> Self {
        Self { run: RunState { active: false, run_id: None, label: None, duration_s: None }, stopping: false, current: None, ending: None, next_run: 1 }
    }
}

/// The length of a new run: `duration_s` if given, else the reference's,
/// at the loop period `dt_s`. A run lasts at most [`MAX_RUN_S`] and has at least one sample.
pub(super) fn plan(duration_s: Option<f64>, reference_duration_s: f64, dt_s: f64) -> Result<Plan, ProtoError> {
    let duration = duration_s.unwrap_or(reference_duration_s);
    // a reference is at most a day long, and so is duration_s; checked
    // again here so that no planned length can ever overflow
    if !(duration.is_finite() && duration <= MAX_RUN_S) {
        return Err(ProtoError::new(ErrorCode::RunDurationOutOfRange, format!("a run lasts at most {MAX_RUN_S} s; give a shorter duration_s")));
    }
    let samples = fingerlab_control::sim::sample_count(duration, dt_s);
    if samples == 0 {
        return Err(ProtoError::new(ErrorCode::RunDurationOutOfRange, "the run would have no samples; give duration_s or a longer reference"));
    }
    Ok(Plan { duration_s: duration, samples: samples as u64 })
}

/// A run's id: its start time to the second, letters and digits only, and its number (`20260102T030405Z-7`).
pub(super) fn run_id(started: SystemTime, number: u64) -> String {
    let stamp: String = humantime::format_rfc3339_seconds(started).to_string().chars().filter(|c| c.is_ascii_alphanumeric()).collect();
    format!("{stamp}-{number}")
}

/// The manifest's `status` of a run that stopped for `reason`.
pub(super) fn stop_status(reason: StopReason) -> &'static str {
    match reason {
        StopReason::Completed => "completed",
        StopReason::Stopped => "stopped",
        StopReason::Tripped(_) => "tripped",
        StopReason::Shutdown => "shutdown",
    }
}

impl RunBook {
    /// The run as `state` shows it.
    pub(super) fn state(&self) -> &RunState {
        &self.run
    }

    /// Whether a run is active (stopping or not).
    pub(super) fn active(&self) -> bool {
        self.run.active
    }

    /// The number the next run gets.
    pub(super) fn next_number(&self) -> u64 {
        self.next_run
    }

    /// The run whose events are recorded now.
    pub(super) fn current_number(&self) -> Option<u64> {
        self.current.as_ref().map(|c| c.number)
    }

    /// A new run may start unless one is active and not asked to stop.
    pub(super) fn check_start(&self) -> Result<(), ProtoError> {
        if self.run.active && !self.stopping {
            return Err(ProtoError::new(ErrorCode::RunAlreadyActive, format!("run {} is active; stop it first", self.run.run_id.clone().unwrap_or_default())));
        }
        Ok(())
    }

    /// A stop needs an active run.
    pub(super) fn check_stop(&self) -> Result<(), ProtoError> {
        if !self.run.active {
            return Err(ProtoError::new(ErrorCode::RunNotActive, "no run is active"));
        }
        Ok(())
    }

    /// The loop was told to stop the current run.
    pub(super) fn stop_sent(&mut self) {
        self.stopping = true;
    }

    /// The loop was told to stop at once (an emergency stop), run or not.
    pub(super) fn estop_sent(&mut self) {
        self.stopping = self.run.active;
    }

    /// The loop was told to start run [`RunBook::next_number`] as `id`: it
    /// is current now, and a run still stopping becomes the ending one.
    pub(super) fn started(&mut self, id: String, label: Option<String>, duration_s: f64, dropped_at_start: u64) {
        let number = self.next_run;
        self.next_run += 1;
        self.stopping = false;
        self.ending = self.current.take();
        self.run = RunState { active: true, run_id: Some(id.clone()), label, duration_s: Some(duration_s) };
        self.current = Some(BookedRun { number, id, dropped_at_start });
    }

    /// The id of run `number` if it is the current one (empty otherwise).
    pub(super) fn current_id(&self, number: u64) -> String {
        self.current.as_ref().filter(|c| c.number == number).map(|c| c.id.clone()).unwrap_or_default()
    }

    /// What the book knows of run `number`, current or ending.
    pub(super) fn lookup(&self, number: u64) -> StoppedRun {
        let this = self.current.as_ref().filter(|c| c.number == number).or(self.ending.as_ref().filter(|c| c.number == number));
        StoppedRun { id: this.map(|c| c.id.clone()).unwrap_or_default(), dropped_at_start: this.map(|c| c.dropped_at_start).unwrap_or(0) }
    }

    /// The loop reports run `number` stopped: it is forgotten, and if it was
    /// the current one no run is active any more.
    pub(super) fn stopped(&mut self, number: u64) {
        if self.ending.as_ref().is_some_and(|c| c.number == number) {
            self.ending = None;
        }
        if self.current.as_ref().is_some_and(|c| c.number == number) {
            self.current = None;
            self.run.active = false;
            self.stopping = false;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, UNIX_EPOCH};

    fn start(book: &mut RunBook, id: &str) -> u64 {
        book.check_start().unwrap();
        let n = book.next_number();
        book.started(id.into(), None, 1.0, 10 * n);
        n
    }

    #[test]
    fn a_run_is_active_until_the_loop_reports_it_stopped() {
        let mut book = RunBook::default();
        assert_eq!(book.check_stop().unwrap_err().code, ErrorCode::RunNotActive);
        let n = start(&mut book, "a-1");
        assert_eq!((n, book.current_number()), (1, Some(1)));
        assert_eq!(book.state(), &RunState { active: true, run_id: Some("a-1".into()), label: None, duration_s: Some(1.0) });
        let e = book.check_start().unwrap_err();
        assert_eq!((e.code, e.message.as_str()), (ErrorCode::RunAlreadyActive, "run a-1 is active; stop it first"));
        book.check_stop().unwrap();
        book.stop_sent();
        // still active while stopping
        assert!(book.active());
        book.stopped(1);
        assert!(!book.active());
        assert_eq!(book.current_number(), None);
        // the last run's id stays for `state`
        assert_eq!(book.state().run_id.as_deref(), Some("a-1"));
    }

    #[test]
    fn a_run_may_start_while_the_last_one_is_stopping() {
        let mut book = RunBook::default();
        start(&mut book, "a-1");
        book.stop_sent();
        let n = start(&mut book, "b-2");
        assert_eq!(n, 2);
        // the ending run is still known for its stop report
        assert_eq!(book.lookup(1), StoppedRun { id: "a-1".into(), dropped_at_start: 10 });
        book.stopped(1);
        assert!(book.active(), "the old run's stop must not end the new one");
        assert_eq!(book.current_id(2), "b-2");
        assert_eq!(book.lookup(1), StoppedRun { id: String::new(), dropped_at_start: 0 });
        book.stopped(2);
        assert!(!book.active());
    }

    #[test]
    fn an_emergency_stop_lets_a_new_run_start_only_if_one_was_active() {
        let mut book = RunBook::default();
        book.estop_sent();
        start(&mut book, "a-1");
        book.estop_sent();
        start(&mut book, "b-2");
        assert_eq!(book.current_id(2), "b-2");
        assert_eq!(book.current_id(1), "");
    }

    #[test]
    fn the_plan_takes_the_reference_length_unless_given_one() {
        assert_eq!(plan(None, 2.0, 0.01).unwrap(), Plan { duration_s: 2.0, samples: 200 });
        assert_eq!(plan(Some(0.5), 2.0, 0.01).unwrap(), Plan { duration_s: 0.5, samples: 50 });
        for bad in [f64::INFINITY, f64::NAN, MAX_RUN_S + 1.0] {
            assert_eq!(plan(Some(bad), 2.0, 0.01).unwrap_err().code, ErrorCode::RunDurationOutOfRange, "{bad}");
        }
        let e = plan(None, 0.001, 0.01).unwrap_err();
        assert_eq!(e.code, ErrorCode::RunDurationOutOfRange);
        assert!(e.message.contains("no samples"));
    }

    #[test]
    fn run_ids_are_the_start_time_and_the_number() {
        assert_eq!(run_id(UNIX_EPOCH + Duration::from_secs(86_400 + 3_723), 7), "19700102T010203Z-7");
    }

    #[test]
    fn stop_reasons_name_the_manifest_status() {
        assert_eq!(stop_status(StopReason::Completed), "completed");
        assert_eq!(stop_status(StopReason::Tripped(crate::trip::Trip::Estop)), "tripped");
    }
}
