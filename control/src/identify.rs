//! Identifying `K_s` and the hysteresis weights (`docs/MODEL.md` §9; paper Fig. 8).
//!
//! From a run of slow triangular pressure sweeps, each measured angle is
//! mapped back to an effective pressure `p = N^-1(theta) / gamma`; the weights
//! of `H_p` are then fitted by non-negative least squares over the play
//! operators' outputs, and `K_s` is their sum.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::finger::Finger;
use crate::hysteresis::{Density, HysteresisError, PiModel, PiParams, midpoint_thresholds, play};

/// How to fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentifyOptions {
    /// Number of thresholds `n`.
    pub n_thresholds: usize,
    /// Upper end `H` of the thresholds (Pa).
    pub h_max_pa: f64,
    /// Largest delay (samples) between a command and the angle it causes
    /// that the fit tries; the best one is kept.
    pub max_lag_samples: usize,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        Self { n_thresholds: 64, h_max_pa: Density::default().h_max, max_lag_samples: 5 }
    }
}

/// An identified hysteresis model, as saved to and loaded from `MODEL.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdentifiedModel {
    /// Always 1.
    pub schema: u32,
    /// `K_s = sum_i w_i`.
    pub k_s: f64,
    /// Thresholds `h_i` (Pa).
    pub thresholds_pa: Vec<f64>,
    /// Weights `w_i`.
    pub weights: Vec<f64>,
    /// RMS of the fit residual in effective pressure (kPa).
    pub fit_rmse_kpa: f64,
    /// The command-to-angle delay the fit chose (samples).
    pub lag_samples: usize,
    /// Samples used.
    pub samples: usize,
}

impl IdentifiedModel {
    /// The hysteresis part as [`PiParams`].
    pub fn params(&self) -> PiParams {
        PiParams { thresholds_pa: self.thresholds_pa.clone(), weights: self.weights.clone() }
    }

    /// Reads and checks a model file's text.
    pub fn from_json(text: &str) -> Result<Self, IdentifyError> {
        let m: Self = serde_json::from_str(text).map_err(|e| IdentifyError::File(e.to_string()))?;
        if m.schema != 1 {
            return Err(IdentifyError::File(format!("schema {} is not supported; this version reads schema 1", m.schema)));
        }
        let model = PiModel::new(&m.params()).map_err(IdentifyError::Model)?;
        if (model.k_s() - m.k_s).abs() > 1e-6 * m.k_s.abs().max(1.0) {
            return Err(IdentifyError::File(format!("k_s = {} but the weights sum to {}", m.k_s, model.k_s())));
        }
        Ok(m)
    }

    /// The file text.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("model serialises")
    }
}

/// Why identification failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum IdentifyError {
    /// Too few samples for the number of weights.
    #[error("{samples} samples cannot fit {weights} weights; record a longer sweep")]
    TooFewSamples {
        /// Samples given.
        samples: usize,
        /// Weights wanted.
        weights: usize,
    },
    /// Commands and angles differ in length, or hold a non-finite value.
    #[error("bad data: {0}")]
    Data(String),
    /// The fit found no positive weight (the sweep never moved the finger).
    #[error("the fit found no hysteresis gain (all weights zero); did the sweep reach the finger?")]
    NoGain,
    /// A model file that cannot be read.
    #[error("model file: {0}")]
    File(String),
    /// A model file whose hysteresis is malformed.
    #[error("model file: {0}")]
    Model(HysteresisError),
}

impl IdentifyError {
    /// Stable machine-readable code.
    pub fn code(&self) -> &'static str {
        match self {
            Self::TooFewSamples { .. } => "identify.too_few_samples",
            Self::Data(_) => "identify.bad_data",
            Self::NoGain => "identify.no_gain",
            Self::File(_) => "model.file_invalid",
            Self::Model(e) => e.code(),
        }
    }
}

/// Non-negative least squares, `min ||A x - b||` subject to `x >= 0`, by the
/// active-set method of Lawson and Hanson (Solving Least Squares Problems, 1974, ch. 23).
pub fn nnls(a: &DMatrix<f64>, b: &DVector<f64>) -> DVector<f64> {
    let n = a.ncols();
    let mut x = DVector::zeros(n);
    let mut passive = vec![false; n];
    let tol = 10.0 * f64::EPSILON * a.abs().column_sum().max() * a.nrows().max(n) as f64;
    let max_outer = 3 * n + 10;
    let gradient = |x: &DVector<f64>| a.transpose() * (b - a * x);
    let mut w = gradient(&x);
    for _ in 0..max_outer {
        let candidate = (0..n).filter(|&j| !passive[j]).max_by(|&i, &j| w[i].total_cmp(&w[j]));
        let Some(t) = candidate.filter(|&j| w[j] > tol) else { break };
        passive[t] = true;
        loop {
            let cols: Vec<usize> = (0..n).filter(|&j| passive[j]).collect();
            let s_p = least_squares(&a.select_columns(&cols), b);
            if s_p.iter().all(|&v| v > 0.0) {
                for (k, &j) in cols.iter().enumerate() {
                    x[j] = s_p[k];
                }
                break;
            }
            // step from x toward s as far as feasibility allows
            let mut alpha = f64::INFINITY;
            for (k, &j) in cols.iter().enumerate() {
                if s_p[k] <= 0.0 {
                    alpha = alpha.min(x[j] / (x[j] - s_p[k]));
                }
            }
            for (k, &j) in cols.iter().enumerate() {
                x[j] += alpha * (s_p[k] - x[j]);
                if x[j] <= tol {
                    x[j] = 0.0;
                    passive[j] = false;
                }
            }
            if !passive.iter().any(|&p| p) {
                break;
            }
        }
        w = gradient(&x);
    }
    x
}

fn least_squares(a: &DMatrix<f64>, b: &DVector<f64>) -> DVector<f64> {
    let svd = a.clone().svd(true, true);
    let eps = f64::EPSILON * a.nrows().max(a.ncols()) as f64 * svd.singular_values.max();
    svd.solve(b, eps).expect("SVD with both factors computed solves")
}

/// The play-operator regressors `F_{h_i}(u)_k` (one column per threshold).
fn play_matrix(commands_pa: &[f64], thresholds: &[f64]) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(commands_pa.len(), thresholds.len());
    for (i, &h) in thresholds.iter().enumerate() {
        let mut state = 0.0;
        for (k, &u) in commands_pa.iter().enumerate() {
            state = play(h, u, state);
            m[(k, i)] = state;
        }
    }
    m
}

/// Fits the PI weights to a sweep: `commands_pa[k]` applied at sample k,
/// `angles_rad[k]` measured at sample k.
pub fn identify(finger: &Finger, commands_pa: &[f64], angles_rad: &[f64], options: &IdentifyOptions) -> Result<IdentifiedModel, IdentifyError> {
    if commands_pa.len() != angles_rad.len() {
        return Err(IdentifyError::Data(format!("{} commands but {} angles", commands_pa.len(), angles_rad.len())));
    }
    if let Some(k) = commands_pa.iter().chain(angles_rad).position(|v| !v.is_finite()) {
        return Err(IdentifyError::Data(format!("value {k} is not finite")));
    }
    let n = options.n_thresholds;
    let rows = commands_pa.len().saturating_sub(options.max_lag_samples);
    if n == 0 || rows < 4 * n {
        return Err(IdentifyError::TooFewSamples { samples: commands_pa.len(), weights: n });
    }
    let thresholds = midpoint_thresholds(n, options.h_max_pa);
    let full = play_matrix(commands_pa, &thresholds);
    let p_eff: Vec<f64> = angles_rad.iter().map(|&y| finger.pressure_for(y)).collect();
    // the angle at k answers the commands up to k - lag; fit rows k >= max_lag
    let start = options.max_lag_samples;
    let system = |lag: usize| {
        let a = full.rows(start - lag, rows).into_owned();
        let b = DVector::from_iterator(rows, p_eff[start..start + rows].iter().copied());
        (a, b)
    };
    let residual = |a: &DMatrix<f64>, b: &DVector<f64>, x: &DVector<f64>| (b - a * x).norm();
    let lag = (0..=options.max_lag_samples)
        .map(|lag| {
            let (a, b) = system(lag);
            let x = least_squares(&a, &b);
            (lag, residual(&a, &b, &x))
        })
        .min_by(|p, q| p.1.total_cmp(&q.1))
        .map(|(lag, _)| lag)
        .unwrap_or(0);
    let (a, b) = system(lag);
    let w = nnls(&a, &b);
    let k_s: f64 = w.iter().sum();
    if k_s <= 0.0 {
        return Err(IdentifyError::NoGain);
    }
    let fit_rmse_kpa = residual(&a, &b, &w) / (rows as f64).sqrt() / 1e3;
    Ok(IdentifiedModel { schema: 1, k_s, thresholds_pa: thresholds, weights: w.iter().copied().collect(), fit_rmse_kpa, lag_samples: lag, samples: rows })
}

/// The sweep command: for each amplitude, a slow triangle 0 -> A -> 0 with
/// ramps of `ramp_s` seconds, sampled every `dt_s`, then `ramp_s` at 0.
pub fn sweep_commands(amplitudes_pa: &[f64], ramp_s: f64, dt_s: f64) -> Vec<f64> {
    let per_ramp = (ramp_s / dt_s).round().max(1.0) as usize;
    let mut out = Vec::new();
    for &amp in amplitudes_pa {
        out.extend((0..per_ramp).map(|k| amp * k as f64 / per_ramp as f64));
        out.extend((0..per_ramp).map(|k| amp * (1.0 - k as f64 / per_ramp as f64)));
    }
    out.extend(std::iter::repeat_n(0.0, per_ramp));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nnls_matches_a_known_solution_and_stays_non_negative() {
        // b = A x* with x* >= 0 (some zeros): recovered exactly
        let a = DMatrix::from_fn(30, 5, |i, j| ((i * 7 + j * 3) % 11) as f64 + (i as f64 * 0.1 + j as f64).sin());
        let x_true = DVector::from_vec(vec![1.0, 0.0, 2.5, 0.0, 0.3]);
        let b = &a * &x_true;
        let x = nnls(&a, &b);
        assert!((x - x_true).norm() < 1e-9);
        // a target that wants a negative weight gets 0 there
        let b2 = &a * DVector::from_vec(vec![1.0, -2.0, 0.5, 0.0, 0.0]);
        let x2 = nnls(&a, &b2);
        assert!(x2.iter().all(|&v| v >= 0.0));
    }

    #[test]
    fn model_file_round_trip_and_checks() {
        let p = PiParams::paper(0.8, 8);
        let m = IdentifiedModel {
            schema: 1,
            k_s: p.k_s(),
            thresholds_pa: p.thresholds_pa.clone(),
            weights: p.weights.clone(),
            fit_rmse_kpa: 0.1,
            lag_samples: 2,
            samples: 100,
        };
        assert_eq!(IdentifiedModel::from_json(&m.to_json()).unwrap(), m);
        let mut bad = m.clone();
        bad.k_s = 2.0;
        assert_eq!(IdentifiedModel::from_json(&bad.to_json()).unwrap_err().code(), "model.file_invalid");
        let mut bad = m;
        bad.weights[0] = -1.0;
        assert_eq!(IdentifiedModel::from_json(&bad.to_json()).unwrap_err().code(), "model.weight_invalid");
        assert_eq!(IdentifiedModel::from_json("{").unwrap_err().code(), "model.file_invalid");
    }
}
