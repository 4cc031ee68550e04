//! Controller gains and their admissibility (`docs/MODEL.md` §3-4; Table 1 and the convergence bound stated before eq. 16).
//!
//! A [`Gains`] value can only be built through [`Gains::new`] (or a
//! [`GainUpdate`]), so holding one means the gains are admissible.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Admissible design parameters: `K` (eq. 30), `lambda`, `Kp`, `Kd` (eq. 15) and `K_s`
/// (the controller's hysteresis gain in `D~` and `A`, eqs. 29, 31).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Gains {
    k: f64,
    lambda: f64,
    kp: f64,
    kd: f64,
    k_s: f64,
}

/// A refused gain: which gain, and the bound of `docs/MODEL.md` §4.3 it breaks.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GainError {
    /// A gain is NaN or infinite.
    #[error("{name} is {value}; gains must be finite numbers")]
    NotFinite {
        /// The gain's name.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// `K <= 0`.
    #[error("K = {0} breaks K > 0")]
    K(f64),
    /// `lambda <= 0`.
    #[error("lambda = {0} breaks lambda > 0")]
    Lambda(f64),
    /// `Kp` outside `(-1, 0)`.
    #[error("Kp = {0} breaks -1 < Kp < 0 (the improved PD of eq. 15 needs it for convergence)")]
    Kp(f64),
    /// `Kd < 0`.
    #[error("Kd = {0} breaks Kd >= 0")]
    Kd(f64),
    /// `K_s <= 0`.
    #[error("K_s = {0} breaks K_s > 0")]
    Ks(f64),
}

impl GainError {
    /// Stable machine-readable code (the same over every interface).
    pub fn code(&self) -> &'static str {
        match self {
            Self::NotFinite { .. } => "gain.not_finite",
            Self::K(_) => "gain.k_out_of_range",
            Self::Lambda(_) => "gain.lambda_out_of_range",
            Self::Kp(_) => "gain.kp_out_of_range",
            Self::Kd(_) => "gain.kd_out_of_range",
            Self::Ks(_) => "gain.k_s_out_of_range",
        }
    }

    /// The name of the gain the error is about, as in [`GainUpdate`]'s fields.
    pub fn field(&self) -> &'static str {
        match self {
            Self::NotFinite { name, .. } => name,
            Self::K(_) => "k",
            Self::Lambda(_) => "lambda",
            Self::Kp(_) => "kp",
            Self::Kd(_) => "kd",
            Self::Ks(_) => "k_s",
        }
    }
}

/// One gain's admissible range (docs/MODEL.md §4) as data: the one place
/// the bounds are written, read by [`Gains::new`] and shown to users (the
/// dashboard checks a field against it before it sends anything).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GainBound {
    /// The gain's field name (as in [`GainUpdate`]).
    pub field: &'static str,
    /// Lower bound.
    pub min: Option<f64>,
    /// Whether `min` itself is admissible.
    pub min_inclusive: bool,
    /// Upper bound (never admissible itself).
    pub max: Option<f64>,
    /// The rule as written in docs/MODEL.md §4.
    pub rule: &'static str,
}

impl GainBound {
    /// Whether `v` lies within the bound (a NaN never does).
    pub fn admits(&self, v: f64) -> bool {
        let above = match self.min {
            Some(m) if self.min_inclusive => v >= m,
            Some(m) => v > m,
            None => !v.is_nan(),
        };
        above && self.max.is_none_or(|m| v < m)
    }
}

/// The bounds of docs/MODEL.md §4, in the order of [`Gains::new`]'s arguments.
pub const BOUNDS: [GainBound; 5] = [
    GainBound { field: "k", min: Some(0.0), min_inclusive: false, max: None, rule: "K > 0" },
    GainBound { field: "lambda", min: Some(0.0), min_inclusive: false, max: None, rule: "lambda > 0" },
    GainBound { field: "kp", min: Some(-1.0), min_inclusive: false, max: Some(0.0), rule: "-1 < Kp < 0" },
    GainBound { field: "kd", min: Some(0.0), min_inclusive: true, max: None, rule: "Kd >= 0" },
    GainBound { field: "k_s", min: Some(0.0), min_inclusive: false, max: None, rule: "K_s > 0" },
];

impl Default for Gains {
    /// Table 1's design parameters, with `K_s = 0.75` equal to the twin's
    /// default (D3, `docs/MODEL.md` §7.1) so that the default controller matches
    /// the default plant.
    fn default() -> Self {
        Self { k: 1.25, lambda: 4.10, kp: -0.63, kd: 1.0e-4, k_s: 0.75 }
    }
}

impl Gains {
    /// Checks every bound of `docs/MODEL.md` §4.3; refuses rather than clamps.
    pub fn new(k: f64, lambda: f64, kp: f64, kd: f64, k_s: f64) -> Result<Self, GainError> {
        for (name, value) in [("k", k), ("lambda", lambda), ("kp", kp), ("kd", kd), ("k_s", k_s)] {
            if !value.is_finite() {
                return Err(GainError::NotFinite { name, value });
            }
        }
        let errors = [GainError::K(k), GainError::Lambda(lambda), GainError::Kp(kp), GainError::Kd(kd), GainError::Ks(k_s)];
        for ((bound, value), error) in BOUNDS.iter().zip([k, lambda, kp, kd, k_s]).zip(errors) {
            if !bound.admits(value) {
                return Err(error);
            }
        }
        Ok(Self { k, lambda, kp, kd, k_s })
    }

    /// `K` of `B` (eq. 30).
    pub fn k(&self) -> f64 {
        self.k
    }
    /// `lambda` of `K_F` (eq. 15).
    pub fn lambda(&self) -> f64 {
        self.lambda
    }
    /// `Kp` (eq. 15).
    pub fn kp(&self) -> f64 {
        self.kp
    }
    /// `Kd` (eq. 15).
    pub fn kd(&self) -> f64 {
        self.kd
    }
    /// The controller's `K_s` (eqs. 29, 31).
    pub fn k_s(&self) -> f64 {
        self.k_s
    }

    /// The convergence bound (stated just before eq. 16, unnumbered; `docs/MODEL.md` §4.3): every reference must stay below
    /// `lambda (Kp + 1) / Kp^2` (3.8221 rad for Table 1).
    pub fn convergence_bound(&self) -> f64 {
        self.lambda * (self.kp + 1.0) / (self.kp * self.kp)
    }

    /// The largest admissible reference (rad): `min(pi, convergence bound)`
    /// (pi is the end of the finger's working range, `docs/MODEL.md` §2.2).
    pub fn reference_limit(&self) -> f64 {
        std::f64::consts::PI.min(self.convergence_bound())
    }
}

/// Any subset of the gains; applied atomically (all or none).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainUpdate {
    /// New `K`.
    pub k: Option<f64>,
    /// New `lambda`.
    pub lambda: Option<f64>,
    /// New `Kp`.
    pub kp: Option<f64>,
    /// New `Kd`.
    pub kd: Option<f64>,
    /// New `K_s`.
    pub k_s: Option<f64>,
}

impl GainUpdate {
    /// The gains after this update, or the first bound it breaks; `current` is untouched.
    pub fn apply(&self, current: &Gains) -> Result<Gains, GainError> {
        Gains::new(
            self.k.unwrap_or(current.k),
            self.lambda.unwrap_or(current.lambda),
            self.kp.unwrap_or(current.kp),
            self.kd.unwrap_or(current.kd),
            self.k_s.unwrap_or(current.k_s),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bounds_as_data_are_the_bounds_new_checks() {
        let d = Gains::default();
        let with = |field: &str, v: f64| {
            let mut g = [d.k(), d.lambda(), d.kp(), d.kd(), d.k_s()];
            g[BOUNDS.iter().position(|b| b.field == field).unwrap()] = v;
            Gains::new(g[0], g[1], g[2], g[3], g[4]).is_ok()
        };
        for b in BOUNDS {
            if let Some(min) = b.min {
                assert_eq!(with(b.field, min), b.min_inclusive, "{} at its min", b.field);
                assert!(!with(b.field, min - 1e-9), "{} below its min", b.field);
                assert!(with(b.field, min + 1e-9), "{} above its min", b.field);
            }
            if let Some(max) = b.max {
                assert!(!with(b.field, max), "{} at its max", b.field);
                assert!(with(b.field, max - 1e-9), "{} below its max", b.field);
            }
            assert!(!b.admits(f64::NAN));
        }
    }

    #[test]
    fn table_1_convergence_bound() {
        let g = Gains::default();
        assert!((g.convergence_bound() - 3.8221).abs() < 5e-5, "{}", g.convergence_bound());
        assert_eq!(g.reference_limit(), std::f64::consts::PI);
    }

    #[test]
    fn every_bound_is_enforced_with_its_code() {
        let cases = [
            ((0.0, 4.1, -0.63, 0.0, 1.0), "gain.k_out_of_range"),
            ((1.0, 0.0, -0.63, 0.0, 1.0), "gain.lambda_out_of_range"),
            ((1.0, 4.1, -1.0, 0.0, 1.0), "gain.kp_out_of_range"),
            ((1.0, 4.1, 0.0, 0.0, 1.0), "gain.kp_out_of_range"),
            ((1.0, 4.1, 0.5, 0.0, 1.0), "gain.kp_out_of_range"),
            ((1.0, 4.1, -0.63, -1e-9, 1.0), "gain.kd_out_of_range"),
            ((1.0, 4.1, -0.63, 0.0, 0.0), "gain.k_s_out_of_range"),
            ((f64::NAN, 4.1, -0.63, 0.0, 1.0), "gain.not_finite"),
            ((1.0, f64::INFINITY, -0.63, 0.0, 1.0), "gain.not_finite"),
        ];
        for ((k, l, kp, kd, ks), code) in cases {
            let err = Gains::new(k, l, kp, kd, ks).unwrap_err();
            assert_eq!(err.code(), code, "{err}");
        }
        assert!(Gains::new(1.25, 4.1, -0.63, 1e-4, 0.75).is_ok());
    }

    #[test]
    fn update_is_all_or_none() {
        let g = Gains::default();
        let bad = GainUpdate { kd: Some(0.5), kp: Some(-2.0), ..Default::default() };
        assert_eq!(bad.apply(&g).unwrap_err().field(), "kp");
        let ok = GainUpdate { kd: Some(0.5), ..Default::default() }.apply(&g).unwrap();
        assert_eq!(ok.kd(), 0.5);
        assert_eq!(ok.kp(), g.kp());
    }
}
