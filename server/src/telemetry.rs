//! The telemetry hub (docs/ARCHITECTURE.md, Processes): every loop step leaves the loop
//! once, as a [`Telemetry`], and the hub hands it to every subscriber — the
//! zenoh publisher, the HTTP stream, the recorder — each through a bounded
//! queue of its own. The loop thread owns the hub: publishing is a
//! `try_send` per subscriber, never a wait, never an allocation; a full
//! queue loses that subscriber's sample and counts it, and slows nobody else.
//!
//! Subscribers are declared while the server is wired, before the loop runs;
//! the order of samples in each queue is the loop's, and a sample is queued
//! before the loop reports the event that follows it (a run's stop reaches
//! the recorder after every sample of the run).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use crossbeam_channel::{Receiver, Sender};
use fingerlab_control::sim::Sample;
use fingerlab_proto::run_csv::Row;
use fingerlab_proto::{AngleMsg, LiveStep, PressureMsg};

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

impl Telemetry {
    /// The `angle` and `pressure` messages of this step (docs/ZENOH.md), the
    /// same for every interface that sends them.
    pub fn messages(&self) -> (AngleMsg, PressureMsg) {
        let step =
            LiveStep { seq: self.seq, t_s: self.t_s, run: self.run, has_pressure: self.has_pressure, has_truth: self.has_truth, published_unix_us: unix_us() };
        step.messages(&Row::of(&self.sample))
    }
}

/// Microseconds since the Unix epoch.
pub fn unix_us() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0)
}

/// Which steps a subscriber wants.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Steps {
    /// Every step.
    All,
    /// Only the steps of a run (the recorder).
    InRun,
}

struct Subscriber {
    queue: Sender<Telemetry>,
    steps: Steps,
    dropped: Arc<AtomicU64>,
}

/// The hub: declare subscribers, then move it into the loop.
#[derive(Default)]
pub struct TelemetryHub {
    subscribers: Vec<Subscriber>,
}

impl std::fmt::Debug for TelemetryHub {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TelemetryHub").field("subscribers", &self.subscribers.len()).finish()
    }
}

impl TelemetryHub {
    /// A hub with no subscribers.
    pub fn new() -> Self {
        Self::default()
    }

    /// A subscriber of `steps` with a queue of `capacity` samples; a sample
    /// its full queue cannot take is counted in `dropped`.
    pub fn subscribe(&mut self, steps: Steps, capacity: usize, dropped: Arc<AtomicU64>) -> Receiver<Telemetry> {
        let (queue, rx) = crossbeam_channel::bounded(capacity);
        self.subscribers.push(Subscriber { queue, steps, dropped });
        rx
    }

    /// Hands `t` to every subscriber that wants it (loop thread: never
    /// blocks, never allocates). A subscriber that went away is skipped.
    pub fn publish(&self, t: &Telemetry) {
        for s in &self.subscribers {
            if s.steps == Steps::InRun && t.run.is_none() {
                continue;
            }
            if let Err(crossbeam_channel::TrySendError::Full(_)) = s.queue.try_send(*t) {
                s.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(seq: u64, run: Option<u64>) -> Telemetry {
        Telemetry { seq, t_s: seq as f64, run, sample: Sample::default(), has_pressure: false, has_truth: false }
    }

    #[test]
    fn each_subscriber_gets_what_it_asked_for_and_a_full_one_slows_nobody() {
        let mut hub = TelemetryHub::new();
        let (slow_drops, rec_drops) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
        let all = hub.subscribe(Steps::All, 100, Arc::new(AtomicU64::new(0)));
        let slow = hub.subscribe(Steps::All, 2, slow_drops.clone());
        let rec = hub.subscribe(Steps::InRun, 100, rec_drops.clone());
        for k in 0..10 {
            hub.publish(&step(k, (k >= 5).then_some(1)));
        }
        assert_eq!(all.try_iter().map(|t| t.seq).collect::<Vec<_>>(), (0..10).collect::<Vec<_>>());
        assert_eq!(slow.len(), 2);
        assert_eq!(slow_drops.load(Ordering::Relaxed), 8);
        assert_eq!(rec.try_iter().map(|t| t.seq).collect::<Vec<_>>(), vec![5, 6, 7, 8, 9]);
        assert_eq!(rec_drops.load(Ordering::Relaxed), 0);
        // a subscriber that went away is no drop
        drop(all);
        hub.publish(&step(10, None));
    }

    #[test]
    fn messages_carry_run_fields_only_in_a_run() {
        let (a, p) = step(3, None).messages();
        assert_eq!((a.seq, a.reference_rad, p.pressure_kpa), (3, None, None));
        let (a, _) = step(4, Some(2)).messages();
        assert_eq!((a.run, a.reference_rad), (Some(2), Some(0.0)));
    }
}
