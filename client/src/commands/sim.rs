//! `fingerlab sim`: one method on the twin, every sample as CSV.
//!
//! [`settings`] turns the flags into a run's settings and [`samples`] runs
//! them; `replay --twin` builds its settings from a recorded run's manifest
//! and goes through the same [`samples`] and the same CSV writer.

use std::io::Write;

use fingerlab_control::sim::{Sample, score_measured, score_truth, simulate};
use fingerlab_control::{ControllerConfig, Method, Trajectory, TwinParams};

use crate::cli::SimArgs;
use crate::failure::{Failure, write_file};
use crate::report::{MethodSummary, SeedScores, markdown_table};
use crate::{run_csv, setup};

/// Everything one twin run is made of.
#[derive(Debug, Clone)]
pub struct Settings {
    /// The method.
    pub method: Method,
    /// The controller (method, gains, dt, model).
    pub control: ControllerConfig,
    /// The plant.
    pub twin: TwinParams,
    /// The reference.
    pub trajectory: Trajectory,
    /// Run length (s).
    pub duration_s: f64,
    /// Seed of the twin's random parts.
    pub seed: u64,
}

/// The settings the flags give, each checked.
pub fn settings(args: &SimArgs) -> Result<Settings, Failure> {
    let method = setup::method(&args.method)?;
    let control = setup::controller(&args.control, method)?;
    let twin = setup::twin(&args.twin, control.dt_s)?;
    let (trajectory, duration_s) = setup::reference(&args.reference, &control.gains)?;
    Ok(Settings { method, control, twin, trajectory, duration_s, seed: args.seed })
}

/// Every sample of the run `s` describes.
pub fn samples(s: &Settings) -> Result<Vec<Sample>, Failure> {
    simulate(&s.control, &s.twin, &s.trajectory, s.duration_s, s.seed).map_err(super::refused)
}

/// Runs the command.
pub fn run(args: &SimArgs) -> Result<(), Failure> {
    let settings = settings(args)?;
    let samples = samples(&settings)?;
    let csv = run_csv::to_csv(&samples);
    let Some(path) = &args.out else {
        let mut stdout = std::io::stdout().lock();
        return stdout.write_all(csv.as_bytes()).map_err(|e| Failure::io("standard output".as_ref(), "write", e));
    };
    write_file(path, csv)?;
    let run = SeedScores { seed: args.seed, scores: score_measured(&samples), truth_scores: score_truth(&samples) };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&run).expect("scores serialise"));
    } else {
        println!("{}", markdown_table(&[MethodSummary::new(settings.method, vec![run])]));
        println!("{} samples written to {}", samples.len(), path.display());
    }
    Ok(())
}
