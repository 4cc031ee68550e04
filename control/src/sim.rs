//! Offline runs: the controller of `docs/MODEL.md` §5 closed around the twin
//! of §7, sample by sample, faster than real time ([`Simulation`]), and the
//! recorded [`Sample`] every loop writes, offline or on a server.
//!
//! One sample k: measure `y_k`, compute `u_k`, hold it over `[t_k, t_k + dt)`
//! (`docs/MODEL.md` §5.3). This is the same order the server's loop uses, so a
//! server run and an offline run with the same seed give the same numbers.

use crate::controller::{Controller, ControllerConfig, ControllerError, StepOutput};
use crate::method::Method;
use crate::score::{Scores, score};
use crate::trajectory::Trajectory;
use crate::twin::{Twin, TwinError, TwinParams, TwinTruth};

/// One recorded sample (SI units; files convert to the units in their column names).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sample {
    /// Sample index k.
    pub seq: u64,
    /// Time `t_k` (s).
    pub t_s: f64,
    /// Reference `r_k` (rad).
    pub reference_rad: f64,
    /// Measured angle `y_k` (rad).
    pub angle_rad: f64,
    /// Nominal output `y_a,k` (rad).
    pub nominal_rad: f64,
    /// `r_k - y_k` (rad).
    pub error_rad: f64,
    /// `F_k` (rad).
    pub f_rad: f64,
    /// `r_a,k` (rad).
    pub r_a_rad: f64,
    /// Applied command `u_k` (Pa).
    pub command_pa: f64,
    /// Pressure in the finger at `t_k` (Pa; the twin's truth).
    pub pressure_pa: f64,
    /// True angle at `t_k` (rad; twin truth).
    pub true_angle_rad: f64,
    /// Output disturbance at `t_k` (rad; twin truth).
    pub disturbance_rad: f64,
}

impl Sample {
    /// The sample of one controller step: sample index `seq`, run time `t_s`,
    /// reference `r_k` and measurement `y_k` (rad) and what
    /// [`Controller::step`] made of them. The command is the controller's
    /// `u_k`; a shell that limits it further (a safety supervisor) overwrites
    /// `command_pa` with what it applied. The plant's side (pressure, truth)
    /// is 0 until [`Sample::with_truth`] or the shell fills it in.
    ///
    /// This is the one place where a step's output becomes a recorded sample,
    /// offline ([`Simulation::step`]) and on a server alike.
    #[inline]
    pub fn from_step(seq: u64, t_s: f64, reference_rad: f64, angle_rad: f64, out: &StepOutput) -> Self {
        Self {
            seq,
            t_s,
            reference_rad,
            angle_rad,
            nominal_rad: out.y_a_rad,
            error_rad: out.x_e_rad,
            f_rad: out.f_rad,
            r_a_rad: out.r_a_rad,
            command_pa: out.u_pa,
            ..Self::default()
        }
    }

    /// The same sample with the twin's truth at `t_k` (pressure, true angle,
    /// output disturbance) filled in.
    #[inline]
    pub fn with_truth(self, truth: &TwinTruth) -> Self {
        Self { pressure_pa: truth.p_pa, true_angle_rad: truth.theta_rad, disturbance_rad: truth.disturbance_rad, ..self }
    }
}

/// Why a run cannot be set up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// Bad controller configuration.
    #[error(transparent)]
    Controller(#[from] ControllerError),
    /// Bad twin parameters.
    #[error(transparent)]
    Twin(#[from] TwinError),
}

impl SimError {
    /// Stable machine-readable code.
    pub fn code(&self) -> &'static str {
        match self {
            Self::Controller(e) => e.code(),
            Self::Twin(e) => e.code(),
        }
    }
}

/// An offline run: a controller closed around a twin, following a trajectory.
#[derive(Debug, Clone)]
pub struct Simulation {
    controller: Controller,
    twin: Twin,
    trajectory: Trajectory,
    seq: u64,
}

impl Simulation {
    /// A simulation at the start of a run.
    pub fn new(controller: &ControllerConfig, twin: &TwinParams, trajectory: Trajectory, seed: u64) -> Result<Self, SimError> {
        Ok(Self { controller: Controller::new(controller)?, twin: Twin::new(twin, controller.dt_s, seed)?, trajectory, seq: 0 })
    }

    /// The controller, e.g. to switch method mid-run.
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
    }

    /// The twin.
    pub fn twin(&self) -> &Twin {
        &self.twin
    }

    /// One sample: measure, decide, act (D7, `docs/MODEL.md` §5.3). Allocates nothing.
    #[inline]
    pub fn step(&mut self) -> Sample {
        let t = self.twin.time();
        let truth = self.twin.truth();
        let y = self.twin.measure();
        let r = self.trajectory.sample(t);
        let out = self.controller.step(r, y);
        self.twin.apply(out.u_pa);
        let sample = Sample::from_step(self.seq, t, r, y, &out).with_truth(&truth);
        self.seq += 1;
        sample
    }
}

/// The number of samples in `duration_s` at `dt_s`: `round(duration / dt)`.
pub fn sample_count(duration_s: f64, dt_s: f64) -> usize {
    (duration_s / dt_s).round().max(0.0) as usize
}

/// Runs `method` on the twin for `duration_s` and returns every sample.
pub fn simulate(controller: &ControllerConfig, twin: &TwinParams, trajectory: &Trajectory, duration_s: f64, seed: u64) -> Result<Vec<Sample>, SimError> {
    let mut run = Simulation::new(controller, twin, trajectory.clone(), seed)?;
    Ok((0..sample_count(duration_s, controller.dt_s)).map(|_| run.step()).collect())
}

/// Scores samples against the measurement (`docs/MODEL.md` §8).
pub fn score_measured(samples: &[Sample]) -> Scores {
    let (t, r, y) = columns(samples, |s| s.angle_rad);
    score(&t, &r, &y)
}

/// Scores samples against the twin's true angle.
pub fn score_truth(samples: &[Sample]) -> Scores {
    let (t, r, y) = columns(samples, |s| s.true_angle_rad);
    score(&t, &r, &y)
}

fn columns(samples: &[Sample], y: impl Fn(&Sample) -> f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    (samples.iter().map(|s| s.t_s).collect(), samples.iter().map(|s| s.reference_rad).collect(), samples.iter().map(y).collect())
}

/// Open loop: applies `commands_pa` to the twin, one per sample, and returns
/// the samples (reference 0; `nominal`, `f`, `r_a` are 0). For sweeps (`docs/MODEL.md` §9).
pub fn open_loop(twin: &TwinParams, commands_pa: &[f64], dt_s: f64, seed: u64) -> Result<Vec<Sample>, SimError> {
    let mut twin = Twin::new(twin, dt_s, seed)?;
    Ok(commands_pa
        .iter()
        .enumerate()
        .map(|(k, &u)| {
            let t = twin.time();
            let truth = twin.truth();
            let y = twin.measure();
            twin.apply(u);
            Sample { seq: k as u64, t_s: t, angle_rad: y, error_rad: -y, command_pa: u, ..Sample::default() }.with_truth(&truth)
        })
        .collect())
}

/// The result of one method on one seed.
#[derive(Debug, Clone)]
pub struct MethodRun {
    /// The method.
    pub method: Method,
    /// The seed.
    pub seed: u64,
    /// Every sample.
    pub samples: Vec<Sample>,
    /// Scores against the measurement.
    pub scores: Scores,
    /// Scores against the twin's true angle.
    pub truth_scores: Scores,
}

/// Runs every method on every seed with the same twin and trajectory (the
/// paper's comparison, Fig. 18). `base` supplies everything but the method.
pub fn compare(
    base: &ControllerConfig,
    twin: &TwinParams,
    trajectory: &Trajectory,
    duration_s: f64,
    methods: &[Method],
    seeds: &[u64],
    mut progress: impl FnMut(),
) -> Result<Vec<MethodRun>, SimError> {
    let mut runs = Vec::with_capacity(methods.len() * seeds.len());
    for &method in methods {
        for &seed in seeds {
            let config = ControllerConfig { method, ..base.clone() };
            let samples = simulate(&config, twin, trajectory, duration_s, seed)?;
            runs.push(MethodRun { method, seed, scores: score_measured(&samples), truth_scores: score_truth(&samples), samples });
            progress();
        }
    }
    Ok(runs)
}
