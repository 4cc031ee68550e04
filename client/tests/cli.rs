//! The `fingerlab` binary as a user runs it: real processes, real files.

use std::path::Path;
use std::process::{Command, Output};

fn fingerlab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fingerlab")).args(args).output().expect("run fingerlab")
}

fn ok(args: &[&str]) -> String {
    let out = fingerlab(args);
    assert!(out.status.success(), "{args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    // no progress bar or chatter on stderr when it is not a terminal
    assert!(out.stderr.is_empty(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

fn fails(args: &[&str], exit: i32, code: &str) -> String {
    let out = fingerlab(args);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(exit), "{args:?}: {stderr}");
    assert!(stderr.contains(&format!("error[{code}]")), "{args:?}: {stderr}");
    stderr
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn sim_writes_the_columns_in_order_one_row_per_sample() {
    let dir = tmp();
    let out = dir.path().join("run.csv");
    let printed = ok(&["sim", "--method", "proposed", "--out", s(&out)]);
    assert!(printed.contains("RMSE"), "{printed}");
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert!(
        lines.next().unwrap().starts_with("t_s,reference_rad,angle_rad,nominal_rad,error_rad,f_rad,command_kpa,pressure_kpa,true_angle_rad,disturbance_rad")
    );
    assert_eq!(lines.count(), 600);
}

#[test]
fn same_seed_gives_byte_identical_csv() {
    let dir = tmp();
    let (a, b, c) = (dir.path().join("a.csv"), dir.path().join("b.csv"), dir.path().join("c.csv"));
    ok(&["sim", "--method", "proposed-inverse", "--seed", "7", "--out", s(&a)]);
    ok(&["sim", "--method", "proposed-inverse", "--seed", "7", "--out", s(&b)]);
    ok(&["sim", "--method", "proposed-inverse", "--seed", "8", "--out", s(&c)]);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&c).unwrap());
}

#[test]
fn deterministic_flags_remove_all_randomness() {
    let clean = ["sim", "--disturbance", "none", "--noise-rad", "0", "--delay-samples", "0", "--seed"];
    let a = ok(&[&clean[..], &["1"]].concat());
    let b = ok(&[&clean[..], &["2"]].concat());
    assert_eq!(a, b, "different seeds must not matter without random parts");
    assert!(a.lines().nth(1).unwrap().starts_with("0,0.5,0,"));
}

#[test]
fn sim_to_stdout_and_json_scores() {
    let csv = ok(&["sim", "--method", "rcf", "--duration", "1"]);
    assert_eq!(csv.lines().count(), 11);
    let dir = tmp();
    let json = ok(&["sim", "--json", "--out", s(&dir.path().join("x.csv"))]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert!(v["scores"]["rmse_rad"].as_f64().unwrap() > 0.0);
    assert!(v["truth_scores"]["segments"].as_array().unwrap().len() == 6);
}

#[test]
fn refused_gains_name_the_bound_and_exit_4() {
    let e = fails(&["sim", "--kp", "-1.5"], 4, "gain.kp_out_of_range");
    assert!(e.contains("-1 < Kp < 0") && e.contains("--kp"), "{e}");
    let e = fails(&["sim", "--lambda", "0"], 4, "gain.lambda_out_of_range");
    assert!(e.contains("lambda > 0"), "{e}");
    fails(&["sim", "--kd", "-1"], 4, "gain.kd_out_of_range");
    fails(&["sim", "--ks", "0"], 4, "gain.k_s_out_of_range");
    fails(&["sim", "--k", "NaN"], 4, "gain.not_finite");
    fails(&["sim", "--method", "pid"], 4, "method.unknown");
    fails(&["sim", "--dt", "0"], 4, "config.dt_out_of_range");
    fails(&["sim", "--duration", "-1"], 4, "config.duration_out_of_range");
    // 0 is no lag (the sensitivity table runs it); a negative lag is refused
    fails(&["sim", "--tau-p", "-0.1"], 4, "twin.param_out_of_range");
    fails(&["sim", "--reference", "nonexistent-preset"], 4, "reference.unknown");
    // a small lambda pulls the convergence bound (§4.3) below the staircase's 1.5 rad
    let e = fails(&["sim", "--lambda", "1.0"], 4, "trajectory.angle_out_of_range");
    assert!(e.contains("convergence bound"), "{e}");
    fails(&["compare", "--methods", "proposed,nope", "--out", "/tmp/never"], 4, "method.unknown");
}

#[test]
fn bad_trajectory_files_say_file_line_and_column() {
    let dir = tmp();
    let cases: [(&str, &str, &str); 6] = [
        ("nan.csv", "t_s,angle_rad\n0,0.1\n1,nan\n", "line 3, column 3"),
        ("order.csv", "t_s,angle_rad\n0,0.1\n2,0.2\n1,0.3\n", "line 4, column 1"),
        ("range.csv", "t_s,angle_rad\n0,3.5\n", "line 2, column 3"),
        ("empty.csv", "", ""),
        ("order.json", "{\"schema\":1,\"points\":[\n{\"t_s\":1,\"angle_rad\":0.1},\n{\"t_s\":1,\"angle_rad\":0.2}]}", "line 3, column 1"),
        ("bad.json", "{\"schema\":1,\"points\":[{\"t_s\":0,\"angle_rad\":0.1}", "line 1"),
    ];
    let codes = [
        "trajectory.not_finite",
        "trajectory.time_not_increasing",
        "trajectory.angle_out_of_range",
        "trajectory.empty",
        "trajectory.time_not_increasing",
        "trajectory.syntax",
    ];
    for ((name, text, at), code) in cases.iter().zip(codes) {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let e = fails(&["sim", "--reference", s(&path)], 3, code);
        assert!(e.contains(&format!("{}: {at}", path.display())), "{e}");
    }
    let path = dir.path().join("bin.csv");
    std::fs::write(&path, b"t_s,angle_rad\n0,\xff\n").unwrap();
    fails(&["sim", "--reference", s(&path)], 3, "file.not_utf8");
    let path = dir.path().join("dist.json");
    std::fs::write(&path, "{\"ou\":{\"sigma_rad\":0.1},\"bound_rad\":1}").unwrap();
    fails(&["sim", "--disturbance", s(&path)], 3, "disturbance.invalid");
}

#[test]
fn trajectory_files_in_both_forms_are_followed() {
    let dir = tmp();
    let csv = dir.path().join("t.csv");
    std::fs::write(&csv, "t_s,angle_rad\n0,0.2\n10,1.2\n").unwrap();
    let json = dir.path().join("t.json");
    std::fs::write(&json, "{\"schema\":1,\"interpolation\":\"step\",\"points\":[{\"t_s\":0,\"angle_rad\":0.8},{\"t_s\":10,\"angle_rad\":0.8}]}").unwrap();
    let out = ok(&["sim", "--reference", s(&csv), "--disturbance", "none", "--noise-rad", "0"]);
    let r: Vec<f64> = out.lines().skip(1).map(|l| l.split(',').nth(1).unwrap().parse().unwrap()).collect();
    assert_eq!(r.len(), 100);
    assert!((r[50] - 0.7).abs() < 1e-12);
    let out = ok(&["sim", "--reference", s(&json)]);
    assert!(out.lines().skip(1).all(|l| l.split(',').nth(1) == Some("0.8")));
}

#[test]
fn compare_writes_runs_summary_and_figures() {
    let dir = tmp();
    let out = dir.path().join("cmp");
    let printed = ok(&["compare", "--seeds", "2", "--out", s(&out)]);
    assert!(printed.contains("| `proposed` |"), "{printed}");
    for m in ["rcf", "c-rcf", "c-pd-rcf", "hs-c-pd-rcf", "proposed", "proposed-inverse"] {
        for seed in 0..2 {
            assert!(out.join(format!("runs/{m}_seed{seed}.csv")).is_file());
        }
        for ext in ["png", "svg"] {
            let f = out.join(format!("figures/method_{m}.{ext}"));
            assert!(std::fs::metadata(&f).unwrap().len() > 1000, "{f:?}");
        }
    }
    let png = std::fs::read(out.join("figures/errors.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let svg = std::fs::read_to_string(out.join("figures/errors.svg")).unwrap();
    assert!(svg.contains("time t (s)"), "the error figure has its axis label");
    // without a scenario nothing is named after a paper figure: these settings are not the paper's
    let names: Vec<String> = std::fs::read_dir(out.join("figures")).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into()).collect();
    assert!(!names.iter().any(|n| n.starts_with("fig")), "{names:?}");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let methods = summary["methods"].as_array().unwrap();
    assert_eq!(methods.len(), 6);
    let rmse = &methods[4]["metrics"]["rmse_rad"];
    assert_eq!(methods[4]["method"], "proposed");
    assert_eq!(rmse["n"], 2);
    assert!(rmse["sd"].as_f64().unwrap() > 0.0);
    assert!(std::fs::read_to_string(out.join("summary.md")).unwrap().contains("| `c-rcf` |"));
    // --json prints the same summary
    let json = ok(&["compare", "--seeds", "1", "--methods", "proposed,rcf", "--json", "--out", s(&dir.path().join("j"))]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["methods"].as_array().unwrap().len(), 2);
}

#[test]
fn each_paper_scenario_runs_with_its_settings_and_names_its_figure() {
    let dir = tmp();
    let cases: [(&str, &[&str], &str, u64, usize); 6] = [
        ("fig09", &["rcf"], "fig09_rcf_angle", 1, 0),
        ("fig10", &["rcf"], "fig10_rcf_command", 1, 0),
        ("disturbance", &["proposed"], "disturbance", 1, 1),
        ("fig13", &["proposed"], "fig13_proposed", 5, 1),
        ("fig14", &["proposed"], "fig14_proposed_command", 5, 1),
        ("fig16", &["c-pd-rcf"], "fig16_c-pd-rcf", 5, 1),
    ];
    for (id, methods, figure, seeds, delay) in cases {
        let out = dir.path().join(id);
        ok(&["compare", "--scenario", id, "--out", s(&out)]);
        let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        let settings = &summary["scenario"];
        assert_eq!(settings["scenario"], id);
        assert_eq!(settings["seeds"].as_array().unwrap().len() as u64, seeds, "{id}");
        assert_eq!(settings["twin"]["delay_samples"], delay, "{id}");
        assert_eq!(settings["gains"]["kp"], -0.63, "{id}: Table 1");
        let got: Vec<&str> = summary["methods"].as_array().unwrap().iter().map(|m| m["method"].as_str().unwrap()).collect();
        assert_eq!(got, methods, "{id}");
        let png = std::fs::read(out.join(format!("figures/{figure}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{id}");
    }
    // the simulated figures have no disturbance; the experiments have the poor regulator
    let fig09: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("fig09/summary.json")).unwrap()).unwrap();
    assert!(fig09["scenario"]["twin"]["disturbance"]["ou"].is_null());
    assert_eq!(fig09["scenario"]["twin"]["noise_rad"], 0.0);
    let fig13: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("fig13/summary.json")).unwrap()).unwrap();
    assert_eq!(fig13["scenario"]["twin"]["disturbance"]["ou"]["sigma_rad"], 0.04);
    // a scenario sets the twin, the methods and the seeds itself; unknown ones are refused
    let out = fingerlab(&["compare", "--scenario", "fig13", "--seeds", "2", "--out", s(&dir.path().join("x"))]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    // Fig. 11 is the paper's photograph of the equipment: no scenario stands for it
    let e = fails(&["compare", "--scenario", "fig11", "--out", s(&dir.path().join("y"))], 4, "scenario.unknown");
    assert!(e.contains("fig13") && e.contains("regulator-sticking"), "{e}");
}

#[test]
fn a_faulty_regulator_is_selectable_and_checked() {
    let clean = ["sim", "--disturbance", "none", "--noise-rad", "0", "--duration", "20"];
    let healthy = ok(&clean);
    let sticking = ok(&[&clean[..], &["--regulator-dead-band-kpa", "2"]].concat());
    let drifting = ok(&[&clean[..], &["--regulator-drift-per-s", "-0.01", "--regulator-offset-kpa", "1"]].concat());
    assert_ne!(healthy, sticking);
    assert_ne!(healthy, drifting);
    // the healthy regulator's flags at their defaults change nothing at all
    let explicit = ok(&[&clean[..], &["--regulator-gain", "1", "--regulator-dead-band-kpa", "0"]].concat());
    assert_eq!(healthy, explicit);
    fails(&["sim", "--regulator-gain", "-1"], 4, "twin.param_out_of_range");
    let e = fails(&["sim", "--regulator-dead-band-kpa", "-0.5"], 4, "twin.param_out_of_range");
    assert!(e.contains("regulator.dead_band_pa"), "{e}");
    // and the comparison records it with the twin
    let dir = tmp();
    let out = dir.path().join("reg");
    ok(&["compare", "--scenario", "regulator-sticking", "--out", s(&out)]);
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["scenario"]["twin"]["regulator"]["dead_band_pa"], 1000.0);
}

#[test]
fn k_has_no_effect_on_the_command() {
    let column = |csv: &str, name: &str| -> Vec<f64> {
        let mut lines = csv.lines();
        let i = lines.next().unwrap().split(',').position(|h| h == name).unwrap();
        lines.map(|l| l.split(',').nth(i).unwrap().parse().unwrap()).collect()
    };
    let a = ok(&["sim", "--k", "0.5", "--seed", "2"]);
    let b = ok(&["sim", "--k", "2.0", "--seed", "2"]);
    let (ua, ub) = (column(&a, "command_kpa"), column(&b, "command_kpa"));
    assert_eq!(ua.len(), 600);
    let worst = ua.iter().zip(&ub).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-9, "K changed the command by {worst} kPa");
    assert!(ok(&["sim", "--help"]).contains("K cancels"));
}

#[test]
fn sweep_identify_and_use_the_model() {
    let dir = tmp();
    let sweep = dir.path().join("sweep.csv");
    let model = dir.path().join("model.json");
    ok(&["sweep", "--out", s(&sweep), "--seed", "3"]);
    let printed = ok(&["identify", "--run", s(&sweep), "--out", s(&model)]);
    assert!(printed.contains("K_s = ") && printed.contains("fit error"), "{printed}");
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    let k_s = m["k_s"].as_f64().unwrap();
    assert!((k_s - 0.75).abs() / 0.75 < 0.02, "K_s {k_s}");
    assert_eq!(m["thresholds_pa"].as_array().unwrap().len(), 64);
    assert_eq!(m["weights"].as_array().unwrap().len(), 64);
    // the model drives the controller (K_s and the inverse's shape) and the twin
    let out = dir.path().join("with_model.csv");
    ok(&["sim", "--method", "proposed-inverse", "--model", s(&model), "--out", s(&out)]);
    ok(&["compare", "--seeds", "1", "--methods", "proposed-inverse", "--model", s(&model), "--twin-model", s(&model), "--out", s(&dir.path().join("c"))]);
    // a twin with a different K_s is identified as such
    let sweep2 = dir.path().join("sweep2.csv");
    ok(&["sweep", "--twin-ks", "0.9", "--out", s(&sweep2)]);
    let json = ok(&["identify", "--json", "--run", s(&sweep2), "--out", s(&dir.path().join("m2.json"))]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert!((v["k_s"].as_f64().unwrap() - 0.9).abs() / 0.9 < 0.02, "{v}");
    // bad inputs
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"schema\":1}").unwrap();
    fails(&["sim", "--model", s(&bad)], 3, "model.file_invalid");
    let short = dir.path().join("short.csv");
    std::fs::write(&short, "command_kpa,angle_rad\n1,0.1\n").unwrap();
    fails(&["identify", "--run", s(&short), "--out", s(&dir.path().join("m3.json"))], 3, "identify.too_few_samples");
    std::fs::write(&short, "t_s,angle_rad\n1,0.1\n").unwrap();
    fails(&["identify", "--run", s(&short), "--out", s(&dir.path().join("m3.json"))], 3, "run.missing_column");
}

#[test]
fn every_command_has_help_with_an_example() {
    for cmd in ["sim", "compare", "sweep", "identify", "report"] {
        let help = ok(&[cmd, "--help"]);
        assert!(help.contains("Example:\n  fingerlab "), "{cmd}: {help}");
    }
    assert!(ok(&["--help"]).contains("Exit codes"));
    let out = fingerlab(&["sim", "--no-such-flag"]);
    assert_eq!(out.status.code(), Some(2));
}

/// The repository's docs folder.
fn docs() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs")
}

#[test]
fn committed_results_are_what_the_code_gives() {
    // the generation test: every table of docs/RESULTS.md, at its printed precision
    let printed = ok(&["report", "--check", "--out", s(&docs())]);
    assert!(printed.contains("generated blocks are what the code gives"), "{printed}");
}

#[test]
fn report_regenerates_results_and_check_catches_a_changed_number() {
    let dir = tmp();
    let committed = std::fs::read_to_string(docs().join("RESULTS.md")).unwrap();
    std::fs::write(dir.path().join("RESULTS.md"), &committed).unwrap();
    ok(&["report", "--no-figures", "--out", s(dir.path())]);
    let regenerated = std::fs::read_to_string(dir.path().join("RESULTS.md")).unwrap();
    assert_eq!(regenerated, committed, "regenerating the committed file changes nothing");
    // prose outside the blocks is the writer's: changing it is not stale
    let prose = committed.replacen("# Results on the digital twin", "# Results on the digital twin (edited)", 1);
    std::fs::write(dir.path().join("RESULTS.md"), &prose).unwrap();
    ok(&["report", "--check", "--out", s(dir.path())]);
    // one digit inside the fig18 table is
    let start = committed.find("<!-- generated: fig18").unwrap();
    let row = start + committed[start..].find("| `proposed` |").unwrap();
    let digit = row + committed[row..].find(|c: char| c.is_ascii_digit()).unwrap();
    let mut changed = committed.clone();
    let d = committed.as_bytes()[digit];
    changed.replace_range(digit..digit + 1, if d == b'9' { "8" } else { "9" });
    std::fs::write(dir.path().join("RESULTS.md"), &changed).unwrap();
    let e = fails(&["report", "--check", "--out", s(dir.path())], 4, "report.stale");
    assert!(e.contains("fig18"), "{e}");
    // a folder with no RESULTS.md gets every block, and its figures
    let fresh = dir.path().join("fresh");
    ok(&["report", "--out", s(&fresh)]);
    let text = std::fs::read_to_string(fresh.join("RESULTS.md")).unwrap();
    for id in ["settings", "findings", "fig18", "clean", "figures", "fig08", "claims", "poles", "sensitivity", "grid", "model-error", "regulator", "scores"] {
        assert!(text.contains(&format!("<!-- generated: {id} ")), "{id}");
    }
    for link in image_links(&text) {
        let png = std::fs::read(fresh.join(&link)).unwrap_or_else(|e| panic!("{link}: {e}"));
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{link}");
    }
}

fn image_links(md: &str) -> Vec<String> {
    md.match_indices("](figures/").map(|(i, _)| md[i + 2..].split(')').next().unwrap().to_string()).collect()
}

#[test]
fn every_figure_results_shows_is_committed_and_the_tables_come_from_their_commands() {
    let committed = std::fs::read_to_string(docs().join("RESULTS.md")).unwrap();
    let links = image_links(&committed);
    assert!(links.len() >= 16, "{links:?}");
    for link in &links {
        assert!(docs().join(link).is_file(), "{link} is linked from RESULTS.md but not in docs/");
    }
    // the command above the fig18 table prints exactly that table
    let dir = tmp();
    let printed = ok(&["compare", "--scenario", "fig18", "--out", s(&dir.path().join("fig18"))]);
    let table: String = printed.lines().filter(|l| l.starts_with('|')).map(|l| format!("{l}\n")).collect();
    let block = &committed[committed.find("<!-- generated: fig18").unwrap()..committed.find("<!-- end: fig18 -->").unwrap()];
    assert!(block.contains("`fingerlab compare --scenario fig18 --out out/fig18`"));
    assert!(block.contains(&table), "{table}");
}

#[test]
fn the_docs_name_no_fig_11_analogue_and_declare_the_twins_choices() {
    // the paper's Fig. 11 is a photograph of the equipment: nothing in the docs stands for it
    let results = std::fs::read_to_string(docs().join("RESULTS.md")).unwrap();
    let model = std::fs::read_to_string(docs().join("MODEL.md")).unwrap();
    for (name, text) in [("RESULTS.md", &results), ("MODEL.md", &model)] {
        assert!(!text.contains("Fig. 11 analogue") && !text.contains("fig11"), "{name} names a Fig. 11 analogue");
    }
    assert!(results.contains("![Fig. 8 analogue](figures/fig08_sweep.png)") && results.contains("![Fig. 14 analogue](figures/fig14_proposed_command.png)"));
    // the lag, the delay and the disturbance are decisions of the table, and the verdict rule is written down
    for d in ["| D16 (§7.1) | the pneumatic lag", "| D17 (§7.3) | the measurement is one frame", "| D18 (§7.3) | the output disturbance"] {
        assert!(model.contains(d), "{d}");
    }
    assert!(model.contains("## 14. How a finding is judged") && model.contains("**2 seed standard deviations**"));
}
