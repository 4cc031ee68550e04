//! One validation function per incoming message: bytes in, a typed value or
//! a [`ProtoError`] out. Nothing here changes any state; the caller applies a
//! value only once it is fully valid, so a rejected command changes nothing.

use fingerlab_control::{GainUpdate, Gains, Method, Trajectory};
use serde_json::{Map, Value};

use crate::command::Command;
use crate::error::{ErrorCode, PayloadFault, ProtoError};
use crate::json::{self, StrictError};
use crate::messages::SCHEMA;

/// Largest reference payload (bytes): room for 1 000 000 CSV points and more.
pub const MAX_REFERENCE_BYTES: usize = 64 * 1024 * 1024;
/// Largest payload of any other command (bytes).
pub const MAX_COMMAND_BYTES: usize = 64 * 1024;
/// Longest run label (characters).
pub const MAX_LABEL_CHARS: usize = 64;
/// Longest run a command may ask for (s): a day, as long as a reference may be.
pub const MAX_RUN_S: f64 = crate::trajectory::MAX_T_S;
/// Longest client name (characters).
pub const MAX_CLIENT_CHARS: usize = 64;
/// The characters besides letters and digits a run label may hold.
pub const LABEL_PUNCTUATION: &str = " -_.,:;()[]#+/@=%~";
/// The characters besides ASCII letters and digits a client name may hold.
pub const CLIENT_PUNCTUATION: &str = "-_.@:";

/// `<kind>.too_large`: a payload of `cmd` of `len` bytes (`None`: unknown, over `max`) is refused.
/// Also used by adapters that stop reading a body at the limit (HTTP).
pub fn too_large(kind: Command, len: Option<usize>, max: usize) -> ProtoError {
    let size = match len {
        Some(n) => format!("{n} bytes"),
        None => format!("over {max} bytes"),
    };
    ProtoError::new(ErrorCode::Payload(kind, PayloadFault::TooLarge), format!("the payload is {size}; at most {max} bytes are accepted"))
}

fn text(kind: Command, payload: &[u8], max: usize) -> Result<&str, ProtoError> {
    if payload.len() > max {
        return Err(too_large(kind, Some(payload.len()), max));
    }
    std::str::from_utf8(payload).map_err(|e| {
        ProtoError::new(ErrorCode::Payload(kind, PayloadFault::NotUtf8), format!("byte {} is not valid UTF-8; payloads are UTF-8 JSON", e.valid_up_to()))
    })
}

/// Parses a JSON object with `"schema": 1`; `allow_empty` accepts an empty payload as `{}`.
fn object(kind: Command, payload: &[u8], allow_empty: bool) -> Result<Map<String, Value>, ProtoError> {
    let text = text(kind, payload, MAX_COMMAND_BYTES)?;
    if allow_empty && text.trim().is_empty() {
        return Ok(Map::new());
    }
    let value = json::parse(text).map_err(|e| match e {
        StrictError::Syntax { .. } => ProtoError::new(ErrorCode::Payload(kind, PayloadFault::Syntax), e.to_string()),
        StrictError::DuplicateKey { ref key, .. } => ProtoError::new(ErrorCode::Payload(kind, PayloadFault::DuplicateField), e.to_string()).field(key.as_str()),
    })?;
    let Value::Object(map) = value else {
        return Err(ProtoError::new(ErrorCode::Payload(kind, PayloadFault::NotObject), "the payload must be a JSON object"));
    };
    match map.get("schema") {
        Some(v) if v.as_u64() == Some(SCHEMA as u64) => Ok(map),
        Some(v) => Err(ProtoError::new(ErrorCode::SchemaUnsupported, format!("schema {v} is not supported; this server speaks schema 1")).field("schema")),
        None if allow_empty && map.is_empty() => Ok(map),
        None => Err(ProtoError::new(ErrorCode::SchemaMissing, "the payload needs \"schema\": 1").field("schema")),
    }
}

fn only_fields(kind: Command, map: &Map<String, Value>, allowed: &[&str]) -> Result<(), ProtoError> {
    match map.keys().find(|k| k.as_str() != "schema" && !allowed.contains(&k.as_str())) {
        Some(k) => {
            Err(ProtoError::new(ErrorCode::Payload(kind, PayloadFault::UnknownField), format!("unknown field '{k}'; the fields are {}", allowed.join(", ")))
                .field(k.as_str()))
        }
        None => Ok(()),
    }
}

fn number(kind: Command, map: &Map<String, Value>, name: &str) -> Result<Option<f64>, ProtoError> {
    match map.get(name) {
        None => Ok(None),
        Some(Value::Number(n)) => match n.as_f64() {
            Some(v) if v.is_finite() => Ok(Some(v)),
            _ => Err(ProtoError::new(ErrorCode::Payload(kind, PayloadFault::NotFinite), format!("{name} must be a finite number")).field(name)),
        },
        Some(other) => {
            Err(ProtoError::new(ErrorCode::Payload(kind, PayloadFault::WrongType), format!("{name} must be a number, not {}", type_name(other))).field(name))
        }
    }
}

fn string<'a>(kind: Command, map: &'a Map<String, Value>, name: &str) -> Result<Option<&'a str>, ProtoError> {
    match map.get(name) {
        None => Ok(None),
        Some(Value::String(s)) => Ok(Some(s)),
        Some(other) => {
            Err(ProtoError::new(ErrorCode::Payload(kind, PayloadFault::WrongType), format!("{name} must be a string, not {}", type_name(other))).field(name))
        }
    }
}

fn type_name(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// `cmd/reference`: a trajectory as JSON (`{"schema":1,"points":[..]}`) or CSV
/// text (`t_s,angle_rad`), each angle within `limit_rad`.
pub fn reference(payload: &[u8], limit_rad: f64) -> Result<Trajectory, ProtoError> {
    let text = text(Command::Reference, payload, MAX_REFERENCE_BYTES)?;
    crate::trajectory::parse(text, limit_rad).map_err(|e| {
        let field = match (e.line, e.column) {
            (Some(l), Some(c)) => Some(format!("line {l}, column {c}")),
            (Some(l), None) => Some(format!("line {l}")),
            _ => None,
        };
        ProtoError { code: ErrorCode::Invalid(e.code()), message: e.to_string(), field }
    })
}

/// `cmd/gains`: any subset of `k`, `lambda`, `kp`, `kd`, `k_s`, applied to
/// `current` all or none; the result must also keep the installed reference
/// (largest angle `reference_max_rad`) within the new convergence bound.
pub fn gains(payload: &[u8], current: &Gains, reference_max_rad: f64) -> Result<Gains, ProtoError> {
    let map = object(Command::Gains, payload, false)?;
    const FIELDS: [&str; 5] = ["k", "lambda", "kp", "kd", "k_s"];
    only_fields(Command::Gains, &map, &FIELDS)?;
    let update = GainUpdate {
        k: number(Command::Gains, &map, "k")?,
        lambda: number(Command::Gains, &map, "lambda")?,
        kp: number(Command::Gains, &map, "kp")?,
        kd: number(Command::Gains, &map, "kd")?,
        k_s: number(Command::Gains, &map, "k_s")?,
    };
    if update == GainUpdate::default() {
        return Err(ProtoError::new(ErrorCode::GainsEmpty, "give at least one of k, lambda, kp, kd, k_s"));
    }
    let new = update.apply(current).map_err(|e| ProtoError::new(ErrorCode::Invalid(e.code()), e.to_string()).field(e.field()))?;
    if reference_max_rad > new.reference_limit() {
        return Err(ProtoError::new(
            ErrorCode::GainBreaksReferenceBound,
            format!(
                "with these gains the convergence bound of eq. 16 is {:.4} rad, below the installed reference's {reference_max_rad} rad",
                new.convergence_bound()
            ),
        )
        .field("lambda"));
    }
    Ok(new)
}

/// `cmd/method`: `{"schema":1,"method":"proposed"}`.
pub fn method(payload: &[u8]) -> Result<Method, ProtoError> {
    let map = object(Command::Method, payload, false)?;
    only_fields(Command::Method, &map, &["method"])?;
    let id = string(Command::Method, &map, "method")?
        .ok_or_else(|| ProtoError::new(ErrorCode::MethodMissing, "give \"method\": one of the method ids").field("method"))?;
    id.parse::<Method>().map_err(|e| ProtoError::new(ErrorCode::Invalid(e.code()), e.to_string()).field("method"))
}

/// A validated `cmd/run`.
#[derive(Debug, Clone, PartialEq)]
pub enum RunCmd {
    /// Start a run.
    Start {
        /// Label (see [`label`]).
        label: Option<String>,
        /// Seed for the twin (the server's default when absent).
        seed: Option<u64>,
        /// Run length (s); the reference's length when absent.
        duration_s: Option<f64>,
    },
    /// Stop the run.
    Stop,
}

/// `cmd/run`: `{"schema":1,"action":"start","label":"..","seed":N,"duration_s":S}` or `{"schema":1,"action":"stop"}`.
pub fn run(payload: &[u8]) -> Result<RunCmd, ProtoError> {
    let map = object(Command::Run, payload, false)?;
    only_fields(Command::Run, &map, &["action", "label", "seed", "duration_s"])?;
    let action = string(Command::Run, &map, "action")?;
    match action {
        Some("start") => {
            let label = string(Command::Run, &map, "label")?.map(label).transpose()?;
            let seed = match map.get("seed") {
                None => None,
                Some(v) => Some(v.as_u64().ok_or_else(|| {
                    ProtoError::new(ErrorCode::Payload(Command::Run, PayloadFault::WrongType), "seed must be a whole number from 0 to 2^64-1").field("seed")
                })?),
            };
            let duration_s = number(Command::Run, &map, "duration_s")?;
            if let Some(d) = duration_s {
                if !(d > 0.0 && d <= MAX_RUN_S) {
                    return Err(ProtoError::new(ErrorCode::RunDurationOutOfRange, format!("duration_s must be in (0, {MAX_RUN_S}] s")).field("duration_s"));
                }
            }
            Ok(RunCmd::Start { label, seed, duration_s })
        }
        Some("stop") => Ok(RunCmd::Stop),
        Some(other) => Err(ProtoError::new(ErrorCode::RunUnknownAction, format!("action '{other}' is not start or stop")).field("action")),
        None => Err(ProtoError::new(ErrorCode::RunMissingAction, "give \"action\": \"start\" or \"stop\"").field("action")),
    }
}

/// A run label: 1 to [`MAX_LABEL_CHARS`] characters, each a letter or digit
/// (any script) or one of [`LABEL_PUNCTUATION`], with no space at either end.
///
/// **decision**: labels end up in file listings, CSV exports, terminals and
/// web pages; markup characters (`<>&"'`), backslashes, back-ticks and
/// control or formatting characters (bidirectional overrides among them)
/// are refused, so a label reads the same wherever it is shown. Pages must
/// still treat labels as text: recordings made elsewhere may hold anything.
pub fn label(text: &str) -> Result<String, ProtoError> {
    let allowed = |c: char| c.is_alphanumeric() || LABEL_PUNCTUATION.contains(c);
    let n = text.chars().count();
    let bad = text.chars().find(|&c| !allowed(c));
    if n == 0 || n > MAX_LABEL_CHARS || bad.is_some() || text.trim() != text {
        let why = match bad {
            Some(c) => format!("'{}' is not allowed", c.escape_default()),
            None if n == 0 => "it is empty".into(),
            None if n > MAX_LABEL_CHARS => format!("it has {n} characters"),
            None => "it starts or ends with a space".into(),
        };
        return Err(ProtoError::new(
            ErrorCode::RunBadLabel,
            format!(
                "the label is refused: {why}; a label is 1 to {MAX_LABEL_CHARS} letters, digits, spaces and {LABEL_PUNCTUATION:?}, with no space at either end"
            ),
        )
        .field("label"));
    }
    Ok(text.to_string())
}

/// A client name (who a caller says it is, shown as the lease holder when no
/// token names it): 1 to [`MAX_CLIENT_CHARS`] ASCII letters, digits and
/// [`CLIENT_PUNCTUATION`], e.g. `ada@lab-pc`.
pub fn client_name(text: &str) -> Result<String, ProtoError> {
    let ok =
        !text.is_empty() && text.len() <= MAX_CLIENT_CHARS && text.bytes().all(|b| b.is_ascii_alphanumeric() || CLIENT_PUNCTUATION.as_bytes().contains(&b));
    if !ok {
        return Err(ProtoError::new(
            ErrorCode::ClientBadName,
            format!("a client name is 1 to {MAX_CLIENT_CHARS} ASCII letters, digits and {CLIENT_PUNCTUATION:?} (e.g. ada@lab-pc)"),
        )
        .field("client"));
    }
    Ok(text.to_string())
}

/// `cmd/estop`: an empty payload or `{"schema":1}` (an emergency stop needs no more).
pub fn estop(payload: &[u8]) -> Result<(), ProtoError> {
    let map = object(Command::Estop, payload, true)?;
    only_fields(Command::Estop, &map, &["reason"])?;
    Ok(())
}

/// `cmd/calibrate`: empty, or an empty JSON object.
pub fn calibrate(payload: &[u8]) -> Result<(), ProtoError> {
    let map = object(Command::Calibrate, payload, true)?;
    only_fields(Command::Calibrate, &map, &[])?;
    Ok(())
}

/// A validated `cmd/lease`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LeaseCmd {
    /// Take the lease if it is free (or renew it if held).
    Acquire,
    /// Renew a held lease.
    Renew,
    /// Give the lease up.
    Release,
    /// Take the lease from its holder (admin).
    Take,
    /// Wait in line for the lease (or take it, when it is free and nobody is ahead); sent again to stay in line.
    Queue,
    /// Leave the line.
    Leave,
    /// Lengthen the current turn by `seconds` (admin; a rig with turns).
    Extend {
        /// Whole seconds, 1 to [`MAX_EXTEND_S`].
        seconds: u32,
    },
    /// End the current turn now (admin): the rig is reset and the next in line gets the lease.
    End,
}

/// The most a turn is extended by at once (s): a day.
pub const MAX_EXTEND_S: u32 = 86_400;

/// `cmd/lease`: `{"schema":1,"action":"acquire"|"renew"|"release"|"take"|"queue"|"leave"|"end"}`,
/// or `{"schema":1,"action":"extend","seconds":N}`.
pub fn lease(payload: &[u8]) -> Result<LeaseCmd, ProtoError> {
    let map = object(Command::Lease, payload, false)?;
    only_fields(Command::Lease, &map, &["action", "seconds"])?;
    let seconds = number(Command::Lease, &map, "seconds")?;
    let action = match string(Command::Lease, &map, "action")? {
        Some("acquire") => LeaseCmd::Acquire,
        Some("renew") => LeaseCmd::Renew,
        Some("release") => LeaseCmd::Release,
        Some("take") => LeaseCmd::Take,
        Some("queue") => LeaseCmd::Queue,
        Some("leave") => LeaseCmd::Leave,
        Some("end") => LeaseCmd::End,
        Some("extend") => {
            let Some(s) = seconds else {
                return Err(ProtoError::new(ErrorCode::Invalid("lease.seconds_out_of_range"), "extend needs \"seconds\": how much longer the turn lasts")
                    .field("seconds"));
            };
            if !(s >= 1.0 && s <= f64::from(MAX_EXTEND_S) && s.fract() == 0.0) {
                return Err(ProtoError::new(
                    ErrorCode::Invalid("lease.seconds_out_of_range"),
                    format!("seconds must be a whole number from 1 to {MAX_EXTEND_S}, not {s}"),
                )
                .field("seconds"));
            }
            return Ok(LeaseCmd::Extend { seconds: s as u32 });
        }
        Some(other) => {
            return Err(ProtoError::new(
                ErrorCode::LeaseUnknownAction,
                format!("action '{other}' is not acquire, renew, release, take, queue, leave, extend or end"),
            )
            .field("action"));
        }
        None => return Err(ProtoError::new(ErrorCode::LeaseMissingAction, "give \"action\"").field("action")),
    };
    if seconds.is_some() {
        return Err(ProtoError::new(ErrorCode::Payload(Command::Lease, PayloadFault::UnknownField), "\"seconds\" is for action extend only").field("seconds"));
    }
    Ok(action)
}

/// A validated `cmd/book`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BookCmd {
    /// Book the rig for `for_name` from `from` to `to`.
    Add {
        /// A token's configured name.
        for_name: String,
        /// Start.
        from: std::time::SystemTime,
        /// End (after the start).
        to: std::time::SystemTime,
    },
    /// Cancel booking `id`.
    Cancel {
        /// The booking's number.
        id: u64,
    },
}

/// The longest booking (s): a week.
pub const MAX_BOOKING_S: u64 = 7 * 86_400;

/// `cmd/book`: `{"schema":1,"action":"add","for":"ada","from":"2026-12-18T15:00:00Z","to":"2026-12-18T15:30:00Z"}`
/// or `{"schema":1,"action":"cancel","id":N}`.
pub fn book(payload: &[u8]) -> Result<BookCmd, ProtoError> {
    let map = object(Command::Book, payload, false)?;
    only_fields(Command::Book, &map, &["action", "for", "from", "to", "id"])?;
    let time = |name: &str| -> Result<std::time::SystemTime, ProtoError> {
        let text = string(Command::Book, &map, name)?
            .ok_or_else(|| ProtoError::new(ErrorCode::Invalid("book.missing_field"), format!("give \"{name}\"")).field(name))?;
        humantime::parse_rfc3339_weak(text).map_err(|e| {
            ProtoError::new(ErrorCode::Invalid("book.bad_time"), format!("{name} '{text}' is not an RFC 3339 time such as 2026-12-18T15:00:00Z: {e}"))
                .field(name)
        })
    };
    match string(Command::Book, &map, "action")? {
        Some("add") => {
            let who = string(Command::Book, &map, "for")?
                .ok_or_else(|| ProtoError::new(ErrorCode::Invalid("book.missing_field"), "give \"for\": whom the rig is booked for").field("for"))?;
            let for_name = client_name(who).map_err(|e| ProtoError::new(ErrorCode::Invalid("book.bad_name"), e.message).field("for"))?;
            let (from, to) = (time("from")?, time("to")?);
            let span = to.duration_since(from).map(|d| d.as_secs_f64()).unwrap_or(0.0);
            if !(span > 0.0 && span <= MAX_BOOKING_S as f64) {
                return Err(ProtoError::new(
                    ErrorCode::Invalid("book.bad_window"),
                    format!("a booking ends after it begins and lasts at most {} days", MAX_BOOKING_S / 86_400),
                )
                .field("to"));
            }
            if map.contains_key("id") {
                return Err(ProtoError::new(ErrorCode::Payload(Command::Book, PayloadFault::UnknownField), "\"id\" is for action cancel").field("id"));
            }
            Ok(BookCmd::Add { for_name, from, to })
        }
        Some("cancel") => {
            let id = match map.get("id") {
                Some(Value::Number(n)) if n.as_u64().is_some() => n.as_u64().unwrap_or(0),
                _ => return Err(ProtoError::new(ErrorCode::Invalid("book.missing_field"), "cancel needs \"id\": the booking's number").field("id")),
            };
            if let Some(extra) = ["for", "from", "to"].into_iter().find(|k| map.contains_key(*k)) {
                return Err(
                    ProtoError::new(ErrorCode::Payload(Command::Book, PayloadFault::UnknownField), format!("\"{extra}\" is for action add")).field(extra)
                );
            }
            Ok(BookCmd::Cancel { id })
        }
        Some(other) => Err(ProtoError::new(ErrorCode::Invalid("book.unknown_action"), format!("action '{other}' is not add or cancel")).field("action")),
        None => Err(ProtoError::new(ErrorCode::Invalid("book.missing_field"), "give \"action\": add or cancel").field("action")),
    }
}

/// A validated `cmd/fault` (tests only).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultCmd {
    /// The backend stops answering.
    StallBackend,
    /// The backend answers again.
    ResumeBackend,
    /// The loop overruns its deadline for `samples` steps.
    Overrun {
        /// How many steps.
        samples: u32,
    },
}

/// `cmd/fault`: `{"schema":1,"fault":"stall_backend"|"resume_backend"|"overrun","samples":N}`.
pub fn fault(payload: &[u8]) -> Result<FaultCmd, ProtoError> {
    let map = object(Command::Fault, payload, false)?;
    only_fields(Command::Fault, &map, &["fault", "samples"])?;
    match string(Command::Fault, &map, "fault")? {
        Some("stall_backend") => Ok(FaultCmd::StallBackend),
        Some("resume_backend") => Ok(FaultCmd::ResumeBackend),
        Some("overrun") => {
            let samples = map.get("samples").and_then(Value::as_u64).unwrap_or(5).min(1000) as u32;
            Ok(FaultCmd::Overrun { samples })
        }
        _ => Err(ProtoError::new(ErrorCode::FaultUnknown, "fault must be stall_backend, resume_backend or overrun").field("fault")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn code<T: std::fmt::Debug>(r: Result<T, ProtoError>) -> String {
        r.unwrap_err().code.to_string()
    }

    #[test]
    fn gains_are_checked_field_by_field() {
        let g = Gains::default();
        let ok = gains(br#"{"schema":1,"kp":-0.5}"#, &g, 1.5).unwrap();
        assert_eq!(ok.kp(), -0.5);
        assert_eq!(ok.k(), g.k());
        assert_eq!(code(gains(br#"{"schema":1,"kp":-1.5}"#, &g, 1.5)), "gain.kp_out_of_range");
        assert_eq!(code(gains(br#"{"schema":1,"kp":"x"}"#, &g, 1.5)), "gains.wrong_type");
        assert_eq!(code(gains(br#"{"schema":1,"kq":1}"#, &g, 1.5)), "gains.unknown_field");
        assert_eq!(code(gains(br#"{"schema":1}"#, &g, 1.5)), "gains.empty");
        assert_eq!(code(gains(br#"{"kp":-0.5}"#, &g, 1.5)), "schema.missing");
        assert_eq!(code(gains(br#"{"schema":2,"kp":-0.5}"#, &g, 1.5)), "schema.unsupported");
        assert_eq!(code(gains(br#"{"schema":1,"kp":NaN}"#, &g, 1.5)), "gains.syntax");
        assert_eq!(code(gains(br#"[1]"#, &g, 1.5)), "gains.not_object");
        assert_eq!(code(gains(b"\xff", &g, 1.5)), "gains.not_utf8");
        assert_eq!(code(gains(&vec![b' '; MAX_COMMAND_BYTES + 1], &g, 1.5)), "gains.too_large");
        assert_eq!(code(gains(br#"{"schema":1,"lambda":1.0}"#, &g, 1.5)), "gain.breaks_reference_bound");
    }

    #[test]
    fn other_commands() {
        assert_eq!(method(br#"{"schema":1,"method":"c-rcf"}"#).unwrap(), Method::CRcf);
        assert_eq!(code(method(br#"{"schema":1,"method":"pid"}"#)), "method.unknown");
        assert_eq!(code(method(br#"{"schema":1,"method":3}"#)), "method.wrong_type");
        assert_eq!(code(method(br#"{"schema":1}"#)), "method.missing");
        assert_eq!(
            run(br#"{"schema":1,"action":"start","label":"a","seed":3}"#).unwrap(),
            RunCmd::Start { label: Some("a".into()), seed: Some(3), duration_s: None }
        );
        assert_eq!(code(run(br#"{"schema":1,"action":"go"}"#)), "run.unknown_action");
        assert_eq!(code(run(br#"{"schema":1,"action":"start","seed":-1}"#)), "run.wrong_type");
        assert_eq!(code(run(br#"{"schema":1,"action":"start","duration_s":0}"#)), "run.duration_out_of_range");
        let long = format!(r#"{{"schema":1,"action":"start","label":"{}"}}"#, "x".repeat(65));
        assert_eq!(code(run(long.as_bytes())), "run.bad_label");
        for bad in ["<img src=x onerror=alert(1)>", "a\"b", "tab\there", "", " lead", "rtl\u{202e}override", "back`tick", "a&b"] {
            let p = serde_json::json!({"schema": 1, "action": "start", "label": bad}).to_string();
            assert_eq!(code(run(p.as_bytes())), "run.bad_label", "{bad:?}");
        }
        for good in ["trial-1", "Kp -0.5 (run #3)", "essai été", "staircase/proposed@10Hz"] {
            let p = serde_json::json!({"schema": 1, "action": "start", "label": good}).to_string();
            assert!(run(p.as_bytes()).is_ok(), "{good:?}");
        }
        assert!(estop(b"").is_ok());
        assert!(estop(br#"{"schema":1}"#).is_ok());
        assert_eq!(code(estop(br#"{"schema":1,"x":1}"#)), "estop.unknown_field");
        assert_eq!(lease(br#"{"schema":1,"action":"take"}"#).unwrap(), LeaseCmd::Take);
    }

    #[test]
    fn repeated_keys_are_refused_as_ambiguous() {
        let g = Gains::default();
        let e = gains(br#"{"schema":1,"kp":-0.5,"kp":0.9}"#, &g, 1.5).unwrap_err();
        assert_eq!((e.code.to_string().as_str(), e.field.as_deref()), ("gains.duplicate_field", Some("kp")));
        assert_eq!(code(run(br#"{"schema":1,"action":"start","action":"stop"}"#)), "run.duplicate_field");
        assert_eq!(code(method(br#"{"schema":1,"schema":1,"method":"rcf"}"#)), "method.duplicate_field");
        assert_eq!(code(reference(br#"{"schema":1,"points":[{"t_s":0,"angle_rad":0.1,"angle_rad":3}]}"#, 3.0)), "trajectory.duplicate_field");
    }

    #[test]
    fn client_names() {
        assert_eq!(client_name("ada@lab-pc").unwrap(), "ada@lab-pc");
        for bad in ["", "a b", "<svg onload=x>", "ünï", &"x".repeat(65)] {
            assert_eq!(client_name(bad).unwrap_err().code, ErrorCode::ClientBadName, "{bad:?}");
        }
    }

    #[test]
    fn references_in_both_forms() {
        let t = reference(b"t_s,angle_rad\n0,0.5\n1,0.6\n", 3.0).unwrap();
        assert_eq!(t.len(), 2);
        let e = reference(b"t_s,angle_rad\n0,0.5\n0,0.6\n", 3.0).unwrap_err();
        assert_eq!((e.code.to_string().as_str(), e.field.as_deref()), ("trajectory.time_not_increasing", Some("line 3, column 1")));
        assert_eq!(code(reference(br#"{"schema":1,"points":[{"t_s":0,"angle_rad":3.9}]}"#, 3.0)), "trajectory.angle_out_of_range");
        assert_eq!(code(reference(b"\xfe\xff", 3.0)), "trajectory.not_utf8");
        let e = reference(b"t_s,angle_rad\n0,0\n1e300,0.5\n", 3.0).unwrap_err();
        assert_eq!((e.code.to_string().as_str(), e.field.as_deref()), ("trajectory.time_out_of_range", Some("line 3, column 1")));
    }
}
