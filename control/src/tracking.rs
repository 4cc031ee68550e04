//! The tracking controller F (`docs/MODEL.md` §4; paper eqs. 14-21, Appendix A).

use serde::{Deserialize, Serialize};

/// Which F a method uses (`docs/MODEL.md` §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Tracking {
    /// No tracking controller: `F = 0` (eq. 12).
    None,
    /// Conventional PD: `F = Kp x_e + Kd dx_e/dt` (`K_F = 1`).
    Pd,
    /// Improved PD (proposed, eq. 15): `F = K_F(x_e) (Kp x_e + Kd dx_e/dt)`.
    ImprovedPd,
}

/// `K_F(x_e) = lambda / (lambda + Kp^2 |x_e|)` (eq. 15; **D14**, `docs/MODEL.md` §4.1:
/// Appendix A's two cases `x_e >= 0` and `x_e < 0` are the two signs of `|x_e|`).
#[inline]
pub fn k_f(lambda: f64, kp: f64, x_e: f64) -> f64 {
    lambda / (lambda + kp * kp * x_e.abs())
}

/// One sample of F: `x_e` is this sample's error, `x_e_prev` the previous one;
/// the derivative is the backward difference over `dt` (D14, §4.1).
#[inline]
pub fn f(tracking: Tracking, lambda: f64, kp: f64, kd: f64, x_e: f64, x_e_prev: f64, dt: f64) -> f64 {
    let pd = || kp * x_e + kd * (x_e - x_e_prev) / dt;
    match tracking {
        Tracking::None => 0.0,
        Tracking::Pd => pd(),
        Tracking::ImprovedPd => k_f(lambda, kp, x_e) * pd(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn improved_gain_falls_with_error_size() {
        // Kp = -0.63: K_F = 1 at zero error and shrinks as |x_e| grows, for both signs
        assert_eq!(k_f(4.1, -0.63, 0.0), 1.0);
        assert!(k_f(4.1, -0.63, 1.0) < k_f(4.1, -0.63, 0.1));
        assert_eq!(k_f(4.1, -0.63, -0.7), k_f(4.1, -0.63, 0.7));
        let expected = 4.1 / (4.1 + 0.63 * 0.63 * 0.5);
        assert!((k_f(4.1, -0.63, 0.5) - expected).abs() < 1e-15);
    }

    #[test]
    fn pd_forms() {
        let (l, kp, kd, dt) = (4.1, -0.63, 1e-4, 0.1);
        assert_eq!(f(Tracking::None, l, kp, kd, 0.5, 0.2, dt), 0.0);
        let pd = kp * 0.5 + kd * 0.3 / dt;
        assert!((f(Tracking::Pd, l, kp, kd, 0.5, 0.2, dt) - pd).abs() < 1e-15);
        assert!((f(Tracking::ImprovedPd, l, kp, kd, 0.5, 0.2, dt) - k_f(l, kp, 0.5) * pd).abs() < 1e-15);
    }
}
