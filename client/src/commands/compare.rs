//! `fingerlab compare`: every method on the same seeds, and any recorded runs
//! beside them, scored by control.md section 8 and drawn as the paper's figures.
//! A fetched hardware or remote run goes through exactly the same scoring and
//! plotting as a simulated one.

use std::io::IsTerminal;
use std::path::Path;

use fingerlab_control::Method;
use fingerlab_control::sim::{Sample, compare, score_measured, score_truth};
use indicatif::{ProgressBar, ProgressStyle};

use crate::cli::CompareArgs;
use crate::failure::{Failure, read_text, write_file};
use crate::plots::{Chart, PALETTE, Series};
use crate::report::{MethodSummary, SeedScores, markdown_table};
use crate::{run_csv, setup};

/// One run in a comparison: simulated (a method on a seed) or recorded.
#[derive(Debug, Clone)]
pub struct Entry {
    /// Group name: the method id for simulated runs, the label or run id for recorded ones.
    pub name: String,
    /// What it is (the paper's name of the method, or where the recording came from).
    pub description: String,
    /// The method, when known.
    pub method: Option<Method>,
    /// Seed.
    pub seed: u64,
    /// Every sample.
    pub samples: Vec<Sample>,
}

/// Reads a recorded run: a folder from `fingerlab fetch` (samples.csv and
/// manifest.json) or a run CSV file.
pub fn recorded(path: &Path) -> Result<Entry, Failure> {
    let (csv, manifest) = if path.is_dir() { (path.join("samples.csv"), Some(path.join("manifest.json"))) } else { (path.to_path_buf(), None) };
    let table = run_csv::parse(&csv, &read_text(&csv)?)?;
    let col = |name: &str| table.column(&csv, name);
    let (t, r, y, ya, e, f, u, p, th, d) = (
        col("t_s")?,
        col("reference_rad")?,
        col("angle_rad")?,
        col("nominal_rad")?,
        col("error_rad")?,
        col("f_rad")?,
        col("command_kpa")?,
        col("pressure_kpa")?,
        col("true_angle_rad")?,
        col("disturbance_rad")?,
    );
    let samples = (0..t.len())
        .map(|k| Sample {
            seq: k as u64,
            t_s: t[k],
            reference_rad: r[k],
            angle_rad: y[k],
            nominal_rad: ya[k],
            error_rad: e[k],
            f_rad: f[k],
            command_pa: u[k] * 1e3,
            pressure_pa: p[k] * 1e3,
            true_angle_rad: th[k],
            disturbance_rad: d[k],
            r_a_rad: 0.0,
        })
        .collect();
    let stem = path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "run".into());
    let mut entry = Entry { name: stem.clone(), description: format!("recorded run {}", path.display()), method: None, seed: 0, samples };
    if let Some(m) = manifest.filter(|m| m.exists()) {
        let v: serde_json::Value = serde_json::from_str(&read_text(&m)?).map_err(|e| Failure::bad_file(&m, "run.bad_manifest", e))?;
        entry.method = v["method"].as_str().and_then(|s| s.parse().ok());
        entry.seed = v["seed"].as_u64().unwrap_or(0);
        entry.name = v["label"].as_str().map(str::to_string).unwrap_or(stem);
        entry.description = format!(
            "recorded run {} on rig {} ({}, {})",
            v["run_id"].as_str().unwrap_or("?"),
            v["rig"].as_str().unwrap_or("?"),
            v["method"].as_str().unwrap_or("?"),
            v["status"].as_str().unwrap_or("?")
        );
    }
    Ok(entry)
}

/// Runs the command.
pub fn run(args: &CompareArgs) -> Result<(), Failure> {
    let methods = if args.methods == "none" { vec![] } else { setup::methods(&args.methods)? };
    if methods.is_empty() && args.runs.is_empty() {
        return Err(Failure::refused("compare.nothing", "nothing to compare: give --methods or --runs"));
    }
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
    let mut entries: Vec<Entry> = runs
        .into_iter()
        .map(|r| Entry { name: r.method.id().into(), description: r.method.paper_name().into(), method: Some(r.method), seed: r.seed, samples: r.samples })
        .collect();
    for path in &args.runs {
        entries.push(recorded(path)?);
    }
    let scenario = serde_json::json!({
        "reference": args.reference.reference,
        "duration_s": duration,
        "dt_s": base.dt_s,
        "seeds": seeds,
        "gains": base.gains,
        "twin": twin,
        "recorded_runs": args.runs,
        "version": env!("CARGO_PKG_VERSION"),
    });
    let intro = format!(
        "Reference `{}`, {} s at dt = {} s, seeds {:?}, twin K_s {}, disturbance `{}`{}.",
        args.reference.reference,
        duration,
        base.dt_s,
        seeds,
        twin.k_s,
        args.twin.disturbance,
        if args.runs.is_empty() { String::new() } else { format!(", plus {} recorded run(s)", args.runs.len()) }
    );
    write_comparison(&args.out, &entries, scenario, &intro, args.json)
}

/// Writes CSVs, summary.md, summary.json and the figures of `entries` to
/// `out`, and prints the table (or the JSON summary).
pub fn write_comparison(out: &Path, entries: &[Entry], scenario: serde_json::Value, intro: &str, json: bool) -> Result<(), Failure> {
    for e in entries {
        write_file(&out.join("runs").join(format!("{}_seed{}.csv", e.name, e.seed)), run_csv::to_csv(&e.samples))?;
    }
    let mut names: Vec<&str> = vec![];
    for e in entries {
        if !names.contains(&e.name.as_str()) {
            names.push(&e.name);
        }
    }
    let summaries: Vec<MethodSummary> = names
        .iter()
        .map(|&name| {
            let group: Vec<&Entry> = entries.iter().filter(|e| e.name == name).collect();
            let per_seed = group
                .iter()
                .map(|e| SeedScores { seed: e.seed, scores: score_measured(&e.samples), truth_scores: score_truth(&e.samples) })
                .collect();
            MethodSummary::named(name.to_string(), group[0].description.clone(), per_seed)
        })
        .collect();
    let table = markdown_table(&summaries);
    let doc = serde_json::json!({"schema": 1, "scenario": scenario, "methods": summaries});
    write_file(&out.join("summary.json"), serde_json::to_string_pretty(&doc).expect("summary serialises"))?;
    let md = format!(
        "# Method comparison\n\n{intro}\nMean ± standard deviation over seeds; scores of control.md section 8 against the measured angle \
         (last column: against the twin's true angle).\n\n{table}"
    );
    write_file(&out.join("summary.md"), md)?;
    let figures = out.join("figures");
    write_figures(&figures, entries)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&doc).expect("summary serialises"));
    } else {
        println!("{table}");
        println!("runs, summary.md and summary.json in {}; figures (PNG and SVG) in {}", out.display(), figures.display());
    }
    Ok(())
}

fn progress(total: u64) -> ProgressBar {
    if total == 0 || !std::io::stderr().is_terminal() {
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

fn col(e: &Entry, f: impl Fn(&Sample) -> f64) -> Vec<f64> {
    e.samples.iter().map(f).collect()
}

fn file_safe(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

fn write_figures(dir: &Path, entries: &[Entry]) -> Result<(), Failure> {
    // one entry per group: the first seed
    let mut firsts: Vec<&Entry> = vec![];
    for e in entries {
        if !firsts.iter().any(|f| f.name == e.name) {
            firsts.push(e);
        }
    }
    let simulated = |m: Method| firsts.iter().copied().find(|e| e.method == Some(m) && e.name == m.id());
    let t = |e: &Entry| col(e, |s| s.t_s);
    if let Some(r) = simulated(Method::Proposed) {
        let note = format!("seed {}", r.seed);
        Chart {
            title: format!("Fig. 9 analogue: proposed method, reference and angle ({note})"),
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
            title: format!("Fig. 10 analogue: proposed method, command and pressure ({note})"),
            x_label: "time t (s)".into(),
            y_label: "pressure (kPa)".into(),
            series: vec![
                Series::new("command u", PALETTE[1], t(r), col(r, |s| s.command_pa / 1e3)),
                Series::new("pressure in finger p (twin)", PALETTE[0], t(r), col(r, |s| s.pressure_pa / 1e3)),
            ],
        }
        .write(&dir.join("fig10_proposed_command"))?;
    }
    if let Some(r) = simulated(Method::Rcf) {
        Chart {
            title: format!("Fig. 12 analogue: RCF without F under output disturbance (seed {})", r.seed),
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
    for (i, e) in firsts.iter().enumerate() {
        let fig = match e.method {
            Some(m) if e.name == m.id() => figure_number(m).map(|n| format!("Fig. {n} analogue: ")).unwrap_or_default(),
            _ => String::new(),
        };
        let stem = match e.method {
            Some(m) if e.name == m.id() => format!("method_{m}"),
            _ => format!("run_{}", file_safe(&e.name)),
        };
        Chart {
            title: format!("{fig}{} (seed {})", e.description, e.seed),
            x_label: "time t (s)".into(),
            y_label: "bending angle (rad)".into(),
            series: vec![
                Series::new("reference r", PALETTE[7], t(e), col(e, |s| s.reference_rad)),
                Series::new(format!("angle y, {}", e.name), PALETTE[i % 7], t(e), col(e, |s| s.angle_rad)),
            ],
        }
        .write(&dir.join(stem))?;
    }
    let series: Vec<Series> =
        firsts.iter().enumerate().map(|(i, e)| Series::new(e.name.clone(), PALETTE[i % PALETTE.len()], t(e), col(e, |s| s.error_rad))).collect();
    if !series.is_empty() {
        Chart {
            title: "Fig. 18 analogue: tracking error of every method".into(),
            x_label: "time t (s)".into(),
            y_label: "error r - y (rad)".into(),
            series,
        }
        .write(&dir.join("fig18_errors"))?;
    }
    Ok(())
}
