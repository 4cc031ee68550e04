//! `fingerlab`: the command-line tool. Offline, it runs the paper's
//! experiments on the digital twin (`sim`, `compare`, `sweep`, `identify`)
//! and regenerates `docs/RESULTS.md` from them (`report`); it converts a
//! recorded run between its CSV and MCAP forms (`export`) and reruns one on
//! the twin (`replay --twin`);
//! remotely, it operates any rig over zenoh (`rigs`, `status`, `watch`,
//! `upload`, `gains`, `method`, `run`, `estop`, `runs`, `fetch`,
//! `experiment`) and plays a recorded run back as a rig (`replay`).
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
pub mod remote;
pub mod report;
pub mod run_csv;
pub mod run_files;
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
        Command::Report(a) => commands::report::run(a),
        Command::Rigs(a) => commands::rigs::rigs(a),
        Command::Status(a) => commands::rigs::status(a),
        Command::Watch(a) => commands::watch::watch(a),
        Command::Upload(a) => commands::upload::upload(a),
        Command::Gains(a) => commands::gains::gains(a),
        Command::Method(a) => commands::method::method(a),
        Command::Run(a) => commands::run::run(a),
        Command::Estop(a) => commands::estop::estop(a),
        Command::Lease(a) => commands::lease::run(a),
        Command::Audit(a) => commands::audit::run(a),
        Command::Book(a) => commands::book::run(a),
        Command::Runs(a) => commands::runs::runs(a),
        Command::Fetch(a) => commands::runs::fetch(a),
        Command::Experiment(a) => commands::experiment::run(a),
        Command::Export(a) => commands::export::run(a),
        Command::Replay(a) => commands::replay::run(a),
        Command::Completions { shell } => {
            let mut cmd = <Cli as clap::CommandFactory>::command();
            clap_complete::generate(*shell, &mut cmd, "fingerlab", &mut std::io::stdout());
            Ok(())
        }
    }
}
