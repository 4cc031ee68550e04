//! `fingerlab-proto`: the wire contract between a fingerlab server and its
//! clients — message types ([`messages`]), key expressions ([`keys`]),
//! validation of every incoming value ([`validate`]) with stable error codes
//! ([`error`]), the write commands and roles ([`command`]), the trajectory
//! file forms ([`trajectory`], CSV and JSON with line and column) and the
//! strict JSON reader every payload goes through ([`json`]), the command
//! proof that keeps tokens off the network ([`sign`]), so that the
//! CLI, the server and any adapter share one vocabulary and one parser.
//!
//! What this crate is not: it knows nothing of zenoh, HTTP or files; it turns
//! bytes into typed values and values into JSON.

#![warn(missing_docs)]

pub mod command;
pub mod error;
pub mod json;
pub mod keys;
pub mod manifest;
pub mod messages;
pub mod retry;
pub mod run_csv;
pub mod run_mcap;
pub mod sign;
pub mod trajectory;
pub mod validate;

pub use command::{Command, Interface, Role};
pub use error::{ErrorCode, PayloadFault, ProtoError};
pub use keys::{Keys, RigId};
pub use manifest::RunManifest;
pub use messages::*;
