//! The one error shape of every interface: a stable code, a sentence, and the
//! field it is about (`{code, message, field}` over zenoh and HTTP alike).

use serde::{Deserialize, Serialize};

/// A refused input.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, thiserror::Error)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[error("{code}: {message}")]
pub struct ProtoError {
    /// Stable machine-readable code, e.g. `gain.kp_out_of_range`.
    pub code: String,
    /// What was wrong, where, and what is allowed.
    pub message: String,
    /// The field the error is about, when there is one.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub field: Option<String>,
}

impl ProtoError {
    /// An error with a code and a sentence.
    pub fn new(code: impl Into<String>, message: impl Into<String>) -> Self {
        Self { code: code.into(), message: message.into(), field: None }
    }

    /// Names the field.
    pub fn field(mut self, field: impl Into<String>) -> Self {
        self.field = Some(field.into());
        self
    }
}
