//! The discrete closed loop of `docs/MODEL.md` §5 (paper Figs. 3-5, eqs. 10-16).
//!
//! One [`Controller::step`] turns the measured output `y_k` into the command
//! `u_k`. It allocates nothing and touches no clock or I/O.

use crate::finger::Finger;
use crate::gains::Gains;
use crate::hysteresis::{PiModel, PiParams};
use crate::method::Method;
use crate::rcf::Rcf;
use crate::tracking;

/// The regulator's range: `u_max = 60 kPa` (`docs/MODEL.md` §5.1 step 6).
pub const U_MAX_PA: f64 = 60_000.0;

/// Everything a controller is built from.
#[derive(Debug, Clone)]
pub struct ControllerConfig {
    /// The finger model (§2).
    pub finger: Finger,
    /// Admissible gains (§4).
    pub gains: Gains,
    /// The method (§6).
    pub method: Method,
    /// Sample period `dt` (s), > 0.
    pub dt_s: f64,
    /// Upper saturation of the command (Pa), > 0.
    pub u_max_pa: f64,
    /// The hysteresis shape the controller believes in, for `proposed-inverse`
    /// (the paper's density by default, or an identified model, §9).
    /// Its weights are rescaled to sum to `gains.k_s()`.
    pub model: PiParams,
}

impl ControllerConfig {
    /// Table 1's design with the paper's hysteresis shape (n = 64) for `method`.
    pub fn paper(method: Method) -> Self {
        let gains = Gains::default();
        Self { finger: Finger::default(), gains, method, dt_s: 0.1, u_max_pa: U_MAX_PA, model: PiParams::paper(gains.k_s(), 64) }
    }
}

/// What one step computed (all in SI units).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepOutput {
    /// The applied command `u_k` after saturation (Pa).
    pub u_pa: f64,
    /// The tracking error `x_e = r_k - y_k` (rad).
    pub x_e_rad: f64,
    /// `F_k` (rad), 0 for methods without F.
    pub f_rad: f64,
    /// `y~_k = y_k - y_a,{k-1}` (eq. 11) (rad).
    pub y_tilde_rad: f64,
    /// `r_a,k` after clamping (eq. 16) (rad).
    pub r_a_rad: f64,
    /// The nominal output `y_a,k` (rad).
    pub y_a_rad: f64,
    /// Whether the command was saturated.
    pub saturated: bool,
}

/// The controller of `docs/MODEL.md` §5 with its state.
#[derive(Debug, Clone)]
pub struct Controller {
    finger: Finger,
    gains: Gains,
    method: Method,
    dt: f64,
    u_max: f64,
    /// The controller's copy of the input hysteresis, fed with every applied
    /// command so that a switch to `proposed-inverse` finds a true state.
    model: PiModel,
    rcf: Rcf,
    y_a_prev: f64,
    x_e_prev: f64,
    u_prev: f64,
}

impl Controller {
    /// A controller at the start of a run (§5.3).
    ///
    /// # Errors
    /// A malformed hysteresis model, or a non-positive `dt` / `u_max`.
    pub fn new(config: &ControllerConfig) -> Result<Self, ControllerError> {
        if !(config.dt_s.is_finite() && config.dt_s > 0.0) {
            return Err(ControllerError::Dt(config.dt_s));
        }
        if !(config.u_max_pa.is_finite() && config.u_max_pa > 0.0) {
            return Err(ControllerError::UMax(config.u_max_pa));
        }
        let mut model = PiModel::new(&config.model).map_err(ControllerError::Model)?;
        model.set_k_s(config.gains.k_s());
        let mut c = Self {
            finger: config.finger,
            gains: config.gains,
            method: config.method,
            dt: config.dt_s,
            u_max: config.u_max_pa,
            model,
            rcf: Rcf::new(config.finger, 1.0, 1.0),
            y_a_prev: 0.0,
            x_e_prev: 0.0,
            u_prev: 0.0,
        };
        c.rcf = c.operators();
        Ok(c)
    }

    /// The operators for the current method and gains: `K_s = 1` when the
    /// method does not consider hysteresis (D15, §3.3).
    fn operators(&self) -> Rcf {
        let k_s = if self.method.considers_hysteresis() { self.gains.k_s() } else { 1.0 };
        Rcf::new(self.finger, self.gains.k(), k_s)
    }

    /// Back to the start-of-run state (§5.3).
    pub fn reset(&mut self) {
        self.y_a_prev = 0.0;
        self.x_e_prev = 0.0;
        self.u_prev = 0.0;
        self.model.reset();
    }

    /// The current method.
    pub fn method(&self) -> Method {
        self.method
    }

    /// The current gains.
    pub fn gains(&self) -> Gains {
        self.gains
    }

    /// The sample period (s).
    pub fn dt_s(&self) -> f64 {
        self.dt
    }

    /// The last applied command `u_{k-1}` (Pa).
    pub fn last_command(&self) -> f64 {
        self.u_prev
    }

    /// The nominal output `y_a` of the last step (rad).
    pub fn nominal(&self) -> f64 {
        self.y_a_prev
    }

    /// The quasi-state the method's input model gives for command `u`:
    /// `D~^-1(u)` (eq. 29), or `gamma H_p(u)` for the exact-inverse method.
    /// This is the anti-windup map of §5.2 (D5; D9 for the exact inverse).
    fn omega_of_applied(&self, u: f64, model_output_pa: f64) -> f64 {
        if self.method.uses_inverse() { self.finger.d_inv(model_output_pa) } else { self.rcf.d_tilde_inv(u) }
    }

    /// Switches method without a bump (§5.5).
    ///
    /// **D6** (§5.5): the new method starts from the old one's state, with its
    /// nominal output re-expressed through its own input model from the last
    /// applied command, `y_a := N(D~_new^-1(u_{k-1}))`. Where both methods use
    /// the same `K_s` this is exactly the old `y_a` (the spec's wording); where
    /// they differ (e.g. `proposed` to `c-rcf`) keeping the old `y_a` would
    /// scale the command by `K_s_old / K_s_new` in one sample.
    pub fn set_method(&mut self, method: Method) {
        self.method = method;
        self.rebase();
    }

    /// Changes gains between samples, bumpless in the same way as [`Controller::set_method`].
    pub fn set_gains(&mut self, gains: Gains) {
        self.gains = gains;
        self.model.set_k_s(gains.k_s());
        self.rebase();
    }

    fn rebase(&mut self) {
        self.rcf = self.operators();
        let omega = self.omega_of_applied(self.u_prev, self.model.output());
        self.y_a_prev = self.finger.n(omega);
    }

    /// One controller step from reference `r_k` and measurement `y_k` (rad)
    /// to the command `u_k` (§5.1, steps 1-6).
    #[inline]
    pub fn step(&mut self, r: f64, y: f64) -> StepOutput {
        self.step_within(r, y, 0.0, self.u_max)
    }

    /// [`Controller::step`] with the command saturated to `[lo, hi]`, a
    /// sub-range of `[0, u_max]` (a safety supervisor's slew limit). The
    /// anti-windup of step 6 then accounts for the narrower range too.
    #[inline]
    pub fn step_within(&mut self, r: f64, y: f64, lo: f64, hi: f64) -> StepOutput {
        let lo = lo.clamp(0.0, self.u_max);
        let hi = hi.clamp(lo, self.u_max);
        let g = &self.gains;
        // 1. error and F (eq. 15)
        let x_e = r - y;
        let f = tracking::f(self.method.tracking(), g.lambda(), g.kp(), g.kd(), x_e, self.x_e_prev, self.dt);
        // 2. eq. 11
        let y_tilde = y - self.y_a_prev;
        // 3. eq. 16 (eq. 12 when F = 0), clamped to what u_max can reach (D5, §5.2)
        let r_a_max = self.rcf.n(self.rcf.d_tilde_inv(self.u_max));
        let r_a = (r + f - y_tilde).clamp(0.0, r_a_max);
        // 4. omega* = C(r_a) (eq. 10)
        let omega_star = self.rcf.c(r_a);
        // 5. the RCF loop of Fig. 3: u = B^-1(omega* - A(y_a)), y_a = N(omega*)
        let mut y_a = self.rcf.n(omega_star);
        // D9 (§6): proposed-inverse inverts the controller's own PI model exactly
        let u_raw =
            if self.method.uses_inverse() { self.model.inverse(omega_star / self.finger.gamma()) } else { self.rcf.b_inv(omega_star - self.rcf.a(y_a)) };
        // 6. saturation and anti-windup (D5, §5.2)
        let u = u_raw.clamp(lo, hi);
        let model_out = self.model.step(u);
        let saturated = u != u_raw;
        if saturated {
            y_a = self.finger.n(self.omega_of_applied(u, model_out));
        }
        self.y_a_prev = y_a;
        self.x_e_prev = x_e;
        self.u_prev = u;
        StepOutput { u_pa: u, x_e_rad: x_e, f_rad: f, y_tilde_rad: y_tilde, r_a_rad: r_a, y_a_rad: y_a, saturated }
    }
}

/// A controller that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerError {
    /// `dt <= 0` or not finite.
    #[error("dt = {0} s; the sample period must be a finite number > 0")]
    Dt(f64),
    /// `u_max <= 0` or not finite.
    #[error("u_max = {0} Pa; the command limit must be a finite number > 0")]
    UMax(f64),
    /// The hysteresis model is malformed.
    #[error("hysteresis model: {0}")]
    Model(crate::hysteresis::HysteresisError),
}

impl ControllerError {
    /// Stable machine-readable code.
    pub fn code(&self) -> &'static str {
        match self {
            Self::Dt(_) => "config.dt_out_of_range",
            Self::UMax(_) => "config.u_max_out_of_range",
            Self::Model(e) => e.code(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn command_through_operators_equals_d_tilde(r in 0.0..1.5f64, y in 0.0..1.5f64) {
            // §5.1 step 5: by the Bezout identity u = D~(omega*)
            let mut c = Controller::new(&ControllerConfig::paper(Method::Proposed)).unwrap();
            let out = c.step(r, y);
            prop_assume!(!out.saturated);
            let rcf = Rcf::new(Finger::default(), 1.25, 0.75);
            let expected = rcf.d_tilde(rcf.c(out.r_a_rad));
            prop_assert!((out.u_pa - expected).abs() <= 1e-9 * expected.max(1.0));
        }
    }

    #[test]
    fn loop_is_an_integrator_when_unsaturated() {
        // §5.4: r_a,k = r_a,{k-1} + x_e,k + F_k while y_a = r_a
        let mut c = Controller::new(&ControllerConfig::paper(Method::Proposed)).unwrap();
        let first = c.step(1.0, 0.0);
        let second = c.step(1.0, 0.4);
        let expected = first.r_a_rad + second.x_e_rad + second.f_rad;
        assert!((second.r_a_rad - expected).abs() < 1e-12);
    }

    #[test]
    fn command_is_always_within_range() {
        let mut c = Controller::new(&ControllerConfig::paper(Method::ProposedInverse)).unwrap();
        for &(r, y) in &[(3.0, 0.0), (3.0, -5.0), (0.0, 3.0), (1.0, f64::MAX / 1e300)] {
            let out = c.step(r, y);
            assert!((0.0..=U_MAX_PA).contains(&out.u_pa));
        }
    }

    #[test]
    fn bad_config_is_refused() {
        let mut cfg = ControllerConfig::paper(Method::Rcf);
        cfg.dt_s = 0.0;
        assert_eq!(Controller::new(&cfg).unwrap_err().code(), "config.dt_out_of_range");
    }
}
