//! `fingerlab upload`: a reference trajectory, validated here first, installed on a rig.

use crate::cli::UploadArgs;
use crate::failure::{Failure, read_text};
use crate::remote::{Remote, rig};
use fingerlab_control::Trajectory;
use fingerlab_proto::Command;
use std::path::Path;

use super::gains::gains_of;
use super::spinner;

/// `fingerlab upload`: checked here first (line and column), then sent.
pub fn upload(args: &UploadArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let keys = rig(&args.rig)?;
    let limit = gains_of(&remote.status(&keys)?)?.reference_limit();
    let (payload, points) = reference_payload(&args.reference, limit)?;
    let bar = spinner(format!("uploading {points} points to {}", args.rig));
    let reply = remote.command(&keys, Command::Reference, payload);
    bar.finish_and_clear();
    let data = reply?;
    println!("{}: reference installed, {} points, {} s, up to {} rad", args.rig, data["points"], data["duration_s"], data["max_angle_rad"]);
    Ok(())
}

/// A preset or file as a reference payload, validated against `limit` first.
pub fn reference_payload(reference: &str, limit: f64) -> Result<(Vec<u8>, usize), Failure> {
    if let Some(t) = Trajectory::preset(reference) {
        return Ok((fingerlab_proto::trajectory::to_json(&t).into_bytes(), t.len()));
    }
    let path = Path::new(reference);
    if !path.exists() {
        return Err(Failure::refused(
            "reference.unknown",
            format!("'{reference}' is neither a preset ({}) nor an existing file", Trajectory::PRESETS.join(", ")),
        ));
    }
    let text = read_text(path)?;
    let t = fingerlab_proto::trajectory::parse(&text, limit).map_err(|e| Failure::bad_file(path, e.code(), &e))?;
    Ok((text.into_bytes(), t.len()))
}
