//! Everything `docs/RESULTS.md` reports, computed once from the code: the
//! scenarios of the paper's figures, the faulty regulators, the linearised
//! loop against simulation, the robustness grid and the model-error study.

use fingerlab_control::robustness::{GridCell, ModelErrorRow, grid, model_error};
use fingerlab_control::scenario::{Scenario, clean_twin};
use fingerlab_control::sim::{Sample, Simulation};
use fingerlab_control::stability::{LinearLoop, OperatingPoint, hysteresis_free, simulated_decay_rate};
use fingerlab_control::twin::DisturbanceParams;
use fingerlab_control::{ControllerConfig, GainUpdate, Method, Trajectory, TwinParams};

use crate::commands::compare::{Entry, Plan, summaries};
use crate::failure::Failure;
use crate::report::MethodSummary;

/// One plan's runs and their summaries.
#[derive(Debug, Clone)]
pub struct PlanRun {
    /// What was run.
    pub plan: Plan,
    /// Every run.
    pub entries: Vec<Entry>,
    /// One summary per method.
    pub summaries: Vec<MethodSummary>,
}

impl PlanRun {
    fn run(plan: Plan, base: &ControllerConfig) -> Result<Self, Failure> {
        let entries = plan.simulate(base, || {})?;
        let summaries = summaries(&entries);
        Ok(Self { plan, entries, summaries })
    }

    /// The mean of metric `key` for method `m`.
    pub fn mean(&self, m: Method, key: &str) -> f64 {
        self.summaries.iter().find(|s| s.method == m.id()).and_then(|s| s.mean(key)).unwrap_or(f64::NAN)
    }

    /// Method `m`'s runs, seed by seed.
    pub fn runs(&self, m: Method) -> impl Iterator<Item = &Entry> {
        self.entries.iter().filter(move |e| e.method == Some(m))
    }
}

/// The floor the input hysteresis leaves at a command of 0 (§7).
#[derive(Debug, Clone)]
pub struct Floor {
    /// `H_p(0)` after the staircase (Pa).
    pub h_p0_pa: f64,
    /// The angle it holds the finger at (rad).
    pub theta_rad: f64,
    /// RMSE over the first 50 s (before the 0 rad step), per method: (measured, truth), mean over seeds.
    pub first_50_s: Vec<(Method, f64, f64)>,
}

/// One line of the check of the linearised loop against simulation.
#[derive(Debug, Clone)]
pub struct DecayCheck {
    /// Method.
    pub method: Method,
    /// Frame delay.
    pub delay: usize,
    /// Lag (s).
    pub tau_p_s: f64,
    /// The twin's `K_s`.
    pub k_s_plant: f64,
    /// Largest pole magnitude of the linearised loop.
    pub linear: f64,
    /// Fitted from a simulation whose hysteresis is its gain (the linearisation's plant).
    pub gain_only: Option<f64>,
    /// Fitted from a simulation of the twin with its PI hysteresis.
    pub with_hysteresis: Option<f64>,
}

/// Every number and run of the report.
#[derive(Debug, Clone)]
pub struct Studies {
    /// The controller design (Table 1).
    pub base: ControllerConfig,
    /// Every scenario of `Scenario::all()`, in order.
    pub scenarios: Vec<PlanRun>,
    /// The faulty regulators' baseline: the same twin with a healthy regulator.
    pub no_fault: PlanRun,
    /// The floor at 0 rad.
    pub floor: Floor,
    /// The largest change of the command when K goes from 0.5 to 2 (Pa), on `proposed`'s fig18 run.
    pub k_effect_pa: f64,
    /// The linearised loop against simulation.
    pub decay: Vec<DecayCheck>,
    /// The robustness grid.
    pub grid: Vec<GridCell>,
    /// The model-error study.
    pub model_error: Vec<ModelErrorRow>,
}

/// The cases of the decay check: (method, delay, tau_p, twin K_s).
pub const DECAY_CASES: [(Method, usize, f64, f64); 8] = [
    (Method::Rcf, 0, 0.1, 0.75),
    (Method::Rcf, 1, 0.1, 0.75),
    (Method::Rcf, 1, 0.1, 0.6),
    (Method::CRcf, 1, 0.1, 0.75),
    (Method::CPdRcf, 1, 0.1, 0.75),
    (Method::HsCPdRcf, 1, 0.1, 0.75),
    (Method::HsCPdRcf, 2, 0.2, 0.75),
    (Method::Proposed, 0, 0.3, 0.6),
];

impl Studies {
    /// Runs everything (a second or two in a release build).
    pub fn compute(base: &ControllerConfig) -> Result<Self, Failure> {
        let refused = |e: fingerlab_control::sim::SimError| Failure::refused(e.code(), e.to_string());
        let scenarios = Scenario::all().into_iter().map(|s| PlanRun::run(Plan::of(s), base)).collect::<Result<Vec<_>, _>>()?;
        let fig18 = scenarios.iter().find(|r| r.plan.scenario.as_ref().is_some_and(|s| s.id == "fig18"));
        let no_fault = PlanRun::run(
            Plan {
                scenario: None,
                methods: Method::ALL.to_vec(),
                seeds: (0..5).collect(),
                twin: TwinParams { disturbance: DisturbanceParams::none(), ..TwinParams::default() },
                reference: (Trajectory::staircase(), "staircase".into()),
                duration_s: 60.0,
            },
            base,
        )?;
        let floor = floor(base, fig18).map_err(refused)?;
        let k_effect_pa = k_effect(base).map_err(refused)?;
        let decay = DECAY_CASES
            .iter()
            .map(|&(method, delay, tau_p_s, k_s_plant)| {
                let config = ControllerConfig { method, ..base.clone() };
                let l = LinearLoop::new(&config, tau_p_s, k_s_plant, delay, OperatingPoint::default());
                let twin = TwinParams { delay_samples: delay, tau_p_s, k_s: k_s_plant, ..TwinParams::deterministic() };
                let gain_only = TwinParams { hysteresis: Some(hysteresis_free(k_s_plant)), ..twin.clone() };
                let fit = |t: &TwinParams| simulated_decay_rate(&config, t, OperatingPoint::default(), 0.01, l.dynamic_order());
                DecayCheck { method, delay, tau_p_s, k_s_plant, linear: l.spectral_radius(), gain_only: fit(&gain_only), with_hysteresis: fit(&twin) }
            })
            .collect();
        let staircase = Trajectory::staircase();
        let grid = grid(base, &staircase, 60.0, &Method::ALL).map_err(refused)?;
        let model_error = model_error(base, &clean_twin(), &staircase, 60.0).map_err(|e| Failure::refused(e.code(), e.to_string()))?;
        Ok(Self { base: base.clone(), scenarios, no_fault, floor, k_effect_pa, decay, grid, model_error })
    }

    /// A scenario's runs by id.
    pub fn scenario(&self, id: &str) -> &PlanRun {
        self.scenarios
            .iter()
            .find(|r| r.plan.scenario.as_ref().is_some_and(|s| s.id == id))
            .unwrap_or_else(|| panic!("scenario {id} is one of Scenario::all()"))
    }

    /// The grid cell of `m` at `(delay, tau, ratio)`.
    pub fn cell(&self, m: Method, delay: usize, tau: f64, ratio: f64) -> Option<&GridCell> {
        self.grid.iter().find(|c| c.method == m && c.delay == delay && c.tau_p_s == tau && c.ratio == ratio)
    }
}

fn rmse_until(samples: &[Sample], t_end: f64, y: impl Fn(&Sample) -> f64) -> f64 {
    let e: Vec<f64> = samples.iter().filter(|s| s.t_s < t_end).map(|s| s.reference_rad - y(s)).collect();
    (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt()
}

fn floor(base: &ControllerConfig, fig18: Option<&PlanRun>) -> Result<Floor, fingerlab_control::sim::SimError> {
    let config = ControllerConfig { method: Method::Proposed, ..base.clone() };
    let mut run = Simulation::new(&config, &clean_twin(), Trajectory::staircase(), 0)?;
    (0..600).for_each(|_| {
        run.step();
    });
    let h_p0_pa = run.twin().hysteresis().peek(0.0);
    let theta_rad = run.twin().finger().theta(h_p0_pa);
    let first_50_s = match fig18 {
        Some(r) => r
            .plan
            .methods
            .iter()
            .map(|&m| {
                let runs: Vec<&Entry> = r.runs(m).collect();
                let n = runs.len().max(1) as f64;
                let measured = runs.iter().map(|e| rmse_until(&e.samples, 50.0, |s| s.angle_rad)).sum::<f64>() / n;
                let truth = runs.iter().map(|e| rmse_until(&e.samples, 50.0, |s| s.true_angle_rad)).sum::<f64>() / n;
                (m, measured, truth)
            })
            .collect(),
        None => vec![],
    };
    Ok(Floor { h_p0_pa, theta_rad, first_50_s })
}

/// K cancels out of the command (eq. 32): the same run with K = 0.5 and K = 2.
fn k_effect(base: &ControllerConfig) -> Result<f64, fingerlab_control::sim::SimError> {
    let with_k = |k: f64| -> Result<Vec<Sample>, fingerlab_control::sim::SimError> {
        let gains = GainUpdate { k: Some(k), ..Default::default() }.apply(&base.gains).unwrap_or(base.gains);
        let config = ControllerConfig { method: Method::Proposed, gains, ..base.clone() };
        fingerlab_control::sim::simulate(&config, &TwinParams::default(), &Trajectory::staircase(), 60.0, 0)
    };
    let (a, b) = (with_k(0.5)?, with_k(2.0)?);
    Ok(a.iter().zip(&b).map(|(x, y)| (x.command_pa - y.command_pa).abs()).fold(0.0, f64::max))
}
