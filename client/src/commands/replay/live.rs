//! `fingerlab replay RUN`: a recorded run published on zenoh again, as the
//! rig published it live: the same keys under a replay rig id
//! (`<rig>-replay` unless `--rig`), the same payloads (`angle` and `pressure`
//! through `fingerlab_proto::LiveStep`, the server's own builder), the
//! recorded events on `events` at their run times, a `state` message at
//! 1 Hz, a `status` reply and a liveliness token, so that `fingerlab rigs`,
//! `watch`, the dashboard's gateway or any subscriber sees a rig.
//!
//! Pace: sample k goes out at `start + (t_k - t_from) / speed`, an absolute
//! deadline, so that sleeping late once never delays what follows.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use fingerlab_proto::run_csv::Row;
use fingerlab_proto::run_mcap::RecordedEvent;
use fingerlab_proto::{Keys, LiveStep, LoopStats, Reply, RunManifest, RunState, SCHEMA, SafetyState, StateMsg, StatusMsg};
use serde::Serialize;
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;

use crate::cli::ReplayArgs;
use crate::failure::{Exit, Failure};
use crate::remote::{Remote, rig};
use crate::run_files::{self, RunFiles};

/// Fastest replay accepted (times the recorded pace).
pub const MAX_SPEED: f64 = 10_000.0;
/// How long the replay waits, after declaring its keys, for a subscriber to be known (it plays without one).
const SUBSCRIBER_WAIT: Duration = Duration::from_secs(1);

/// One thing to send, in time order.
#[derive(Debug, Clone, Copy)]
pub enum Item<'a> {
    /// A sample (`angle` and `pressure`).
    Sample(&'a Row),
    /// An event.
    Event(&'a RecordedEvent),
}

impl Item<'_> {
    /// Its run time (s).
    pub fn t_s(&self) -> f64 {
        match self {
            Item::Sample(r) => r.t_s,
            Item::Event(e) => e.run_t_s,
        }
    }
}

/// What a replay sends: the samples and events between `--from` and `--to`, merged in time order.
#[derive(Debug, Clone)]
pub struct Schedule<'a> {
    /// Run time the replay starts at (s): `--from`, or the first sample's or event's.
    pub t_from: f64,
    /// Everything to send, in order.
    pub items: Vec<Item<'a>>,
    /// Samples among the items.
    pub samples: usize,
    /// Run time of the first and the last sample (s).
    pub span_s: (f64, f64),
}

/// The samples with `from <= t_s <= to` and the events in the same window;
/// an event goes before the samples of its time, except a `run_stop`, which
/// follows them, as it does live.
pub fn schedule<'a>(all: &'a [Row], events: &'a [RecordedEvent], from: Option<f64>, to: Option<f64>) -> Result<Schedule<'a>, Failure> {
    for (flag, v) in [("--from", from), ("--to", to)] {
        if let Some(v) = v.filter(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(Failure::refused("replay.bad_range", format!("{flag} {v} s: a run time is a number of seconds >= 0")));
        }
    }
    let (lo, hi) = (from.unwrap_or(f64::NEG_INFINITY), to.unwrap_or(f64::INFINITY));
    if lo > hi {
        return Err(Failure::refused("replay.bad_range", format!("--from {lo} s is after --to {hi} s")));
    }
    let inside = |t: f64| lo <= t && t <= hi;
    let rows: Vec<&Row> = all.iter().filter(|r| inside(r.t_s)).collect();
    let (Some(first), Some(last)) = (rows.first(), rows.last()) else {
        let span = match (all.first(), all.last()) {
            (Some(a), Some(b)) => format!("at {} .. {} s", a.t_s, b.t_s),
            _ => "none: the recording is empty".into(),
        };
        return Err(Failure::refused("replay.empty_range", format!("no sample between --from {lo} s and --to {hi} s; the run's samples are {span}")));
    };
    let span_s = (first.t_s, last.t_s);
    let first_t = first.t_s;
    let mut pending = events.iter().filter(|e| inside(e.run_t_s)).peekable();
    let t_from = from.unwrap_or_else(|| pending.peek().map_or(first_t, |e| e.run_t_s.min(first_t)));
    let mut items = Vec::with_capacity(rows.len() + events.len());
    for r in &rows {
        while let Some(e) = pending.next_if(|e| e.run_t_s < r.t_s || (e.run_t_s == r.t_s && e.event.kind != "run_stop")) {
            items.push(Item::Event(e));
        }
        items.push(Item::Sample(r));
    }
    items.extend(pending.map(Item::Event));
    Ok(Schedule { t_from, samples: rows.len(), span_s, items })
}

/// The state a replay publishes, from the recorded run's manifest.
pub fn state_of(m: &RunManifest, rig: &str, speed: f64) -> StateMsg {
    StateMsg {
        schema: SCHEMA,
        rig: rig.to_string(),
        backend: m.backend.clone(),
        run: RunState { active: true, run_id: Some(m.run_id.clone()), label: m.label.clone(), duration_s: Some(m.planned_samples as f64 * m.dt_s) },
        method: m.method,
        gains: m.gains,
        reference: m.reference.clone(),
        safety: SafetyState { state: "ok".into(), reason: None, code: None, trips: 0 },
        lease: None,
        queue: vec![],
        bookings: vec![],
        timing: LoopStats {
            // the rate the samples go out at
            rate_hz: speed / m.dt_s,
            steps: 0,
            deadline_misses: 0,
            lateness_p50_us: 0.0,
            lateness_p99_us: 0.0,
            lateness_max_us: 0.0,
            telemetry_dropped: 0,
            recorder_dropped: m.dropped_samples,
        },
    }
}

fn unix_us() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0)
}

/// The p-quantile of `v` (sorted here), 0 for none.
fn quantile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// What a replay did.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The rig id it published under.
    pub rig: String,
    /// The recorded run.
    pub run_id: String,
    /// The file played.
    pub source: String,
    /// Samples sent.
    pub samples: u64,
    /// Events sent.
    pub events: u64,
    /// State messages sent.
    pub states: u64,
    /// Run time of the first and last sample sent (s).
    pub first_t_s: f64,
    /// ..
    pub last_t_s: f64,
    /// Wall time from the start to the last message (s).
    pub wall_s: f64,
    /// The speed asked for.
    pub speed: f64,
    /// Recorded span of the samples sent over the wall time between the first and the last.
    pub achieved_speed: Option<f64>,
    /// How late samples went out after their deadline (us): p99 and largest.
    pub lateness_p99_us: f64,
    /// ..
    pub lateness_max_us: f64,
}

/// The zenoh side of a replay: the rig's publishers, its status queryable and liveliness token.
struct Outlet {
    angle: Publisher<'static>,
    pressure: Publisher<'static>,
    events: Publisher<'static>,
    state: Publisher<'static>,
    _status: zenoh::query::Queryable<()>,
    _token: zenoh::liveliness::LivelinessToken,
}

fn unreachable(what: &str) -> impl Fn(zenoh::Error) -> Failure + '_ {
    move |e| Failure::new(Exit::Unreachable, "rig.unreachable", format!("{what}: {e}"))
}

impl Outlet {
    /// Declares every key of rig `keys`, as a live rig's server does;
    /// `status` answers status queries, with the samples `steps` says were
    /// sent and the time since now.
    fn declare(session: &zenoh::Session, keys: &Keys, status: Arc<Mutex<StatusMsg>>, steps: Arc<AtomicU64>) -> Result<Self, Failure> {
        let began = Instant::now();
        let publisher = |key: String| {
            session
                .declare_publisher(key)
                .encoding(Encoding::APPLICATION_JSON)
                .congestion_control(CongestionControl::Block)
                .wait()
                .map_err(unreachable("publisher"))
        };
        let status = session
            .declare_queryable(keys.status())
            .callback(move |query| {
                let mut now = status.lock().unwrap_or_else(|p| p.into_inner()).clone();
                now.state.timing.steps = steps.load(Ordering::Relaxed);
                now.uptime_s = began.elapsed().as_secs_f64();
                let data = serde_json::to_value(&now).ok();
                let _ = query.reply(query.key_expr().clone(), Reply::accepted(data).to_json()).encoding(Encoding::APPLICATION_JSON).wait();
            })
            .wait()
            .map_err(unreachable("queryable"))?;
        Ok(Self {
            angle: publisher(keys.angle())?,
            pressure: publisher(keys.pressure())?,
            events: publisher(keys.events())?,
            state: publisher(keys.state())?,
            _status: status,
            _token: session.liveliness().declare_token(keys.alive()).wait().map_err(unreachable("liveliness"))?,
        })
    }

    fn put(p: &Publisher<'static>, value: &impl Serialize) -> Result<(), Failure> {
        let bytes = serde_json::to_vec(value).map_err(|e| Failure::new(Exit::Internal, "io.json", e.to_string()))?;
        p.put(bytes).wait().map_err(unreachable("publish"))
    }

    /// Waits (up to [`SUBSCRIBER_WAIT`]) until a subscriber of `angle` is known, so the first samples are not sent to no one.
    fn wait_for_subscribers(&self) {
        let deadline = Instant::now() + SUBSCRIBER_WAIT;
        while Instant::now() < deadline {
            if self.angle.matching_status().wait().is_ok_and(|m| m.matching()) {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// Refuses to publish under a rig id that is alive already (a live rig, another replay).
fn refuse_if_alive(session: &zenoh::Session, keys: &Keys, id: &str) -> Result<(), Failure> {
    let replies = session.liveliness().get(keys.alive()).timeout(Duration::from_secs(2)).wait().map_err(unreachable("liveliness"))?;
    if replies.iter().any(|r| r.into_result().is_ok()) {
        return Err(Failure::refused("replay.rig_alive", format!("rig '{id}' is alive on the network already; replay under another id with --rig ID")));
    }
    Ok(())
}

/// Runs the command.
pub fn play(args: &ReplayArgs) -> Result<(), Failure> {
    if !(args.speed.is_finite() && args.speed > 0.0 && args.speed <= MAX_SPEED) {
        return Err(Failure::refused("replay.bad_speed", format!("--speed {}: must be > 0 and at most {MAX_SPEED} (1 is the recorded pace)", args.speed)));
    }
    let run = run_files::read(&args.run)?;
    let manifest = run.manifest_for("a replay")?.clone();
    let plan = schedule(&run.rows, &run.events, args.from, args.to)?;
    let id = args.rig.clone().unwrap_or_else(|| format!("{}-replay", manifest.rig));
    let keys = rig(&id)?;
    let remote = Remote::connect(&args.remote)?;
    let session = remote
        .session
        .as_ref()
        .ok_or_else(|| Failure::refused("replay.needs_zenoh", "replay publishes over zenoh (--connect); the HTTP interface (--http) cannot publish"))?;
    refuse_if_alive(session, &keys, &id)?;
    let status = Arc::new(Mutex::new(StatusMsg {
        state: state_of(&manifest, &id, args.speed),
        version: env!("CARGO_PKG_VERSION").into(),
        uptime_s: 0.0,
        link: None,
        camera: None,
        scheduling: None,
    }));
    let steps = Arc::new(AtomicU64::new(0));
    let outlet = Outlet::declare(session, &keys, status.clone(), steps.clone())?;
    outlet.wait_for_subscribers();
    if !run.complete {
        eprintln!("warning: {} was cut short (a crash?): replaying its samples up to its last complete chunk", run.path.display());
    }
    let (first_t, last_t) = plan.span_s;
    if !args.json {
        println!(
            "replaying run {} (rig {}, {} backend, method {}) from {}: {} samples at {} .. {} s and {} events, as rig {id} at {}x via {}",
            manifest.run_id,
            manifest.rig,
            manifest.backend,
            manifest.method,
            run.path.display(),
            plan.samples,
            first_t,
            last_t,
            plan.items.len() - plan.samples,
            args.speed,
            args.remote.connect
        );
    }
    let summary = send(&outlet, &run, &manifest, &plan, args.speed, (&status, &steps), &id)?;
    drop(outlet);
    if let Some(s) = remote.session {
        let _ = s.close().wait();
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary).unwrap_or_default());
    } else {
        println!(
            "sent {} samples, {} events and {} state messages in {:.3} s: {} (asked {}x); samples at most {:.2} ms late (p99 {:.2} ms)",
            summary.samples,
            summary.events,
            summary.states,
            summary.wall_s,
            summary.achieved_speed.map_or_else(|| "one sample, no pace".into(), |x| format!("{x:.3}x")),
            summary.speed,
            summary.lateness_max_us / 1e3,
            summary.lateness_p99_us / 1e3
        );
    }
    Ok(())
}

/// Sends `plan` at `speed`, the state at 1 Hz; returns what was sent.
fn send(
    outlet: &Outlet,
    run: &RunFiles,
    m: &RunManifest,
    plan: &Schedule,
    speed: f64,
    (status, sent): (&Mutex<StatusMsg>, &AtomicU64),
    id: &str,
) -> Result<Summary, Failure> {
    let start = Instant::now();
    let deadline = |t: f64| start + Duration::from_secs_f64(((t - plan.t_from) / speed).max(0.0));
    let has_truth = m.backend == "twin";
    let period_us = m.dt_s / speed * 1e6;
    let mut late: Vec<f64> = Vec::with_capacity(plan.samples);
    let mut window: Vec<f64> = vec![];
    let (mut samples, mut events, mut states) = (0u64, 0u64, 0u64);
    // (run time, sent at) of the first and the last sample
    let mut first: Option<(f64, Instant)> = None;
    let mut last = first;
    let mut next_state = start;
    let publish_state = |window: &mut Vec<f64>, late: &[f64], samples: u64, states: &mut u64, active: Option<bool>| -> Result<(), Failure> {
        let state = {
            let mut s = status.lock().unwrap_or_else(|p| p.into_inner());
            if let Some(a) = active {
                s.state.run.active = a;
            }
            let t = &mut s.state.timing;
            t.steps = samples;
            t.deadline_misses = late.iter().filter(|&&l| l > period_us).count() as u64;
            t.lateness_p50_us = quantile(window, 0.5);
            t.lateness_p99_us = quantile(window, 0.99);
            t.lateness_max_us = late.iter().copied().fold(0.0, f64::max);
            s.state.clone()
        };
        window.clear();
        Outlet::put(&outlet.state, &state)?;
        *states += 1;
        Ok(())
    };
    for item in &plan.items {
        let due = deadline(item.t_s());
        loop {
            let now = Instant::now();
            if now >= next_state {
                publish_state(&mut window, &late, samples, &mut states, None)?;
                next_state = (next_state + Duration::from_secs(1)).max(now + Duration::from_millis(500));
            }
            if now >= due {
                break;
            }
            std::thread::sleep(due.min(next_state) - now);
        }
        match item {
            Item::Sample(r) => {
                let step = LiveStep { seq: r.seq, t_s: r.t_s, run: Some(m.run_number), has_pressure: true, has_truth, published_unix_us: unix_us() };
                let (angle, pressure) = step.messages(r);
                Outlet::put(&outlet.angle, &angle)?;
                Outlet::put(&outlet.pressure, &pressure)?;
                let now = Instant::now();
                let l = now.saturating_duration_since(due).as_secs_f64() * 1e6;
                late.push(l);
                window.push(l);
                samples += 1;
                sent.store(samples, Ordering::Relaxed);
                first = first.or(Some((r.t_s, now)));
                last = Some((r.t_s, now));
            }
            Item::Event(e) => {
                Outlet::put(&outlet.events, &e.event)?;
                events += 1;
                let mut s = status.lock().unwrap_or_else(|p| p.into_inner());
                match e.event.kind.as_str() {
                    "safety_trip" => {
                        let safety = &mut s.state.safety;
                        *safety =
                            SafetyState { state: "tripped".into(), reason: Some(e.event.message.clone()), code: e.event.code.clone(), trips: safety.trips + 1 };
                    }
                    "run_stop" => s.state.run.active = false,
                    _ => {}
                }
            }
        }
    }
    publish_state(&mut window, &late, samples, &mut states, Some(false))?;
    let wall_s = start.elapsed().as_secs_f64();
    let (first, last) = (first.unwrap_or((0.0, start)), last.unwrap_or((0.0, start)));
    let wall_span = last.1.duration_since(first.1).as_secs_f64();
    let lateness_max_us = late.iter().copied().fold(0.0, f64::max);
    Ok(Summary {
        rig: id.to_string(),
        run_id: m.run_id.clone(),
        source: run.path.display().to_string(),
        samples,
        events,
        states,
        first_t_s: first.0,
        last_t_s: last.0,
        wall_s,
        speed,
        achieved_speed: (samples > 1 && wall_span > 0.0).then(|| (last.0 - first.0) / wall_span),
        lateness_p99_us: quantile(&mut late, 0.99),
        lateness_max_us,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use fingerlab_proto::EventMsg;

    fn row(k: u64) -> Row {
        Row { t_s: k as f64 * 0.5, seq: k, angle_rad: k as f64, ..Row::default() }
    }

    fn event(kind: &str, run_t_s: f64) -> RecordedEvent {
        RecordedEvent {
            event: EventMsg { schema: 1, t_s: 0.0, time: String::new(), kind: kind.into(), code: None, message: String::new(), seq: None },
            run_t_s,
        }
    }

    fn names(s: &Schedule) -> Vec<String> {
        s.items
            .iter()
            .map(|i| match i {
                Item::Sample(r) => format!("s{}", r.seq),
                Item::Event(e) => e.event.kind.clone(),
            })
            .collect()
    }

    #[test]
    fn the_window_selects_samples_and_events_in_time_order() {
        let rows: Vec<Row> = (0..7).map(row).collect();
        let events = vec![event("run_start", 0.0), event("gains_changed", 1.2), event("method_switch", 2.0), event("run_stop", 3.0)];
        let all = schedule(&rows, &events, None, None).unwrap();
        assert_eq!(names(&all), ["run_start", "s0", "s1", "s2", "gains_changed", "s3", "method_switch", "s4", "s5", "s6", "run_stop"]);
        assert_eq!((all.t_from, all.samples), (0.0, 7));
        let part = schedule(&rows, &events, Some(1.0), Some(2.0)).unwrap();
        assert_eq!(names(&part), ["s2", "gains_changed", "s3", "method_switch", "s4"]);
        assert_eq!(part.t_from, 1.0);
        let late = schedule(&rows, &events, Some(0.9), None).unwrap();
        assert_eq!((late.t_from, late.samples), (0.9, 5));
        for (from, to, code) in [
            (Some(2.0), Some(1.0), "replay.bad_range"),
            (Some(-1.0), None, "replay.bad_range"),
            (Some(3.1), None, "replay.empty_range"),
            (Some(0.1), Some(0.4), "replay.empty_range"),
        ] {
            let e = schedule(&rows, &events, from, to).unwrap_err();
            assert_eq!((e.code.as_str(), e.exit), (code, Exit::Refused), "{from:?} {to:?}: {}", e.message);
        }
    }

    #[test]
    fn the_state_is_the_manifests() {
        let m = crate::run_files::tests::manifest(300, 0.01);
        let s = state_of(&m, "twin-replay", 2.0);
        assert_eq!((s.rig.as_str(), s.backend.as_str(), s.method, s.gains, &s.reference), ("twin-replay", "twin", m.method, m.gains, &m.reference));
        assert_eq!((s.run.run_id.as_deref(), s.run.active, s.run.duration_s), (Some(m.run_id.as_str()), true, Some(300.0 * 0.01)));
        assert_eq!(s.timing.rate_hz, 200.0);
    }
}
