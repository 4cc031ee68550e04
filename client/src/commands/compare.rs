//! `fingerlab compare`: every method on the same seeds, the section 8 scores,
//! and the analogues of the paper's figures.

use std::io::IsTerminal;
use std::path::Path;

use fingerlab_control::Method;
use fingerlab_control::sim::{MethodRun, compare};
use indicatif::{ProgressBar, ProgressStyle};

use crate::cli::CompareArgs;
use crate::failure::{Failure, write_file};
use crate::plots::{Chart, PALETTE, Series};
use crate::report::{MethodSummary, SeedScores, markdown_table};
use crate::{run_csv, setup};

/// Runs the command.
pub fn run(args: &CompareArgs) -> Result<(), Failure> {
    let methods = setup::methods(&args.methods)?;
    if !(1..=1000).contains(&args.seeds) {
        return Err(Failure::refused("compare.seeds_out_of_range", format!("--seeds {}: must be in 1..=1000", args.seeds)));
    }
    let base = setup::controller(&args.control, Method::Proposed)?;
    let twin = setup::twin(&args.twin, base.dt_s)?;
    let (trajectory, duration) = setup::reference(&args.reference, &base.gains)?;
    let seeds: Vec<u64> = (0..args.seeds).collect();

    let bar = progress((methods.len() * seeds.len()) as u64);
    let runs = compare(&base, &twin, &trajectory, duration, &methods, &seeds, || bar.inc(1)).map_err(super::refused)?;
    bar.finish_and_clear();

    for r in &runs {
        write_file(&args.out.join("runs").join(format!("{}_seed{}.csv", r.method, r.seed)), run_csv::to_csv(&r.samples))?;
    }
    let summaries: Vec<MethodSummary> = methods
        .iter()
        .map(|&m| {
            let per_seed = runs
                .iter()
                .filter(|r| r.method == m)
                .map(|r| SeedScores { seed: r.seed, scores: r.scores.clone(), truth_scores: r.truth_scores.clone() })
                .collect();
            MethodSummary::new(m, per_seed)
        })
        .collect();
    let table = markdown_table(&summaries);
    let scenario = serde_json::json!({
        "reference": args.reference.reference,
        "duration_s": duration,
        "dt_s": base.dt_s,
        "seeds": seeds,
        "gains": base.gains,
        "twin": twin,
        "version": env!("CARGO_PKG_VERSION"),
    });
    let json = serde_json::json!({"schema": 1, "scenario": scenario, "methods": summaries});
    write_file(&args.out.join("summary.json"), serde_json::to_string_pretty(&json).expect("summary serialises"))?;
    let md = format!(
        "# Method comparison\n\nReference `{}`, {} s at dt = {} s, seeds {:?}, twin K_s {}, disturbance `{}`.\n\
         Mean ± standard deviation over seeds; scores of control.md section 8 against the measured angle \
         (last column: against the twin's true angle).\n\n{table}",
        args.reference.reference, duration, base.dt_s, seeds, twin.k_s, args.twin.disturbance
    );
    write_file(&args.out.join("summary.md"), md)?;
    let figures = args.out.join("figures");
    write_figures(&figures, &runs)?;

    if args.json {
        println!("{}", serde_json::to_string_pretty(&json).expect("summary serialises"));
    } else {
        println!("{table}");
        println!("runs, summary.md and summary.json in {}; figures (PNG and SVG) in {}", args.out.display(), figures.display());
    }
    Ok(())
}

fn progress(total: u64) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(total);
    if let Ok(style) = ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} runs ({eta})") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message("comparing");
    bar
}

/// The paper's figure number for a method's tracking plot (Figs. 12-17).
fn figure_number(m: Method) -> Option<u32> {
    match m {
        Method::Rcf => Some(12),
        Method::Proposed => Some(13),
        Method::CRcf => Some(15),
        Method::CPdRcf => Some(16),
        Method::HsCPdRcf => Some(17),
        Method::ProposedInverse => None,
    }
}

fn col(run: &MethodRun, f: impl Fn(&fingerlab_control::sim::Sample) -> f64) -> Vec<f64> {
    run.samples.iter().map(f).collect()
}

fn write_figures(dir: &Path, runs: &[MethodRun]) -> Result<(), Failure> {
    let first_seed = runs.first().map(|r| r.seed).unwrap_or(0);
    let first = |m: Method| runs.iter().find(|r| r.method == m && r.seed == first_seed);
    let t = |r: &MethodRun| col(r, |s| s.t_s);
    let seed_note = format!("seed {first_seed}");
    if let Some(r) = first(Method::Proposed) {
        Chart {
            title: format!("Fig. 9 analogue: proposed method, reference and angle ({seed_note})"),
            x_label: "time t (s)".into(),
            y_label: "bending angle (rad)".into(),
            series: vec![
                Series::new("reference r", PALETTE[7], t(r), col(r, |s| s.reference_rad)),
                Series::new("measured angle y", PALETTE[0], t(r), col(r, |s| s.angle_rad)),
                Series::new("true angle (twin)", PALETTE[2], t(r), col(r, |s| s.true_angle_rad)),
            ],
        }
        .write(&dir.join("fig09_proposed_angle"))?;
        Chart {
            title: format!("Fig. 10 analogue: proposed method, command and pressure ({seed_note})"),
            x_label: "time t (s)".into(),
            y_label: "pressure (kPa)".into(),
            series: vec![
                Series::new("command u", PALETTE[1], t(r), col(r, |s| s.command_pa / 1e3)),
                Series::new("pressure in finger p (twin)", PALETTE[0], t(r), col(r, |s| s.pressure_pa / 1e3)),
            ],
        }
        .write(&dir.join("fig10_proposed_command"))?;
    }
    if let Some(r) = first(Method::Rcf) {
        Chart {
            title: format!("Fig. 12 analogue: RCF without F under output disturbance ({seed_note})"),
            x_label: "time t (s)".into(),
            y_label: "angle (rad)".into(),
            series: vec![
                Series::new("reference r", PALETTE[7], t(r), col(r, |s| s.reference_rad)),
                Series::new("measured angle y", PALETTE[3], t(r), col(r, |s| s.angle_rad)),
                Series::new("disturbance Δd", PALETTE[4], t(r), col(r, |s| s.disturbance_rad)),
            ],
        }
        .write(&dir.join("fig12_rcf_disturbance"))?;
    }
    for (i, m) in Method::ALL.into_iter().enumerate() {
        let Some(r) = first(m) else { continue };
        let fig = figure_number(m).map(|n| format!("Fig. {n} analogue: ")).unwrap_or_default();
        Chart {
            title: format!("{fig}{} ({seed_note})", m.paper_name()),
            x_label: "time t (s)".into(),
            y_label: "bending angle (rad)".into(),
            series: vec![
                Series::new("reference r", PALETTE[7], t(r), col(r, |s| s.reference_rad)),
                Series::new(format!("angle y, {m}"), PALETTE[i], t(r), col(r, |s| s.angle_rad)),
            ],
        }
        .write(&dir.join(format!("method_{m}")))?;
    }
    let series: Vec<Series> = Method::ALL
        .into_iter()
        .enumerate()
        .filter_map(|(i, m)| first(m).map(|r| Series::new(m.id(), PALETTE[i], t(r), col(r, |s| s.error_rad))))
        .collect();
    if !series.is_empty() {
        Chart {
            title: format!("Fig. 18 analogue: tracking error of every method ({seed_note})"),
            x_label: "time t (s)".into(),
            y_label: "error r - y (rad)".into(),
            series,
        }
        .write(&dir.join("fig18_errors"))?;
    }
    Ok(())
}
