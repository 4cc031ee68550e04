//! `fingerlab identify`: K_s and the hysteresis weights from a sweep run
//! (`docs/MODEL.md` §9).

use fingerlab_control::Finger;
use fingerlab_control::identify::{IdentifyOptions, identify};

use crate::cli::IdentifyArgs;
use crate::failure::{Failure, read_text, write_file};
use crate::run_csv;

/// Runs the command.
pub fn run(args: &IdentifyArgs) -> Result<(), Failure> {
    if !(1..=1000).contains(&args.thresholds) {
        return Err(Failure::refused("identify.thresholds_out_of_range", format!("--thresholds {}: must be in 1..=1000", args.thresholds)));
    }
    let text = read_text(&args.run)?;
    let table = run_csv::parse(&args.run, &text)?;
    let commands: Vec<f64> = table.column(&args.run, "command_kpa")?.into_iter().map(|u| u * 1e3).collect();
    let angles = table.column(&args.run, "angle_rad")?;
    let options = IdentifyOptions { n_thresholds: args.thresholds, max_lag_samples: args.max_lag, ..IdentifyOptions::default() };
    let model = identify(&Finger::default(), &commands, &angles, &options).map_err(|e| Failure::bad_file(&args.run, e.code(), e))?;
    write_file(&args.out, model.to_json())?;
    if args.json {
        println!(
            "{}",
            serde_json::json!({"k_s": model.k_s, "fit_rmse_kpa": model.fit_rmse_kpa, "lag_samples": model.lag_samples,
                "samples": model.samples, "model": args.out})
        );
    } else {
        println!("K_s = {:.5}", model.k_s);
        println!("fit error (RMS, effective pressure) = {:.4} kPa over {} samples, delay {} samples", model.fit_rmse_kpa, model.samples, model.lag_samples);
        println!("model written to {}", args.out.display());
    }
    Ok(())
}
