//! `fingerlab export`: a recorded run from one of its forms to the other
//! (`crate::run_files`), losslessly. `--to mcap` writes `run.mcap` from
//! `samples.csv`, `manifest.json` and `events.jsonl`; `--to csv` writes those
//! three from a run MCAP. Both carry the same `f64`s, so CSV -> MCAP -> CSV
//! gives back the same `samples.csv`, byte for byte, and an equal manifest.
//! A CSV that would not come back byte for byte (extra columns, another
//! number spelling, CRLF) is refused rather than exported with a loss.

use std::path::{Path, PathBuf};

use crate::cli::{ExportArgs, ExportFormat};
use crate::failure::{Exit, Failure};
use crate::run_files::{self, EVENTS, Form, MANIFEST, MCAP, SAMPLES};

/// Runs the command.
pub fn run(args: &ExportArgs) -> Result<(), Failure> {
    match args.to {
        ExportFormat::Mcap => to_mcap(args),
        ExportFormat::Csv => to_csv(args),
    }
}

/// Refuses to write over `paths` that exist, unless `--force`.
fn check_free(paths: &[PathBuf], force: bool) -> Result<(), Failure> {
    let taken: Vec<String> = paths.iter().filter(|p| p.exists()).map(|p| p.display().to_string()).collect();
    if taken.is_empty() || force {
        return Ok(());
    }
    Err(Failure::refused(
        "export.exists",
        format!("{} already exist{}; give --force to overwrite, or --out DIR", taken.join(", "), if taken.len() == 1 { "s" } else { "" }),
    ))
}

fn to_mcap(args: &ExportArgs) -> Result<(), Failure> {
    let (form, csv) = run_files::locate(&args.run)?;
    if form == Form::Mcap {
        return Err(Failure::bad_file(
            &args.run,
            "export.no_csv",
            format!("no {SAMPLES} here to make an MCAP of (it is an MCAP already; --to csv goes the other way)"),
        ));
    }
    let text = crate::failure::read_text(&csv)?;
    let run = run_files::read_csv(&csv)?;
    let manifest = run.manifest_for("an MCAP")?;
    // lossless or not at all: the rows must give back this very file
    let canonical = fingerlab_proto::run_csv::rows_to_csv(&run.rows);
    if canonical != text {
        let (ours, theirs) = (canonical.split('\n'), text.split('\n'));
        let line = ours.clone().zip(theirs.clone()).position(|(a, b)| a != b).unwrap_or_else(|| ours.count().min(theirs.count()));
        return Err(Failure::bad_file(
            &csv,
            "export.not_lossless",
            format!(
                "line {}: not in the run CSV's own form (its {} columns in order, numbers in shortest form, LF line ends), \
                 so samples.csv would not come back byte for byte from an MCAP",
                line + 1,
                fingerlab_proto::run_csv::COLUMNS.len()
            ),
        ));
    }
    let out = args.out.clone().unwrap_or_else(|| run.folder()).join(MCAP);
    check_free(std::slice::from_ref(&out), args.force)?;
    let chunks = run_files::write_mcap(&out, manifest, &run.rows, &run.events)?;
    // verify, not assume: the file reads back to what it was made of
    let back = run_files::read_mcap(&out)?;
    if (back.manifest.as_ref(), &back.rows, &back.events) != (Some(manifest), &run.rows, &run.events) {
        return Err(Failure::new(Exit::Internal, "export.mismatch", format!("{} does not read back to the run it was written from", out.display())));
    }
    println!(
        "run {}: {} samples and {} events from {} written to {} ({chunks} chunks of at most {} s)",
        manifest.run_id,
        run.rows.len(),
        run.events.len(),
        csv.display(),
        out.display(),
        run_files::CHUNK_S
    );
    Ok(())
}

fn to_csv(args: &ExportArgs) -> Result<(), Failure> {
    let file = mcap_of(&args.run)?;
    let run = run_files::read_mcap(&file)?;
    let manifest = run.manifest_for("a run folder")?;
    if !run.complete {
        eprintln!("warning: {} was cut short (a crash?): exporting its samples up to its last complete chunk", file.display());
    }
    if run.frames > 0 {
        eprintln!("note: its {} camera frames stay in the MCAP: the CSV form holds samples, manifest and events", run.frames);
    }
    let dir = args.out.clone().unwrap_or_else(|| run.folder());
    let files = run_files::folder_files(manifest, &run.rows, &run.events)?;
    check_free(&files.iter().map(|(name, _)| dir.join(name)).collect::<Vec<_>>(), args.force)?;
    run_files::write_folder(&dir, &files)?;
    println!(
        "run {}: {} samples and {} events from {} written to {} ({SAMPLES}, {MANIFEST}, {EVENTS})",
        manifest.run_id,
        run.rows.len(),
        run.events.len(),
        file.display(),
        dir.display()
    );
    Ok(())
}

/// The MCAP of `run`: the file itself, or a folder's `run.mcap`.
fn mcap_of(run: &Path) -> Result<PathBuf, Failure> {
    if run.is_dir() {
        let file = run.join(MCAP);
        return if file.is_file() { Ok(file) } else { Err(Failure::bad_file(run, "export.no_mcap", format!("no {MCAP} in this folder to export from"))) };
    }
    match run_files::locate(run)? {
        (Form::Mcap, file) => Ok(file),
        (Form::Csv, _) => Err(Failure::bad_file(run, "export.no_mcap", "not a .mcap file (--to mcap goes the other way)")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_files::tests::run_folder;

    fn export(run: &Path, to: ExportFormat, out: Option<&Path>, force: bool) -> Result<(), Failure> {
        super::run(&ExportArgs { run: run.to_path_buf(), to, out: out.map(Path::to_path_buf), force })
    }

    #[test]
    fn csv_to_mcap_to_csv_gives_the_same_samples_byte_for_byte_and_an_equal_manifest() {
        let tmp = tempfile::tempdir().unwrap();
        let a = tmp.path().join("a");
        let (manifest, csv) = run_folder(&a, 4.0);
        export(&a, ExportFormat::Mcap, None, false).unwrap();
        assert!(a.join(MCAP).is_file(), "by default next to the CSV");
        let b = tmp.path().join("b");
        export(&a.join(MCAP), ExportFormat::Csv, Some(&b), false).unwrap();
        assert_eq!(std::fs::read_to_string(b.join(SAMPLES)).unwrap(), csv);
        assert_eq!(run_files::read_manifest(&b.join(MANIFEST)).unwrap(), manifest);
        let events = |d: &Path| run_files::read_events(&d.join(EVENTS), None).unwrap();
        assert_eq!(events(&b), events(&a));
        // and the folder's own MCAP back into it: refused, the files are there, unless --force
        let e = export(&a, ExportFormat::Csv, None, false).unwrap_err();
        assert_eq!((e.code.as_str(), e.exit), ("export.exists", Exit::Refused));
        export(&a, ExportFormat::Csv, None, true).unwrap();
        assert_eq!(std::fs::read_to_string(a.join(SAMPLES)).unwrap(), csv);
        assert_eq!(export(&a, ExportFormat::Mcap, None, false).unwrap_err().code, "export.exists");
    }

    #[test]
    fn what_cannot_be_exported_losslessly_is_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let a = tmp.path().join("a");
        let (_, csv) = run_folder(&a, 1.0);
        std::fs::write(a.join(SAMPLES), csv.replace('\n', "\r\n")).unwrap();
        let e = export(&a, ExportFormat::Mcap, None, false).unwrap_err();
        assert_eq!((e.code.as_str(), e.exit), ("export.not_lossless", Exit::BadFile));
        let longer = csv.replacen("\n0,", "\n0.0,", 1);
        assert_ne!(longer, csv);
        std::fs::write(a.join(SAMPLES), &longer).unwrap();
        assert!(export(&a, ExportFormat::Mcap, None, false).unwrap_err().message.contains("line 2: "));
        std::fs::write(a.join(SAMPLES), &csv).unwrap();
        std::fs::remove_file(a.join(MANIFEST)).unwrap();
        assert_eq!(export(&a, ExportFormat::Mcap, None, false).unwrap_err().code, "run.no_manifest");
        assert_eq!(export(&a, ExportFormat::Csv, None, false).unwrap_err().code, "export.no_mcap");
        assert_eq!(export(&tmp.path().join("nope"), ExportFormat::Mcap, None, false).unwrap_err().code, "run.not_found");
    }
}
