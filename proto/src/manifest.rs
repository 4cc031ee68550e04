//! The manifest of a recorded run (`<data_dir>/runs/<id>/manifest.json`,
//! `runs/<id>` over zenoh, `/api/v1/runs/<id>` over HTTP): what was run, with
//! what, by whom, and how it ended. The server writes it; the CLI, the
//! dashboard and any script read it with this type.

use serde::{Deserialize, Serialize};

/// Everything a run's manifest holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RunManifest {
    /// Always 1.
    pub schema: u32,
    /// Run id (folder name).
    pub run_id: String,
    /// Run number since the server started.
    pub run_number: u64,
    /// Rig id.
    pub rig: String,
    /// Operator's label.
    pub label: Option<String>,
    /// Who started it.
    pub started_by: String,
    /// Method at start.
    #[cfg_attr(feature = "openapi", schema(value_type = String))]
    pub method: fingerlab_control::Method,
    /// Gains at start.
    pub gains: crate::GainsMsg,
    /// The reference.
    pub reference: crate::ReferenceInfo,
    /// Sample period (s).
    pub dt_s: f64,
    /// Twin seed.
    pub seed: u64,
    /// Backend name.
    pub backend: String,
    /// Twin parameters, when the backend is the twin.
    #[cfg_attr(feature = "openapi", schema(value_type = Option<Object>))]
    pub twin: Option<fingerlab_control::TwinParams>,
    /// Server version.
    pub version: String,
    /// Wall-clock start (RFC 3339).
    pub started_at: String,
    /// Wall-clock stop.
    pub stopped_at: Option<String>,
    /// `running`, `completed`, `stopped`, `tripped`, `shutdown` or `interrupted`.
    pub status: String,
    /// Stable code of why it stopped.
    pub stop_code: Option<String>,
    /// Samples written.
    pub samples: u64,
    /// Samples planned.
    pub planned_samples: u64,
    /// Samples the loop produced but the recorder queue could not take.
    pub dropped_samples: u64,
    /// Column names of samples.csv.
    pub columns: Vec<String>,
}
