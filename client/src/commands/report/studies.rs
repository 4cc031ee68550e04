//! Everything `docs/RESULTS.md` reports, computed once from the code: the
//! scenarios of the paper's figures, the K_s sweep of Fig. 8, the faulty
//! regulators, the linearised loop against simulation, the robustness grid,
//! the sensitivity to lag and delay, and the model-error study.

use fingerlab_control::identify::{IdentifiedModel, IdentifyOptions, identify, sweep_commands};
use fingerlab_control::robustness::{DELAYS, GridCell, ModelErrorRow, grid, grid_twin, model_error};
use fingerlab_control::scenario::{Scenario, clean_twin};
use fingerlab_control::sim::{Sample, Simulation, open_loop, score_truth, simulate};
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
    /// `fig18`'s plan with no frame of delay (the paper's simulations have none).
    pub fig18_d0: PlanRun,
    /// The sweep and identification of the Fig. 8 analogue.
    pub fig08: Fig08,
    /// The grid's clean twin at ratio 1 with no lag (tau_p = 0), every method and delay.
    pub no_lag: Vec<GridCell>,
    /// The brake check of the improved PD, one per cell of the sensitivity table.
    pub brake: Vec<BrakeCheck>,
}

/// The lags of the sensitivity table (s): none, then three of the grid's.
pub const SENSITIVITY_TAUS_S: [f64; 4] = [0.0, 0.05, 0.1, 0.2];

/// The amplitudes of `fingerlab sweep`'s default (kPa).
pub const SWEEP_AMPLITUDES_KPA: [f64; 4] = [15.0, 30.0, 45.0, 60.0];

/// The Fig. 8 analogue: `fingerlab sweep` (its defaults: the default twin,
/// seed 0) and `fingerlab identify` (64 thresholds, lags up to 5 samples).
#[derive(Debug, Clone)]
pub struct Fig08 {
    /// The sweep's samples.
    pub samples: Vec<Sample>,
    /// What identify fits to them.
    pub model: IdentifiedModel,
    /// The identified model's `H_p` of the sweep's commands (Pa).
    pub model_pa: Vec<f64>,
}

/// The largest error the staircase's steps give the improved PD (rad): its
/// steps are 0.5 rad, so K_F stays at or above `K_F(0.5)` once a step is under way.
pub const LARGEST_STEP_RAD: f64 = 0.5;

/// The improved PD's vibration between two conventional PDs: the full brake
/// (`hs-c-pd-rcf`, Table 1's Kp and Kd) and the weakest brake K_F gives it
/// on the staircase (Kp and Kd times `K_F(0.5 rad)`), on the clean twin.
#[derive(Debug, Clone, PartialEq)]
pub struct BrakeCheck {
    /// Frame delay.
    pub delay: usize,
    /// Lag (s).
    pub tau_p_s: f64,
    /// `hs-c-pd-rcf`'s vibration of θ (rad).
    pub full: f64,
    /// `proposed`'s.
    pub proposed: f64,
    /// `hs-c-pd-rcf` with Kp and Kd scaled by `K_F(0.5 rad)`.
    pub weakest: f64,
}

/// Relative difference that is rounding, not a difference (the brake check's only tolerance).
pub const ROUNDING: f64 = 1e-9;

impl BrakeCheck {
    /// The mechanism's prediction: `full <= proposed <= weakest`, equal to
    /// rounding counting as equal (where no loop rings, the three runs give
    /// the same vibration but for the last bits).
    pub fn holds(&self) -> bool {
        let le = |a: f64, b: f64| a <= b + ROUNDING * b.abs().max(1.0);
        le(self.full, self.proposed) && le(self.proposed, self.weakest)
    }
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
        let fig18_d0 = PlanRun::run(
            Plan {
                scenario: None,
                methods: Method::ALL.to_vec(),
                seeds: (0..5).collect(),
                twin: TwinParams { delay_samples: 0, ..TwinParams::default() },
                reference: (Trajectory::staircase(), "staircase".into()),
                duration_s: 60.0,
            },
            base,
        )?;
        let fig08 = fig08(base).map_err(|e| Failure::refused(e.code(), e.to_string()))?;
        let no_lag = no_lag(base, &staircase).map_err(refused)?;
        let mut studies =
            Self { base: base.clone(), scenarios, no_fault, floor, k_effect_pa, decay, grid, model_error, fig18_d0, fig08, no_lag, brake: vec![] };
        studies.brake = brake(&studies, &staircase).map_err(refused)?;
        Ok(studies)
    }

    /// The clean cell of `m` at ratio 1 with `delay` and `tau` (tau 0 from [`Studies::no_lag`]).
    pub fn sensitivity_cell(&self, m: Method, delay: usize, tau: f64) -> Option<&GridCell> {
        if tau == 0.0 { self.no_lag.iter().find(|c| c.method == m && c.delay == delay) } else { self.cell(m, delay, tau, 1.0) }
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

fn fig08(base: &ControllerConfig) -> Result<Fig08, fingerlab_control::robustness::StudyError> {
    let amplitudes: Vec<f64> = SWEEP_AMPLITUDES_KPA.iter().map(|a| a * 1e3).collect();
    let commands = sweep_commands(&amplitudes, 20.0, base.dt_s);
    let samples = open_loop(&TwinParams::default(), &commands, base.dt_s, 0)?;
    let u: Vec<f64> = samples.iter().map(|s| s.command_pa).collect();
    let y: Vec<f64> = samples.iter().map(|s| s.angle_rad).collect();
    let model = identify(&base.finger, &u, &y, &IdentifyOptions::default())?;
    let mut pi = fingerlab_control::hysteresis::PiModel::new(&model.params()).map_err(fingerlab_control::identify::IdentifyError::Model)?;
    let model_pa = u.iter().map(|&c| pi.step(c)).collect();
    Ok(Fig08 { samples, model, model_pa })
}

/// Every method on the clean twin with no lag, ratio 1, each delay of the grid.
fn no_lag(base: &ControllerConfig, reference: &Trajectory) -> Result<Vec<GridCell>, fingerlab_control::sim::SimError> {
    let mut out = vec![];
    for method in Method::ALL {
        let config = ControllerConfig { method, ..base.clone() };
        for delay in DELAYS {
            let twin = grid_twin(base.gains.k_s(), delay, 0.0, 1.0);
            let truth = score_truth(&simulate(&config, &twin, reference, 60.0, 0)?);
            let linear = LinearLoop::new(&config, 0.0, twin.k_s, delay, OperatingPoint::default());
            out.push(GridCell {
                method,
                delay,
                tau_p_s: 0.0,
                ratio: 1.0,
                rmse_rad: truth.rmse_rad,
                vibration_rad: truth.vibration_rad,
                spectral_radius: linear.spectral_radius(),
            });
        }
    }
    Ok(out)
}

/// The brake check on every cell of the sensitivity table.
fn brake(s: &Studies, reference: &Trajectory) -> Result<Vec<BrakeCheck>, fingerlab_control::sim::SimError> {
    let g = s.base.gains;
    let kf = fingerlab_control::tracking::k_f(g.lambda(), g.kp(), LARGEST_STEP_RAD);
    let weak = GainUpdate { kp: Some(g.kp() * kf), kd: Some(g.kd() * kf), ..Default::default() }.apply(&g).unwrap_or(g);
    let config = ControllerConfig { method: Method::HsCPdRcf, gains: weak, ..s.base.clone() };
    let mut out = vec![];
    for delay in DELAYS {
        for tau in SENSITIVITY_TAUS_S {
            let vib = |m: Method| s.sensitivity_cell(m, delay, tau).map(|c| c.vibration_rad).unwrap_or(f64::NAN);
            let twin = grid_twin(s.base.gains.k_s(), delay, tau, 1.0);
            let weakest = score_truth(&simulate(&config, &twin, reference, 60.0, 0)?).vibration_rad;
            out.push(BrakeCheck { delay, tau_p_s: tau, full: vib(Method::HsCPdRcf), proposed: vib(Method::Proposed), weakest });
        }
    }
    Ok(out)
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
