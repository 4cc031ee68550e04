//! The server's integration tests, one binary (issue 24): the loop on the
//! twin with its channels kept by the test, and the crate's module layers.

mod common;
mod loop_commands;
mod loop_no_alloc;
mod module_layers;
