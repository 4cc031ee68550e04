//! `fingerlab estop`: the emergency stop.

use crate::cli::RigArgs;
use crate::failure::Failure;
use crate::remote::{Remote, rig};
use fingerlab_proto::Command;

/// `fingerlab estop`.
pub fn estop(args: &RigArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    remote.command(&rig(&args.rig)?, Command::Estop, br#"{"schema":1}"#.to_vec())?;
    println!("{}: EMERGENCY STOP sent: command 0 kPa, run stopped", args.rig);
    Ok(())
}
