//! Prandtl-Ishlinskii hysteresis (`docs/MODEL.md` §1; paper eqs. 1-7).
//!
//! Discrete time: every call to a `step` is one sample `k`. Inputs are in Pa.
//! The play model is written `H_p`, the stop model `H_s`; they satisfy
//! `H_p(u) = K_s u - H_s(u)` (eqs. 5-6), which is how the paper splits the
//! input hysteresis into a gain `K_s` and a bounded hysteresis part.
//!
//! Beyond the paper, [`PiModel::inverse`] gives the exact input that makes the
//! play model produce a wanted output from its current state.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Play operator `F_h` (eq. 1): `F_h(u)_k = max(u_k - h, min(u_k + h, F_h(u)_{k-1}))`.
///
/// Initial state `F_h(u)_{-1} = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlayOperator {
    /// Threshold `h >= 0` (Pa).
    pub h: f64,
    /// The last output `F_h(u)_{k-1}`.
    pub state: f64,
}

impl PlayOperator {
    /// A play operator at rest (state 0).
    pub fn new(h: f64) -> Self {
        Self { h, state: 0.0 }
    }

    /// One sample of eq. 1.
    #[inline]
    pub fn step(&mut self, u: f64) -> f64 {
        self.state = play(self.h, u, self.state);
        self.state
    }
}

/// The play recursion of eq. 1 as a plain function.
#[inline]
pub fn play(h: f64, u: f64, previous: f64) -> f64 {
    (u - h).max((u + h).min(previous))
}

/// Stop operator `E_h` by its direct recursion (eq. 3's companion):
/// `E_h(u)_k = min(h, max(-h, E_h(u)_{k-1} + u_k - u_{k-1}))`, `u_{-1} = 0`, `E_{-1} = 0`.
///
/// It equals `u_k - F_h(u)_k` (eq. 3) to rounding; the tests check both.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopOperator {
    /// Threshold `h >= 0` (Pa).
    pub h: f64,
    /// The last output `E_h(u)_{k-1}`.
    pub state: f64,
    /// The last input `u_{k-1}`.
    pub last_input: f64,
}

impl StopOperator {
    /// A stop operator at rest.
    pub fn new(h: f64) -> Self {
        Self { h, state: 0.0, last_input: 0.0 }
    }

    /// One sample of the direct stop recursion.
    #[inline]
    pub fn step(&mut self, u: f64) -> f64 {
        self.state = (self.state + u - self.last_input).max(-self.h).min(self.h);
        self.last_input = u;
        self.state
    }
}

/// The threshold density of Section 4.4: `rho(h) = exp(-alpha (h + beta)^2)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Density {
    /// `alpha` (Pa^-2).
    pub alpha: f64,
    /// `beta` (Pa).
    pub beta: f64,
    /// Upper end `H` of the threshold range (Pa).
    pub h_max: f64,
}

impl Default for Density {
    /// The paper's numbers read on a pascal scale (`docs/MODEL.md` §1.2).
    fn default() -> Self {
        Self { alpha: 1.904e-8, beta: 2.0e-4, h_max: 10_000.0 }
    }
}

impl Density {
    /// `rho(h)`.
    #[inline]
    pub fn rho(&self, h: f64) -> f64 {
        (-self.alpha * (h + self.beta).powi(2)).exp()
    }

    /// The raw integral of `rho` over `[0, H]` in closed form,
    /// `sqrt(pi)/(2 sqrt(alpha)) (erf(sqrt(alpha)(H + beta)) - erf(sqrt(alpha) beta))`
    /// (about 6095 for the paper's numbers).
    ///
    /// **D1** (`docs/MODEL.md` §1.2): this number is *not* used as `K_s`;
    /// the density only shapes the weights and `K_s` is identified separately.
    pub fn raw_integral(&self) -> f64 {
        let s = self.alpha.sqrt();
        std::f64::consts::PI.sqrt() / (2.0 * s) * (libm::erf(s * (self.h_max + self.beta)) - libm::erf(s * self.beta))
    }

    /// The midpoint-rule approximation of [`Density::raw_integral`] with `n` points.
    pub fn midpoint_integral(&self, n: usize) -> f64 {
        let dh = self.h_max / n as f64;
        midpoint_thresholds(n, self.h_max).iter().map(|&h| self.rho(h) * dh).sum()
    }

    /// Weights `w_i = K_s rho(h_i) / sum_j rho(h_j)` for the given thresholds.
    pub fn weights(&self, k_s: f64, thresholds: &[f64]) -> Vec<f64> {
        let total: f64 = thresholds.iter().map(|&h| self.rho(h)).sum();
        thresholds.iter().map(|&h| k_s * self.rho(h) / total).collect()
    }
}

/// Thresholds by the midpoint rule on `[0, H]`: `h_i = (i - 1/2) H / n`, i = 1..n.
pub fn midpoint_thresholds(n: usize, h_max: f64) -> Vec<f64> {
    (1..=n).map(|i| (i as f64 - 0.5) * h_max / n as f64).collect()
}

/// A Prandtl-Ishlinskii model as data: thresholds and weights (serialisable;
/// this is the hysteresis part of an identified model file, `docs/MODEL.md` §9).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PiParams {
    /// Thresholds `h_i` (Pa), non-negative and strictly increasing.
    pub thresholds_pa: Vec<f64>,
    /// Weights `w_i`, non-negative; their sum is `K_s`.
    pub weights: Vec<f64>,
}

impl PiParams {
    /// The paper's model: `n` midpoint thresholds on `[0, H]`, weights shaped by
    /// the default [`Density`] and scaled to sum to `k_s`.
    pub fn paper(k_s: f64, n: usize) -> Self {
        let density = Density::default();
        let thresholds_pa = midpoint_thresholds(n, density.h_max);
        let weights = density.weights(k_s, &thresholds_pa);
        Self { thresholds_pa, weights }
    }

    /// `K_s = sum_i w_i` (eq. 6).
    pub fn k_s(&self) -> f64 {
        self.weights.iter().sum()
    }
}

/// A malformed hysteresis model.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum HysteresisError {
    /// Thresholds and weights differ in length, or there are none.
    #[error("the model needs as many weights as thresholds, and at least one (got {thresholds} thresholds, {weights} weights)")]
    Shape {
        /// Number of thresholds.
        thresholds: usize,
        /// Number of weights.
        weights: usize,
    },
    /// A threshold is negative, not finite, or not above the previous one.
    #[error("threshold {index} is {value} Pa; thresholds must be finite, >= 0 and strictly increasing")]
    Threshold {
        /// Index of the offending threshold.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A weight is negative or not finite.
    #[error("weight {index} is {value}; weights must be finite and >= 0")]
    Weight {
        /// Index of the offending weight.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// All weights are zero, so `K_s = 0`.
    #[error("the weights sum to {0}; K_s must be > 0")]
    ZeroGain(f64),
}

impl HysteresisError {
    /// Stable machine-readable code.
    pub fn code(&self) -> &'static str {
        match self {
            Self::Shape { .. } => "model.shape",
            Self::Threshold { .. } => "model.threshold_invalid",
            Self::Weight { .. } => "model.weight_invalid",
            Self::ZeroGain(_) => "model.k_s_zero",
        }
    }
}

/// The play model `H_p(u)_k = sum_i w_i F_{h_i}(u)_k` (eq. 4) with its state.
///
/// All buffers are allocated at construction; [`PiModel::step`],
/// [`PiModel::peek`] and [`PiModel::inverse`] allocate nothing.
#[derive(Debug, Clone)]
pub struct PiModel {
    thresholds: Vec<f64>,
    weights: Vec<f64>,
    /// `F_{h_i}(u)_{k-1}` for each i.
    state: Vec<f64>,
    /// `u_{k-1}`.
    last_input: f64,
    /// Breakpoint scratch for the inverse: (breakpoint, weight).
    scratch: Vec<(f64, f64)>,
}

impl PiModel {
    /// Builds a model at rest from validated parameters.
    pub fn new(params: &PiParams) -> Result<Self, HysteresisError> {
        let PiParams { thresholds_pa, weights } = params;
        if thresholds_pa.is_empty() || thresholds_pa.len() != weights.len() {
            return Err(HysteresisError::Shape { thresholds: thresholds_pa.len(), weights: weights.len() });
        }
        for (index, &value) in thresholds_pa.iter().enumerate() {
            let increasing = index == 0 || value > thresholds_pa[index - 1];
            if !value.is_finite() || value < 0.0 || !increasing {
                return Err(HysteresisError::Threshold { index, value });
            }
        }
        for (index, &value) in weights.iter().enumerate() {
            if !value.is_finite() || value < 0.0 {
                return Err(HysteresisError::Weight { index, value });
            }
        }
        let k_s: f64 = weights.iter().sum();
        if k_s <= 0.0 {
            return Err(HysteresisError::ZeroGain(k_s));
        }
        let n = thresholds_pa.len();
        Ok(Self { thresholds: thresholds_pa.clone(), weights: weights.clone(), state: vec![0.0; n], last_input: 0.0, scratch: vec![(0.0, 0.0); n] })
    }

    /// The paper's model with gain `k_s` and `n` thresholds ([`PiParams::paper`]).
    ///
    /// # Panics
    /// If `k_s` is not a positive finite number or `n == 0`.
    pub fn paper(k_s: f64, n: usize) -> Self {
        Self::new(&PiParams::paper(k_s, n)).expect("paper model with k_s > 0 and n > 0")
    }

    /// The parameters of this model.
    pub fn params(&self) -> PiParams {
        PiParams { thresholds_pa: self.thresholds.clone(), weights: self.weights.clone() }
    }

    /// Thresholds (Pa).
    pub fn thresholds(&self) -> &[f64] {
        &self.thresholds
    }

    /// Weights.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// `K_s = sum_i w_i` (eq. 6).
    pub fn k_s(&self) -> f64 {
        self.weights.iter().sum()
    }

    /// Rescales the weights in place so that they sum to `k_s`, keeping the
    /// threshold distribution's shape and the operator states.
    ///
    /// # Panics
    /// If `k_s` is not a positive finite number.
    pub fn set_k_s(&mut self, k_s: f64) {
        assert!(k_s.is_finite() && k_s > 0.0, "K_s must be > 0");
        let factor = k_s / self.k_s();
        self.weights.iter_mut().for_each(|w| *w *= factor);
    }

    /// Back to rest: all operator states 0, last input 0 (`docs/MODEL.md` §5.3).
    pub fn reset(&mut self) {
        self.state.iter_mut().for_each(|s| *s = 0.0);
        self.last_input = 0.0;
    }

    /// The last input `u_{k-1}` (Pa).
    pub fn last_input(&self) -> f64 {
        self.last_input
    }

    /// The current output `H_p(u)_{k-1}` (Pa).
    pub fn output(&self) -> f64 {
        self.weights.iter().zip(&self.state).map(|(w, s)| w * s).sum()
    }

    /// The current stop-model output `H_s(u)_{k-1} = sum_i w_i (u_{k-1} - F_i)` (eqs. 3, 5).
    pub fn stop_output(&self) -> f64 {
        self.weights.iter().zip(&self.state).map(|(w, s)| w * (self.last_input - s)).sum()
    }

    /// One sample: applies input `u` (Pa), returns `H_p(u)_k` (Pa).
    #[inline]
    pub fn step(&mut self, u: f64) -> f64 {
        let mut out = 0.0;
        for ((s, &h), &w) in self.state.iter_mut().zip(&self.thresholds).zip(&self.weights) {
            *s = play(h, u, *s);
            out += w * *s;
        }
        self.last_input = u;
        out
    }

    /// The output input `u` would give now, without changing the state.
    #[inline]
    pub fn peek(&self, u: f64) -> f64 {
        self.state.iter().zip(&self.thresholds).zip(&self.weights).map(|((&s, &h), &w)| w * play(h, u, s)).sum()
    }

    /// The exact inverse (`docs/MODEL.md` §1.4, beyond the paper): the input
    /// `u` for which the next [`PiModel::step`] returns `target`.
    ///
    /// From the current state, `H_p` is a continuous, non-decreasing,
    /// piecewise-linear function of the next input with breakpoints at
    /// `F_i +- h_i`. Above the last input only the upper breakpoints matter
    /// (operator i starts to move at `F_i + h_i`), below it only the lower
    /// ones. The walk visits breakpoints in order from the last input and
    /// solves the linear piece that reaches `target`; on a flat piece it
    /// therefore returns the input nearest the previous one.
    ///
    /// The breakpoints are nearly always sorted already (the play outputs of
    /// a PI model are 1-Lipschitz in `h`), so the insertion sort is linear.
    pub fn inverse(&mut self, target: f64) -> f64 {
        let current = self.output();
        let u0 = self.last_input;
        if target == current {
            return u0;
        }
        let up = target > current;
        for (slot, ((&s, &h), &w)) in self.scratch.iter_mut().zip(self.state.iter().zip(&self.thresholds).zip(&self.weights)) {
            *slot = if up { (s + h, w) } else { (s - h, w) };
        }
        insertion_sort(&mut self.scratch, up);
        let delta = (target - current).abs();
        let (mut x, mut reached, mut slope) = (u0, 0.0_f64, 0.0_f64);
        for &(b, w) in &self.scratch {
            let gap = if up { b - x } else { x - b };
            if gap > 0.0 {
                let gain = slope * gap;
                if slope > 0.0 && reached + gain >= delta {
                    break;
                }
                reached += gain;
                x = b;
            }
            slope += w;
        }
        let rest = (delta - reached) / slope;
        if up { x + rest } else { x - rest }
    }
}

/// Sorts ascending (`ascending = true`) or descending by the first field;
/// linear on sorted input, allocation-free.
fn insertion_sort(v: &mut [(f64, f64)], ascending: bool) {
    for i in 1..v.len() {
        let mut j = i;
        while j > 0 && (if ascending { v[j - 1].0 > v[j].0 } else { v[j - 1].0 < v[j].0 }) {
            v.swap(j - 1, j);
            j -= 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn inputs() -> impl Strategy<Value = Vec<f64>> {
        prop::collection::vec(-20_000.0..80_000.0f64, 1..200)
    }

    proptest! {
        #[test]
        fn stop_equals_input_minus_play_and_direct_recursion(us in inputs(), h in 0.0..15_000.0f64) {
            let mut play_op = PlayOperator::new(h);
            let mut stop_op = StopOperator::new(h);
            for &u in &us {
                let f = play_op.step(u);
                let e = stop_op.step(u);
                let scale = u.abs().max(h).max(1.0);
                // eq. 3: E_h = u - F_h, and E_h + F_h = u
                prop_assert!(((u - f) - e).abs() <= 1e-9 * scale, "u {u} f {f} e {e}");
                prop_assert!((e + f - u).abs() <= 1e-9 * scale);
            }
        }

        #[test]
        fn play_model_is_ks_u_minus_stop_model(us in inputs(), k_s in 0.05..3.0f64, n in 1usize..100) {
            let params = PiParams::paper(k_s, n);
            let mut hp = PiModel::new(&params).unwrap();
            let mut stops: Vec<StopOperator> = params.thresholds_pa.iter().map(|&h| StopOperator::new(h)).collect();
            for &u in &us {
                let p = hp.step(u);
                // H_s from independent stop operators (direct recursion)
                let hs: f64 = stops.iter_mut().zip(&params.weights).map(|(s, w)| w * s.step(u)).sum();
                let rhs = k_s * u - hs;
                prop_assert!((p - rhs).abs() <= 1e-9 * p.abs().max(k_s * u.abs()).max(1.0), "{p} vs {rhs}");
                prop_assert!((hp.stop_output() - hs).abs() <= 1e-9 * hs.abs().max(1.0));
            }
        }

        #[test]
        fn inverse_is_exact(us in inputs(), k_s in 0.1..2.0f64, target in -10_000.0..70_000.0f64) {
            let mut hp = PiModel::paper(k_s, 64);
            for &u in &us { hp.step(u); }
            let u = hp.inverse(target);
            let got = hp.peek(u);
            prop_assert!((got - target).abs() <= 1e-9 * target.abs().max(1.0), "target {target} got {got}");
        }

        #[test]
        fn inverse_with_zero_weights_picks_nearest(us in inputs(), target in 0.0..50_000.0f64) {
            // identified models can have zero weights: flat pieces beyond the first
            let mut params = PiParams::paper(0.8, 16);
            for w in params.weights.iter_mut().step_by(3) { *w = 0.0; }
            let mut hp = PiModel::new(&params).unwrap();
            for &u in &us { hp.step(u); }
            let u = hp.inverse(target);
            prop_assert!((hp.peek(u) - target).abs() <= 1e-9 * target.abs().max(1.0));
            // nearest: a point a little closer to the last input misses the target
            let toward = u + (hp.last_input() - u) * 1e-3;
            if (u - hp.last_input()).abs() > 1.0 {
                prop_assert!((hp.peek(toward) - target).abs() > 1e-6);
            }
        }
    }

    #[test]
    fn inverse_on_flat_piece_returns_previous_input() {
        let mut hp = PiModel::paper(0.75, 64);
        for u in [0.0, 20_000.0, 30_000.0, 25_000.0] {
            hp.step(u);
        }
        let now = hp.output();
        assert_eq!(hp.inverse(now), 25_000.0);
    }

    #[test]
    fn raw_integral_check_value_and_midpoint_rule() {
        let d = Density::default();
        let raw = d.raw_integral();
        assert!((raw - 6095.0).abs() < 0.5, "raw integral {raw}");
        for n in [64, 100, 256] {
            let m = d.midpoint_integral(n);
            assert!((m - raw).abs() / raw < 1e-3, "n {n}: {m} vs {raw}");
        }
    }

    #[test]
    fn weights_sum_to_ks() {
        let p = PiParams::paper(0.75, 64);
        assert!((p.k_s() - 0.75).abs() < 1e-12);
        assert_eq!(p.thresholds_pa[0], 0.5 * 10_000.0 / 64.0);
    }

    #[test]
    fn malformed_models_are_refused() {
        let ok = PiParams::paper(1.0, 4);
        let mut bad = ok.clone();
        bad.weights.pop();
        assert_eq!(PiModel::new(&bad).unwrap_err().code(), "model.shape");
        let mut bad = ok.clone();
        bad.thresholds_pa[2] = bad.thresholds_pa[1];
        assert_eq!(PiModel::new(&bad).unwrap_err().code(), "model.threshold_invalid");
        let mut bad = ok.clone();
        bad.weights[0] = f64::NAN;
        assert_eq!(PiModel::new(&bad).unwrap_err().code(), "model.weight_invalid");
        let mut bad = ok;
        bad.weights.iter_mut().for_each(|w| *w = 0.0);
        assert_eq!(PiModel::new(&bad).unwrap_err().code(), "model.k_s_zero");
    }
}
