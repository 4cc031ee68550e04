//! The loop of §5 linearised around a steady state, its poles, and the decay
//! rate a simulation shows (`docs/MODEL.md` §10; beyond the paper, which has
//! no such analysis).
//!
//! Small signals around a steady state, unsaturated, with `y_a = r_a`:
//!
//! - controller: `r_a,k = r_a,{k-1} + x_e,k + F_k` (the note of §5), with F
//!   linearised as `F_k = K_F (Kp x_e,k + Kd (x_e,k - x_e,{k-1}) / dt)`;
//!   `K_F` is frozen at the error the analysis names (1 at zero error, so
//!   the improved PD and the conventional PD share their poles there);
//! - plant: `theta_{k+1} = a theta_k + (1 - a) g r_a,k`, the exact
//!   zero-order-hold step of the pneumatic lag, `a = exp(-dt / tau_p)`, with
//!   `g` the small-signal gain from `r_a` to `theta` (1 when the controller's
//!   `K_s` is the plant's; the hysteresis taken as its gain `K_s`, which it is
//!   for a motion longer than the widest play);
//! - measurement: `y_k = theta_{k-d}`, `d` frames of delay.
//!
//! With `c0 = 1 + K_F (Kp + Kd / dt)` and `c1 = K_F Kd / dt` the
//! characteristic polynomial is
//!
//! `(z - 1)(z - a) z^d + (1 - a) g (c0 z - c1)`.
//!
//! Without F (`c0 = 1`, `c1 = 0`) and `d = 1` this is `z (z^2 - (1 + a) z + a + (1 - a) g)`:
//! for `g = 1` the pair's product is 1, so the poles sit on the unit circle
//! whatever `tau_p` is — the loop without F is marginally stable by
//! structure, and any disturbance keeps it ringing.

use nalgebra::{Complex, DMatrix, Schur};

use crate::controller::ControllerConfig;
use crate::finger::Finger;
use crate::hysteresis::PiParams;
use crate::method::Method;
use crate::sim::Simulation;
use crate::tracking::{Tracking, k_f};
use crate::trajectory::{Interpolation, Trajectory};
use crate::twin::TwinParams;

/// The linearised loop of one method at one operating point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearLoop {
    /// `a = exp(-dt / tau_p)`.
    pub a: f64,
    /// Small-signal gain `g` from `r_a` to `theta`.
    pub g: f64,
    /// Frame delay `d` (samples).
    pub delay: usize,
    /// `c0 = 1 + K_F (Kp + Kd / dt)` (1 without F).
    pub c0: f64,
    /// `c1 = K_F Kd / dt` (0 without F).
    pub c1: f64,
}

/// Where to linearise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatingPoint {
    /// The steady angle (rad).
    pub angle_rad: f64,
    /// The error at which `K_F` is frozen (rad): 0 for the poles of the
    /// steady state, the step size for the loop as a large step sees it.
    pub error_rad: f64,
}

impl Default for OperatingPoint {
    /// 1 rad, at zero error.
    fn default() -> Self {
        Self { angle_rad: 1.0, error_rad: 0.0 }
    }
}

/// The small-signal gain from `r_a` to `theta` at a steady angle, for a
/// controller that divides by `k_s_controller` and a plant with `k_s_plant`.
///
/// With `rho = K_s,plant / K_s,controller`, the command `u` gives the plant
/// `omega = rho omega_c` where the controller believes `omega_c = N^-1(r_a)`,
/// so `g = rho N'(rho omega_c) / N'(omega_c) = rho (omega_c + c)^2 / (rho omega_c + c)^2`
/// (eq. 27: `N'(omega) = (L0/b) c / (omega + c)^2`); `g = 1` when the gains agree.
pub fn small_signal_gain(finger: &Finger, k_s_controller: f64, k_s_plant: f64, angle_rad: f64) -> f64 {
    let rho = k_s_plant / k_s_controller;
    let omega_plant = finger.n_inv(angle_rad);
    let omega_c = omega_plant / rho;
    let c = finger.c();
    rho * (omega_c + c).powi(2) / (rho * omega_c + c).powi(2)
}

impl LinearLoop {
    /// The linearised loop of `config`'s method on a plant with lag `tau_p_s`,
    /// hysteresis gain `k_s_plant` and `delay` frames, at `point`. **D13**
    /// (`docs/MODEL.md` §10): the hysteresis enters as its gain.
    pub fn new(config: &ControllerConfig, tau_p_s: f64, k_s_plant: f64, delay: usize, point: OperatingPoint) -> Self {
        let g = &config.gains;
        let k_s_controller = if config.method.considers_hysteresis() { g.k_s() } else { 1.0 };
        let gain = small_signal_gain(&config.finger, k_s_controller, k_s_plant, point.angle_rad);
        let k_f_frozen = match config.method.tracking() {
            Tracking::None => 0.0,
            Tracking::Pd => 1.0,
            Tracking::ImprovedPd => k_f(g.lambda(), g.kp(), point.error_rad),
        };
        let kd_dt = g.kd() / config.dt_s;
        Self { a: (-config.dt_s / tau_p_s).exp(), g: gain, delay, c0: 1.0 + k_f_frozen * (g.kp() + kd_dt), c1: k_f_frozen * kd_dt }
    }

    /// The characteristic polynomial's coefficients, highest power first
    /// (degree `d + 2`, monic).
    pub fn characteristic_polynomial(&self) -> Vec<f64> {
        // (z - 1)(z - a) = z^2 - (1 + a) z + a, times z^d
        let mut p = vec![1.0, -(1.0 + self.a), self.a];
        p.extend(std::iter::repeat_n(0.0, self.delay));
        let n = p.len();
        let b = (1.0 - self.a) * self.g;
        p[n - 2] += b * self.c0;
        p[n - 1] -= b * self.c1;
        p
    }

    /// The closed loop's poles (roots of the characteristic polynomial).
    pub fn poles(&self) -> Vec<Complex<f64>> {
        roots(&self.characteristic_polynomial())
    }

    /// The number of non-zero poles: the degree less the trailing zero
    /// coefficients (without F the polynomial has a factor `z^(d-1)`).
    pub fn dynamic_order(&self) -> usize {
        let p = self.characteristic_polynomial();
        let zeros = p.iter().rev().take_while(|&&c| c == 0.0).count();
        p.len() - 1 - zeros
    }

    /// The largest pole magnitude: below 1 stable, 1 marginal, above 1 unstable.
    /// A disturbance's effect shrinks by this factor per sample.
    pub fn spectral_radius(&self) -> f64 {
        self.poles().iter().map(|z| z.norm()).fold(0.0, f64::max)
    }
}

/// Roots of a monic-normalisable polynomial (coefficients highest power
/// first) as the eigenvalues of its companion matrix.
///
/// # Panics
/// If the leading coefficient is 0 or the eigenvalue iteration does not
/// converge (it does for the small, well-scaled polynomials of this module).
pub fn roots(coefficients: &[f64]) -> Vec<Complex<f64>> {
    let lead = coefficients[0];
    assert!(lead != 0.0, "the leading coefficient must not be 0");
    let n = coefficients.len() - 1;
    if n == 0 {
        return vec![];
    }
    let mut companion = DMatrix::<f64>::zeros(n, n);
    for j in 0..n {
        companion[(0, j)] = -coefficients[j + 1] / lead;
    }
    for i in 1..n {
        companion[(i, i - 1)] = 1.0;
    }
    let schur = Schur::try_new(companion, f64::EPSILON, 10_000).expect("the companion matrix's Schur form converges");
    schur.complex_eigenvalues().iter().copied().collect()
}

/// A plant with the hysteresis reduced to its gain (`H_p(u) = K_s u`, one
/// play operator of threshold 0): the plant the linearisation assumes.
pub fn hysteresis_free(k_s: f64) -> PiParams {
    PiParams { thresholds_pa: vec![0.0], weights: vec![k_s] }
}

/// The poles a simulation shows, found without the linearisation: the run
/// ramps slowly to `point.angle_rad` (20 s, so that the approach itself
/// excites little), holds it to 30 s, then steps by `step_rad`. With the
/// reference constant again, the error `r - theta` of a linear loop obeys the
/// homogeneous recurrence of its characteristic polynomial, so a least-squares
/// fit of `e_k = x_1 e_{k-1} + ... + x_n e_{k-n}` over the next samples (while
/// the error is above 1e-12 rad, far above rounding) gives the polynomial
/// `z^n - x_1 z^{n-1} - ... - x_n` and its roots.
///
/// `twin` is used as given (noise and disturbance off make the fit exact;
/// [`hysteresis_free`] is the plant the linearisation assumes). `order` is
/// the number of non-zero poles to fit ([`LinearLoop::dynamic_order`]).
pub fn simulated_poles(config: &ControllerConfig, twin: &TwinParams, point: OperatingPoint, step_rad: f64, order: usize) -> Option<Vec<Complex<f64>>> {
    let hold = 30.0;
    let (a, b) = (point.angle_rad, point.angle_rad + step_rad);
    let tr = Trajectory::new(&[(0.0, 0.0), (20.0, a), (hold - 1e-6, a), (hold, b), (hold + 60.0, b)], Interpolation::Linear, std::f64::consts::PI).ok()?;
    let mut run = Simulation::new(config, twin, tr, 0).ok()?;
    let settle = (hold / config.dt_s).round() as usize;
    (0..settle).for_each(|_| {
        run.step();
    });
    // a few samples for the step to pass through the delay line, then the homogeneous response
    let skip = twin.delay_samples + 2;
    let e: Vec<f64> = (0..skip + 200).map(|_| run.step()).map(|s| s.reference_rad - s.true_angle_rad).skip(skip).collect();
    let used = e.iter().position(|v| v.abs() < 1e-12).unwrap_or(e.len());
    let rows = used.checked_sub(order)?;
    if order == 0 || rows < 2 * order {
        return None;
    }
    let m = DMatrix::from_fn(rows, order, |i, j| e[i + order - 1 - j]);
    let rhs = nalgebra::DVector::from_iterator(rows, (0..rows).map(|i| e[i + order]));
    let x = m.svd(true, true).solve(&rhs, 1e-14).ok()?;
    let mut poly = vec![1.0];
    poly.extend(x.iter().map(|v| -v));
    Some(roots(&poly))
}

/// The largest pole magnitude of [`simulated_poles`].
pub fn simulated_decay_rate(config: &ControllerConfig, twin: &TwinParams, point: OperatingPoint, step_rad: f64, order: usize) -> Option<f64> {
    simulated_poles(config, twin, point, step_rad, order).map(|p| p.iter().map(|z| z.norm()).fold(0.0, f64::max))
}

/// The poles of every method's loop at Table 1's gains, for a grid of
/// delays (the pole map of `docs/RESULTS.md`).
pub fn pole_map(tau_p_s: f64, k_s_plant: f64, delays: &[usize], point: OperatingPoint) -> Vec<(Method, usize, Vec<Complex<f64>>)> {
    let mut out = vec![];
    for &d in delays {
        for m in Method::ALL {
            let l = LinearLoop::new(&ControllerConfig::paper(m), tau_p_s, k_s_plant, d, point);
            out.push((m, d, l.poles()));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper(method: Method) -> ControllerConfig {
        ControllerConfig::paper(method)
    }

    #[test]
    fn without_f_one_frame_of_delay_is_marginal_for_any_lag() {
        for tau in [0.05, 0.1, 0.2, 0.3, 1.0] {
            let l = LinearLoop::new(&paper(Method::Rcf), tau, 0.75, 1, OperatingPoint::default());
            assert!((l.g - 1.0).abs() < 1e-12);
            // z (z^2 - (1 + a) z + a + (1 - a)) = z (z^2 - (1 + a) z + 1)
            let p = l.characteristic_polynomial();
            assert_eq!(p.len(), 4);
            assert!((p[1] + 1.0 + l.a).abs() < 1e-15 && (p[2] - 1.0).abs() < 1e-12 && p[3] == 0.0, "{p:?}");
            assert!((l.spectral_radius() - 1.0).abs() < 1e-9, "tau {tau}: {}", l.spectral_radius());
        }
    }

    #[test]
    fn roots_of_known_polynomials() {
        let r = roots(&[1.0, -3.0, 2.0]);
        let mut re: Vec<f64> = r.iter().map(|z| z.re).collect();
        re.sort_by(f64::total_cmp);
        assert!((re[0] - 1.0).abs() < 1e-12 && (re[1] - 2.0).abs() < 1e-12);
        let r = roots(&[1.0, 0.0, 1.0]);
        assert!(r.iter().all(|z| (z.norm() - 1.0).abs() < 1e-12 && z.re.abs() < 1e-12));
    }

    #[test]
    fn f_with_negative_kp_lowers_the_loop_gain() {
        // c0 = 1 + Kp + Kd/dt = 0.371 for Table 1: the PD loop is far inside the unit circle
        let pd = LinearLoop::new(&paper(Method::HsCPdRcf), 0.1, 0.75, 1, OperatingPoint::default());
        assert!((pd.c0 - (1.0 - 0.63 + 1e-3)).abs() < 1e-12);
        assert!(pd.spectral_radius() < 0.9, "{}", pd.spectral_radius());
        // the improved PD equals it at zero error and is closer to the F-free loop at a large one
        let prop0 = LinearLoop::new(&paper(Method::Proposed), 0.1, 0.75, 1, OperatingPoint::default());
        assert_eq!(prop0, pd);
        let big = OperatingPoint { error_rad: 0.5, ..Default::default() };
        let prop_big = LinearLoop::new(&paper(Method::Proposed), 0.1, 0.75, 1, big);
        assert!(prop_big.c0 > pd.c0 && prop_big.spectral_radius() > pd.spectral_radius());
    }

    #[test]
    fn hysteresis_unaware_methods_see_a_lower_gain() {
        let l = LinearLoop::new(&paper(Method::CRcf), 0.1, 0.75, 1, OperatingPoint::default());
        assert!(l.g < 0.8 && l.g > 0.7, "{}", l.g);
        assert!(l.spectral_radius() < 1.0);
    }

    #[test]
    fn linearised_poles_agree_with_simulated_decay() {
        // the plant the linearisation assumes: hysteresis as a pure gain, no noise, no disturbance
        for (method, delay, tau, k_s_plant) in [
            (Method::Rcf, 0, 0.1, 0.75),
            (Method::Rcf, 1, 0.1, 0.75),
            (Method::Rcf, 1, 0.1, 0.6),
            (Method::HsCPdRcf, 1, 0.1, 0.75),
            (Method::HsCPdRcf, 2, 0.2, 0.75),
            (Method::CRcf, 1, 0.05, 0.75),
            (Method::CPdRcf, 2, 0.3, 0.75),
            (Method::Proposed, 0, 0.3, 0.6),
        ] {
            let config = paper(method);
            let mut twin = TwinParams::deterministic();
            twin.delay_samples = delay;
            twin.tau_p_s = tau;
            twin.hysteresis = Some(hysteresis_free(k_s_plant));
            let point = OperatingPoint::default();
            let l = LinearLoop::new(&config, tau, k_s_plant, delay, point);
            let linear = l.spectral_radius();
            let simulated = simulated_decay_rate(&config, &twin, point, 0.01, l.dynamic_order()).expect("a decay to measure");
            assert!((simulated - linear).abs() < 1e-3, "{method} d={delay} tau={tau} K_s={k_s_plant}: simulated {simulated:.4}, linearised {linear:.4}");
        }
    }

    #[test]
    fn a_linearly_unstable_loop_does_not_settle_in_simulation() {
        // rcf with two frames of delay: |z| = 1.13 > 1; the simulated step never dies out
        let config = ControllerConfig::paper(Method::Rcf);
        let l = LinearLoop::new(&config, 0.1, 0.75, 2, OperatingPoint::default());
        assert!(l.spectral_radius() > 1.1);
        let mut twin = TwinParams::deterministic();
        twin.delay_samples = 2;
        twin.hysteresis = Some(hysteresis_free(0.75));
        let tr = Trajectory::new(&[(0.0, 1.0), (60.0, 1.0)], Interpolation::Step, std::f64::consts::PI).unwrap();
        let samples = crate::sim::simulate(&config, &twin, &tr, 60.0, 0).unwrap();
        let late = samples[500..].iter().map(|s| (s.reference_rad - s.true_angle_rad).abs()).fold(0.0, f64::max);
        assert!(late > 0.1, "still {late} rad off after 50 s");
    }
}
