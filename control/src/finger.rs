//! The soft finger's static model (`docs/MODEL.md` §2; paper eqs. 22-28, Table 1).
//!
//! Pressure `p` (Pa) maps to the quasi-state `omega` (m) by `D^-1` (eq. 28) and
//! `omega` to the bending angle `theta` (rad) by `N` (eq. 27). All in SI units.

use serde::{Deserialize, Serialize};

/// Geometry and material of the finger (paper Table 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FingerParams {
    /// Channel radius `a` (m).
    pub a_m: f64,
    /// Rubber thickness `b` (m).
    pub b_m: f64,
    /// Initial length `L0` (m).
    pub l0_m: f64,
    /// Young's modulus `E0` (Pa).
    pub e0_pa: f64,
}

impl Default for FingerParams {
    /// The paper's Table 1 values.
    fn default() -> Self {
        Self { a_m: 1.0e-3, b_m: 0.15e-3, l0_m: 1.35e-2, e0_pa: 3.0e6 }
    }
}

/// The finger model with its derived constants precomputed.
///
/// `theta = N(D^-1(p)) = N(gamma p)` is the finger's static map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Finger {
    params: FingerParams,
    gamma: f64,
    c: f64,
    l0_over_b: f64,
}

impl Default for Finger {
    fn default() -> Self {
        Self::new(FingerParams::default())
    }
}

impl Finger {
    /// Builds the model and its constants `gamma`, `c`, `L0/b`.
    pub fn new(params: FingerParams) -> Self {
        let FingerParams { a_m: a, b_m: b, l0_m: l0, e0_pa: e0 } = params;
        let r = a + b / 2.0;
        // eq. 26
        let gamma = (4.0 * a.powi(3) + 3.0 * std::f64::consts::PI * a * a * b) / (6.0 * r * b * e0);
        let c = 2.0 * r + b * std::f64::consts::PI;
        Self { params, gamma, c, l0_over_b: l0 / b }
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> FingerParams {
        self.params
    }

    /// Representative radius `R = a + b/2` (m), Table 1.
    pub fn r(&self) -> f64 {
        self.params.a_m + self.params.b_m / 2.0
    }

    /// `gamma` (m/Pa), eq. 26.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// `c = 2R + b pi` (m), the constant of eq. 27.
    pub fn c(&self) -> f64 {
        self.c
    }

    /// `D^-1(p) = gamma p` (eq. 28): pressure (Pa) to quasi-state omega (m).
    #[inline]
    pub fn d_inv(&self, p_pa: f64) -> f64 {
        self.gamma * p_pa
    }

    /// `N(omega) = (L0/b) omega / (omega + c)` (eq. 27): quasi-state (m) to angle (rad).
    ///
    /// **D2** (`docs/MODEL.md` §2.1): this form is rebuilt from the paper's
    /// legible symbols; it matches operator A of eq. 31. It lives here only.
    #[inline]
    pub fn n(&self, omega_m: f64) -> f64 {
        self.l0_over_b * omega_m / (omega_m + self.c)
    }

    /// `N^-1(y) = c b y / (L0 - b y)` (inverse of eq. 27), for `y < L0/b`.
    ///
    /// **D4** (`docs/MODEL.md` §2.2): the angle is clamped just below the asymptote `L0/b` (90 rad for Table 1),
    /// far outside any reachable angle, so that a wild measurement cannot give
    /// an infinite or negative quasi-state.
    #[inline]
    pub fn n_inv(&self, y_rad: f64) -> f64 {
        let y = y_rad.min(self.l0_over_b * (1.0 - 1e-9));
        self.c * y / (self.l0_over_b - y)
    }

    /// The static map `theta = N(gamma p)` (rad) from pressure (Pa).
    #[inline]
    pub fn theta(&self, p_pa: f64) -> f64 {
        self.n(self.d_inv(p_pa))
    }

    /// The pressure (Pa) that bends the finger to `theta` (rad) statically.
    #[inline]
    pub fn pressure_for(&self, theta_rad: f64) -> f64 {
        self.n_inv(theta_rad) / self.gamma
    }

    /// The asymptote `L0/b` (rad) where `N^-1` is undefined.
    pub fn angle_asymptote(&self) -> f64 {
        self.l0_over_b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs()
    }

    #[test]
    fn check_values_of_section_2() {
        let f = Finger::default();
        assert!((f.r() - 1.075e-3).abs() < 1e-15);
        assert!(close(f.gamma(), 1.865191e-9, 1e-6), "gamma {}", f.gamma());
        assert!(close(f.c(), 2.621239e-3, 1e-6), "c {}", f.c());
        assert!((f.theta(25e3) - 1.573046).abs() < 5e-7, "{}", f.theta(25e3));
        assert!((f.theta(60e3) - 3.685136).abs() < 5e-7, "{}", f.theta(60e3));
        assert!((f.pressure_for(std::f64::consts::PI) / 1e3 - 50.83).abs() < 5e-3);
        assert!(close(f.n_inv(1.0), 2.945212e-5, 1e-6), "{}", f.n_inv(1.0));
        assert!((f.angle_asymptote() - 90.0).abs() < 1e-12);
    }

    #[test]
    fn n_inv_inverts_n() {
        let f = Finger::default();
        for i in 0..=100 {
            let omega = i as f64 * 1e-6;
            assert!((f.n_inv(f.n(omega)) - omega).abs() <= 1e-12 * omega.max(1e-9));
        }
    }
}
