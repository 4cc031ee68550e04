//! `fingerlab method`: the rig's control method switched (bumpless).

use crate::cli::MethodArgs;
use crate::failure::Failure;
use crate::remote::{Remote, rig};
use fingerlab_proto::Command;
use serde_json::json;

/// `fingerlab method`.
pub fn method(args: &MethodArgs) -> Result<(), Failure> {
    let m = crate::setup::method(&args.method)?;
    let remote = Remote::connect(&args.remote)?;
    remote.command(&rig(&args.rig)?, Command::Method, json!({"schema": 1, "method": m}).to_string().into_bytes())?;
    println!("{}: method {m}", args.rig);
    Ok(())
}
