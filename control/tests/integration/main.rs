//! The control crate's integration tests, one binary (issue 24).

mod behaviour;
mod no_alloc;
