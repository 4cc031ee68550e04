//! The digital twin of the finger rig (`docs/MODEL.md` §7).
//!
//! Command `u` (Pa, zero-order hold) -> the pressure regulator (healthy by
//! default; faults of §7.2 in [`crate::regulator`]) -> input hysteresis `H_p` (§1) ->
//! pneumatic lag `dp/dt = (H_p(u) - p) / tau_p` (exact exponential sub-steps
//! of 1 ms) -> static bending `theta = N(gamma p)` -> output disturbance
//! `Delta_d` (Fig. 5) -> measurement noise -> frame delay.
//!
//! Everything random comes from one seeded ChaCha8 generator: the same seed and
//! inputs give bit-identical output on every platform. A part that is switched
//! off draws no random numbers at all.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::finger::{Finger, FingerParams};
use crate::hysteresis::{HysteresisError, PiModel, PiParams};
use crate::regulator::{Regulator, RegulatorParams};

/// Ornstein-Uhlenbeck noise with stationary standard deviation `sigma_rad`
/// and correlation time `tau_s`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OuParams {
    /// Stationary standard deviation (rad).
    pub sigma_rad: f64,
    /// Correlation time (s).
    pub tau_s: f64,
}

/// A sinusoidal disturbance `amplitude sin(2 pi f t + phase)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SinusoidParams {
    /// Amplitude (rad).
    pub amplitude_rad: f64,
    /// Frequency (Hz).
    pub frequency_hz: f64,
    /// Phase (rad).
    #[serde(default)]
    pub phase_rad: f64,
}

/// A step disturbance of `size_rad` from time `t_s` on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepParams {
    /// Time the step happens (s).
    pub t_s: f64,
    /// Size (rad).
    pub size_rad: f64,
}

/// The output disturbance `Delta_d` of Fig. 5: a sum of parts, bounded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceParams {
    /// Ornstein-Uhlenbeck part, if any.
    #[serde(default)]
    pub ou: Option<OuParams>,
    /// Sinusoids.
    #[serde(default)]
    pub sinusoids: Vec<SinusoidParams>,
    /// Steps.
    #[serde(default)]
    pub steps: Vec<StepParams>,
    /// `|Delta_d| <= bound_rad`.
    pub bound_rad: f64,
}

impl Default for DisturbanceParams {
    /// The default "poor regulator": OU sigma = 0.04 rad, tau = 0.5 s, bound 0.3 rad.
    fn default() -> Self {
        Self { ou: Some(OuParams { sigma_rad: 0.04, tau_s: 0.5 }), sinusoids: vec![], steps: vec![], bound_rad: 0.3 }
    }
}

impl DisturbanceParams {
    /// No disturbance at all.
    pub fn none() -> Self {
        Self { ou: None, sinusoids: vec![], steps: vec![], bound_rad: 0.0 }
    }
}

/// Everything the twin is built from (defaults: `docs/MODEL.md` §7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TwinParams {
    /// Finger geometry and material (Table 1).
    pub finger: FingerParams,
    /// The twin's own hysteresis gain `K_s` (default 0.75; D3 of
    /// `docs/MODEL.md` §7.1). Ignored when `hysteresis` is given.
    pub k_s: f64,
    /// Number of thresholds (default 64). Ignored when `hysteresis` is given.
    pub n_thresholds: usize,
    /// An explicit hysteresis model (e.g. identified from the rig) instead of
    /// the paper's density scaled to `k_s`.
    pub hysteresis: Option<PiParams>,
    /// Pneumatic time constant `tau_p` (s); 0 for no lag (default 0.1 s,
    /// **D16** of `docs/MODEL.md` §13).
    pub tau_p_s: f64,
    /// Integration sub-step (s), 1 ms.
    pub substep_s: f64,
    /// Output disturbance.
    pub disturbance: DisturbanceParams,
    /// Gaussian measurement noise (rad).
    pub noise_rad: f64,
    /// Frame delay of the measurement, in samples.
    pub delay_samples: usize,
    /// The pressure regulator between the command and the chain (§7.2);
    /// healthy by default, so configurations and manifests written before
    /// it existed load unchanged.
    pub regulator: RegulatorParams,
}

impl Default for TwinParams {
    fn default() -> Self {
        Self {
            finger: FingerParams::default(),
            k_s: 0.75,
            n_thresholds: 64,
            hysteresis: None,
            tau_p_s: 0.1,
            substep_s: 1e-3,
            disturbance: DisturbanceParams::default(),
            noise_rad: 0.005,
            delay_samples: 1,
            regulator: RegulatorParams::default(),
        }
    }
}

impl TwinParams {
    /// The hysteresis model the twin runs.
    pub fn hysteresis_params(&self) -> PiParams {
        self.hysteresis.clone().unwrap_or_else(|| PiParams::paper(self.k_s, self.n_thresholds))
    }

    /// A twin with no disturbance, no noise and no delay: no randomness at all.
    pub fn deterministic() -> Self {
        Self { disturbance: DisturbanceParams::none(), noise_rad: 0.0, delay_samples: 0, ..Self::default() }
    }
}

/// Bad twin parameters.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TwinError {
    /// A parameter outside its range.
    #[error("twin parameter {name} = {value}: {allowed}")]
    Param {
        /// Field name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The hysteresis model is malformed.
    #[error("twin hysteresis: {0}")]
    Hysteresis(HysteresisError),
}

impl TwinError {
    /// Stable machine-readable code.
    pub fn code(&self) -> &'static str {
        match self {
            Self::Param { .. } => "twin.param_out_of_range",
            Self::Hysteresis(e) => e.code(),
        }
    }
}

/// What the twin knows and a real rig would not (recorded beside the measurement).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TwinTruth {
    /// Pressure in the finger `p` (Pa).
    pub p_pa: f64,
    /// True bending angle `theta` (rad).
    pub theta_rad: f64,
    /// Output disturbance `Delta_d` (rad).
    pub disturbance_rad: f64,
}

/// The twin's state. [`Twin::measure`] and [`Twin::apply`] allocate nothing.
#[derive(Debug, Clone)]
pub struct Twin {
    params: TwinParams,
    finger: Finger,
    regulator: Regulator,
    hysteresis: PiModel,
    dt: f64,
    substeps: u32,
    /// `exp(-h / tau_p)` for one sub-step `h`.
    decay: f64,
    /// OU per-sample factor and innovation scale.
    ou_a: f64,
    ou_b: f64,
    rng: ChaCha8Rng,
    /// Sample index k; the time is `k dt` (no drift from summing dt; D7, §7.1).
    k: u64,
    t: f64,
    p: f64,
    ou: f64,
    disturbance: f64,
    /// Raw measurements of the last `delay + 1` samples (ring).
    delay_line: Vec<f64>,
    delay_head: usize,
    primed: bool,
}

fn check(name: &'static str, value: f64, ok: bool, allowed: &'static str) -> Result<(), TwinError> {
    if value.is_finite() && ok { Ok(()) } else { Err(TwinError::Param { name, value, allowed }) }
}

impl Twin {
    /// A twin at rest (p = 0) at t = 0, sampled every `dt_s`, seeded with `seed`.
    pub fn new(params: &TwinParams, dt_s: f64, seed: u64) -> Result<Self, TwinError> {
        check("dt_s", dt_s, dt_s > 0.0, "must be > 0")?;
        // 0 is no lag at all (the pressure is H_p at once): exp(-h / 0) = 0
        check("tau_p_s", params.tau_p_s, params.tau_p_s >= 0.0, "must be >= 0")?;
        check("substep_s", params.substep_s, params.substep_s > 0.0, "must be > 0")?;
        check("noise_rad", params.noise_rad, params.noise_rad >= 0.0, "must be >= 0")?;
        check("k_s", params.k_s, params.k_s > 0.0, "must be > 0")?;
        let d = &params.disturbance;
        check("disturbance.bound_rad", d.bound_rad, d.bound_rad >= 0.0, "must be >= 0")?;
        if let Some(ou) = d.ou {
            check("disturbance.ou.sigma_rad", ou.sigma_rad, ou.sigma_rad >= 0.0, "must be >= 0")?;
            check("disturbance.ou.tau_s", ou.tau_s, ou.tau_s > 0.0, "must be > 0")?;
        }
        for s in &d.sinusoids {
            check("disturbance.sinusoids.amplitude_rad", s.amplitude_rad, true, "must be finite")?;
            check("disturbance.sinusoids.frequency_hz", s.frequency_hz, s.frequency_hz >= 0.0, "must be >= 0")?;
            check("disturbance.sinusoids.phase_rad", s.phase_rad, true, "must be finite")?;
        }
        for s in &d.steps {
            check("disturbance.steps.t_s", s.t_s, true, "must be finite")?;
            check("disturbance.steps.size_rad", s.size_rad, true, "must be finite")?;
        }
        if let Some((name, value, allowed)) = params.regulator.invalid() {
            return Err(TwinError::Param { name, value, allowed });
        }
        if params.delay_samples > 1000 {
            return Err(TwinError::Param { name: "delay_samples", value: params.delay_samples as f64, allowed: "must be <= 1000" });
        }
        let hysteresis = PiModel::new(&params.hysteresis_params()).map_err(TwinError::Hysteresis)?;
        let substeps = (dt_s / params.substep_s).ceil().max(1.0) as u32;
        let h = dt_s / substeps as f64;
        let (ou_a, ou_b) = match d.ou {
            Some(ou) if ou.sigma_rad > 0.0 => {
                let a = (-dt_s / ou.tau_s).exp();
                (a, ou.sigma_rad * (1.0 - a * a).sqrt())
            }
            _ => (0.0, 0.0),
        };
        let mut twin = Self {
            params: params.clone(),
            finger: Finger::new(params.finger),
            regulator: Regulator::new(params.regulator),
            hysteresis,
            dt: dt_s,
            substeps,
            decay: (-h / params.tau_p_s).exp(),
            ou_a,
            ou_b,
            rng: ChaCha8Rng::seed_from_u64(seed),
            k: 0,
            t: 0.0,
            p: 0.0,
            ou: 0.0,
            disturbance: 0.0,
            delay_line: vec![0.0; params.delay_samples + 1],
            delay_head: 0,
            primed: false,
        };
        twin.disturbance = twin.deterministic_disturbance(0.0);
        Ok(twin)
    }

    /// Back to rest at t = 0 with a new seed, as [`Twin::new`] would build it,
    /// without allocating (a server starting a run).
    pub fn reset(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.regulator.reset();
        self.hysteresis.reset();
        self.k = 0;
        self.t = 0.0;
        self.p = 0.0;
        self.ou = 0.0;
        self.delay_head = 0;
        self.primed = false;
        self.disturbance = self.deterministic_disturbance(0.0);
    }

    /// The sample period (s).
    pub fn dt_s(&self) -> f64 {
        self.dt
    }

    /// The parameters the twin was built with.
    pub fn params(&self) -> &TwinParams {
        &self.params
    }

    /// The time of the current sample (s).
    pub fn time(&self) -> f64 {
        self.t
    }

    /// The finger model.
    pub fn finger(&self) -> &Finger {
        &self.finger
    }

    /// The twin's own hysteresis (its true `K_s` is `hysteresis().k_s()`).
    pub fn hysteresis(&self) -> &PiModel {
        &self.hysteresis
    }

    /// The truth at the current sample.
    pub fn truth(&self) -> TwinTruth {
        TwinTruth { p_pa: self.p, theta_rad: self.theta(), disturbance_rad: self.disturbance }
    }

    fn theta(&self) -> f64 {
        self.finger.theta(self.p).max(0.0)
    }

    fn deterministic_disturbance(&self, t: f64) -> f64 {
        let d = &self.params.disturbance;
        let sines: f64 = d.sinusoids.iter().map(|s| s.amplitude_rad * (2.0 * std::f64::consts::PI * s.frequency_hz * t + s.phase_rad).sin()).sum();
        let steps: f64 = d.steps.iter().filter(|s| t >= s.t_s).map(|s| s.size_rad).sum();
        (self.ou + sines + steps).clamp(-d.bound_rad, d.bound_rad)
    }

    /// The measurement of this sample: `y = theta + Delta_d + noise`, seen
    /// `delay_samples` samples late. Call once per sample, before [`Twin::apply`].
    pub fn measure(&mut self) -> f64 {
        let noise = if self.params.noise_rad > 0.0 {
            let xi: f64 = StandardNormal.sample(&mut self.rng);
            self.params.noise_rad * xi
        } else {
            0.0
        };
        let raw = self.theta() + self.disturbance + noise;
        if !self.primed {
            // D8 (§7.3): before the first frame arrives, the camera shows the finger at rest
            self.delay_line.iter_mut().for_each(|v| *v = raw);
            self.primed = true;
        }
        let len = self.delay_line.len();
        self.delay_line[self.delay_head] = raw;
        self.delay_head = (self.delay_head + 1) % len;
        // the oldest entry is `delay` samples old
        self.delay_line[self.delay_head % len]
    }

    /// Holds command `u` (Pa) over one sample and advances to the next.
    pub fn apply(&mut self, u_pa: f64) {
        let set_pa = self.regulator.step(u_pa, self.t);
        let target = self.hysteresis.step(set_pa);
        for _ in 0..self.substeps {
            self.p = target + (self.p - target) * self.decay;
        }
        if self.ou_b > 0.0 {
            let xi: f64 = StandardNormal.sample(&mut self.rng);
            self.ou = self.ou * self.ou_a + self.ou_b * xi;
        }
        self.k += 1;
        self.t = self.k as f64 * self.dt;
        self.disturbance = self.deterministic_disturbance(self.t);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lag_is_exact_exponential() {
        let mut params = TwinParams::deterministic();
        params.k_s = 1.0;
        let mut twin = Twin::new(&params, 0.1, 0).unwrap();
        twin.apply(40_000.0);
        let target = twin.hysteresis().output();
        let expected = target * (1.0 - (-0.1f64 / 0.1).exp());
        assert!((twin.truth().p_pa - expected).abs() < 1e-9 * expected, "{} {}", twin.truth().p_pa, expected);
    }

    #[test]
    fn delay_shifts_measurement() {
        let mut params = TwinParams::deterministic();
        params.delay_samples = 2;
        let mut twin = Twin::new(&params, 0.1, 0).unwrap();
        let mut truth = vec![];
        let mut seen = vec![];
        for k in 0..8 {
            truth.push(twin.truth().theta_rad);
            seen.push(twin.measure());
            twin.apply(10_000.0 * k as f64);
        }
        for k in 2..8 {
            assert_eq!(seen[k], truth[k - 2]);
        }
    }

    #[test]
    fn disturbance_is_bounded_and_seeded() {
        let mut params = TwinParams::default();
        params.disturbance.ou = Some(OuParams { sigma_rad: 1.0, tau_s: 0.5 });
        let run = |seed| {
            let mut twin = Twin::new(&params, 0.1, seed).unwrap();
            (0..500)
                .map(|_| {
                    let y = twin.measure();
                    twin.apply(0.0);
                    assert!(twin.truth().disturbance_rad.abs() <= 0.3);
                    y
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
    }

    #[test]
    fn steps_and_sinusoids_add_up() {
        let mut params = TwinParams::deterministic();
        params.disturbance = DisturbanceParams {
            ou: None,
            sinusoids: vec![SinusoidParams { amplitude_rad: 0.1, frequency_hz: 0.25, phase_rad: 0.0 }],
            steps: vec![StepParams { t_s: 0.5, size_rad: 0.05 }],
            bound_rad: 1.0,
        };
        let mut twin = Twin::new(&params, 0.1, 0).unwrap();
        for _ in 0..10 {
            twin.apply(0.0);
        }
        let t = twin.time();
        let expected = 0.1 * (2.0 * std::f64::consts::PI * 0.25 * t).sin() + 0.05;
        assert!((twin.truth().disturbance_rad - expected).abs() < 1e-12);
    }

    #[test]
    fn reset_is_a_fresh_twin() {
        let run = |twin: &mut Twin| {
            (0..50)
                .map(|k| {
                    let y = twin.measure();
                    twin.apply(1000.0 * k as f64);
                    y
                })
                .collect::<Vec<_>>()
        };
        let mut fresh = Twin::new(&TwinParams::default(), 0.1, 9).unwrap();
        let expected = run(&mut fresh);
        let mut used = Twin::new(&TwinParams::default(), 0.1, 1).unwrap();
        run(&mut used);
        used.reset(9);
        assert_eq!(run(&mut used), expected);
    }

    #[test]
    fn a_faulty_regulator_changes_the_pressure_as_specified() {
        // no hysteresis to speak of (one threshold at 0: H_p(u) = K_s u) and no lag left after 2 s
        let mut params = TwinParams::deterministic();
        params.hysteresis = Some(PiParams { thresholds_pa: vec![0.0], weights: vec![1.0] });
        let settle = |params: &TwinParams, u: f64| {
            let mut twin = Twin::new(params, 0.1, 0).unwrap();
            (0..20).for_each(|_| twin.apply(u));
            twin.truth().p_pa
        };
        let healthy = settle(&params, 20_000.0);
        assert!((healthy - 20_000.0).abs() < 1.0, "{healthy}");
        // gain and offset: 0.8 u + 3 kPa
        params.regulator = RegulatorParams { gain: 0.8, offset_pa: 3_000.0, ..Default::default() };
        assert!((settle(&params, 20_000.0) - 19_000.0).abs() < 1.0);
        // drift: the gain at t = 1.9 s (the last applied sample) is 1 - 0.1 * 1.9
        params.regulator = RegulatorParams { gain_drift_per_s: -0.1, ..Default::default() };
        let mut twin = Twin::new(&params, 0.1, 0).unwrap();
        (0..60).for_each(|_| twin.apply(20_000.0));
        let expected = 20_000.0 * (1.0 - 0.1 * 5.9);
        assert!((twin.truth().p_pa - expected).abs() < 200.0, "{} vs {expected}", twin.truth().p_pa);
        // a sticking valve: commands that creep by less than the band never reach the finger
        params.regulator = RegulatorParams { dead_band_pa: 5_000.0, ..Default::default() };
        let mut twin = Twin::new(&params, 0.1, 0).unwrap();
        for k in 0..40 {
            twin.apply(100.0 * k as f64);
        }
        assert_eq!(twin.truth().p_pa, 0.0, "stuck at rest below the band");
        twin.apply(6_000.0);
        // beyond the band it jumps: one sample of the lag, 6 kPa (1 - e^-1)
        let jumped = 6_000.0 * (1.0 - (-1.0f64).exp());
        assert!((twin.truth().p_pa - jumped).abs() < 1e-6, "{} vs {jumped}", twin.truth().p_pa);
        // and the twin refuses a broken one with the field's name
        params.regulator.dead_band_pa = -1.0;
        assert!(Twin::new(&params, 0.1, 0).unwrap_err().to_string().contains("regulator.dead_band_pa"));
    }

    #[test]
    fn configs_without_a_regulator_still_load() {
        let old = r#"{"k_s":0.8,"tau_p_s":0.2}"#;
        let p: TwinParams = serde_json::from_str(old).unwrap();
        assert!(p.regulator.is_healthy());
        assert_eq!(p.k_s, 0.8);
    }

    #[test]
    fn bad_params_are_refused() {
        let params = TwinParams { tau_p_s: -1.0, ..TwinParams::default() };
        assert_eq!(Twin::new(&params, 0.1, 0).unwrap_err().code(), "twin.param_out_of_range");
        assert!(Twin::new(&TwinParams::default(), f64::NAN, 0).is_err());
    }
}
