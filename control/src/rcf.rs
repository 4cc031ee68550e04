//! Right coprime factorization operators (`docs/MODEL.md` §3; paper eqs. 8-9, 29-32).
//!
//! The plant `P = N D^-1` is factorized with the hysteresis gain moved into
//! `D~^-1(u) = gamma K_s u`; `A` and `B` are chosen so that the Bezout identity
//! `A N + B D~ = I` (eq. 32) holds.

use crate::finger::Finger;

/// The operators `A`, `B`, `D~`, `C` for one choice of `K` and `K_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rcf {
    finger: Finger,
    k: f64,
    k_s: f64,
}

impl Rcf {
    /// Operators for the finger, design gain `K` and hysteresis gain `K_s`.
    /// A method that does not consider hysteresis passes `k_s = 1` (D15, §3.3).
    pub fn new(finger: Finger, k: f64, k_s: f64) -> Self {
        Self { finger, k, k_s }
    }

    /// The finger model the operators are built on.
    pub fn finger(&self) -> &Finger {
        &self.finger
    }

    /// The `K_s` used in `D~` and `A`.
    pub fn k_s(&self) -> f64 {
        self.k_s
    }

    /// `D~^-1(u) = gamma K_s u` (eq. 29): command (Pa) to quasi-state (m).
    #[inline]
    pub fn d_tilde_inv(&self, u_pa: f64) -> f64 {
        self.finger.gamma() * self.k_s * u_pa
    }

    /// `D~(omega) = omega / (gamma K_s)` (eq. 29): quasi-state (m) to command (Pa).
    #[inline]
    pub fn d_tilde(&self, omega_m: f64) -> f64 {
        omega_m / (self.finger.gamma() * self.k_s)
    }

    /// `B(u) = gamma K u` (eq. 30).
    #[inline]
    pub fn b(&self, u_pa: f64) -> f64 {
        self.finger.gamma() * self.k * u_pa
    }

    /// `B^-1(v) = v / (gamma K)` (eq. 30).
    #[inline]
    pub fn b_inv(&self, v_m: f64) -> f64 {
        v_m / (self.finger.gamma() * self.k)
    }

    /// `A(y) = (1 - K/K_s) N^-1(y)` (eq. 31).
    #[inline]
    pub fn a(&self, y_rad: f64) -> f64 {
        (1.0 - self.k / self.k_s) * self.finger.n_inv(y_rad)
    }

    /// The tracking operator `C = N^-1` (eq. 10), so that `N(C(r_a)) = r_a`.
    #[inline]
    pub fn c(&self, r_a_rad: f64) -> f64 {
        self.finger.n_inv(r_a_rad)
    }

    /// `N` (eq. 27), for convenience.
    #[inline]
    pub fn n(&self, omega_m: f64) -> f64 {
        self.finger.n(omega_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn bezout_identity(p_kpa in 0.0..60.0f64, k in 0.05..5.0f64, k_s in 0.05..5.0f64) {
            // omega over the working range: D^-1 of 0..60 kPa
            let f = Finger::default();
            let omega = f.d_inv(p_kpa * 1e3);
            let rcf = Rcf::new(f, k, k_s);
            let lhs = rcf.a(rcf.n(omega)) + rcf.b(rcf.d_tilde(omega)); // eq. 32
            prop_assert!((lhs - omega).abs() <= 1e-12 * omega.max(f64::MIN_POSITIVE), "{lhs} vs {omega}");
        }

        #[test]
        fn rcf_loop_command_equals_d_tilde(r_a in 0.0..3.2f64, k in 0.05..5.0f64, k_s in 0.05..5.0f64) {
            // §5.1 step 5: u = B^-1(omega* - A(y_a)) with y_a = N(omega*) equals D~(omega*)
            let rcf = Rcf::new(Finger::default(), k, k_s);
            let omega = rcf.c(r_a);
            let u = rcf.b_inv(omega - rcf.a(rcf.n(omega)));
            let direct = rcf.d_tilde(omega);
            prop_assert!((u - direct).abs() <= 1e-9 * direct.abs().max(1e-6), "{u} vs {direct}");
        }
    }

    #[test]
    fn operators_invert_each_other() {
        let rcf = Rcf::new(Finger::default(), 1.25, 0.75);
        let u = 12_345.0;
        assert!((rcf.d_tilde(rcf.d_tilde_inv(u)) - u).abs() < 1e-9);
        assert!((rcf.b_inv(rcf.b(u)) - u).abs() < 1e-9);
        assert!((rcf.n(rcf.c(1.2)) - 1.2).abs() < 1e-12);
    }
}
