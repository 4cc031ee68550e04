//! `fingerlab runs` and `fingerlab fetch`: a rig's recorded runs, listed and downloaded.

use crate::cli::{FetchArgs, RigArgs};
use crate::failure::{Failure, write_file};
use crate::remote::{Remote, rig};
use fingerlab_proto::Keys;
use serde_json::Value;
use std::path::Path;

use super::{print_json, spinner};

/// `fingerlab runs`.
pub fn runs(args: &RigArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let list = remote.query(&rig(&args.rig)?.runs(), None, false)?;
    if args.json {
        print_json(&list);
        return Ok(());
    }
    let runs = list.as_array().cloned().unwrap_or_default();
    if runs.is_empty() {
        println!("{}: no runs recorded", args.rig);
    }
    for r in runs {
        println!(
            "{}  {:<18} {:<11} {:>7} samples  {}",
            r["run_id"].as_str().unwrap_or("?"),
            r["method"].as_str().unwrap_or("?"),
            r["status"].as_str().unwrap_or("?"),
            r["samples"],
            r["label"].as_str().unwrap_or("")
        );
    }
    Ok(())
}

/// Downloads one run into `<out>/<run_id>/`; returns that folder.
pub fn fetch_run(remote: &Remote, keys: &Keys, run_id: &str, out: &Path) -> Result<std::path::PathBuf, Failure> {
    let manifest = remote.query(&keys.run(run_id), None, false)?;
    let bar = spinner(format!("fetching {} samples of {run_id}", manifest["samples"]));
    let csv = remote.get_raw(&keys.run_samples(run_id), None, false);
    bar.finish_and_clear();
    let csv = csv?;
    if csv.first() == Some(&b'{') {
        // a refusal comes back as JSON
        let v: Value = serde_json::from_slice(&csv).unwrap_or_default();
        return Err(Failure::refused(v["code"].as_str().unwrap_or("runs.error"), v["message"].as_str().unwrap_or("refused").to_string()));
    }
    let dir = out.join(run_id);
    write_file(&dir.join("samples.csv"), &csv)?;
    write_file(&dir.join("manifest.json"), serde_json::to_string_pretty(&manifest).unwrap_or_default())?;
    Ok(dir)
}

/// `fingerlab fetch`.
pub fn fetch(args: &FetchArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let dir = fetch_run(&remote, &rig(&args.rig)?, &args.run, &args.out)?;
    println!("{}: run {} written to {}", args.rig, args.run, dir.display());
    Ok(())
}
