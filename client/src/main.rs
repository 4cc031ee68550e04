//! The `fingerlab` binary: parse, run, print the error and exit with its code.

use clap::Parser;

fn main() {
    let cli = fingerlab::cli::Cli::parse();
    if let Err(failure) = fingerlab::run(&cli) {
        eprintln!("{failure}");
        std::process::exit(failure.exit_code());
    }
}
