//! What the reads return besides `status`: who the caller is ([`SessionInfo`]),
//! what the dashboard checks against ([`Limits`]), and a run's scores
//! ([`RunScores`]). One builder each, for every interface that serves them —
//! the HTTP routes, the zenoh `session` and `limits` queries
//! (docs/ZENOH.md), and the gateway, which computes scores from what zenoh
//! gives it.

use fingerlab_control::{Method, Trajectory};
use fingerlab_proto::validate::MAX_LABEL_CHARS;
use fingerlab_proto::{ErrorCode, ProtoError, Role, RunManifest};
use serde::{Deserialize, Serialize};

use super::Handler;
use crate::auth::Caller;

/// Who the caller is for this rig.
#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct SessionInfo {
    /// The caller's name (the lease holder's name when it writes): the token's
    /// configured name, or the `X-Fingerlab-Client` header, or `http-client`.
    pub client: String,
    /// The caller as the lease holder is shown: `ada via http from 10.0.0.7`.
    pub description: String,
    /// `viewer`, `operator`, `admin`, or null for a missing or wrong token.
    pub role: Option<String>,
    /// Whether writes may be sent (operator or admin).
    pub can_write: bool,
    /// Whether the server has tokens at all (without, it binds loopback only and local writes are accepted).
    pub tokens_required: bool,
    /// Why there is no role: `auth.missing_token`, `auth.bad_token`, `client.bad_name`.
    pub refusal: Option<String>,
}

/// A bound of one gain: `min < value < max` (exclusive) or `min <= value` (inclusive).
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Bound {
    /// The gain's field name.
    pub field: &'static str,
    /// Lower bound.
    pub min: Option<f64>,
    /// Whether `min` itself is allowed.
    pub min_inclusive: bool,
    /// Upper bound.
    pub max: Option<f64>,
    /// The rule as written in docs/MODEL.md §4.
    pub rule: &'static str,
}

/// What the dashboard checks before it sends anything.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Limits {
    /// The bounds of docs/MODEL.md §4 as control writes them.
    pub gains: Vec<Bound>,
    /// The convergence bound of eq. 16 for the current gains (rad): a reference must stay below it.
    pub reference_limit_rad: f64,
    /// Method ids (docs/MODEL.md §6).
    pub methods: Vec<&'static str>,
    /// Reference presets.
    pub presets: Vec<&'static str>,
    /// Command limit (kPa).
    pub u_max_kpa: f64,
    /// Loop rate (Hz).
    pub rate_hz: f64,
    /// Longest run label.
    pub max_label_chars: usize,
    /// Largest reference upload (bytes).
    pub max_reference_bytes: usize,
    /// A lease, or a place in line, is free again after this long without news from its holder (s): the dashboard renews within it.
    pub lease_timeout_s: f64,
    /// The length of a turn (s); 0: the rig has no turns (`[lease] turn_s`).
    pub turn_s: f64,
    /// The warnings before a turn ends (s left, `[lease] warn_s`): the dashboard shows a countdown past the first.
    pub turn_warn_s: [f64; 2],
}

/// The scores of docs/MODEL.md §8 of a recorded run, against the measured angle and (twin) the true angle.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct RunScores {
    /// The run.
    pub run_id: String,
    /// Method of the run.
    pub method: String,
    /// Label of the run.
    pub label: Option<String>,
    /// Against the measured angle.
    #[schema(value_type = Object)]
    pub measured: fingerlab_control::score::Scores,
    /// Against the twin's true angle, where the run has it.
    #[schema(value_type = Option<Object>)]
    pub truth: Option<fingerlab_control::score::Scores>,
}

impl RunScores {
    /// The scores of run `m` from its samples (the run CSV).
    pub fn of(m: RunManifest, csv: &str) -> Result<Self, ProtoError> {
        let table = match fingerlab_proto::run_csv::Table::parse(csv) {
            Ok(t) => Some(t),
            // a run that tripped before its first sample has a header only
            Err(e) if e.code == "run.empty" => None,
            Err(e) => return Err(ProtoError::new(ErrorCode::RunsCorrupt, format!("run '{}': samples.csv: {}", m.run_id, e.message))),
        };
        let col = |name: &str| table.as_ref().and_then(|t| t.column(name).ok()).unwrap_or_default();
        let (t, r, y, truth) = (col("t_s"), col("reference_rad"), col("angle_rad"), col("true_angle_rad"));
        let has_truth = truth.iter().any(|v| *v != 0.0);
        Ok(Self {
            method: m.method.id().into(),
            run_id: m.run_id,
            label: m.label,
            measured: fingerlab_control::score::score(&t, &r, &y),
            truth: has_truth.then(|| fingerlab_control::score::score(&t, &r, &truth)),
        })
    }
}

impl Handler {
    /// What `caller` is for this rig (never its token).
    pub fn session_info(&self, caller: Caller) -> SessionInfo {
        SessionInfo {
            description: caller.describe(),
            role: caller.role.map(|r| Role::as_str(r).to_string()),
            can_write: caller.role >= Some(Role::Operator),
            tokens_required: self.tokens_required(),
            refusal: caller.refusal.map(|r| r.code().to_string()),
            client: caller.name,
        }
    }

    /// The gain bounds, methods, presets and limits, with eq. 16's bound for the current gains.
    pub fn limits(&self) -> Limits {
        let limit = self.lock().gains.reference_limit();
        Limits {
            gains: fingerlab_control::gains::BOUNDS
                .iter()
                .map(|b| Bound { field: b.field, min: b.min, min_inclusive: b.min_inclusive, max: b.max, rule: b.rule })
                .collect(),
            reference_limit_rad: limit,
            methods: Method::ALL.iter().map(|m| m.id()).collect(),
            presets: Trajectory::PRESETS.to_vec(),
            u_max_kpa: self.config.safety.u_max_kpa,
            rate_hz: self.config.rate_hz,
            max_label_chars: MAX_LABEL_CHARS,
            max_reference_bytes: self.config.http.body_limit_bytes,
            lease_timeout_s: self.config.lease.timeout_s,
            turn_s: self.config.lease.turn_s,
            turn_warn_s: self.config.lease.warn_s,
        }
    }
}
