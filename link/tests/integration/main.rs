//! The link crate's integration tests, one binary (issue 24): the codec
//! and the board's sketch compiled for the host.

mod codec;
mod sketch;
