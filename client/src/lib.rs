//! `fingerlab`: the command-line tool. This half is offline: run the
//! paper's experiments on the digital twin (`sim`, `compare`, `sweep`,
//! `identify`). Remote operation of a rig comes with the server.
//!
//! The binary is a thin shell: [`cli`] declares the flags, [`setup`] turns
//! them into validated configurations of `fingerlab-control`, and each
//! module of [`commands`] is one command. Every failure carries a stable code
//! and maps to a documented exit code ([`failure`]).

#![warn(missing_docs)]

pub mod cli;
pub mod commands;
pub mod failure;
pub mod plots;
pub mod report;
pub mod run_csv;
pub mod setup;

use cli::{Cli, Command};
use failure::Failure;

/// Runs a parsed command line.
pub fn run(cli: &Cli) -> Result<(), Failure> {
    match &cli.command {
        Command::Sim(a) => commands::sim::run(a),
        Command::Compare(a) => commands::compare::run(a),
        Command::Sweep(a) => commands::sweep::run(a),
        Command::Identify(a) => commands::identify::run(a),
    }
}
