//! `fingerlab replay`: a recorded run (its folder's CSV or its MCAP) played
//! again, either on zenoh as the rig published it live ([`live`]), or on the
//! digital twin with the run's own settings, through `fingerlab sim`'s code,
//! and compared with the recording ([`twin`]).

pub mod live;
pub mod twin;

use crate::cli::ReplayArgs;
use crate::failure::Failure;

/// Runs the command.
pub fn run(args: &ReplayArgs) -> Result<(), Failure> {
    if args.twin { twin::rerun(args) } else { live::play(args) }
}
