//! `fingerlab-proto`: the wire contract between a fingerlab server and its
//! clients — message types ([`messages`]), key expressions ([`keys`]),
//! validation of every incoming value ([`validate`]) with stable error codes
//! ([`error`]). Trajectory parsing (CSV and JSON with line and column) is
//! `fingerlab_control::trajectory`, re-exported here so that the CLI, the
//! server and any adapter share one parser.
//!
//! What this crate is not: it knows nothing of zenoh, HTTP or files; it turns
//! bytes into typed values and values into JSON.

#![warn(missing_docs)]

pub mod error;
pub mod keys;
pub mod messages;
pub mod run_csv;
pub mod validate;

pub use error::ProtoError;
pub use fingerlab_control::trajectory;
pub use keys::{Keys, RigId};
pub use messages::*;
