//! The one command handler every adapter calls (zenoh now, HTTP later): the
//! caller's rights, the control lease, validation, then the change — or a
//! rejection with a stable code that changes nothing.
//!
//! The handler's state lives behind a mutex that only I/O threads take; the
//! loop is reached through its bounded command channel and reports back
//! through [`Handler::on_loop_event`].
//!
//! The decisions are plain code beside it: who holds the control lease
//! (`lease.rs`) and the book of runs, current and ending (`run_book.rs`);
//! this file sends, records and tells the adapters.

use fingerlab_proto::ErrorCode;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Instant, SystemTime};

use crossbeam_channel::Sender;
use fingerlab_control::{Gains, Method, Trajectory};
pub use fingerlab_proto::Command;
use fingerlab_proto::validate::{self, BookCmd, LeaseCmd, RunCmd};
use fingerlab_proto::{EventMsg, GainsMsg, Interface, LoopStats, ProtoError, ReferenceInfo, Reply, Role, SCHEMA, SafetyState, StateMsg, StatusMsg};

use crate::audit::{AuditLog, AuditQuery};
use crate::auth::{Auth, Caller, Credentials};
use crate::config::ServerConfig;
use crate::recorder::{RecorderMsg, RunManifest};
use crate::rt_loop::{LoopCmd, LoopEvent, LoopShared};
use crate::runs::Runs;

mod lease;
mod run_book;
pub mod views;

use lease::{Lease, LeaseAction, LeaseEvent, LeasePolicy, Queue, TurnEnd};
use run_book::RunBook;

/// Where the handler's events and state go (each adapter registers one).
pub trait Outlet: Send + Sync {
    /// An event for the `events` stream.
    fn event(&self, event: &EventMsg);
    /// The state for the `state` stream.
    fn state(&self, state: &StateMsg);
}

struct State {
    gains: Gains,
    method: Method,
    reference: ReferenceInfo,
    reference_max: f64,
    /// The current run, the one ending, the next number.
    book: RunBook,
    safety: SafetyState,
    lease: Option<Lease>,
    /// Who waits for the lease (kept in `<data_dir>/lease-queue.json`).
    line: Queue,
    scheduling: Option<crate::rt::Scheduling>,
    /// `camera.not_started` was reported (once).
    camera_not_started: bool,
}

/// What the rig is reset to between turns: what it started with.
struct Defaults {
    gains: Gains,
    method: Method,
    reference: Trajectory,
}

/// Where the line is kept, so that it survives a restart.
const LINE_FILE: &str = "lease-queue.json";
/// How long a run's start waits for the recorder to have written the run's
/// manifest (a few milliseconds when the disk answers).
const RECORDER_OPEN_WAIT: std::time::Duration = std::time::Duration::from_secs(2);

/// The command handler.
pub struct Handler {
    config: Arc<ServerConfig>,
    auth: Auth,
    backend: &'static str,
    state: Mutex<State>,
    loop_tx: Sender<LoopCmd>,
    recorder: Sender<RecorderMsg>,
    shared: Arc<LoopShared>,
    runs: Runs,
    snapshots: Runs,
    /// Every command, accepted or refused (`data/audit.jsonl`).
    audit: AuditLog,
    /// The rig as it started: what a turn's end resets it to.
    defaults: Defaults,
    /// Whether a failed audit write was reported (once, until one succeeds again).
    audit_failing: std::sync::atomic::AtomicBool,
    /// The snapshot thread, when trip snapshots are on.
    snapshot_tx: std::sync::OnceLock<Sender<crate::snapshots::SnapshotMsg>>,
    outlets: Mutex<Vec<Arc<dyn Outlet>>>,
    started: Instant,
    /// The serial link's counters and device, when the backend is serial.
    link: std::sync::OnceLock<(Arc<crate::serial::LinkCounters>, String)>,
    camera: std::sync::OnceLock<Arc<crate::camera::CameraShared>>,
}

fn info(t: &Trajectory) -> ReferenceInfo {
    ReferenceInfo { points: t.len(), duration_s: t.duration(), max_angle_rad: t.max_angle() }
}

fn now_rfc3339() -> String {
    humantime::format_rfc3339_millis(SystemTime::now()).to_string()
}

fn reject(code: ErrorCode, message: impl Into<String>) -> ProtoError {
    ProtoError::new(code, message)
}

impl Handler {
    /// A handler for a loop started with `gains`, `method` and `reference`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        config: Arc<ServerConfig>,
        backend: &'static str,
        gains: Gains,
        reference: &Trajectory,
        loop_tx: Sender<LoopCmd>,
        recorder: Sender<RecorderMsg>,
        shared: Arc<LoopShared>,
    ) -> Self {
        let state = State {
            gains,
            method: config.method,
            reference: info(reference),
            reference_max: reference.max_angle(),
            book: RunBook::default(),
            safety: SafetyState { state: "ok".into(), reason: None, code: None, trips: 0 },
            lease: None,
            line: {
                let (places, bookings, last_booking) = load_line(&config.data_dir);
                Queue::restored(places, bookings, last_booking, Instant::now())
            },
            scheduling: None,
            camera_not_started: false,
        };
        Self {
            auth: Auth::new(&config.tokens),
            runs: Runs::new(&config.data_dir),
            snapshots: Runs::snapshots(&config.data_dir),
            audit: AuditLog::new(&config.data_dir, config.audit.clone()),
            defaults: Defaults { gains, method: config.method, reference: reference.clone() },
            audit_failing: std::sync::atomic::AtomicBool::new(false),
            snapshot_tx: std::sync::OnceLock::new(),
            config,
            backend,
            state: Mutex::new(state),
            loop_tx,
            recorder,
            shared,
            outlets: Mutex::new(vec![]),
            started: Instant::now(),
            link: std::sync::OnceLock::new(),
            camera: std::sync::OnceLock::new(),
        }
    }

    /// Registers an adapter's outlet.
    pub fn add_outlet(&self, outlet: Arc<dyn Outlet>) {
        self.outlets.lock().unwrap_or_else(|p| p.into_inner()).push(outlet);
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Who a caller is, from what its adapter read.
    /// `signed`: the key expression and payload a command proof must cover.
    pub fn caller(&self, credentials: &Credentials, interface: Interface, signed: Option<(&str, &[u8])>) -> Caller {
        self.auth.identify(credentials, interface, signed)
    }

    /// Whether writes need tokens.
    pub fn tokens_required(&self) -> bool {
        self.auth.enabled()
    }

    fn t_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn emit(&self, kind: &str, code: Option<&str>, message: String, seq: Option<u64>, state: &State) {
        self.emit_event(kind, code, message, seq, state);
    }

    /// [`Handler::emit`], returning the event.
    fn emit_event(&self, kind: &str, code: Option<&str>, message: String, seq: Option<u64>, state: &State) -> EventMsg {
        let event = EventMsg { schema: SCHEMA, t_s: self.t_s(), time: now_rfc3339(), kind: kind.into(), code: code.map(str::to_string), message, seq };
        if let Some(run) = state.book.current_number() {
            let _ = self.recorder.send(RecorderMsg::Event { run, event: event.clone() });
        }
        for o in self.outlets.lock().unwrap_or_else(|p| p.into_inner()).iter() {
            o.event(&event);
        }
        event
    }

    fn publish_state(&self, state: &State) {
        let msg = self.state_msg(state);
        for o in self.outlets.lock().unwrap_or_else(|p| p.into_inner()).iter() {
            o.state(&msg);
        }
    }

    /// The 1 Hz tick: the lease's time (turns that end, warnings, places
    /// in line freed, the lease handed to the next), then the state.
    pub fn tick(&self) {
        let mut state = self.lock();
        let before = (state.line.saved(), state.line.saved_bookings());
        let st = &mut *state;
        let happenings = self.lease_policy().tick(&mut st.lease, &mut st.line, Instant::now(), SystemTime::now());
        self.on_happenings(happenings, &mut state);
        self.save_line_if_changed(&before, &state);
        self.check_camera_started(&mut state);
        self.publish_state(&state);
    }

    /// A camera that sent no frame within `camera.start_timeout_s` of the
    /// start is reported once as `camera.not_started` and shown as degraded
    /// (the watchdog is not armed before a first frame, so it never trips);
    /// its first frame clears that.
    fn check_camera_started(&self, state: &mut State) {
        const NOT_STARTED: &str = "camera.not_started";
        let Some(camera) = self.camera.get() else { return };
        let delivered = camera.frame_age().is_some();
        let degraded_by_it = state.safety.state == "degraded" && state.safety.code.as_deref() == Some(NOT_STARTED);
        if delivered {
            if degraded_by_it {
                state.safety = SafetyState { state: "ok".into(), reason: None, code: None, trips: state.safety.trips };
            }
            return;
        }
        let timeout = self.config.camera.start_timeout_s;
        if state.camera_not_started || self.started.elapsed().as_secs_f64() < timeout {
            return;
        }
        state.camera_not_started = true;
        let message = format!(
            "the camera sent no frame in the {timeout} s after the start (camera.start_timeout_s): is the camera process running? {}",
            if self.config.camera.spawn { "the server keeps starting it; see its camera.exited events" } else { "camera.spawn = false: start it" }
        );
        if state.safety.state == "ok" {
            state.safety = SafetyState { state: "degraded".into(), reason: Some(message.clone()), code: Some(NOT_STARTED.into()), trips: state.safety.trips };
        }
        self.emit("camera", Some(NOT_STARTED), message, None, state);
    }

    fn lease_policy(&self) -> LeasePolicy {
        let l = &self.config.lease;
        LeasePolicy { timeout_s: l.timeout_s, tokens_required: self.auth.enabled(), turn_s: l.turn_s, warn_s: l.warn_s }
    }

    /// Announces what the lease's time and commands did; with turns, each
    /// turn's end resets the rig before the next holder is announced.
    fn on_happenings(&self, happenings: Vec<LeaseEvent>, state: &mut State) {
        let turns = self.config.lease.turn_s > 0.0;
        for h in happenings {
            match h {
                LeaseEvent::TurnEnded { holder, why } => {
                    let how = match &why {
                        TurnEnd::Released => "released the lease".to_string(),
                        TurnEnd::Silent => format!("went silent for {} s", self.config.lease.timeout_s),
                        TurnEnd::TimeUp => "used the whole turn".to_string(),
                        TurnEnd::EndedBy(admin) => format!("had the turn ended by {admin}"),
                        TurnEnd::TakenOverBy(who) => format!("had the lease taken over by {who}"),
                        TurnEnd::Booked(name) => format!("gave way to the booking for {name}"),
                        TurnEnd::BookingOver => "reached the end of the booking".to_string(),
                    };
                    if turns {
                        self.emit("lease", Some("lease.turn_ended"), format!("the turn of {holder} ended: {holder} {how}"), None, state);
                        self.reset(state, &holder);
                    } else if !matches!(why, TurnEnd::Released | TurnEnd::TakenOverBy(_)) {
                        self.emit("lease", Some("lease.expired"), format!("the lease of {holder} ended: {holder} {how}"), None, state);
                    }
                }
                LeaseEvent::Granted { holder, name } => {
                    let turn = if turns { format!(" for a turn of {} s", self.config.lease.turn_s) } else { String::new() };
                    self.emit("lease", Some("lease.granted"), format!("the lease is granted to {name} ({holder}), next in line{turn}"), None, state);
                }
                LeaseEvent::Warning { holder, left_s } => {
                    self.emit("lease", Some("lease.turn_warning"), format!("the turn of {holder} ends in {left_s} s"), None, state);
                }
                LeaseEvent::BookingBegan { name, until } => {
                    self.emit(
                        "lease",
                        Some("lease.booking_began"),
                        format!("the rig is booked for {name} until {until}: only they (and admins) may take the lease"),
                        None,
                        state,
                    );
                }
                LeaseEvent::BookingEnded { name } => {
                    self.emit("lease", Some("lease.booking_ended"), format!("the booking for {name} ended; the line resumes"), None, state);
                }
                LeaseEvent::LeftQueue { who } => {
                    self.emit(
                        "lease",
                        Some("lease.left_line"),
                        format!("{who} lost their place in line: no news for {} s", self.config.lease.timeout_s),
                        None,
                        state,
                    );
                }
            }
        }
    }

    /// Puts the rig back as it started (a turn ended): the run stopped (and
    /// so recorded), the finger vented (the idle loop commands 0 kPa), the
    /// configured reference, method and gains, and (where faults may be
    /// injected) a backend answering again.
    fn reset(&self, state: &mut State, after: &str) {
        let mut done = vec![];
        if state.book.check_stop().is_ok() && self.send(LoopCmd::Stop).is_ok() {
            state.book.stop_sent();
            done.push("the run stopped");
        }
        let d = &self.defaults;
        // a stalled backend injected in one turn is not the next one's
        let faults = if self.config.fault_injection { self.send(LoopCmd::Fault(validate::FaultCmd::ResumeBackend)) } else { Ok(()) };
        let sent = [
            self.send(LoopCmd::SetReference(Box::new(d.reference.clone()))),
            self.send(LoopCmd::SetGains(d.gains)),
            self.send(LoopCmd::SetMethod(d.method)),
            faults,
        ];
        if sent.iter().any(Result::is_err) {
            self.emit("lease", Some("lease.reset_failed"), "the loop did not take the reset; the rig may not be in its starting state".into(), None, state);
            return;
        }
        state.reference = info(&d.reference);
        state.reference_max = d.reference.max_angle();
        state.gains = d.gains;
        state.method = d.method;
        done.extend(["0 kPa", "the configured reference, method and gains"]);
        if self.config.fault_injection {
            done.push("the backend answering again");
        }
        let seq = Some(self.shared.steps.load(Ordering::Relaxed));
        self.emit("lease", Some("lease.reset"), format!("the rig is reset after the turn of {after}: {}", done.join(", ")), seq, state);
    }

    fn save_line_if_changed(&self, before: &(Vec<lease::SavedPlace>, Vec<lease::Booking>), state: &State) {
        let now = (state.line.saved(), state.line.saved_bookings());
        if &now == before {
            return;
        }
        let path = self.config.data_dir.join(LINE_FILE);
        let tmp = path.with_extension("json.tmp");
        let body = serde_json::json!({"schema": SCHEMA, "queue": now.0, "bookings": now.1, "last_booking": state.line.last_booking()});
        let written = std::fs::create_dir_all(&self.config.data_dir)
            .and_then(|()| std::fs::write(&tmp, serde_json::to_vec_pretty(&body).unwrap_or_default()))
            .and_then(|()| std::fs::rename(&tmp, &path));
        if let Err(e) = written {
            self.emit("lease", Some("lease.io"), format!("the line could not be kept on disk ({e}): it is lost if the server restarts"), None, state);
        }
    }

    fn state_msg(&self, s: &State) -> StateMsg {
        let h = &self.shared.lateness;
        StateMsg {
            schema: SCHEMA,
            rig: self.config.rig.clone(),
            backend: self.backend.into(),
            run: s.book.state().clone(),
            method: s.method,
            gains: GainsMsg::from(s.gains),
            reference: s.reference.clone(),
            safety: s.safety.clone(),
            lease: self.lease_policy().state(s.lease.as_ref(), Instant::now()),
            queue: self.lease_policy().queue(s.lease.as_ref(), &s.line, Instant::now(), SystemTime::now()),
            bookings: s.line.bookings(SystemTime::now()),
            timing: LoopStats {
                rate_hz: self.config.rate_hz,
                steps: self.shared.steps.load(Ordering::Relaxed),
                deadline_misses: self.shared.deadline_misses.load(Ordering::Relaxed),
                lateness_p50_us: h.quantile(0.5) as f64,
                lateness_p99_us: h.quantile(0.99) as f64,
                lateness_max_us: h.max() as f64,
                telemetry_dropped: self.shared.telemetry_dropped.load(Ordering::Relaxed),
                recorder_dropped: self.shared.recorder_dropped.load(Ordering::Relaxed),
            },
        }
    }

    /// `status`: the state plus version and uptime.
    pub fn status(&self) -> StatusMsg {
        let state = self.lock();
        StatusMsg {
            state: self.state_msg(&state),
            version: env!("CARGO_PKG_VERSION").into(),
            uptime_s: self.t_s(),
            link: self.link.get().map(|(c, device)| c.snapshot(device)),
            camera: self.camera.get().map(|c| c.status(self.stale_after())),
            scheduling: self.scheduling_status(&state),
        }
    }

    /// Shows the serial link's counters in `status` and its events (`link`) on the events stream (once, at start).
    pub fn set_link(self: &Arc<Self>, counters: Arc<crate::serial::LinkCounters>, device: String) {
        let weak = Arc::downgrade(self);
        counters.notice.set(Box::new(move |code, message| {
            if let Some(h) = weak.upgrade() {
                h.notice("link", code, message);
            }
        }));
        let _ = self.link.set((counters, device));
    }

    /// Measures through the camera: its state in `status`, `cmd/calibrate` (once, at start).
    pub fn set_camera(&self, camera: Arc<crate::camera::CameraShared>) {
        let _ = self.camera.set(camera);
    }

    /// A frame older than this is stale: the supervisor's limit of periods.
    fn stale_after(&self) -> std::time::Duration {
        std::time::Duration::from_secs_f64(self.config.safety.backend_silent_periods as f64 / self.config.rate_hz)
    }

    /// An event from outside the loop (the camera link, the camera process).
    pub fn notice(&self, kind: &str, code: &str, message: String) {
        let state = self.lock();
        self.emit(kind, Some(code), message, None, &state);
    }

    /// The real-time scheduling note of the loop.
    pub fn scheduling(&self) -> Option<String> {
        self.lock().scheduling.as_ref().map(|s| s.message.clone())
    }

    /// The one warning line of `realtime.priority = "auto"` without permission.
    pub fn scheduling_warning(&self) -> Option<String> {
        self.lock().scheduling.as_ref().and_then(|s| s.warning.clone())
    }

    /// The loop's scheduling for `status` (once the loop reported it).
    fn scheduling_status(&self, state: &State) -> Option<fingerlab_proto::messages::SchedulingStatus> {
        let s = state.scheduling.as_ref()?;
        Some(fingerlab_proto::messages::SchedulingStatus {
            configured: match self.config.realtime.priority {
                crate::rt::Priority::Auto => "auto".into(),
                crate::rt::Priority::Fixed(p) => p.to_string(),
            },
            realtime: s.fifo.is_some(),
            priority: s.fifo,
            memory_locked: s.memory_locked,
            camera_priority: s.helper_priority().filter(|_| self.camera.get().is_some()),
            message: s.message.clone(),
        })
    }

    /// `runs/**`: `rest` is what follows `runs` in the key (`""`, `<id>`, `<id>/samples`).
    pub fn runs_query(&self, rest: &str) -> Result<(serde_json::Value, Option<String>), ProtoError> {
        archive_query(&self.runs, "runs", rest)
    }

    /// `snapshots/**`: the same reads as [`Handler::runs_query`], of the trip snapshots.
    pub fn snapshots_query(&self, rest: &str) -> Result<(serde_json::Value, Option<String>), ProtoError> {
        archive_query(&self.snapshots, "snapshots", rest)
    }

    /// Where trips send their snapshot (`crate::snapshots`).
    pub fn set_snapshots(&self, tx: Sender<crate::snapshots::SnapshotMsg>) {
        let _ = self.snapshot_tx.set(tx);
    }

    /// The manifest of a recording of the rig as it is set now.
    #[allow(clippy::too_many_arguments)]
    fn manifest(&self, state: &State, id: String, number: u64, label: Option<String>, started_by: String, seed: u64, planned: u64) -> RunManifest {
        RunManifest {
            schema: SCHEMA,
            run_id: id,
            run_number: number,
            rig: self.config.rig.clone(),
            label,
            started_by,
            method: state.method,
            gains: GainsMsg::from(state.gains),
            reference: state.reference.clone(),
            dt_s: 1.0 / self.config.rate_hz,
            seed,
            backend: self.backend.into(),
            twin: (self.backend == "twin").then(|| self.config.twin.plant.clone()),
            version: env!("CARGO_PKG_VERSION").into(),
            started_at: now_rfc3339(),
            stopped_at: None,
            status: "running".into(),
            stop_code: None,
            samples: 0,
            planned_samples: planned,
            dropped_samples: 0,
            columns: fingerlab_proto::run_csv::COLUMNS.iter().map(|c| c.to_string()).collect(),
        }
    }

    /// Runs a write command from `caller` (see [`Handler::caller`]).
    pub fn command(&self, cmd: Command, payload: &[u8], caller: &Caller) -> Reply {
        // a large reference is parsed without holding the state (status
        // queries and loop events go on meanwhile), but only for callers who
        // may write at all
        let parsed = (cmd == Command::Reference && caller.role >= Some(Role::Operator)).then(|| {
            let limit = self.lock().gains.reference_limit();
            validate::reference(payload, limit)
        });
        let mut state = self.lock();
        let line_before = (state.line.saved(), state.line.saved_bookings());
        let result = self.apply(cmd, payload, parsed, caller, &mut state);
        self.save_line_if_changed(&line_before, &state);
        self.audit_line(cmd.name(), caller, payload.len(), result.as_ref().err(), &state);
        match result {
            Ok(data) => {
                self.publish_state(&state);
                Reply::accepted(data)
            }
            Err(e) => {
                self.emit("rejected", Some(&e.code.to_string()), format!("{cmd} from {}: {}", caller.describe(), e.message), None, &state);
                Reply::rejected(&e)
            }
        }
    }

    /// Appends the audit line of `command` from `caller` (`refused`: why it
    /// was refused). A failed write is reported once as an event; the
    /// command is not held up by it.
    fn audit_line(&self, command: &str, caller: &Caller, payload_bytes: usize, refused: Option<&ProtoError>, state: &State) {
        let now = SystemTime::now();
        let entry = fingerlab_proto::AuditEntry {
            schema: SCHEMA,
            time: humantime::format_rfc3339_millis(now).to_string(),
            unix_ms: crate::audit::unix_ms(now),
            rig: self.config.rig.clone(),
            command: command.into(),
            caller: caller.name.clone(),
            client: caller.client.clone(),
            authenticated: caller.token,
            role: caller.role.map(|r| r.as_str().to_string()),
            interface: caller.interface,
            host: caller.host.clone(),
            ok: refused.is_none(),
            code: refused.map_or_else(|| "ok".to_string(), |e| e.code.to_string()),
            message: refused.map(|e| e.message.clone()),
            payload_bytes,
        };
        match self.audit.append(&entry) {
            Ok(()) => self.audit_failing.store(false, Ordering::Relaxed),
            Err(e) => {
                if !self.audit_failing.swap(true, Ordering::Relaxed) {
                    self.emit("audit", Some("audit.io"), format!("the audit log cannot be written ({e}); commands go on unlogged"), None, state);
                }
            }
        }
    }

    /// A command refused before it reached [`Handler::command`] (an HTTP
    /// body too large, a page of another site): its audit line.
    pub fn audit_refusal(&self, cmd: Command, caller: &Caller, payload_bytes: usize, refusal: &ProtoError) {
        let state = self.lock();
        self.audit_line(cmd.name(), caller, payload_bytes, Some(refusal), &state);
    }

    /// The audit log, for an admin (`fingerlab/<rig>/audit`, `GET
    /// /api/v1/audit`); the read itself is logged too.
    pub fn audit_query(
        &self,
        caller: &Caller,
        query: Result<AuditQuery, ProtoError>,
        payload_bytes: usize,
    ) -> Result<Vec<fingerlab_proto::AuditEntry>, ProtoError> {
        let allowed = match (caller.role, caller.refusal) {
            (Some(Role::Admin), _) => Ok(()),
            // without tokens every caller is a local operator of equal
            // standing (the server binds loopback only), as for taking the lease over
            (Some(_), _) if !self.auth.enabled() => Ok(()),
            (Some(role), _) => Err(reject(ErrorCode::AuthForbidden, format!("the audit log is for admins; a {role} token cannot read it"))),
            (None, Some(refusal)) => Err(reject(refusal.code(), refusal.message())),
            (None, None) => Err(reject(ErrorCode::AuthMissingToken, "the audit log needs an admin token")),
        };
        let result = allowed.and(query);
        {
            let state = self.lock();
            self.audit_line("audit", caller, payload_bytes, result.as_ref().err(), &state);
        }
        self.audit.read(&result?, SystemTime::now())
    }

    fn send(&self, cmd: LoopCmd) -> Result<(), ProtoError> {
        self.loop_tx.try_send(cmd).map_err(|_| reject(ErrorCode::ServerBusy, "the control loop is not taking commands right now; try again"))
    }

    fn apply(
        &self,
        cmd: Command,
        payload: &[u8],
        parsed: Option<Result<Trajectory, ProtoError>>,
        caller: &Caller,
        state: &mut State,
    ) -> Result<Option<serde_json::Value>, ProtoError> {
        // 1. rights
        let role = match (caller.role, caller.refusal) {
            (Some(r), _) => r,
            (None, Some(refusal)) => return Err(reject(refusal.code(), refusal.message())),
            (None, None) => return Err(reject(ErrorCode::AuthMissingToken, "this rig needs a token for writes")),
        };
        if role < cmd.required_role() {
            return Err(reject(ErrorCode::AuthForbidden, format!("a {role} token cannot change the rig; writes need {}", cmd.required_role())));
        }
        if cmd == Command::Fault && !self.config.fault_injection {
            return Err(reject(ErrorCode::FaultDisabled, "fault injection is off on this server (fault_injection = false)"));
        }
        // 2. the lease (checked now, taken only once the command is valid);
        // first what time did since the last tick, so that a turn that ran
        // out or went silent ends (and the rig is reset) before this command
        let policy = self.lease_policy();
        let st = &mut *state;
        let happened = policy.tick(&mut st.lease, &mut st.line, Instant::now(), SystemTime::now());
        self.on_happenings(happened, state);
        if cmd == Command::Book {
            // a booking is an admin's, and takes no lease
            return self.book(validate::book(payload)?, caller, state).map(Some);
        }
        let was_waiting = state.line.contains(caller);
        let lease_cmd = if cmd == Command::Lease { Some(validate::lease(payload)?) } else { None };
        let admission = policy.admit(state.lease.as_ref(), &state.line, caller, role, cmd, lease_cmd, Instant::now(), SystemTime::now())?;
        let mut happenings = vec![];
        // 3. validate and apply
        let seq = Some(self.shared.steps.load(Ordering::Relaxed));
        let data = match cmd {
            Command::Reference => {
                let t = match parsed {
                    Some(r) => r?,
                    None => validate::reference(payload, state.gains.reference_limit())?,
                };
                // the gains may have changed while it was parsed
                if t.max_angle() > state.gains.reference_limit() {
                    return Err(reject(
                        ErrorCode::Invalid("trajectory.angle_out_of_range"),
                        format!("the reference reaches {} rad, beyond {:.4} rad for the current gains", t.max_angle(), state.gains.reference_limit()),
                    ));
                }
                let i = info(&t);
                self.send(LoopCmd::SetReference(Box::new(t)))?;
                state.reference_max = i.max_angle_rad;
                state.reference = i.clone();
                self.emit("reference_installed", None, format!("{} points, {} s, from {}", i.points, i.duration_s, caller.describe()), seq, state);
                Some(serde_json::to_value(i).unwrap_or_default())
            }
            Command::Gains => {
                let g = validate::gains(payload, &state.gains, state.reference_max)?;
                self.send(LoopCmd::SetGains(g))?;
                state.gains = g;
                self.emit("gains_changed", None, format!("gains set by {}", caller.describe()), seq, state);
                Some(serde_json::to_value(GainsMsg::from(g)).unwrap_or_default())
            }
            Command::Method => {
                let m = validate::method(payload)?;
                self.send(LoopCmd::SetMethod(m))?;
                state.method = m;
                None
            }
            Command::Run => match validate::run(payload)? {
                RunCmd::Start { label, seed, duration_s } => Some(self.start_run(state, caller, label, seed, duration_s)?),
                RunCmd::Stop => {
                    state.book.check_stop()?;
                    self.send(LoopCmd::Stop)?;
                    state.book.stop_sent();
                    None
                }
            },
            Command::Estop => {
                validate::estop(payload)?;
                // blocking send: an emergency stop must never be dropped
                self.loop_tx.send(LoopCmd::Estop).map_err(|_| reject(ErrorCode::ServerStopped, "the control loop has ended"))?;
                state.book.estop_sent();
                self.emit("estop", Some("safety.estop"), format!("emergency stop from {}", caller.describe()), seq, state);
                None
            }
            Command::Book => None, // answered above: it takes no lease
            Command::Lease => {
                let st = &mut *state;
                let action = lease_cmd.unwrap_or(LeaseCmd::Acquire);
                let done = policy.act(&mut st.lease, &mut st.line, caller, role, action, &admission, Instant::now(), SystemTime::now(), &mut happenings)?;
                let who = caller.describe();
                let data = match done {
                    LeaseAction::Released => {
                        self.emit("lease", None, format!("{who} released the lease"), seq, state);
                        None
                    }
                    LeaseAction::TookOver => {
                        self.emit("lease", None, format!("{who} took the lease over"), seq, state);
                        None
                    }
                    LeaseAction::Held => None,
                    LeaseAction::Queued(position) => {
                        let line = policy.queue(state.lease.as_ref(), &state.line, Instant::now(), SystemTime::now());
                        if !was_waiting {
                            self.emit("lease", Some("lease.queued"), format!("{who} waits in line, number {position}"), seq, state);
                        }
                        let expected = line.get(position - 1).and_then(|e| e.expected_wait_s);
                        Some(serde_json::json!({"position": position, "waiting": line.len(), "expected_wait_s": expected}))
                    }
                    LeaseAction::Left => Some(serde_json::json!({"position": null})),
                    LeaseAction::Extended => {
                        let left = policy.state(state.lease.as_ref(), Instant::now()).and_then(|l| l.turn_left_s);
                        self.emit("lease", Some("lease.extended"), format!("{who} extended the turn: {:.0} s left", left.unwrap_or(0.0)), seq, state);
                        Some(serde_json::json!({"turn_left_s": left}))
                    }
                    LeaseAction::Ended => None,
                };
                self.on_happenings(std::mem::take(&mut happenings), state);
                if !done.holds() {
                    return Ok(data);
                }
                if done == LeaseAction::Held && action == LeaseCmd::Queue {
                    // nobody ahead: the lease is the caller's at once
                    Some(serde_json::json!({"position": 0, "waiting": state.line.len(), "expected_wait_s": 0.0}))
                } else {
                    data
                }
            }
            Command::Calibrate => {
                validate::calibrate(payload)?;
                let Some(camera) = self.camera.get() else {
                    return Err(reject(ErrorCode::CalibrateNoCamera, "this rig measures without a camera (measurement = \"twin\"): nothing to calibrate"));
                };
                if state.book.active() {
                    return Err(reject(ErrorCode::CalibrateBusy, "a run is active: calibrate between runs, with the finger at rest at 0 kPa"));
                }
                let u = f64::from_bits(self.shared.last_command_bits.load(Ordering::Relaxed));
                if u != 0.0 {
                    return Err(reject(ErrorCode::CalibratePressure, format!("the command is {:.2} kPa: calibration needs the finger at 0 kPa", u / 1e3)));
                }
                let base = camera.calibrate_from_latest(self.stale_after())?;
                self.emit("camera", Some("camera.calibrated"), format!("base direction {base:.5} rad, calibrated by {}", caller.describe()), seq, state);
                Some(serde_json::json!({ "base_dir_rad": base }))
            }
            Command::Fault => {
                let f = validate::fault(payload)?;
                self.send(LoopCmd::Fault(f))?;
                self.emit("fault_injected", None, format!("{f:?}"), seq, state);
                None
            }
        };
        // 4. the caller now holds (or renews) the lease
        let st = &mut *state;
        policy.grant(&mut st.lease, &mut st.line, cmd, caller, role, Instant::now(), SystemTime::now(), &mut happenings);
        self.on_happenings(happenings, state);
        Ok(data)
    }

    /// `cmd/book`: a booking added or cancelled; one that is on already takes effect at once.
    fn book(&self, b: BookCmd, caller: &Caller, state: &mut State) -> Result<serde_json::Value, ProtoError> {
        let data = match b {
            BookCmd::Add { for_name, from, to } => {
                let id = state.line.book(&for_name, from, to, &caller.describe(), SystemTime::now())?;
                let (f, t) = (humantime::format_rfc3339_seconds(from), humantime::format_rfc3339_seconds(to));
                self.emit(
                    "lease",
                    Some("lease.booked"),
                    format!("{} booked the rig for {for_name} from {f} to {t} (booking {id})", caller.describe()),
                    None,
                    state,
                );
                serde_json::json!({"id": id})
            }
            BookCmd::Cancel { id } => {
                let name = state.line.cancel(id)?;
                self.emit("lease", Some("lease.booking_cancelled"), format!("{} cancelled booking {id} for {name}", caller.describe()), None, state);
                serde_json::json!({"id": id})
            }
        };
        let st = &mut *state;
        let happened = self.lease_policy().tick(&mut st.lease, &mut st.line, Instant::now(), SystemTime::now());
        self.on_happenings(happened, state);
        Ok(data)
    }

    fn start_run(
        &self,
        state: &mut State,
        caller: &Caller,
        label: Option<String>,
        seed: Option<u64>,
        duration_s: Option<f64>,
    ) -> Result<serde_json::Value, ProtoError> {
        state.book.check_start()?;
        if let Some(camera) = self.camera.get() {
            let st = camera.status(self.stale_after());
            if !st.frames_arriving {
                return Err(reject(
                    ErrorCode::RunNoMeasurement,
                    "no camera frames are arriving: start the camera process (or wait for the server to restart it)",
                ));
            }
            if !st.calibrated {
                return Err(reject(ErrorCode::RunUncalibrated, "the camera is not calibrated: send cmd/calibrate with the finger at rest at 0 kPa"));
            }
        }
        let dt = 1.0 / self.config.rate_hz;
        let plan = run_book::plan(duration_s, state.reference.duration_s, dt)?;
        let number = state.book.next_number();
        let id = run_book::run_id(SystemTime::now(), number);
        let seed = seed.unwrap_or(self.config.twin.seed);
        let manifest = self.manifest(state, id.clone(), number, label.clone(), caller.describe(), seed, plan.samples);
        // the recorder hears of the run before the loop produces its first
        // sample, and has written its manifest before the reply names it
        let (opened_tx, opened) = crossbeam_channel::bounded(1);
        self.recorder.send(RecorderMsg::Start(Box::new(manifest), Some(opened_tx))).map_err(|_| reject(ErrorCode::ServerStopped, "the recorder has ended"))?;
        if opened.recv_timeout(RECORDER_OPEN_WAIT).is_err() {
            tracing::warn!("recorder: run {id} not opened within {RECORDER_OPEN_WAIT:?}; the run starts, its files may show a moment later");
        }
        self.send(LoopCmd::Start { run: number, seed, samples: plan.samples })?;
        state.book.started(id.clone(), label, plan.duration_s, self.shared.recorder_dropped.load(Ordering::Relaxed));
        state.safety.state = "ok".into();
        state.safety.reason = None;
        state.safety.code = None;
        Ok(serde_json::json!({"run_id": id, "run": number, "planned_samples": plan.samples, "seed": seed}))
    }

    /// What the loop reported.
    pub fn on_loop_event(&self, ev: LoopEvent) {
        let mut state = self.lock();
        match ev {
            LoopEvent::RunStarted { run, seq } => {
                let id = state.book.current_id(run);
                self.emit("run_start", None, format!("run {id} started"), Some(seq), &state);
            }
            LoopEvent::RunStopped { run, seq, samples, reason } => {
                let status = run_book::stop_status(reason);
                let this = state.book.lookup(run);
                self.emit("run_stop", Some(reason.code()), format!("run {} {status} after {samples} samples", this.id), Some(seq), &state);
                let dropped = self.shared.recorder_dropped.load(Ordering::Relaxed).saturating_sub(this.dropped_at_start);
                let _ = self.recorder.send(RecorderMsg::Stop { run, status, code: reason.code(), dropped });
                state.book.stopped(run);
            }
            LoopEvent::Tripped { trip, seq } => {
                state.safety =
                    SafetyState { state: "tripped".into(), reason: Some(trip.message().into()), code: Some(trip.code().into()), trips: state.safety.trips + 1 };
                let event = self.emit_event("safety_trip", Some(trip.code()), trip.message().into(), Some(seq), &state);
                if let Some(tx) = self.snapshot_tx.get() {
                    let run = state.book.current_number().unwrap_or(0);
                    let label = Some(format!("trip snapshot: {}", trip.message()));
                    let manifest = self.manifest(&state, String::new(), run, label, "safety".into(), self.config.twin.seed, 0);
                    let _ = tx.try_send(crate::snapshots::SnapshotMsg::Trip { manifest: Box::new(manifest), event });
                }
            }
            LoopEvent::Degraded { cause, seq } => {
                // a trip's reason is kept until the next run; degraded only shows on a rig that is otherwise ok
                if state.safety.state != "tripped" {
                    state.safety = SafetyState {
                        state: "degraded".into(),
                        reason: Some(cause.degraded_message().into()),
                        code: Some(cause.code().into()),
                        trips: state.safety.trips,
                    };
                }
                self.emit("safety_degraded", Some(cause.code()), cause.degraded_message().into(), Some(seq), &state);
            }
            LoopEvent::Recovered { cause, seq } => {
                if state.safety.state == "degraded" {
                    state.safety = SafetyState { state: "ok".into(), reason: None, code: None, trips: state.safety.trips };
                }
                self.emit("safety_recovered", Some(cause.code()), "the measurement is back; the rig is ok".into(), Some(seq), &state);
            }
            LoopEvent::MethodSwitched { method, seq } => {
                self.emit("method_switch", None, format!("method is now {method}"), Some(seq), &state);
            }
            LoopEvent::GainsChanged { .. } => {}
            LoopEvent::ReferenceInstalled { old, .. } => drop(old),
            LoopEvent::Scheduling { scheduling } => {
                state.scheduling = Some(scheduling);
            }
            LoopEvent::Ended { seq } => {
                self.emit("shutdown", Some("server.shutdown"), "the loop vented to 0 kPa and ended".into(), Some(seq), &state);
            }
        }
        self.publish_state(&state);
    }

    /// Asks the loop to vent and end.
    pub fn shutdown(&self) {
        let _ = self.loop_tx.send(LoopCmd::Shutdown);
    }
}

/// The line as the last server left it (`<data_dir>/lease-queue.json`); none if there is no file or it cannot be read.
fn load_line(data_dir: &std::path::Path) -> (Vec<lease::SavedPlace>, Vec<lease::Booking>, u64) {
    #[derive(serde::Deserialize)]
    struct Saved {
        queue: Vec<lease::SavedPlace>,
        #[serde(default)]
        bookings: Vec<lease::Booking>,
        #[serde(default)]
        last_booking: u64,
    }
    std::fs::read(data_dir.join(LINE_FILE))
        .ok()
        .and_then(|b| serde_json::from_slice::<Saved>(&b).ok())
        .map(|s| (s.queue, s.bookings, s.last_booking))
        .unwrap_or_default()
}

/// The reads of an archive of recordings (`runs/**`, `snapshots/**`): `rest`
/// is what follows `<what>` in the key (`""`, `<id>`, `<id>/samples`).
fn archive_query(archive: &Runs, what: &str, rest: &str) -> Result<(serde_json::Value, Option<String>), ProtoError> {
    let parts: Vec<&str> = rest.split('/').filter(|p| !p.is_empty()).collect();
    match parts.as_slice() {
        [] | ["list"] => Ok((serde_json::to_value(archive.list()).unwrap_or_default(), None)),
        [id] => Ok((serde_json::to_value(archive.manifest(id)?).unwrap_or_default(), None)),
        [id, "samples"] => Ok((serde_json::Value::Null, Some(archive.samples(id)?))),
        _ => Err(reject(ErrorCode::RunsBadQuery, format!("'{what}/{rest}' is not {what}, {what}/<id> or {what}/<id>/samples"))),
    }
}
