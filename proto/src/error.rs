//! The one error shape of every interface: a stable code, a sentence, and the
//! field it is about (`{code, message, field}` over zenoh and HTTP alike).
//!
//! Codes are an enum, [`ErrorCode`]: each carries its HTTP status, so an
//! adapter never chooses a status by matching strings, and a code cannot be
//! misspelt. On the wire a code is the dotted string it always was
//! (`gain.kp_out_of_range`, `gains.syntax`, `lease.held`).

use serde::{Serialize, Serializer};

use crate::command::Command;

/// How a payload fails to be what its command takes: `<kind>.<fault>`, the
/// kind being the command's [`Command::payload_kind`] (`gains.syntax`,
/// `trajectory.too_large`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PayloadFault {
    /// Not JSON.
    Syntax,
    /// An object names a key twice.
    DuplicateField,
    /// JSON, but not an object.
    NotObject,
    /// Not UTF-8.
    NotUtf8,
    /// Over the size limit.
    TooLarge,
    /// A field the command does not have.
    UnknownField,
    /// A field of the wrong JSON type.
    WrongType,
    /// A number that is NaN or infinite.
    NotFinite,
}

impl PayloadFault {
    /// The second half of the code.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Syntax => "syntax",
            Self::DuplicateField => "duplicate_field",
            Self::NotObject => "not_object",
            Self::NotUtf8 => "not_utf8",
            Self::TooLarge => "too_large",
            Self::UnknownField => "unknown_field",
            Self::WrongType => "wrong_type",
            Self::NotFinite => "not_finite",
        }
    }
}

/// Defines [`ErrorCode`]'s fixed codes: variant, wire string, HTTP status.
macro_rules! codes {
    ($($(#[$doc:meta])* $variant:ident = $code:literal => $status:literal,)*) => {
        /// A stable refusal code with its HTTP status.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum ErrorCode {
            $($(#[$doc])* $variant,)*
            /// A payload that is not what its command takes (400; 413 when too large).
            Payload(Command, PayloadFault),
            /// A value refused by a rule that names its own code: control's
            /// gains (`gain.*`), methods (`method.unknown`), trajectory points
            /// and files (`trajectory.*`), twin parameters, the vision's
            /// verdicts (`vision.*`). Always 400: the input was wrong.
            Invalid(&'static str),
        }

        impl ErrorCode {
            /// Every fixed code (not the [`ErrorCode::Payload`] and [`ErrorCode::Invalid`] families).
            pub const FIXED: &'static [ErrorCode] = &[$(ErrorCode::$variant,)*];

            /// The fixed codes' wire strings.
            fn fixed_str(self) -> Option<&'static str> {
                match self {
                    $(Self::$variant => Some($code),)*
                    _ => None,
                }
            }

            /// The HTTP status of a refusal with this code.
            pub fn http_status(self) -> u16 {
                match self {
                    $(Self::$variant => $status,)*
                    Self::Payload(_, PayloadFault::TooLarge) => 413,
                    Self::Payload(..) | Self::Invalid(_) => 400,
                }
            }
        }
    };
}

codes! {
    /// A write without a token where tokens are required.
    AuthMissingToken = "auth.missing_token" => 401,
    /// A token that is not this rig's.
    AuthBadToken = "auth.bad_token" => 401,
    /// A role too low for the command.
    AuthForbidden = "auth.forbidden" => 403,
    /// An attachment that is neither a token nor the credentials JSON.
    AuthBadAttachment = "auth.bad_attachment" => 400,
    /// A token sent in the clear over zenoh: send a proof of it instead.
    AuthTokenInClear = "auth.token_in_clear" => 401,
    /// A command proof whose MAC is wrong for its key, key expression or payload.
    AuthBadProof = "auth.bad_proof" => 401,
    /// A command proof made too long ago (or in the future) by the rig's clock.
    AuthStaleProof = "auth.stale_proof" => 401,
    /// A command proof seen before: a replay.
    AuthReplayed = "auth.replayed" => 401,
    /// A client or host name outside the allowed characters.
    ClientBadName = "client.bad_name" => 400,
    /// A payload without `"schema"`.
    SchemaMissing = "schema.missing" => 400,
    /// A schema other than 1.
    SchemaUnsupported = "schema.unsupported" => 400,
    /// A gains command that changes nothing.
    GainsEmpty = "gains.empty" => 400,
    /// Gains under which the installed reference breaks eq. 16's bound.
    GainBreaksReferenceBound = "gain.breaks_reference_bound" => 400,
    /// A method command without a method.
    MethodMissing = "method.missing" => 400,
    /// A run command whose action is neither start nor stop.
    RunUnknownAction = "run.unknown_action" => 400,
    /// A run command without an action.
    RunMissingAction = "run.missing_action" => 400,
    /// A label outside the label rule.
    RunBadLabel = "run.bad_label" => 400,
    /// A run of no samples, or longer than a day.
    RunDurationOutOfRange = "run.duration_out_of_range" => 400,
    /// A start while a run is active.
    RunAlreadyActive = "run.already_active" => 409,
    /// A stop with no run active.
    RunNotActive = "run.not_active" => 409,
    /// A start while no camera frames arrive.
    RunNoMeasurement = "run.no_measurement" => 400,
    /// A start before the camera is calibrated.
    RunUncalibrated = "run.uncalibrated" => 400,
    /// A lease command whose action is unknown.
    LeaseUnknownAction = "lease.unknown_action" => 400,
    /// A lease command without an action.
    LeaseMissingAction = "lease.missing_action" => 400,
    /// Another caller holds the control lease.
    LeaseHeld = "lease.held" => 409,
    /// A renewal by a caller who does not hold the lease.
    LeaseNotHeld = "lease.not_held" => 409,
    /// The lease is free but others wait in line before the caller.
    LeaseQueued = "lease.queued" => 409,
    /// `extend` on a rig without turns.
    LeaseNoTurns = "lease.no_turns" => 409,
    /// The rig is booked for someone else now.
    LeaseReserved = "lease.reserved" => 409,
    /// A booking whose window overlaps another's.
    BookOverlap = "book.overlap" => 409,
    /// A booking that does not exist.
    BookNotFound = "book.not_found" => 404,
    /// A fault the server does not know.
    FaultUnknown = "fault.unknown" => 400,
    /// Fault injection is switched off.
    FaultDisabled = "fault.disabled" => 403,
    /// Calibration on a rig without a camera.
    CalibrateNoCamera = "calibrate.no_camera" => 404,
    /// Calibration during a run.
    CalibrateBusy = "calibrate.busy" => 409,
    /// Calibration away from 0 kPa.
    CalibratePressure = "calibrate.pressure" => 409,
    /// The calibration could not be stored.
    CalibrateIo = "calibrate.io" => 500,
    /// No camera on this rig.
    CameraNone = "camera.none" => 404,
    /// No fresh camera frame.
    CameraNoFrame = "camera.no_frame" => 503,
    /// A preset that does not exist.
    PresetUnknown = "preset.unknown" => 404,
    /// A rig id outside the id rule.
    RigInvalidId = "rig.invalid_id" => 400,
    /// A rig this server (or gateway) does not reach.
    RigUnknown = "rig.unknown" => 404,
    /// The rig did not answer in time (a gateway's query).
    RigUnreachable = "rig.unreachable" => 504,
    /// Replies came, none proven by the rig with the caller's key (a gateway's command).
    RigUnprovenReply = "rig.unproven_reply" => 502,
    /// A reply from the rig that is not what the zenoh interface sends.
    RigBadReply = "rig.bad_reply" => 502,
    /// A run file the gateway cannot fetch over zenoh (only the rig's own HTTP serves it).
    RunsFileNotServed = "runs.file_not_served" => 404,
    /// A run id outside the id rule.
    RunsBadId = "runs.bad_id" => 400,
    /// A runs query of an unknown shape.
    RunsBadQuery = "runs.bad_query" => 400,
    /// A run that does not exist.
    RunsNotFound = "runs.not_found" => 404,
    /// A recording that cannot be read back.
    RunsCorrupt = "runs.corrupt" => 500,
    /// An audit query of an unknown shape (`since_s`, `limit`).
    AuditBadQuery = "audit.bad_query" => 400,
    /// The audit log could not be read.
    AuditIo = "audit.io" => 500,
    /// The loop or the query queue is full: try again.
    ServerBusy = "server.busy" => 503,
    /// The server is shutting down.
    ServerStopped = "server.stopped" => 503,
    /// An HTTP body that could not be read.
    HttpBody = "http.body" => 400,
    /// No such HTTP route.
    HttpNotFound = "http.not_found" => 404,
    /// A route that does not take this method (a POST to a read, a GET to a command).
    HttpMethodNotAllowed = "http.method_not_allowed" => 405,
    /// A write from another site's page.
    HttpCrossOrigin = "http.cross_origin" => 403,
    /// A reference body that is neither CSV nor JSON.
    HttpUnsupportedMediaType = "http.unsupported_media_type" => 415,
    /// A stream request that is not a WebSocket upgrade.
    StreamNotWebsocket = "stream.not_websocket" => 400,
    /// A stream rate out of range.
    StreamBadRate = "stream.bad_rate" => 400,
    /// A stream frame rate out of range.
    StreamBadFrame = "stream.bad_frame" => 400,
}

impl ErrorCode {
    /// The HTTP status of a refusal whose code arrived as text (a gateway
    /// passing on a rig's reply): the code's own status, 413 for any
    /// `*.too_large`, else 400 (a code this build does not know is an input the rig refused).
    pub fn http_status_of(code: &str) -> u16 {
        if let Some(c) = Self::FIXED.iter().find(|c| c.fixed_str() == Some(code)) {
            return c.http_status();
        }
        if code.ends_with(".too_large") { 413 } else { 400 }
    }

    /// The wire string.
    pub fn as_str(self) -> std::borrow::Cow<'static, str> {
        match self {
            Self::Payload(cmd, fault) => format!("{}.{}", cmd.payload_kind(), fault.as_str()).into(),
            Self::Invalid(code) => code.into(),
            fixed => fixed.fixed_str().unwrap_or("internal").into(),
        }
    }
}

impl std::fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.as_str())
    }
}

impl PartialEq<&str> for ErrorCode {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

impl Serialize for ErrorCode {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.as_str())
    }
}

/// A refused input.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, thiserror::Error)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[error("{code}: {message}")]
pub struct ProtoError {
    /// Stable machine-readable code, e.g. `gain.kp_out_of_range`.
    #[cfg_attr(feature = "openapi", schema(value_type = String))]
    pub code: ErrorCode,
    /// What was wrong, where, and what is allowed.
    pub message: String,
    /// The field the error is about, when there is one.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub field: Option<String>,
}

impl ProtoError {
    /// An error with a code and a sentence.
    pub fn new(code: ErrorCode, message: impl Into<String>) -> Self {
        Self { code, message: message.into(), field: None }
    }

    /// Names the field.
    pub fn field(mut self, field: impl Into<String>) -> Self {
        self.field = Some(field.into());
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_the_strings_they_always_were_with_their_statuses() {
        assert_eq!(ErrorCode::LeaseHeld.as_str(), "lease.held");
        assert_eq!(ErrorCode::LeaseHeld.http_status(), 409);
        assert_eq!(ErrorCode::AuthMissingToken.http_status(), 401);
        assert_eq!(ErrorCode::Payload(Command::Gains, PayloadFault::Syntax).as_str(), "gains.syntax");
        assert_eq!(ErrorCode::Payload(Command::Reference, PayloadFault::TooLarge).as_str(), "trajectory.too_large");
        assert_eq!(ErrorCode::Payload(Command::Reference, PayloadFault::TooLarge).http_status(), 413);
        assert_eq!(ErrorCode::Invalid("gain.kp_out_of_range").http_status(), 400);
        // a code passed on as text keeps its status
        assert_eq!(ErrorCode::http_status_of("lease.held"), 409);
        assert_eq!(ErrorCode::http_status_of("auth.replayed"), 401);
        assert_eq!(ErrorCode::http_status_of("trajectory.too_large"), 413);
        assert_eq!(ErrorCode::http_status_of("gain.kp_out_of_range"), 400);
        assert_eq!(serde_json::to_string(&ProtoError::new(ErrorCode::RunNotActive, "x")).unwrap(), r#"{"code":"run.not_active","message":"x"}"#);
        // every fixed code is a dotted lower-case string, and no two are the same
        let mut seen = std::collections::HashSet::new();
        for c in ErrorCode::FIXED {
            let s = c.as_str();
            assert!(s.split_once('.').is_some() && s.bytes().all(|b| b.is_ascii_lowercase() || b == b'.' || b == b'_'), "{s}");
            assert!(seen.insert(s.to_string()), "{s} twice");
        }
    }
}
