//! `fingerlab compare`: every method on the same seeds, and any recorded runs
//! beside them, scored by `docs/MODEL.md` §8 and drawn. With `--scenario` the
//! settings are those of one of the paper's figures (§11) and the figure file
//! is named after it (`disturbance` draws the twin's output disturbance, no
//! figure of the paper, under that name); without, the figures have generic
//! names, because a comparison with other settings is not the paper's figure.
//! A fetched hardware or remote run goes through exactly the same scoring and
//! plotting as a simulated one.

use std::io::IsTerminal;
use std::path::Path;

use fingerlab_control::scenario::{Plot, Scenario};
use fingerlab_control::sim::{Sample, compare, score_measured, score_truth};
use fingerlab_control::{ControllerConfig, Method, Trajectory, TwinParams};
use indicatif::{ProgressBar, ProgressStyle};

use crate::cli::CompareArgs;
use crate::failure::{Failure, read_text, write_file};
use crate::plots::{Chart, Drawing, Figure, PALETTE, Series, Stacked};
use crate::report::{MethodSummary, SeedScores, markdown_table};
use crate::{run_csv, run_files, setup};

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

/// Reads a recorded run: a folder from `fingerlab fetch` or the server's
/// recorder (samples.csv and manifest.json, or only run.mcap), a run CSV
/// file, or a run MCAP file. An MCAP run gives the same entry as the CSV it
/// was exported from (or to), so it is scored and drawn exactly alike.
pub fn recorded(path: &Path) -> Result<Entry, Failure> {
    let csv_in_folder = path.is_dir() && path.join(run_files::SAMPLES).is_file();
    if !csv_in_folder && (path.is_dir() || run_files::is_mcap_file(path)) {
        return recorded_mcap(path);
    }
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
    let mut entry = Entry { name: stem(path), description: format!("recorded run {}", path.display()), method: None, seed: 0, samples };
    if let Some(m) = manifest.filter(|m| m.exists()) {
        let v: serde_json::Value = serde_json::from_str(&read_text(&m)?).map_err(|e| Failure::bad_file(&m, "run.bad_manifest", e))?;
        name_by_manifest(&mut entry, &v, stem(path));
    }
    Ok(entry)
}

/// The name of a recorded run without a label: its folder's (or file's) name.
fn stem(path: &Path) -> String {
    path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "run".into())
}

fn name_by_manifest(entry: &mut Entry, v: &serde_json::Value, stem: String) {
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

/// A run MCAP (a `.mcap` file, or a run folder's `run.mcap`), read into the
/// entry its CSV gives: the same columns, the same conversions, the same names.
fn recorded_mcap(path: &Path) -> Result<Entry, Failure> {
    // a folder without samples.csv: its run.mcap; a .mcap file: itself
    let (_, file) = run_files::locate(path)?;
    let run = run_files::read_mcap(&file)?;
    if !run.complete {
        eprintln!("warning: {} was cut short; its samples up to its last complete chunk are compared", file.display());
    }
    // a folder's run.mcap is named after the folder, as its CSV is
    let stem = if path.is_dir() || file.file_name().is_some_and(|n| n == run_files::MCAP) {
        file.parent().map(stem).unwrap_or_else(|| "run".into())
    } else {
        stem(&file)
    };
    let samples = run.rows.iter().enumerate().map(|(k, r)| Sample { seq: k as u64, r_a_rad: 0.0, ..r.sample() }).collect();
    let mut entry = Entry { name: stem.clone(), description: format!("recorded run {}", path.display()), method: None, seed: 0, samples };
    if let Some(m) = &run.manifest {
        let v = serde_json::to_value(m).map_err(|e| Failure::bad_file(&file, "run.bad_manifest", e))?;
        name_by_manifest(&mut entry, &v, stem);
    }
    Ok(entry)
}

/// What to simulate: from a scenario or from the flags.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The scenario, when one was named.
    pub scenario: Option<Scenario>,
    /// Methods.
    pub methods: Vec<Method>,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// The plant.
    pub twin: TwinParams,
    /// The reference and its name.
    pub reference: (Trajectory, String),
    /// Run length (s).
    pub duration_s: f64,
}

impl Plan {
    /// A scenario's plan.
    pub fn of(scenario: Scenario) -> Self {
        Self {
            methods: scenario.methods.clone(),
            seeds: scenario.seed_list(),
            twin: scenario.twin.clone(),
            reference: (scenario.reference.clone(), scenario.reference_name.to_string()),
            duration_s: scenario.duration_s,
            scenario: Some(scenario),
        }
    }

    /// Runs every method on every seed.
    pub fn simulate(&self, base: &ControllerConfig, progress: impl FnMut()) -> Result<Vec<Entry>, Failure> {
        let runs = compare(base, &self.twin, &self.reference.0, self.duration_s, &self.methods, &self.seeds, progress).map_err(super::refused)?;
        Ok(runs
            .into_iter()
            .map(|r| Entry { name: r.method.id().into(), description: r.method.paper_name().into(), method: Some(r.method), seed: r.seed, samples: r.samples })
            .collect())
    }

    /// The line above a table that says what made it.
    pub fn intro(&self, base: &ControllerConfig) -> String {
        let what = match &self.scenario {
            Some(s) => format!("Scenario `{}` ({}): ", s.id, s.title),
            None => String::new(),
        };
        let t = &self.twin;
        format!(
            "{what}reference `{}`, {} s at dt = {} s, seeds {:?}; twin K_s {}, tau_p {} s, {} frame(s) of delay, noise {} rad, {}{}.",
            self.reference.1,
            self.duration_s,
            base.dt_s,
            self.seeds,
            t.k_s,
            t.tau_p_s,
            t.delay_samples,
            t.noise_rad,
            match t.disturbance.ou {
                Some(ou) if ou.sigma_rad > 0.0 => format!("OU output disturbance sigma {} rad, tau {} s", ou.sigma_rad, ou.tau_s),
                _ if t.disturbance.sinusoids.is_empty() && t.disturbance.steps.is_empty() => "no output disturbance".into(),
                _ => "an output disturbance from a file".into(),
            },
            if t.regulator.is_healthy() { String::new() } else { format!(", regulator {:?}", t.regulator) },
        )
    }
}

/// Runs the command.
pub fn run(args: &CompareArgs) -> Result<(), Failure> {
    let base = setup::controller(&args.control, Method::Proposed)?;
    let plan = match &args.scenario {
        Some(id) => Plan::of(setup::scenario(id)?),
        None => {
            let methods = if args.methods == "none" { vec![] } else { setup::methods(&args.methods)? };
            if !(1..=1000).contains(&args.seeds) {
                return Err(Failure::refused("compare.seeds_out_of_range", format!("--seeds {}: must be in 1..=1000", args.seeds)));
            }
            let (trajectory, duration_s) = setup::reference(&args.reference, &base.gains)?;
            Plan {
                scenario: None,
                methods,
                seeds: (0..args.seeds).collect(),
                twin: setup::twin(&args.twin, base.dt_s)?,
                reference: (trajectory, args.reference.reference.clone()),
                duration_s,
            }
        }
    };
    if plan.methods.is_empty() && args.runs.is_empty() {
        return Err(Failure::refused("compare.nothing", "nothing to compare: give --methods or --runs"));
    }
    let bar = progress((plan.methods.len() * plan.seeds.len()) as u64);
    let mut entries = plan.simulate(&base, || bar.inc(1))?;
    bar.finish_and_clear();
    for path in &args.runs {
        entries.push(recorded(path)?);
    }
    let scenario = serde_json::json!({
        "scenario": plan.scenario.as_ref().map(|s| s.id),
        "reference": plan.reference.1,
        "duration_s": plan.duration_s,
        "dt_s": base.dt_s,
        "seeds": plan.seeds,
        "gains": base.gains,
        "twin": plan.twin,
        "recorded_runs": args.runs,
        "version": env!("CARGO_PKG_VERSION"),
    });
    let mut intro = plan.intro(&base);
    if !args.runs.is_empty() {
        intro.push_str(&format!(" Plus {} recorded run(s).", args.runs.len()));
    }
    write_scenario_comparison(&args.out, &entries, plan.scenario.as_ref(), scenario, &intro, args.json)
}

/// The summaries of `entries`, one per name (method or recorded run), in order.
pub fn summaries(entries: &[Entry]) -> Vec<MethodSummary> {
    let mut names: Vec<&str> = vec![];
    for e in entries {
        if !names.contains(&e.name.as_str()) {
            names.push(&e.name);
        }
    }
    names
        .iter()
        .map(|&name| {
            let group: Vec<&Entry> = entries.iter().filter(|e| e.name == name).collect();
            let per_seed =
                group.iter().map(|e| SeedScores { seed: e.seed, scores: score_measured(&e.samples), truth_scores: score_truth(&e.samples) }).collect();
            MethodSummary::named(name.to_string(), group[0].description.clone(), per_seed)
        })
        .collect()
}

/// Writes CSVs, summary.md, summary.json and the figures of `entries` to
/// `out`, and prints the table (or the JSON summary).
pub fn write_comparison(out: &Path, entries: &[Entry], settings: serde_json::Value, intro: &str, json: bool) -> Result<(), Failure> {
    write_scenario_comparison(out, entries, None, settings, intro, json)
}

/// [`write_comparison`], plus the paper figure `scenario` stands for.
pub fn write_scenario_comparison(
    out: &Path,
    entries: &[Entry],
    scenario: Option<&Scenario>,
    settings: serde_json::Value,
    intro: &str,
    json: bool,
) -> Result<(), Failure> {
    for e in entries {
        write_file(&out.join("runs").join(format!("{}_seed{}.csv", e.name, e.seed)), run_csv::to_csv(&e.samples))?;
    }
    let summaries = summaries(entries);
    let table = markdown_table(&summaries);
    let doc = serde_json::json!({"schema": 1, "scenario": settings, "methods": summaries});
    write_file(&out.join("summary.json"), serde_json::to_string_pretty(&doc).expect("summary serialises"))?;
    let md = format!("# Method comparison\n\n{intro}\n{}\n\n{table}", crate::report::table_legend());
    write_file(&out.join("summary.md"), md)?;
    let figures = out.join("figures");
    write_figures(&figures, entries)?;
    if let Some(chart) = scenario.and_then(|s| paper_figure(s, entries)) {
        chart.1.write(&figures.join(chart.0))?;
    }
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

fn col(e: &Entry, f: impl Fn(&Sample) -> f64) -> Vec<f64> {
    e.samples.iter().map(f).collect()
}

fn file_safe(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

/// The first entry of every group (the first seed).
fn firsts(entries: &[Entry]) -> Vec<&Entry> {
    let mut out: Vec<&Entry> = vec![];
    for e in entries {
        if !out.iter().any(|f| f.name == e.name) {
            out.push(e);
        }
    }
    out
}

/// The file stem of the figure a scenario draws: named after the paper's
/// figure and what it draws (`fig13_proposed`), `disturbance` for the twin's
/// output disturbance (no figure of the paper), `None` for other scenarios.
pub fn paper_figure_stem(s: &Scenario) -> Option<String> {
    if s.plot == Plot::Disturbance {
        return Some("disturbance".into());
    }
    let n = s.figure?;
    Some(match s.plot {
        Plot::Angle(m) if n <= 10 => format!("fig{n:02}_{m}_angle"),
        Plot::Angle(m) => format!("fig{n:02}_{m}"),
        Plot::Command(m) => format!("fig{n:02}_{m}_command"),
        Plot::Errors => format!("fig{n:02}_errors"),
        Plot::Disturbance | Plot::None => return None,
    })
}

/// The figure a scenario draws, from its simulated entries (first seed):
/// `(file stem, drawing)`. For a paper figure its title names the figure.
pub fn paper_figure(s: &Scenario, entries: &[Entry]) -> Option<(String, Drawing)> {
    let stem = paper_figure_stem(s)?;
    let analogue = s.figure.map(|n| format!("Fig. {n} analogue: ")).unwrap_or_default();
    let first = |m: Method| entries.iter().find(|e| e.method == Some(m) && e.name == m.id());
    let t = |e: &Entry| col(e, |s| s.t_s);
    let drawing = match s.plot {
        Plot::Angle(m) => {
            let e = first(m)?;
            let mut series = vec![Series::new("reference r", PALETTE[7], t(e), col(e, |s| s.reference_rad))];
            if e.samples.iter().all(|s| s.angle_rad == s.true_angle_rad) {
                // one line, named for both: drawn twice, the second would hide the first
                series.push(Series::new("measured angle y = true angle θ (no delay, noise or disturbance)", PALETTE[0], t(e), col(e, |s| s.angle_rad)));
            } else {
                series.push(Series::new("measured angle y", PALETTE[0], t(e), col(e, |s| s.angle_rad)));
                series.push(Series::new("true angle θ (twin)", PALETTE[2], t(e), col(e, |s| s.true_angle_rad)));
            }
            if e.samples.iter().any(|s| s.disturbance_rad != 0.0) {
                series.push(Series::new("output disturbance Δd", PALETTE[4], t(e), col(e, |s| s.disturbance_rad)));
            }
            let what = if s.twin.delay_samples == 0 && s.twin.disturbance.ou.is_none() {
                "simulated without delay, disturbance or noise".to_string()
            } else {
                format!("under the output disturbance, seed {}", e.seed)
            };
            Drawing::Chart(Chart { title: format!("{analogue}{m}, {what}"), x_label: "time t (s)".into(), y_label: "bending angle (rad)".into(), series })
        }
        Plot::Command(m) => {
            let e = first(m)?;
            let what = if s.twin.delay_samples == 0 && s.twin.disturbance.ou.is_none() {
                "simulated".to_string()
            } else {
                format!("under the output disturbance, seed {}", e.seed)
            };
            Drawing::Chart(Chart {
                title: format!("{analogue}{m}, command and pressure, {what}"),
                x_label: "time t (s)".into(),
                y_label: "pressure (kPa)".into(),
                series: vec![
                    Series::new("command u", PALETTE[1], t(e), col(e, |s| s.command_pa / 1e3)),
                    Series::new("pressure in the finger p (twin)", PALETTE[0], t(e), col(e, |s| s.pressure_pa / 1e3)),
                ],
            })
        }
        Plot::Disturbance => {
            let e = entries.first()?;
            Drawing::Chart(Chart {
                title: format!("The twin's output disturbance Δd (OU, poor regulator), seed {}", e.seed),
                x_label: "time t (s)".into(),
                y_label: "output disturbance Δd (rad)".into(),
                series: vec![Series::new("Δd", PALETTE[4], t(e), col(e, |s| s.disturbance_rad))],
            })
        }
        Plot::Errors => {
            // one panel per method: rcf's error (about 1 rad) would flatten the others'
            // (about 0.1 rad), and two nearly equal methods would hide each other
            let panels: Vec<Chart> = s
                .plotted
                .iter()
                .enumerate()
                .filter_map(|(i, &m)| {
                    first(m).map(|e| Chart {
                        title: m.id().to_string(),
                        x_label: "time t (s)".into(),
                        y_label: "r - y (rad)".into(),
                        series: vec![Series::new(format!("error r - y, {m}"), PALETTE[i % PALETTE.len()], t(e), col(e, |s| s.error_rad))],
                    })
                })
                .collect();
            let shared = s.plotted.iter().enumerate().filter(|(_, m)| **m != Method::Rcf).map(|(i, _)| i).collect();
            Drawing::Stacked(Stacked {
                title: format!("{analogue}tracking error of the paper's methods, seed 0 (the panels after rcf share one axis)"),
                panels,
                shared,
            })
        }
        Plot::None => return None,
    };
    Some((stem, drawing))
}

/// Generic figures: each group's angle, and every group's error.
fn write_figures(dir: &Path, entries: &[Entry]) -> Result<(), Failure> {
    let firsts = firsts(entries);
    let t = |e: &Entry| col(e, |s| s.t_s);
    for (i, e) in firsts.iter().enumerate() {
        let stem = match e.method {
            Some(m) if e.name == m.id() => format!("method_{m}"),
            _ => format!("run_{}", file_safe(&e.name)),
        };
        Chart {
            title: format!("{} (seed {})", e.description, e.seed),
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
        Chart { title: "tracking error of every run (first seed)".into(), x_label: "time t (s)".into(), y_label: "error r - y (rad)".into(), series }
            .write(&dir.join("errors"))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_files::tests::run_folder;
    use fingerlab_proto::RunManifest;

    #[test]
    fn an_mcap_run_is_scored_exactly_like_its_csv() {
        let tmp = tempfile::tempdir().unwrap();
        let csv_dir = tmp.path().join("csv").join("20261218T100000Z-3");
        let (m, _) = run_folder(&csv_dir, 3.0);
        let run = run_files::read(&csv_dir).unwrap();
        // the same run as a folder that holds only run.mcap, and as that file
        let mcap_dir = tmp.path().join("mcap").join("20261218T100000Z-3");
        run_files::write_mcap(&mcap_dir.join(run_files::MCAP), &m, &run.rows, &run.events).unwrap();
        let from_csv = recorded(&csv_dir).unwrap();
        assert_eq!((from_csv.name.as_str(), from_csv.method, from_csv.seed, from_csv.samples.len()), ("trial", Some(Method::Proposed), 4, 300));
        for path in [mcap_dir.clone(), mcap_dir.join(run_files::MCAP)] {
            let from_mcap = recorded(&path).unwrap();
            assert_eq!(from_mcap.samples, from_csv.samples, "{}", path.display());
            assert_eq!(
                (&from_mcap.name, &from_mcap.description, from_mcap.method, from_mcap.seed),
                (&from_csv.name, &from_csv.description, from_csv.method, from_csv.seed)
            );
            let json = |e: Entry| serde_json::to_value(summaries(&[e])).unwrap();
            assert_eq!(json(from_mcap), json(from_csv.clone()));
        }
        // without a label, a folder's run.mcap is named after the folder, like its CSV
        let unlabelled = RunManifest { label: None, ..m };
        run_files::write_mcap(&mcap_dir.join(run_files::MCAP), &unlabelled, &run.rows, &run.events).unwrap();
        assert_eq!(recorded(&mcap_dir.join(run_files::MCAP)).unwrap().name, "20261218T100000Z-3");
        assert_eq!(recorded(&tmp.path().join("nope.mcap")).unwrap_err().code, "run.not_found");
    }
}
