//! `fingerlab lease`: acquire, renew, release or take over a rig's control
//! lease (`cmd/lease`), and say who holds it afterwards.

use fingerlab_proto::Command;
use serde_json::json;

use crate::cli::LeaseArgs;
use crate::failure::Failure;
use crate::remote::{Remote, rig};

/// `fingerlab lease RIG ACTION`.
pub fn run(args: &LeaseArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let keys = rig(&args.rig)?;
    remote.command(&keys, Command::Lease, json!({"schema": 1, "action": args.action}).to_string().into_bytes())?;
    let status = remote.status(&keys)?;
    match status["lease"]["description"].as_str() {
        Some(holder) if args.action != "release" => println!("{}: lease {}: held by {holder}", args.rig, args.action),
        Some(holder) => println!("{}: released; the lease is held by {holder}", args.rig),
        None => println!("{}: lease {}: nobody holds control now", args.rig, args.action),
    }
    Ok(())
}
