//! From command-line arguments to validated configurations: the edge where
//! every value is checked once, with the stable error codes of `fingerlab-control`.

use std::path::Path;

use fingerlab_control::identify::IdentifiedModel;
use fingerlab_control::twin::{DisturbanceParams, Twin};
use fingerlab_control::{ControllerConfig, Finger, GainUpdate, Gains, Method, PiParams, RegulatorParams, Scenario, Trajectory, TwinParams, U_MAX_PA};

use crate::cli::{ControlArgs, ReferenceArgs, TwinArgs};
use crate::failure::{Failure, read_text};

/// Longest run accepted (s): a day.
pub const MAX_DURATION_S: f64 = 86_400.0;

/// A named scenario (docs/MODEL.md §11).
pub fn scenario(id: &str) -> Result<Scenario, Failure> {
    Scenario::get(id).ok_or_else(|| Failure::refused("scenario.unknown", format!("unknown scenario '{id}'; the scenarios are {}", Scenario::ids().join(", "))))
}

/// Parses a method id.
pub fn method(id: &str) -> Result<Method, Failure> {
    id.parse::<Method>().map_err(|e| Failure::refused(e.code(), e.to_string()))
}

/// Parses `all` or `ID,ID,..`.
pub fn methods(list: &str) -> Result<Vec<Method>, Failure> {
    if list == "all" {
        return Ok(Method::ALL.to_vec());
    }
    let mut out = Vec::new();
    for id in list.split(',').map(str::trim) {
        let m = method(id)?;
        if !out.contains(&m) {
            out.push(m);
        }
    }
    Ok(out)
}

/// Loads an identified model file.
pub fn model(path: &Path) -> Result<IdentifiedModel, Failure> {
    IdentifiedModel::from_json(&read_text(path)?).map_err(|e| Failure::bad_file(path, e.code(), e))
}

/// The controller configuration for `method` from the flags.
pub fn controller(args: &ControlArgs, method: Method) -> Result<ControllerConfig, Failure> {
    let identified = args.model.as_deref().map(model).transpose()?;
    let update = GainUpdate { k: args.k, lambda: args.lambda, kp: args.kp, kd: args.kd, k_s: args.ks.or(identified.as_ref().map(|m| m.k_s)) };
    let gains = update.apply(&Gains::default()).map_err(|e| Failure::refused(e.code(), format!("--{}: {e}", flag_name(e.field()))))?;
    if !(args.dt.is_finite() && args.dt > 0.0 && args.dt <= 10.0) {
        return Err(Failure::refused("config.dt_out_of_range", format!("--dt {} s: the sample period must be in (0, 10] s", args.dt)));
    }
    let model = identified.map(|m| m.params()).unwrap_or_else(|| PiParams::paper(gains.k_s(), 64));
    Ok(ControllerConfig { finger: Finger::default(), gains, method, dt_s: args.dt, u_max_pa: U_MAX_PA, model })
}

fn flag_name(field: &str) -> &str {
    if field == "k_s" { "ks" } else { field }
}

/// The twin's parameters from the flags (checked by building a twin once).
pub fn twin(args: &TwinArgs, dt_s: f64) -> Result<TwinParams, Failure> {
    let disturbance = match args.disturbance.as_str() {
        "default" => DisturbanceParams::default(),
        "none" => DisturbanceParams::none(),
        file => {
            let path = Path::new(file);
            let text = read_text(path)?;
            serde_json::from_str::<DisturbanceParams>(&text)
                .map_err(|e| Failure::bad_file(path, "disturbance.invalid", format!("line {}, column {}: {e}", e.line(), e.column())))?
        }
    };
    let hysteresis = match &args.twin_model {
        Some(path) => Some(model(path)?.params()),
        None => None,
    };
    let params = TwinParams {
        k_s: args.twin_ks,
        tau_p_s: args.tau_p,
        noise_rad: args.noise_rad,
        delay_samples: args.delay_samples,
        disturbance,
        hysteresis,
        regulator: RegulatorParams {
            gain: args.regulator_gain,
            gain_drift_per_s: args.regulator_drift_per_s,
            offset_pa: args.regulator_offset_kpa * 1e3,
            dead_band_pa: args.regulator_dead_band_kpa * 1e3,
        },
        ..TwinParams::default()
    };
    Twin::new(&params, dt_s, 0).map_err(|e| Failure::refused(e.code(), e.to_string()))?;
    Ok(params)
}

/// The reference trajectory (preset or file, checked against the gains' limit)
/// and the run length.
pub fn reference(args: &ReferenceArgs, gains: &Gains) -> Result<(Trajectory, f64), Failure> {
    let trajectory = match Trajectory::preset(&args.reference) {
        Some(t) => t,
        None => {
            let path = Path::new(&args.reference);
            if !path.exists() {
                return Err(Failure::refused(
                    "reference.unknown",
                    format!("'{}' is neither a preset ({}) nor an existing file", args.reference, Trajectory::PRESETS.join(", ")),
                ));
            }
            let text = read_text(path)?;
            fingerlab_proto::trajectory::parse(&text, gains.reference_limit()).map_err(|e| Failure::bad_file(path, e.code(), &e))?
        }
    };
    if trajectory.max_angle() > gains.reference_limit() {
        return Err(Failure::refused(
            "trajectory.angle_out_of_range",
            format!(
                "the reference reaches {} rad, beyond {:.4} rad (min(pi, the convergence bound of docs/MODEL.md §4.3))",
                trajectory.max_angle(),
                gains.reference_limit()
            ),
        ));
    }
    let duration = args.duration.unwrap_or(trajectory.duration());
    if !(duration.is_finite() && duration > 0.0 && duration <= MAX_DURATION_S) {
        return Err(Failure::refused("config.duration_out_of_range", format!("--duration {duration} s: must be in (0, {MAX_DURATION_S}] s")));
    }
    Ok((trajectory, duration))
}
