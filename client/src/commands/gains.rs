//! `fingerlab gains`: a rig's controller gains, read or changed.

use crate::cli::GainsArgs;
use crate::failure::{Exit, Failure};
use crate::remote::{Remote, rig};
use fingerlab_control::{GainUpdate, Gains};
use fingerlab_proto::Command;
use serde_json::{Value, json};

/// The gains a status reports.
pub(crate) fn gains_of(status: &Value) -> Result<Gains, Failure> {
    let g = &status["gains"];
    let f = |k: &str| g[k].as_f64().ok_or_else(|| Failure::new(Exit::Internal, "rig.bad_reply", format!("status has no gains.{k}")));
    Gains::new(f("k")?, f("lambda")?, f("kp")?, f("kd")?, f("k_s")?).map_err(|e| Failure::new(Exit::Internal, "rig.bad_reply", e.to_string()))
}

/// `fingerlab gains`.
pub fn gains(args: &GainsArgs) -> Result<(), Failure> {
    let update = GainUpdate { k: args.k, lambda: args.lambda, kp: args.kp, kd: args.kd, k_s: args.ks };
    if update == GainUpdate::default() {
        return Err(Failure::refused("gains.empty", "give at least one of --k, --lambda, --kp, --kd, --ks"));
    }
    // the bounds of docs/MODEL.md §4, checked before anything is sent
    update.apply(&Gains::default()).map_err(|e| Failure::refused(e.code(), format!("--{}: {e}", if e.field() == "k_s" { "ks" } else { e.field() })))?;
    let remote = Remote::connect(&args.remote)?;
    let mut payload = serde_json::to_value(update).unwrap_or_default();
    payload["schema"] = json!(1);
    if let Some(m) = payload.as_object_mut() {
        m.retain(|_, v| !v.is_null());
    }
    let g = remote.command(&rig(&args.rig)?, Command::Gains, payload.to_string().into_bytes())?;
    println!("{}: gains K {} lambda {} Kp {} Kd {} K_s {}", args.rig, g["k"], g["lambda"], g["kp"], g["kd"], g["k_s"]);
    Ok(())
}
