//! `fingerlab experiment`: the paper's experiment section in one command.
//! For each reference and each method of a plan: install, switch, run, wait,
//! fetch; then score and plot all runs together (as `compare` does).

use std::path::Path;
use std::time::Duration;

use serde::Deserialize;

use super::compare::{recorded, write_comparison};
use super::gains::gains_of;
use super::run::{run_outcome, start_run, wait_for_run};
use super::runs::fetch_run;
use super::upload::reference_payload;
use crate::cli::ExperimentArgs;
use crate::failure::{Failure, read_text};
use crate::remote::{Remote, rig};

/// A plan file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Method ids, in order.
    pub methods: Vec<String>,
    /// Presets or trajectory files (relative to the plan's folder).
    pub references: Vec<String>,
    /// Twin seed of every run.
    pub seed: Option<u64>,
    /// Label prefix of the runs.
    pub label: Option<String>,
    /// Length of every run (s) [default: each reference's].
    pub duration_s: Option<f64>,
}

/// Runs the command.
pub fn run(args: &ExperimentArgs) -> Result<(), Failure> {
    let text = read_text(&args.plan)?;
    let plan: Plan = toml::from_str(&text).map_err(|e| Failure::bad_file(&args.plan, "plan.invalid", e.message()))?;
    let methods: Vec<_> = plan.methods.iter().map(|m| crate::setup::method(m)).collect::<Result<_, _>>()?;
    if methods.is_empty() || plan.references.is_empty() {
        return Err(Failure::bad_file(&args.plan, "plan.empty", "the plan needs at least one method and one reference"));
    }
    let base = args.plan.parent().unwrap_or(Path::new("."));
    let resolve = |r: &str| if fingerlab_control::Trajectory::preset(r).is_some() { r.to_string() } else { base.join(r).display().to_string() };
    let remote = Remote::connect(&args.remote)?;
    let keys = rig(&args.rig)?;
    let limit = gains_of(&remote.status(&keys)?)?.reference_limit();
    // every reference is checked before the first run starts
    let payloads: Vec<(String, Vec<u8>)> =
        plan.references.iter().map(|r| reference_payload(&resolve(r), limit).map(|(p, _)| (r.clone(), p))).collect::<Result<_, _>>()?;
    let prefix = plan.label.clone().unwrap_or_else(|| "experiment".into());
    let fetched = args.out.join("fetched");
    let mut entries = vec![];
    let many_refs = payloads.len() > 1;
    for (reference, payload) in &payloads {
        remote.command(&keys, fingerlab_proto::Command::Reference, payload.clone())?;
        let ref_name: String = Path::new(reference).file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| reference.clone());
        for &m in &methods {
            remote.command(&keys, fingerlab_proto::Command::Method, serde_json::json!({"schema": 1, "method": m}).to_string().into_bytes())?;
            let label = format!("{prefix}-{m}-{ref_name}");
            let d = start_run(&remote, &keys, Some(&label), plan.seed, plan.duration_s)?;
            let run_id = d["run_id"].as_str().unwrap_or_default().to_string();
            eprintln!("{}: {label}: run {run_id} ({} samples)", args.rig, d["planned_samples"]);
            let manifest = wait_for_run(&remote, &keys, &run_id, Duration::from_secs(86_400))?;
            run_outcome(&manifest)?;
            let dir = fetch_run(&remote, &keys, &run_id, &fetched)?;
            let mut entry = recorded(&dir)?;
            entry.name = if many_refs { format!("{m}@{ref_name}") } else { m.id().to_string() };
            entry.description = format!("{} on rig {}, run {run_id}", m.paper_name(), args.rig);
            entries.push(entry);
        }
    }
    let scenario = serde_json::json!({
        "rig": args.rig, "plan": args.plan, "methods": plan.methods, "references": plan.references,
        "seed": plan.seed, "duration_s": plan.duration_s, "version": env!("CARGO_PKG_VERSION"),
    });
    let intro = format!("Experiment on rig `{}`: methods {:?} on references {:?} (plan {}).", args.rig, plan.methods, plan.references, args.plan.display());
    write_comparison(&args.out, &entries, scenario, &intro, args.json)
}
