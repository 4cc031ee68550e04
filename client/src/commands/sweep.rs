//! `fingerlab sweep`: slow triangular pressure sweeps on the twin, open loop
//! (the experiment of the paper's Fig. 8, input to `identify`).

use fingerlab_control::identify::sweep_commands;
use fingerlab_control::sim::open_loop;

use crate::cli::SweepArgs;
use crate::failure::{Failure, write_file};
use crate::{run_csv, setup};

/// Runs the command.
pub fn run(args: &SweepArgs) -> Result<(), Failure> {
    if let Some(a) = args.amplitudes_kpa.iter().find(|a| !(a.is_finite() && **a > 0.0 && **a <= 60.0)) {
        return Err(Failure::refused("sweep.amplitude_out_of_range", format!("--amplitudes-kpa {a}: each amplitude must be in (0, 60] kPa")));
    }
    if !(args.ramp_s.is_finite() && args.ramp_s >= args.dt && args.ramp_s <= 3600.0) {
        return Err(Failure::refused("sweep.ramp_out_of_range", format!("--ramp-s {}: must be between dt and 3600 s", args.ramp_s)));
    }
    if !(args.dt.is_finite() && args.dt > 0.0 && args.dt <= 10.0) {
        return Err(Failure::refused("config.dt_out_of_range", format!("--dt {} s: the sample period must be in (0, 10] s", args.dt)));
    }
    let twin = setup::twin(&args.twin, args.dt)?;
    let amplitudes: Vec<f64> = args.amplitudes_kpa.iter().map(|a| a * 1e3).collect();
    let commands = sweep_commands(&amplitudes, args.ramp_s, args.dt);
    let samples = open_loop(&twin, &commands, args.dt, args.seed).map_err(super::refused)?;
    write_file(&args.out, run_csv::to_csv(&samples))?;
    println!(
        "{} samples of sweeps ({} kPa) written to {}",
        samples.len(),
        args.amplitudes_kpa.iter().map(|a| a.to_string()).collect::<Vec<_>>().join(", "),
        args.out.display()
    );
    Ok(())
}
