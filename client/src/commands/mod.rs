//! One module per command; each is a plain function from parsed arguments to
//! files and printed output, so tests can call it directly.

pub mod audit;
pub mod book;
pub mod compare;
pub mod estop;
pub mod experiment;
pub mod export;
pub mod gains;
pub mod identify;
pub mod lease;
pub mod method;
pub mod replay;
pub mod report;
pub mod rigs;
pub mod run;
pub mod runs;
pub mod sim;
pub mod sweep;
pub mod upload;
pub mod watch;

use crate::failure::Failure;
use fingerlab_control::sim::SimError;
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::Value;
use std::io::IsTerminal;
use std::time::Duration;

/// A run that cannot be set up is a refused value.
pub(crate) fn refused(e: SimError) -> Failure {
    Failure::refused(e.code(), e.to_string())
}

pub(crate) fn print_json(v: &Value) {
    println!("{}", serde_json::to_string_pretty(v).unwrap_or_default());
}

pub(crate) fn spinner(message: String) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new_spinner();
    if let Ok(style) = ProgressStyle::with_template("{spinner} {msg} {elapsed}") {
        bar.set_style(style);
    }
    bar.set_message(message);
    bar.enable_steady_tick(Duration::from_millis(100));
    bar
}
