//! `fingerlab replay RUN --twin`: the recorded run again on the digital twin,
//! with the run's own reference, method, gains, dt, seed and twin parameters,
//! through exactly what `fingerlab sim` runs (`sim::samples`, the same CSV
//! writer), then scored and drawn beside the recording as `compare` does.
//!
//! The manifest holds only a summary of the reference, so the reference is
//! rebuilt from the recording's `reference_rad` column: one point per sample,
//! held until the next (step interpolation). The twin's sample k is taken at
//! `t_k = k dt`, the recorded sample's own time, where a step trajectory
//! returns that point's value as it is, with no arithmetic; the rerun's
//! reference column is then checked against the recorded one, bit for bit,
//! and a recording it cannot reproduce exactly is refused with the sample
//! where it differs.

use std::path::{Path, PathBuf};

use fingerlab_control::sim::{Sample, sample_count};
use fingerlab_control::{Interpolation, Trajectory, Twin};
use fingerlab_proto::RunManifest;

use crate::cli::{ControlArgs, ReplayArgs};
use crate::commands::compare::{self, Entry};
use crate::commands::sim::{self, Settings};
use crate::failure::{Exit, Failure, write_file};
use crate::plots::{Chart, Figure, PALETTE, Series};
use crate::run_files::{self, RunFiles};
use crate::{run_csv, setup};

/// The twin's CSV in the output folder.
pub const TWIN_CSV: &str = "twin.csv";

/// The settings of `fingerlab sim` that rerun the recorded run `run`.
pub fn settings(run: &RunFiles, m: &RunManifest) -> Result<Settings, Failure> {
    let n = run.rows.len();
    if n == 0 {
        return Err(Failure::bad_file(&run.path, "replay.no_samples", "the recording has no samples"));
    }
    if let Some(k) = run.rows.iter().enumerate().position(|(k, r)| r.seq != k as u64) {
        return Err(Failure::bad_file(
            &run.path,
            "replay.gaps",
            format!(
                "sample {k} is step {} (dropped samples: {}): the reference between the steps present is unknown, and a twin rerun needs every step",
                run.rows[k].seq, m.dropped_samples
            ),
        ));
    }
    let g = m.gains;
    let flags = ControlArgs { dt: m.dt_s, k: Some(g.k), lambda: Some(g.lambda), kp: Some(g.kp), kd: Some(g.kd), ks: Some(g.k_s), model: None };
    let control = setup::controller(&flags, m.method).map_err(|e| Failure { message: format!("the manifest's dt and gains: {}", e.message), ..e })?;
    let twin = m.twin.clone().unwrap_or_default();
    Twin::new(&twin, control.dt_s, 0).map_err(|e| Failure::bad_file(&run.path, e.code(), format!("the manifest's twin parameters: {e}")))?;
    let points: Vec<(f64, f64)> = run.rows.iter().map(|r| (r.t_s, r.reference_rad)).collect();
    let trajectory = Trajectory::new(&points, Interpolation::Step, control.gains.reference_limit())
        .map_err(|e| Failure::bad_file(&run.path, e.code(), format!("the recorded reference_rad column as a reference: {e}")))?;
    let duration_s = n as f64 * control.dt_s;
    if !(duration_s <= setup::MAX_DURATION_S && sample_count(duration_s, control.dt_s) == n) {
        return Err(Failure::bad_file(&run.path, "replay.duration", format!("{n} samples of {} s: not a run length the twin can take", control.dt_s)));
    }
    Ok(Settings { method: m.method, control, twin, trajectory, duration_s, seed: m.seed })
}

/// Checks that the rerun's times and reference are the recorded ones, bit for bit.
pub fn check_exact(run: &RunFiles, twin: &[Sample]) -> Result<(), Failure> {
    if twin.len() != run.rows.len() {
        return Err(Failure::new(Exit::Internal, "replay.sample_count", format!("the twin ran {} samples, the recording has {}", twin.len(), run.rows.len())));
    }
    for (k, (r, s)) in run.rows.iter().zip(twin).enumerate() {
        if s.t_s.to_bits() != r.t_s.to_bits() {
            return Err(Failure::bad_file(
                &run.path,
                "replay.time_not_exact",
                format!(
                    "sample {k} is at {} s, the twin's at {} s: the recording's times are not k dt, so the twin cannot rerun it step for step",
                    r.t_s, s.t_s
                ),
            ));
        }
        if s.reference_rad.to_bits() != r.reference_rad.to_bits() {
            return Err(Failure::bad_file(
                &run.path,
                "replay.reference_not_exact",
                format!(
                    "sample {k} ({} s): the rerun's reference is {} rad, the recorded {} rad; the reference cannot be rebuilt exactly",
                    r.t_s, s.reference_rad, r.reference_rad
                ),
            ));
        }
    }
    Ok(())
}

/// Where `--out` goes by default: `<run folder>/twin`, or `<file stem>-twin` beside a `.mcap` file.
fn default_out(path: &Path) -> PathBuf {
    if path.is_dir() {
        return path.join("twin");
    }
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into());
    path.with_file_name(format!("{stem}-twin"))
}

/// Runs the command.
pub fn rerun(args: &ReplayArgs) -> Result<(), Failure> {
    let run = run_files::read(&args.run)?;
    let m = run.manifest_for("a twin rerun")?.clone();
    let settings = settings(&run, &m)?;
    let samples = sim::samples(&settings)?;
    check_exact(&run, &samples)?;
    let out = args.out.clone().unwrap_or_else(|| default_out(&args.run));
    let csv = out.join(TWIN_CSV);
    write_file(&csv, run_csv::to_csv(&samples))?;

    let mut recorded = compare::recorded(&args.run)?;
    recorded.name = "recorded".into();
    let twin = Entry {
        name: "twin".into(),
        description: format!("the twin rerunning run {} ({}, seed {})", m.run_id, m.method, m.seed),
        method: Some(m.method),
        seed: m.seed,
        samples,
    };
    let t = |e: &Entry| e.samples.iter().map(|s| s.t_s).collect::<Vec<_>>();
    let y = |e: &Entry| e.samples.iter().map(|s| s.angle_rad).collect::<Vec<_>>();
    let apart = recorded.samples.iter().zip(&twin.samples).map(|(a, b)| (a.angle_rad - b.angle_rad).abs()).fold(0.0, f64::max);
    let same = recorded.samples.iter().zip(&twin.samples).all(|(a, b)| a.angle_rad.to_bits() == b.angle_rad.to_bits());
    Chart {
        title: format!(
            "run {} on rig {} and the twin rerunning it ({})",
            m.run_id,
            m.rig,
            if same { "identical angles: the lines coincide".to_string() } else { format!("angles up to {apart:.3} rad apart") }
        ),
        x_label: "time t (s)".into(),
        y_label: "bending angle (rad)".into(),
        series: vec![
            Series::new("reference r", PALETTE[7], t(&recorded), recorded.samples.iter().map(|s| s.reference_rad)),
            Series::new(format!("recorded angle y ({} backend)", m.backend), PALETTE[0], t(&recorded), y(&recorded)),
            Series::new("twin angle y", PALETTE[1], t(&twin), y(&twin)),
        ],
    }
    .write(&out.join("figures").join("recorded_vs_twin"))?;
    let defaulted = m.twin.is_none();
    let doc = serde_json::json!({
        "replay_of": m.run_id, "rig": m.rig, "backend": m.backend, "method": m.method, "gains": m.gains, "dt_s": m.dt_s,
        "seed": m.seed, "samples": run.rows.len(), "twin": settings.twin, "twin_from_manifest": !defaulted,
        "twin_csv": csv, "version": env!("CARGO_PKG_VERSION"),
    });
    let intro = format!(
        "Run `{}` of rig `{}` ({} backend, method `{}`, seed {}, {} samples at dt = {} s) beside the twin rerunning it: the recorded reference, \
         the manifest's method, gains and seed, {}.",
        m.run_id,
        m.rig,
        m.backend,
        m.method,
        m.seed,
        run.rows.len(),
        m.dt_s,
        if defaulted { "and the default twin (the manifest has no twin parameters)" } else { "and the manifest's twin parameters" }
    );
    compare::write_comparison(&out, &[recorded, twin], doc, &intro, args.json)?;
    if !args.json {
        println!(
            "the twin's samples (as `fingerlab sim` writes them): {}; recorded and twin drawn together in {}",
            csv.display(),
            out.join("figures/recorded_vs_twin.png").display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_files::tests::run_folder;

    #[test]
    fn a_step_reference_through_every_sample_gives_every_node_back_bit_for_bit() {
        // awkward values: not representable in decimal, tiny, the limit itself, zero
        let dt = 1.0 / 30.0;
        let values: Vec<f64> = (0..3000).map(|k| ((k as f64 * 0.7).sin().abs() * std::f64::consts::PI / 3.0) + if k % 7 == 0 { 1e-300 } else { 0.0 }).collect();
        let points: Vec<(f64, f64)> = values.iter().enumerate().map(|(k, &v)| (k as f64 * dt, if k % 11 == 0 { 0.0 } else { v })).collect();
        let tr = Trajectory::new(&points, Interpolation::Step, std::f64::consts::PI).unwrap();
        for &(t, v) in &points {
            assert_eq!(tr.sample(t).to_bits(), v.to_bits(), "at {t} s");
        }
    }

    #[test]
    fn the_rerun_of_a_simulated_recording_is_that_recording() {
        let tmp = tempfile::tempdir().unwrap();
        let (m, csv) = run_folder(tmp.path(), 3.0);
        let run = run_files::read(tmp.path()).unwrap();
        let s = settings(&run, &m).unwrap();
        let samples = sim::samples(&s).unwrap();
        check_exact(&run, &samples).unwrap();
        // the recording came from the staircase preset on this seed: the rerun is it, byte for byte
        assert_eq!(run_csv::to_csv(&samples), csv);
        // a recording it cannot reproduce is refused where it differs
        let mut shifted = run.clone();
        shifted.rows[5].t_s += 1e-12;
        let s = settings(&shifted, &m).unwrap();
        assert_eq!(check_exact(&shifted, &sim::samples(&s).unwrap()).unwrap_err().code, "replay.time_not_exact");
        let mut gap = run.clone();
        gap.rows.remove(10);
        assert_eq!(settings(&gap, &m).unwrap_err().code, "replay.gaps");
    }
}
