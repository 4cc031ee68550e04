//! Every message of the zenoh table (docs/ARCHITECTURE.md), JSON with `"schema": 1` and
//! units in the field names.

use fingerlab_control::{Gains, Method};
use serde::{Deserialize, Serialize};

use crate::error::ProtoError;

/// The schema version every payload carries.
pub const SCHEMA: u32 = 1;

fn schema() -> u32 {
    SCHEMA
}

/// The reply to every command and query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Reply {
    /// Always 1.
    #[serde(default = "schema")]
    pub schema: u32,
    /// Accepted or not.
    pub ok: bool,
    /// Why not: a stable code.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub code: Option<String>,
    /// Why not: a sentence.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub message: Option<String>,
    /// Why not: the field.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub field: Option<String>,
    /// What an accepted command or query returns.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub data: Option<serde_json::Value>,
    /// The HTTP status of this reply (200, or the refusal's code's): for the
    /// HTTP adapter, never sent.
    #[serde(skip)]
    pub http_status: u16,
}

impl Reply {
    /// Accepted, with optional data.
    pub fn accepted(data: Option<serde_json::Value>) -> Self {
        Self { schema: SCHEMA, ok: true, code: None, message: None, field: None, data, http_status: 200 }
    }

    /// Rejected.
    pub fn rejected(e: &ProtoError) -> Self {
        Self {
            schema: SCHEMA,
            ok: false,
            code: Some(e.code.to_string()),
            message: Some(e.message.clone()),
            field: e.field.clone(),
            data: None,
            http_status: e.code.http_status(),
        }
    }

    /// The JSON text.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("reply serialises")
    }
}

/// `fingerlab/<rig>/angle`: one per loop step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AngleMsg {
    /// Always 1.
    pub schema: u32,
    /// Time since the server started (s); in a replay (`<rig>-replay`,
    /// `fingerlab replay`) the recorded run's time.
    pub t_s: f64,
    /// Loop step counter since the server started; consecutive, never
    /// repeats. In a replay, the recorded step counter of the run.
    pub seq: u64,
    /// The run this sample belongs to (run number since start), if a run is active.
    pub run: Option<u64>,
    /// Time since the run started (s), if a run is active.
    pub run_t_s: Option<f64>,
    /// Reference (rad), while a run is active.
    pub reference_rad: Option<f64>,
    /// Measured angle (rad).
    pub angle_rad: f64,
    /// Nominal output y_a (rad), while a run is active.
    pub nominal_rad: Option<f64>,
    /// r - y (rad), while a run is active.
    pub error_rad: Option<f64>,
    /// The twin's true angle (rad), when the backend is the twin.
    pub true_angle_rad: Option<f64>,
    /// Wall-clock time the server published this message (us since the Unix epoch), for latency.
    pub published_unix_us: u64,
}

/// `fingerlab/<rig>/pressure`: one per loop step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct PressureMsg {
    /// Always 1.
    pub schema: u32,
    /// Time since the server started (s); in a replay, the run's time (as the angle message's).
    pub t_s: f64,
    /// Loop step counter (the same as the angle message's).
    pub seq: u64,
    /// The applied command (kPa).
    pub command_kpa: f64,
    /// Measured pressure (kPa), where the backend has one.
    pub pressure_kpa: Option<f64>,
}

/// Gains as they travel (the five of docs/MODEL.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct GainsMsg {
    /// K.
    pub k: f64,
    /// lambda.
    pub lambda: f64,
    /// Kp.
    pub kp: f64,
    /// Kd.
    pub kd: f64,
    /// K_s.
    pub k_s: f64,
}

impl From<Gains> for GainsMsg {
    fn from(g: Gains) -> Self {
        Self { k: g.k(), lambda: g.lambda(), kp: g.kp(), kd: g.kd(), k_s: g.k_s() }
    }
}

/// The run part of the state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RunState {
    /// A run is in progress.
    pub active: bool,
    /// The current (or last) run's id.
    pub run_id: Option<String>,
    /// Its label.
    pub label: Option<String>,
    /// Its planned length (s).
    pub duration_s: Option<f64>,
}

/// Safety supervisor state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SafetyState {
    /// `ok`, `degraded` (idle at 0 kPa with the measurement missing, or a
    /// camera that never sent a frame: no trip, no run can start) or `tripped`.
    pub state: String,
    /// Why it tripped (kept until the next run starts).
    pub reason: Option<String>,
    /// Stable code of the reason.
    pub code: Option<String>,
    /// Trips since start.
    pub trips: u64,
}

/// Who holds the control lease.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LeaseState {
    /// The holder's name: the token's configured name, or the name the caller
    /// gave (`<interface>-client` when it gave none).
    pub holder: String,
    /// Whether a token proved that name.
    pub authenticated: bool,
    /// The interface the holder came through.
    pub via: crate::Interface,
    /// Where from, when known (the peer address over HTTP; the host a zenoh client names).
    pub host: Option<String>,
    /// The holder as a person reads it: `ada (lab-pc) via zenoh from vm`.
    pub description: String,
    /// The holder's role.
    pub role: String,
    /// Seconds until the lease expires without news from the holder.
    pub expires_in_s: f64,
    /// Seconds left of the holder's turn, when the rig has turns (`[lease] turn_s`).
    #[serde(default)]
    pub turn_left_s: Option<f64>,
}

/// A booking of the rig for one person and a time window (`state.bookings`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Booking {
    /// Its number, for `cancel`.
    pub id: u64,
    /// Who the rig is booked for: a token's configured name.
    #[serde(rename = "for")]
    pub for_name: String,
    /// From (RFC 3339, UTC).
    pub from: String,
    /// Until (RFC 3339, UTC).
    pub to: String,
    /// Whether it is on now.
    pub active: bool,
    /// The admin who booked it.
    pub by: String,
}

/// One person waiting in line for the control lease (`state.queue`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct QueueEntry {
    /// 1 for the next to get the lease.
    pub position: usize,
    /// Their name: the token's configured name, or the name the caller gave.
    pub name: String,
    /// Whether a token proved that name.
    pub authenticated: bool,
    /// As a person reads it: `ada (lab-pc) via http from 10.0.0.7`.
    pub description: String,
    /// Seconds in line so far.
    pub waiting_s: f64,
    /// Seconds until their turn is expected to begin, when the rig has turns
    /// (the holder's turn left plus a whole turn for each one ahead).
    pub expected_wait_s: Option<f64>,
}

/// Loop timing figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LoopStats {
    /// Loop rate (Hz).
    pub rate_hz: f64,
    /// Loop steps since start.
    pub steps: u64,
    /// Deadlines missed (woke more than one period late) since start.
    pub deadline_misses: u64,
    /// Wake-up lateness p50 (us).
    pub lateness_p50_us: f64,
    /// Wake-up lateness p99 (us).
    pub lateness_p99_us: f64,
    /// Largest wake-up lateness (us).
    pub lateness_max_us: f64,
    /// Samples the publisher could not take (queue full).
    pub telemetry_dropped: u64,
    /// Samples the recorder could not take (queue full).
    pub recorder_dropped: u64,
}

/// `fingerlab/<rig>/state`: on change and at 1 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct StateMsg {
    /// Always 1.
    pub schema: u32,
    /// Rig id.
    pub rig: String,
    /// Backend name (`twin`, ...).
    pub backend: String,
    /// Run status.
    pub run: RunState,
    /// Current method.
    #[cfg_attr(feature = "openapi", schema(value_type = String))]
    pub method: Method,
    /// Current gains.
    pub gains: GainsMsg,
    /// The installed reference: points and length.
    pub reference: ReferenceInfo,
    /// Safety.
    pub safety: SafetyState,
    /// Control lease, if held.
    pub lease: Option<LeaseState>,
    /// Who waits for the lease, in order (`cmd/lease` with action `queue`).
    #[serde(default)]
    pub queue: Vec<QueueEntry>,
    /// The rig's bookings (`cmd/book`), soonest first; during one only its person (and admins) may take the lease.
    #[serde(default)]
    pub bookings: Vec<Booking>,
    /// Loop timing.
    pub timing: LoopStats,
}

/// What the installed reference is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ReferenceInfo {
    /// Number of points.
    pub points: usize,
    /// Time of the last point (s).
    pub duration_s: f64,
    /// Largest angle (rad).
    pub max_angle_rad: f64,
}

/// `fingerlab/<rig>/status` reply data: the state plus version and uptime.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct StatusMsg {
    /// Everything `state` holds.
    #[serde(flatten)]
    pub state: StateMsg,
    /// Server version.
    pub version: String,
    /// Seconds since the server started.
    pub uptime_s: f64,
    /// The serial link's counters, when the backend is `serial`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkStats>,
    /// The camera and its vision, when the rig measures through one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraStatus>,
    /// The loop thread's scheduling as the OS granted it (`[realtime] priority`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scheduling: Option<SchedulingStatus>,
}

/// What scheduling the loop thread and the camera's threads got (`status.scheduling`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SchedulingStatus {
    /// What `[realtime] priority` asked for: `auto`, `0` or a level.
    pub configured: String,
    /// The loop thread runs SCHED_FIFO.
    pub realtime: bool,
    /// Its SCHED_FIFO level, if it runs SCHED_FIFO.
    pub priority: Option<i32>,
    /// The process's memory is locked (mlockall).
    pub memory_locked: bool,
    /// The SCHED_FIFO level of the camera process and the vision thread (below the loop), if any.
    pub camera_priority: Option<i32>,
    /// What was done and refused, as the banner says it.
    pub message: String,
}

/// The camera link and the vision (`status.camera`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CameraStatus {
    /// A new frame came within the stale limit (3 periods).
    pub frames_arriving: bool,
    /// Age of the newest frame (ms), if one ever came.
    pub last_frame_age_ms: Option<f64>,
    /// Frame width (px).
    pub width: u32,
    /// Frame height (px).
    pub height: u32,
    /// Frames the server received.
    pub frames_received: u64,
    /// Frames the camera sent that the server never saw.
    pub frames_lost: u64,
    /// Frames the vision refused.
    pub frames_refused: u64,
    /// Times a new camera process started sending.
    pub camera_restarts: u64,
    /// Red marker pixels on the newest frame (the quality figure).
    pub red_pixels: Option<u32>,
    /// Blue marker pixels on the newest frame.
    pub blue_pixels: Option<u32>,
    /// Why the newest frame was refused (stable code), if it was.
    pub refusal: Option<String>,
    /// ... as a sentence.
    pub refusal_message: Option<String>,
    /// Whether a base direction is calibrated.
    pub calibrated: bool,
    /// The calibrated base direction (rad, image axes).
    pub base_dir_rad: Option<f64>,
    /// The angle measured on the newest frame (rad).
    pub angle_rad: Option<f64>,
    /// The twin's true visible angle the newest frame was rendered at (synthetic camera).
    pub truth_angle_rad: Option<f64>,
    /// Vision time of the newest frame (us).
    pub vision_us: f64,
    /// Process id of the camera process the server started.
    pub process_id: Option<u32>,
    /// Whether the server starts (and restarts) the camera process itself.
    pub spawned: bool,
}

/// The serial link to the rig's board (firmware/PROTOCOL.md), as counted by the server.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LinkStats {
    /// The device path configured.
    pub device: String,
    /// The device is open.
    pub connected: bool,
    /// The board accepted the configuration on this connection.
    pub configured: bool,
    /// Frames written.
    pub frames_sent: u64,
    /// Valid frames received.
    pub frames_received: u64,
    /// Frames received with a wrong checksum.
    pub bad_checksum: u64,
    /// Received chunks that were not frames (garbage), or not messages of this protocol version.
    pub bad_frames: u64,
    /// Received bytes thrown away as garbage.
    pub bad_bytes: u64,
    /// Commands whose reply did not come within the reply timeout.
    pub timeouts: u64,
    /// ERROR replies from the board.
    pub board_errors: u64,
    /// Times the device was opened again after it went away.
    pub reconnects: u64,
    /// Frames not sent (queue full, write timed out).
    pub dropped: u64,
}

/// `fingerlab/<rig>/events`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct EventMsg {
    /// Always 1.
    pub schema: u32,
    /// Time since the server started (s).
    pub t_s: f64,
    /// Wall-clock time (RFC 3339).
    pub time: String,
    /// `safety_trip`, `estop`, `method_switch`, `gains_changed`, `reference_installed`,
    /// `run_start`, `run_stop`, `rejected`, `lease`, `shutdown`.
    pub kind: String,
    /// A stable code for the event's reason, where there is one.
    pub code: Option<String>,
    /// A sentence.
    pub message: String,
    /// The loop step the event happened at, where it came from the loop.
    pub seq: Option<u64>,
}

/// What a live rig publishes on `angle` and `pressure` for one step (the
/// server for every step, `fingerlab replay` for every recorded one), so the
/// payloads are the same whoever sends them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveStep {
    /// The step counter of the stream (the loop's since start; the run's in a replay).
    pub seq: u64,
    /// The stream's time (s).
    pub t_s: f64,
    /// Run number, if the step belongs to a run.
    pub run: Option<u64>,
    /// Whether the backend measures pressure.
    pub has_pressure: bool,
    /// Whether the row holds twin truth.
    pub has_truth: bool,
    /// Wall clock at sending (us since the Unix epoch).
    pub published_unix_us: u64,
}

impl LiveStep {
    /// The `angle` and `pressure` messages of `row` (the run CSV's values of this step).
    pub fn messages(&self, row: &crate::run_csv::Row) -> (AngleMsg, PressureMsg) {
        let in_run = self.run.is_some();
        let opt = |v: f64| in_run.then_some(v);
        let angle = AngleMsg {
            schema: SCHEMA,
            t_s: self.t_s,
            seq: self.seq,
            run: self.run,
            run_t_s: opt(row.t_s),
            reference_rad: opt(row.reference_rad),
            angle_rad: row.angle_rad,
            nominal_rad: opt(row.nominal_rad),
            error_rad: opt(row.error_rad),
            true_angle_rad: self.has_truth.then_some(row.true_angle_rad),
            published_unix_us: self.published_unix_us,
        };
        let pressure = PressureMsg {
            schema: SCHEMA,
            t_s: self.t_s,
            seq: self.seq,
            command_kpa: row.command_kpa,
            pressure_kpa: self.has_pressure.then_some(row.pressure_kpa),
        };
        (angle, pressure)
    }
}

/// One line of the rig's audit log (`data/audit.jsonl`; `fingerlab/<rig>/audit`,
/// `GET /api/v1/audit`): a command, accepted or refused. It never holds a
/// payload or a token.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AuditEntry {
    /// Always 1.
    pub schema: u32,
    /// When the rig decided (RFC 3339, UTC, ms).
    pub time: String,
    /// The same instant (ms since the Unix epoch).
    pub unix_ms: u64,
    /// The rig.
    pub rig: String,
    /// The command (`gains`, `lease`, ...; `audit` for a read of this log).
    pub command: String,
    /// Who: the token's configured name when a token proved it, else the name the caller gave.
    pub caller: String,
    /// The program or machine the caller named beside a token (`lab-pc`).
    pub client: Option<String>,
    /// Whether a token proved the caller.
    pub authenticated: bool,
    /// The caller's role, if it had one.
    pub role: Option<String>,
    /// Through which interface.
    pub interface: crate::Interface,
    /// From where, when known (an HTTP peer's address, the host a zenoh caller named).
    pub host: Option<String>,
    /// Whether the command was accepted.
    pub ok: bool,
    /// `ok`, or the refusal's code.
    pub code: String,
    /// The refusal's sentence.
    pub message: Option<String>,
    /// The payload's size in bytes (its content is not kept).
    pub payload_bytes: usize,
}
