//! How robust each method is (`docs/MODEL.md` §12; beyond the paper): the
//! methods over a grid of plants that differ from the design, and the exact
//! PI inverse of `proposed-inverse` with a model identified from a plant
//! whose hysteresis is not the paper's.
//!
//! Everything here is the pure computation; the CLI's `report` draws it.

use crate::controller::ControllerConfig;
use crate::gains::{GainError, GainUpdate};
use crate::hysteresis::{Density, PiParams, midpoint_thresholds};
use crate::identify::{IdentifiedModel, IdentifyError, IdentifyOptions, identify, sweep_commands};
use crate::method::Method;
use crate::score::Scores;
use crate::sim::{SimError, open_loop, score_truth, simulate};
use crate::stability::{LinearLoop, OperatingPoint};
use crate::trajectory::Trajectory;
use crate::twin::TwinParams;

/// Frame delays of the grid (samples).
pub const DELAYS: [usize; 3] = [0, 1, 2];
/// Pneumatic lags of the grid (s).
pub const TAUS_S: [f64; 4] = [0.05, 0.1, 0.2, 0.3];
/// `K_s` of the controller over `K_s` of the twin. The controller keeps Table
/// 1's design (`K_s = 0.75` for the methods that consider hysteresis); the
/// twin's `K_s` is `0.75 / ratio`. Methods that do not consider hysteresis
/// divide by 1, so their own ratio is `ratio / 0.75`.
pub const RATIOS: [f64; 5] = [0.7, 0.85, 1.0, 1.15, 1.3];

/// One cell of the grid for one method.
#[derive(Debug, Clone, PartialEq)]
pub struct GridCell {
    /// The method.
    pub method: Method,
    /// Frame delay (samples).
    pub delay: usize,
    /// Pneumatic lag (s).
    pub tau_p_s: f64,
    /// Controller `K_s` / twin `K_s`.
    pub ratio: f64,
    /// RMSE against the twin's true angle (rad).
    pub rmse_rad: f64,
    /// Vibration index of the true angle, TV(theta) - TV(r) (rad).
    pub vibration_rad: f64,
    /// Largest pole magnitude of the linearised loop at zero error (§10).
    pub spectral_radius: f64,
}

/// The twin of one grid cell: the clean twin (no disturbance, no noise, so
/// one run per cell says everything) with the cell's delay, lag and `K_s`.
pub fn grid_twin(design_k_s: f64, delay: usize, tau_p_s: f64, ratio: f64) -> TwinParams {
    TwinParams { delay_samples: delay, tau_p_s, k_s: design_k_s / ratio, ..TwinParams::deterministic() }
}

/// Every method on every cell of the grid, on `reference` for `duration_s`.
pub fn grid(base: &ControllerConfig, reference: &Trajectory, duration_s: f64, methods: &[Method]) -> Result<Vec<GridCell>, SimError> {
    let design_k_s = base.gains.k_s();
    let mut out = Vec::with_capacity(methods.len() * DELAYS.len() * TAUS_S.len() * RATIOS.len());
    for &method in methods {
        let config = ControllerConfig { method, ..base.clone() };
        for delay in DELAYS {
            for tau_p_s in TAUS_S {
                for ratio in RATIOS {
                    let twin = grid_twin(design_k_s, delay, tau_p_s, ratio);
                    let samples = simulate(&config, &twin, reference, duration_s, 0)?;
                    let truth = score_truth(&samples);
                    let linear = LinearLoop::new(&config, tau_p_s, twin.k_s, delay, OperatingPoint::default());
                    out.push(GridCell {
                        method,
                        delay,
                        tau_p_s,
                        ratio,
                        rmse_rad: truth.rmse_rad,
                        vibration_rad: truth.vibration_rad,
                        spectral_radius: linear.spectral_radius(),
                    });
                }
            }
        }
    }
    Ok(out)
}

/// A plant whose hysteresis differs from the paper's: (id, description, model).
/// Every one has the twin's `K_s = 0.75`, so only the loop's shape differs.
pub fn model_error_plants(k_s: f64) -> Vec<(&'static str, &'static str, PiParams)> {
    let paper = Density::default();
    let shaped = |n: usize, weight: &dyn Fn(f64) -> f64| {
        let thresholds_pa = midpoint_thresholds(n, paper.h_max);
        let raw: Vec<f64> = thresholds_pa.iter().map(|&h| weight(h)).collect();
        let total: f64 = raw.iter().sum();
        PiParams { weights: raw.iter().map(|w| k_s * w / total).collect(), thresholds_pa }
    };
    let narrow = Density { alpha: paper.alpha * 10.0, ..paper };
    vec![
        ("paper", "the paper's density, 64 thresholds: the controller's own model", PiParams::paper(k_s, 64)),
        ("uniform", "equal weights on 64 thresholds", shaped(64, &|_| 1.0)),
        ("narrow", "the paper's density with alpha x 10: hysteresis in small thresholds", shaped(64, &|h| narrow.rho(h))),
        ("wide", "weights rising with the threshold, w ~ h: wide loops", shaped(64, &|h| h)),
        ("n16", "the paper's density on 16 thresholds", PiParams::paper(k_s, 16)),
        ("n256", "the paper's density on 256 thresholds", PiParams::paper(k_s, 256)),
    ]
}

/// One plant of the model-error study and what each controller model does on it.
#[derive(Debug, Clone)]
pub struct ModelErrorRow {
    /// Plant id.
    pub plant: &'static str,
    /// What the plant's hysteresis is.
    pub description: &'static str,
    /// The model `identify` fitted to a sweep of this plant.
    pub identified: IdentifiedModel,
    /// `proposed-inverse` with the plant's exact hysteresis (no model error).
    pub exact: Scores,
    /// `proposed-inverse` with the identified model.
    pub identified_run: Scores,
    /// `proposed-inverse` with the paper's density at `K_s = 0.75` (the default
    /// controller: the model error left uncorrected).
    pub paper_model: Scores,
    /// `proposed` (no inverse) with the default `K_s`.
    pub proposed: Scores,
}

/// Why the model-error study failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StudyError {
    /// A run could not be set up.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// Identification failed.
    #[error(transparent)]
    Identify(#[from] IdentifyError),
    /// An identified `K_s` the gains refuse.
    #[error(transparent)]
    Gain(#[from] GainError),
}

impl StudyError {
    /// Stable machine-readable code.
    pub fn code(&self) -> &'static str {
        match self {
            Self::Sim(e) => e.code(),
            Self::Identify(e) => e.code(),
            Self::Gain(e) => e.code(),
        }
    }
}

/// The model-error study: for each plant of [`model_error_plants`], sweep it
/// (the default sweep of `fingerlab sweep`, default noise and disturbance,
/// seed 1), identify a 64-threshold model as `fingerlab identify` does, then
/// run the staircase on the plant (`eval_twin` with the plant's hysteresis)
/// with each controller model; scores against the twin's truth.
pub fn model_error(base: &ControllerConfig, eval_twin: &TwinParams, reference: &Trajectory, duration_s: f64) -> Result<Vec<ModelErrorRow>, StudyError> {
    let k_s = eval_twin.k_s;
    let dt = base.dt_s;
    let commands = sweep_commands(&[15e3, 30e3, 45e3, 60e3], 20.0, dt);
    let mut rows = vec![];
    for (plant, description, hysteresis) in model_error_plants(k_s) {
        let sweep_twin = TwinParams { hysteresis: Some(hysteresis.clone()), ..TwinParams::default() };
        let sweep = open_loop(&sweep_twin, &commands, dt, 1)?;
        let u: Vec<f64> = sweep.iter().map(|s| s.command_pa).collect();
        let y: Vec<f64> = sweep.iter().map(|s| s.angle_rad).collect();
        let identified = identify(&base.finger, &u, &y, &IdentifyOptions::default())?;
        let plant_twin = TwinParams { hysteresis: Some(hysteresis.clone()), ..eval_twin.clone() };
        let run = |method: Method, model: PiParams, k_s: f64| -> Result<Scores, StudyError> {
            let gains = GainUpdate { k_s: Some(k_s), ..Default::default() }.apply(&base.gains)?;
            let config = ControllerConfig { method, gains, model, ..base.clone() };
            Ok(score_truth(&simulate(&config, &plant_twin, reference, duration_s, 0)?))
        };
        rows.push(ModelErrorRow {
            plant,
            description,
            exact: run(Method::ProposedInverse, hysteresis.clone(), hysteresis.k_s())?,
            identified_run: run(Method::ProposedInverse, identified.params(), identified.k_s)?,
            paper_model: run(Method::ProposedInverse, PiParams::paper(base.gains.k_s(), 64), base.gains.k_s())?,
            proposed: run(Method::Proposed, PiParams::paper(base.gains.k_s(), 64), base.gains.k_s())?,
            identified,
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_twins_and_plants_are_what_they_say() {
        let t = grid_twin(0.75, 2, 0.2, 1.25);
        assert_eq!((t.delay_samples, t.tau_p_s), (2, 0.2));
        assert!((t.k_s - 0.6).abs() < 1e-12 && t.noise_rad == 0.0 && t.disturbance.ou.is_none());
        let plants = model_error_plants(0.75);
        assert_eq!(plants.len(), 6);
        for (id, _, p) in &plants {
            assert!((p.k_s() - 0.75).abs() < 1e-12, "{id}");
        }
        assert_eq!(plants[4].2.thresholds_pa.len(), 16);
        assert_eq!(plants[5].2.thresholds_pa.len(), 256);
        // the wide plant puts more weight on its last threshold than its first, the paper's the reverse
        let (paper, wide) = (&plants[0].2.weights, &plants[3].2.weights);
        assert!(paper[0] > paper[63] && wide[0] < wide[63]);
    }
}
