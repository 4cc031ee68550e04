//! `fingerlab-control`: the control mathematics of fingerlab, section by
//! section of `docs/MODEL.md`, after An, Deng and Morohoshi, "Right Coprime
//! Factorization-Based Simultaneous Control of Input Hysteresis and Output
//! Disturbance and Its Application to Soft Robotic Finger", Electronics 2024.
//!
//! | module | `docs/MODEL.md` | paper |
//! |---|---|---|
//! | [`hysteresis`] | §1 | eqs. 1-7 |
//! | [`finger`] | §2 | eqs. 22-28, Table 1 |
//! | [`rcf`] | §3 | eqs. 8-9, 29-32 |
//! | [`gains`], [`tracking`] | §4 | eqs. 14-21 |
//! | [`controller`] | §5 | Figs. 3-5 |
//! | [`method`] | §6 | Fig. 18 |
//! | [`twin`], [`regulator`] | §7 | Fig. 5 |
//! | [`score`] | §8 | Fig. 18 |
//! | [`identify`] | §9 | Fig. 8 |
//! | [`stability`] | §10 | beyond the paper |
//! | [`scenario`] | §11 | Figs. 9-18 |
//! | [`robustness`] | §12 | beyond the paper |
//! | [`trajectory`], [`sim`] | - | references; offline runs |
//!
//! What this crate is not: it does no I/O, keeps no clock, spawns nothing and
//! knows nothing of networks. The per-sample steps ([`controller::Controller::step`],
//! [`twin::Twin::apply`], [`sim::Simulation::step`]) allocate nothing. Units are SI
//! throughout (Pa, rad, m, s).

#![warn(missing_docs)]

pub mod controller;
pub mod finger;
pub mod gains;
pub mod hysteresis;
pub mod identify;
pub mod method;
pub mod rcf;
pub mod regulator;
pub mod robustness;
pub mod scenario;
pub mod score;
pub mod sim;
pub mod stability;
pub mod tracking;
pub mod trajectory;
pub mod twin;

pub use controller::{Controller, ControllerConfig, StepOutput, U_MAX_PA};
pub use finger::{Finger, FingerParams};
pub use gains::{GainBound, GainError, GainUpdate, Gains};
pub use hysteresis::{PiModel, PiParams};
pub use method::Method;
pub use regulator::RegulatorParams;
pub use scenario::Scenario;
pub use sim::{Sample, Simulation};
pub use trajectory::{Interpolation, Trajectory, TrajectoryBuilder, TrajectoryError};
pub use twin::{Twin, TwinParams};
