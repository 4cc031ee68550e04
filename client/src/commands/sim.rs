//! `fingerlab sim`: one method on the twin, every sample as CSV.

use std::io::Write;

use fingerlab_control::sim::{score_measured, score_truth, simulate};

use crate::cli::SimArgs;
use crate::failure::{Failure, write_file};
use crate::report::{MethodSummary, SeedScores, markdown_table};
use crate::{run_csv, setup};

/// Runs the command.
pub fn run(args: &SimArgs) -> Result<(), Failure> {
    let method = setup::method(&args.method)?;
    let control = setup::controller(&args.control, method)?;
    let twin = setup::twin(&args.twin, control.dt_s)?;
    let (trajectory, duration) = setup::reference(&args.reference, &control.gains)?;
    let samples = simulate(&control, &twin, &trajectory, duration, args.seed).map_err(super::refused)?;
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
        println!("{}", markdown_table(&[MethodSummary::new(method, vec![run])]));
        println!("{} samples written to {}", samples.len(), path.display());
    }
    Ok(())
}
