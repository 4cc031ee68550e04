//! Pressure-side disturbances: a faulty pressure regulator in front of the
//! twin's pneumatic chain (`docs/MODEL.md` §7.2).
//!
//! The paper attributes its output disturbance to a poor pressure regulator
//! and models it as an output disturbance `Delta_d` (Fig. 5). This module
//! puts the fault where it happens instead, between the command and the
//! input hysteresis, so that the methods can be compared under a disturbance
//! the RCF design does not assume:
//!
//! `p_set,k = stick(max(0, g(t_k) u_k + offset))`, with
//! `g(t) = max(0, gain + gain_drift_per_s t)`.
//!
//! `stick` is a sticking valve: its output stays where it stuck until the
//! set-point moves more than `dead_band_pa` away, then jumps to it (stick-slip,
//! not backlash: backlash would be one more play operator, which the PI model
//! of §1 already holds). A healthy regulator (the default) passes the command
//! through unchanged, to the bit.

use serde::{Deserialize, Serialize};

/// A faulty regulator's parameters; the default is a healthy one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RegulatorParams {
    /// The regulator's gain at t = 0 (1 = healthy), >= 0.
    pub gain: f64,
    /// How fast the gain drifts (1/s): `g(t) = max(0, gain + gain_drift_per_s t)`.
    pub gain_drift_per_s: f64,
    /// A constant error added to the set-point (Pa).
    pub offset_pa: f64,
    /// Dead band of a sticking valve (Pa), >= 0; 0 = no sticking.
    pub dead_band_pa: f64,
}

impl Default for RegulatorParams {
    fn default() -> Self {
        Self { gain: 1.0, gain_drift_per_s: 0.0, offset_pa: 0.0, dead_band_pa: 0.0 }
    }
}

impl RegulatorParams {
    /// Whether the regulator passes the command through unchanged.
    pub fn is_healthy(&self) -> bool {
        *self == Self::default()
    }

    /// The first parameter outside its range: (field, value, what is allowed).
    pub fn invalid(&self) -> Option<(&'static str, f64, &'static str)> {
        let checks = [
            ("regulator.gain", self.gain, self.gain >= 0.0, "must be >= 0"),
            ("regulator.gain_drift_per_s", self.gain_drift_per_s, true, "must be finite"),
            ("regulator.offset_pa", self.offset_pa, true, "must be finite"),
            ("regulator.dead_band_pa", self.dead_band_pa, self.dead_band_pa >= 0.0, "must be >= 0"),
        ];
        checks.into_iter().find(|&(_, v, ok, _)| !(v.is_finite() && ok)).map(|(name, v, _, allowed)| (name, v, allowed))
    }
}

/// The regulator with its state (where the valve stuck).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Regulator {
    params: RegulatorParams,
    stuck_pa: f64,
}

impl Regulator {
    /// A regulator at rest (output 0 Pa).
    pub fn new(params: RegulatorParams) -> Self {
        Self { params, stuck_pa: 0.0 }
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.stuck_pa = 0.0;
    }

    /// The regulator's gain at time `t_s`.
    #[inline]
    pub fn gain_at(&self, t_s: f64) -> f64 {
        (self.params.gain + self.params.gain_drift_per_s * t_s).max(0.0)
    }

    /// The set-point pressure (Pa) the chain receives for command `u_pa` at `t_s`:
    /// gain, then offset, then no pressure below 0, then the valve (**D11**, §7.2).
    #[inline]
    pub fn step(&mut self, u_pa: f64, t_s: f64) -> f64 {
        if self.params.is_healthy() {
            return u_pa;
        }
        let wanted = (self.gain_at(t_s) * u_pa + self.params.offset_pa).max(0.0);
        if (wanted - self.stuck_pa).abs() > self.params.dead_band_pa {
            self.stuck_pa = wanted;
        }
        self.stuck_pa
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn healthy_passes_through() {
        let mut r = Regulator::new(RegulatorParams::default());
        for u in [0.0, 12_345.678, 60_000.0, -1.0] {
            assert_eq!(r.step(u, 3.0), u);
        }
    }

    #[test]
    fn gain_drifts_and_offset_adds() {
        let p = RegulatorParams { gain: 0.9, gain_drift_per_s: -0.01, offset_pa: 2_000.0, dead_band_pa: 0.0 };
        let mut r = Regulator::new(p);
        assert!((r.step(10_000.0, 0.0) - 11_000.0).abs() < 1e-9);
        assert!((r.step(10_000.0, 30.0) - (0.6 * 10_000.0 + 2_000.0)).abs() < 1e-9);
        // the gain never goes below 0, and no pressure below 0 comes out
        assert_eq!(r.gain_at(1_000.0), 0.0);
        let mut neg = Regulator::new(RegulatorParams { offset_pa: -5_000.0, ..Default::default() });
        assert_eq!(neg.step(1_000.0, 0.0), 0.0);
    }

    #[test]
    fn a_sticking_valve_holds_then_jumps() {
        let mut r = Regulator::new(RegulatorParams { dead_band_pa: 1_000.0, ..Default::default() });
        assert_eq!(r.step(900.0, 0.0), 0.0, "inside the band from rest: stuck at 0");
        assert_eq!(r.step(1_500.0, 0.1), 1_500.0, "beyond the band: jumps to the set-point");
        assert_eq!(r.step(2_400.0, 0.2), 1_500.0);
        assert_eq!(r.step(600.0, 0.3), 1_500.0);
        assert_eq!(r.step(400.0, 0.4), 400.0);
        r.reset();
        assert_eq!(r.step(900.0, 0.0), 0.0);
    }

    #[test]
    fn bad_params_are_named() {
        assert_eq!(RegulatorParams { gain: -1.0, ..Default::default() }.invalid().map(|e| e.0), Some("regulator.gain"));
        assert_eq!(RegulatorParams { dead_band_pa: f64::NAN, ..Default::default() }.invalid().map(|e| e.0), Some("regulator.dead_band_pa"));
        assert!(RegulatorParams::default().invalid().is_none());
    }
}
