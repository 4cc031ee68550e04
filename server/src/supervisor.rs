//! The safety supervisor (docs/ARCHITECTURE.md, Safety): command clamp and slew limit,
//! and the watchdogs that trip the safe state. Pure logic, called by the loop.

use crate::backend::BackendError;
pub use crate::trip::Trip;

/// Limits and watchdog counters.
#[derive(Debug, Clone)]
pub struct Supervisor {
    u_max_pa: f64,
    slew_pa_per_sample: f64,
    silent_limit: u32,
    miss_limit: u32,
    silent: u32,
    missing: u32,
    misses: u32,
}

impl Supervisor {
    /// From the limits: `u_max` (Pa), slew (Pa/s) at period `dt_s`, and the
    /// number of consecutive bad periods that trip.
    pub fn new(u_max_pa: f64, slew_pa_per_s: f64, dt_s: f64, silent_limit: u32, miss_limit: u32) -> Self {
        Self { u_max_pa, slew_pa_per_sample: slew_pa_per_s * dt_s, silent_limit, miss_limit, silent: 0, missing: 0, misses: 0 }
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

    /// Reports whether this period's deadline was missed; trips after `miss_limit` in a row.
    pub fn deadline(&mut self, missed: bool) -> Option<Trip> {
        self.misses = if missed { self.misses + 1 } else { 0 };
        (self.misses == self.miss_limit).then_some(Trip::DeadlineMissed)
    }

    /// Clears the watchdog counters (a new run).
    pub fn rearm(&mut self) {
        self.silent = 0;
        self.missing = 0;
        self.misses = 0;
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
}
