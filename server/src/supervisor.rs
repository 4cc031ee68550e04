//! The safety supervisor (docs/ARCHITECTURE.md, Safety): command clamp and slew limit,
//! and the watchdogs that trip the safe state. Pure logic, called by the loop.

use std::time::Duration;

use crate::backend::BackendError;
pub use crate::trip::Trip;

/// How the loop thread woke for a step (what the deadline watchdog judges).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Wake {
    /// The step's deadline was missed by a period or more.
    pub missed: bool,
    /// How long the regulator has held the command in force: since the
    /// previous step applied it (`None`: not measured, and a missed step
    /// counts one period for each in a row).
    pub held: Option<Duration>,
}

impl From<bool> for Wake {
    /// A step on time, or one missed by an unmeasured time.
    fn from(missed: bool) -> Self {
        Self { missed, held: None }
    }
}

/// Limits and watchdog counters.
#[derive(Debug, Clone)]
pub struct Supervisor {
    u_max_pa: f64,
    slew_pa_per_sample: f64,
    silent_limit: u32,
    dt: Duration,
    max_stale: Duration,
    silent: u32,
    missing: u32,
    misses: u32,
    deadline_tripped: bool,
}

impl Supervisor {
    /// From the limits: `u_max` (Pa), slew (Pa/s) at period `dt_s`, the
    /// number of consecutive bad periods that trip the backend and
    /// measurement watchdogs, and `miss_limit` periods as the deadline
    /// watchdog's time (see [`Supervisor::with_max_stale`]).
    pub fn new(u_max_pa: f64, slew_pa_per_s: f64, dt_s: f64, silent_limit: u32, miss_limit: u32) -> Self {
        let dt = Duration::try_from_secs_f64(dt_s).unwrap_or(Duration::ZERO);
        Self {
            u_max_pa,
            slew_pa_per_sample: slew_pa_per_s * dt_s,
            silent_limit,
            dt,
            max_stale: dt.saturating_mul(miss_limit),
            silent: 0,
            missing: 0,
            misses: 0,
            deadline_tripped: false,
        }
    }

    /// The deadline watchdog trips when no step has run for `max_stale` (`[safety] max_stale_command_ms`): how long the
    /// regulator may hold a stale command (docs/ARCHITECTURE.md, Safety).
    pub fn with_max_stale(mut self, max_stale: Duration) -> Self {
        self.max_stale = max_stale;
        self
    }

    /// The command range this sample allows after `u_prev`: `[0, u_max]`
    /// narrowed by the slew limit.
    pub fn limits(&self, u_prev: f64) -> (f64, f64) {
        ((u_prev - self.slew_pa_per_sample).max(0.0), (u_prev + self.slew_pa_per_sample).min(self.u_max_pa))
    }

    /// The last line of defence: whatever `u` is, the result is in the limits (R6).
    pub fn clamp(&self, u: f64, u_prev: f64) -> f64 {
        let (lo, hi) = self.limits(u_prev);
        if u.is_nan() { lo } else { u.clamp(lo, hi) }
    }

    /// The deadline watchdog's stale-command limit.
    pub fn max_stale(&self) -> Duration {
        self.max_stale
    }

    /// The upper command limit (Pa).
    pub fn u_max_pa(&self) -> f64 {
        self.u_max_pa
    }

    /// Reports whether the backend answered; trips once, at the `silent_limit`-th silent period in a row.
    pub fn backend(&mut self, answered: bool) -> Option<Trip> {
        self.backend_result(if answered { Ok(()) } else { Err(BackendError::Silent) })
    }

    /// [`Supervisor::backend`] with the reason: the trip names the fault of the period that trips.
    pub fn backend_result(&mut self, r: Result<(), BackendError>) -> Option<Trip> {
        self.silent = if r.is_ok() { 0 } else { self.silent + 1 };
        let trip = match r {
            Ok(()) | Err(BackendError::Silent) => Trip::BackendSilent,
            Err(BackendError::Disconnected) => Trip::BackendDisconnected,
            Err(BackendError::BadChecksum) => Trip::BackendBadChecksum,
            Err(BackendError::Garbage) => Trip::BackendGarbage,
            Err(BackendError::Refused(_)) => Trip::BackendRefused,
        };
        (self.silent == self.silent_limit).then_some(trip)
    }

    /// Reports whether an angle was measured; trips after `silent_limit` periods without.
    pub fn measurement(&mut self, measured: bool) -> Option<Trip> {
        self.missing = if measured { 0 } else { self.missing + 1 };
        (self.missing == self.silent_limit).then_some(Trip::MeasurementMissing)
    }

    /// Reports how the loop woke; trips when no step has run for the
    /// stale-command limit (time, not periods: jitter that delays steps but
    /// keeps the command fresh never trips), once per stretch of missed steps.
    pub fn deadline(&mut self, wake: impl Into<Wake>) -> Option<Trip> {
        let w = wake.into();
        if !w.missed {
            self.misses = 0;
            self.deadline_tripped = false;
            return None;
        }
        self.misses = self.misses.saturating_add(1);
        let held = w.held.unwrap_or_else(|| self.dt.saturating_mul(self.misses));
        let trip = !self.deadline_tripped && held >= self.max_stale;
        self.deadline_tripped |= trip;
        trip.then_some(Trip::DeadlineMissed)
    }

    /// Clears the watchdog counters (a new run).
    pub fn rearm(&mut self) {
        self.silent = 0;
        self.missing = 0;
        self.misses = 0;
        self.deadline_tripped = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamp_and_slew() {
        let s = Supervisor::new(60e3, 1000e3, 0.01, 3, 3);
        assert_eq!(s.limits(0.0), (0.0, 10e3));
        assert_eq!(s.clamp(1e9, 55e3), 60e3);
        assert_eq!(s.clamp(-5.0, 0.0), 0.0);
        assert_eq!(s.clamp(f64::NAN, 20e3), 10e3);
        assert_eq!(s.clamp(30e3, 25e3), 30e3);
    }

    #[test]
    fn watchdogs_trip_on_the_third_bad_period() {
        let mut s = Supervisor::new(60e3, 1e6, 0.1, 3, 3);
        assert_eq!(s.backend(false), None);
        assert_eq!(s.backend(false), None);
        assert_eq!(s.backend(true), None);
        assert_eq!(s.backend(false), None);
        assert_eq!(s.backend(false), None);
        assert_eq!(s.backend(false), Some(Trip::BackendSilent));
        // the trip names the fault of the period that trips
        s.rearm();
        assert_eq!(s.backend_result(Err(BackendError::Silent)), None);
        assert_eq!(s.backend_result(Err(BackendError::BadChecksum)), None);
        assert_eq!(s.backend_result(Err(BackendError::Disconnected)), Some(Trip::BackendDisconnected));
        assert_eq!(Trip::BackendDisconnected.code(), "safety.backend_disconnected");
        // the trip names the fault of the period that trips
        s.rearm();
        assert_eq!(s.backend_result(Err(BackendError::Silent)), None);
        assert_eq!(s.backend_result(Err(BackendError::BadChecksum)), None);
        assert_eq!(s.backend_result(Err(BackendError::Disconnected)), Some(Trip::BackendDisconnected));
        assert_eq!(Trip::BackendDisconnected.code(), "safety.backend_disconnected");
        assert_eq!(s.deadline(true), None);
        assert_eq!(s.deadline(true), None);
        assert_eq!(s.deadline(true), Some(Trip::DeadlineMissed));
        // once per fault, not every period while it lasts
        assert_eq!(s.deadline(true), None);
    }

    #[test]
    fn the_deadline_watchdog_counts_the_time_a_command_is_held_not_missed_periods() {
        // 1 kHz with 100 ms of stale command allowed
        let mut s = Supervisor::new(60e3, 1e6, 0.001, 3, 3).with_max_stale(Duration::from_millis(100));
        let late = |ms| Wake { missed: true, held: Some(Duration::from_millis(ms)) };
        // jitter: many missed periods in a row, the command never held 100 ms
        for ms in [2, 5, 9, 30, 99] {
            assert_eq!(s.deadline(late(ms)), None, "held {ms} ms");
        }
        // a loop at half its rate for a long time: fresh commands, no trip
        for _ in 0..1000 {
            assert_eq!(s.deadline(late(2)), None);
        }
        assert_eq!(s.deadline(false), None);
        for _ in 0..50 {
            assert_eq!(s.deadline(late(3)), None);
            assert_eq!(s.deadline(false), None);
        }
        // one stall of 100 ms trips, once
        assert_eq!(s.deadline(late(100)), Some(Trip::DeadlineMissed));
        assert_eq!(s.deadline(late(150)), None);
        assert_eq!(s.deadline(false), None);
        assert_eq!(s.deadline(late(120)), Some(Trip::DeadlineMissed));
    }
}
