//! One module per command; each is a plain function from parsed arguments to
//! files and printed output, so tests can call it directly.

pub mod compare;
pub mod experiment;
pub mod identify;
pub mod lease;
pub mod remote;
pub mod report;
pub mod sim;
pub mod sweep;

use crate::failure::Failure;
use fingerlab_control::sim::SimError;

/// A run that cannot be set up is a refused value.
pub(crate) fn refused(e: SimError) -> Failure {
    Failure::refused(e.code(), e.to_string())
}
