//! The paper's figures as named scenarios (`docs/MODEL.md` §11): each holds
//! the settings of one figure of the paper's §4.4 (which methods, which
//! twin, which reference, how many seeds) and says what the figure shows, so
//! that `fingerlab compare --scenario fig13` and the report run exactly the
//! same thing.
//!
//! What the paper fixes is used as it is (Table 1's gains, dt = 0.1 s, the
//! methods of Figs. 12-18). What our copy of the paper does not give is a
//! reading, stated once here and in `docs/MODEL.md` §11: the reference of every
//! figure is the staircase preset (60 s); the simulations of Figs. 9-10 have
//! no camera and so no frame delay, no disturbance and no noise; the
//! experiments of Figs. 12-18 are the twin with its defaults (§7: one frame of
//! delay, the "poor regulator" OU disturbance, 5 mrad of noise). Fig. 14 is
//! the input pressure of the Fig. 13 run ("the input pressure is implied in
//! Figure 14"), so `fig14` is `fig13`'s run drawn as command and pressure, as
//! `fig10` is `fig09`'s. The paper's Figs. 8 (the K_s measurement, made from
//! `sweep` and `identify` by the report) and 11 (a photograph of the
//! equipment) show no closed-loop run and have no scenario.
//!
//! Scenarios that stand for no figure of the paper (`disturbance`, `clean`,
//! the faulty regulators of §7.2) carry `figure: None`.

use crate::method::Method;
use crate::regulator::RegulatorParams;
use crate::trajectory::Trajectory;
use crate::twin::{DisturbanceParams, TwinParams};

/// What a scenario's figure draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plot {
    /// Reference, measured and true angle of one method (Figs. 9, 12-17).
    Angle(Method),
    /// Command and pressure of one method (Figs. 10, 14).
    Command(Method),
    /// The twin's output disturbance `Delta_d` (no figure of the paper: the
    /// paper shows the disturbance only through its effect, Fig. 12).
    Disturbance,
    /// The tracking error of several methods (Fig. 18).
    Errors,
    /// No figure of the paper.
    None,
}

/// One named scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The name on the command line (`fig09`, ..., `disturbance`, `clean`, `regulator-drift`).
    pub id: &'static str,
    /// The paper's figure it stands for, if any.
    pub figure: Option<u32>,
    /// What the paper's figure shows, or what the scenario is for.
    pub title: &'static str,
    /// The methods it runs.
    pub methods: Vec<Method>,
    /// The methods its figure draws (a subset of `methods`).
    pub plotted: Vec<Method>,
    /// Seeds `0..seeds`.
    pub seeds: u64,
    /// The plant.
    pub twin: TwinParams,
    /// The reference.
    pub reference: Trajectory,
    /// The name of the reference preset.
    pub reference_name: &'static str,
    /// Run length (s).
    pub duration_s: f64,
    /// What its figure draws.
    pub plot: Plot,
}

/// The paper's five methods, in the order of its Fig. 18.
pub const PAPER_METHODS: [Method; 5] = [Method::Rcf, Method::CRcf, Method::CPdRcf, Method::HsCPdRcf, Method::Proposed];

/// The methods of the paper's Figs. 12-17 by figure number.
pub const METHOD_FIGURES: [(u32, Method); 5] = [(12, Method::Rcf), (13, Method::Proposed), (15, Method::CRcf), (16, Method::CPdRcf), (17, Method::HsCPdRcf)];

/// The faulty regulators compared in `docs/RESULTS.md`: (id, what, parameters).
/// Round magnitudes of the order of the default output disturbance, chosen
/// before any run was made: a gain that loses 30 % over the minute, an offset
/// of 2 kPa (about 0.13 rad at rest), a valve that sticks within 1 kPa.
pub fn regulator_faults() -> [(&'static str, &'static str, RegulatorParams); 3] {
    [
        (
            "regulator-drift",
            "a regulator whose gain drifts from 1 to 0.7 over 60 s",
            RegulatorParams { gain_drift_per_s: -0.005, ..RegulatorParams::default() },
        ),
        ("regulator-offset", "a regulator 2 kPa off", RegulatorParams { offset_pa: 2_000.0, ..RegulatorParams::default() }),
        ("regulator-sticking", "a regulator that sticks within a 1 kPa dead band", RegulatorParams { dead_band_pa: 1_000.0, ..RegulatorParams::default() }),
    ]
}

/// The twin of the paper's simulations (Figs. 9-10): no delay, no disturbance, no noise.
pub fn simulation_twin() -> TwinParams {
    TwinParams::deterministic()
}

/// The twin without output disturbance or noise but with its frame of delay.
pub fn clean_twin() -> TwinParams {
    TwinParams { disturbance: DisturbanceParams::none(), noise_rad: 0.0, ..TwinParams::default() }
}

impl Scenario {
    fn new(id: &'static str, figure: Option<u32>, title: &'static str, methods: Vec<Method>, seeds: u64, twin: TwinParams, plot: Plot) -> Self {
        let plotted = match plot {
            Plot::Angle(m) | Plot::Command(m) => vec![m],
            Plot::Errors => PAPER_METHODS.iter().copied().filter(|m| methods.contains(m)).collect(),
            Plot::Disturbance | Plot::None => vec![],
        };
        Self { id, figure, title, methods, plotted, seeds, twin, reference: Trajectory::staircase(), reference_name: "staircase", duration_s: 60.0, plot }
    }

    /// Every scenario, paper figures first (the readings of **D12**, `docs/MODEL.md` §11).
    pub fn all() -> Vec<Scenario> {
        let mut out = vec![
            Self::new(
                "fig09",
                Some(9),
                "the Fig. 3 scheme (RCF with C, no F), simulated without disturbance: reference and angle",
                vec![Method::Rcf],
                1,
                simulation_twin(),
                Plot::Angle(Method::Rcf),
            ),
            Self::new(
                "fig10",
                Some(10),
                "the Fig. 3 scheme, simulated without disturbance: command and pressure",
                vec![Method::Rcf],
                1,
                simulation_twin(),
                Plot::Command(Method::Rcf),
            ),
        ];
        for (n, m) in METHOD_FIGURES {
            out.push(Self::new(FIGURE_IDS[(n - 9) as usize], Some(n), method_title(m), vec![m], 5, TwinParams::default(), Plot::Angle(m)));
        }
        out.push(Self::new(
            "fig14",
            Some(14),
            "the proposed method under the output disturbance (the run of Fig. 13): command and pressure",
            vec![Method::Proposed],
            5,
            TwinParams::default(),
            Plot::Command(Method::Proposed),
        ));
        out.sort_by_key(|s| s.figure);
        out.push(Self::new(
            "fig18",
            Some(18),
            "the tracking errors of all methods under the disturbance",
            Method::ALL.to_vec(),
            5,
            TwinParams::default(),
            Plot::Errors,
        ));
        out.push(Self::new(
            "disturbance",
            None,
            "the twin's output disturbance (the poor regulator's OU noise, seed 0)",
            vec![Method::Proposed],
            1,
            TwinParams::default(),
            Plot::Disturbance,
        ));
        out.push(Self::new("clean", None, "all methods without disturbance or noise, one frame of delay", Method::ALL.to_vec(), 1, clean_twin(), Plot::None));
        for (id, title, regulator) in regulator_faults() {
            let twin = TwinParams { disturbance: DisturbanceParams::none(), regulator, ..TwinParams::default() };
            out.push(Self::new(id, None, title, Method::ALL.to_vec(), 5, twin, Plot::None));
        }
        out
    }

    /// A scenario by id.
    pub fn get(id: &str) -> Option<Scenario> {
        Self::all().into_iter().find(|s| s.id == id)
    }

    /// Every id, for help texts and errors.
    pub fn ids() -> Vec<&'static str> {
        Self::all().iter().map(|s| s.id).collect()
    }

    /// The seeds it runs.
    pub fn seed_list(&self) -> Vec<u64> {
        (0..self.seeds).collect()
    }
}

/// Ids by figure number from 9 (Fig. 11, the photograph of the equipment, has none).
const FIGURE_IDS: [&str; 10] = ["fig09", "fig10", "", "fig12", "fig13", "fig14", "fig15", "fig16", "fig17", "fig18"];

fn method_title(m: Method) -> &'static str {
    match m {
        Method::Rcf => "RCF without F under the output disturbance",
        Method::Proposed => "the proposed method under the output disturbance",
        Method::CRcf => "C-RCF (hysteresis not considered, no F) under the output disturbance",
        Method::CPdRcf => "C-PD-RCF (hysteresis not considered, conventional PD) under the output disturbance",
        Method::HsCPdRcf => "Hs-C-PD-RCF (hysteresis considered, conventional PD) under the output disturbance",
        Method::ProposedInverse => "the proposed method with the exact PI inverse under the output disturbance",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_run_figure_of_section_4_4_has_its_scenario() {
        // Fig. 11 is a photograph of the equipment: nothing stands for it
        let figures: Vec<u32> = Scenario::all().iter().filter_map(|s| s.figure).collect();
        assert_eq!(figures, vec![9, 10, 12, 13, 14, 15, 16, 17, 18]);
        for s in Scenario::all() {
            assert_eq!(Scenario::get(s.id).map(|g| g.id), Some(s.id));
            if let Some(n) = s.figure {
                assert_eq!(s.id, format!("fig{n:02}"));
            }
            assert!(s.plotted.iter().all(|m| s.methods.contains(m)));
        }
        assert!(Scenario::get("fig11").is_none());
        let disturbance = Scenario::get("disturbance").unwrap();
        assert_eq!((disturbance.figure, disturbance.plot), (None, Plot::Disturbance));
        // Fig. 14 is the input pressure of Fig. 13's run: the same run, drawn as command and pressure
        let (fig13, fig14) = (Scenario::get("fig13").unwrap(), Scenario::get("fig14").unwrap());
        assert_eq!((fig14.methods.clone(), fig14.seeds, fig14.twin.clone()), (fig13.methods.clone(), fig13.seeds, fig13.twin.clone()));
        assert_eq!(fig14.plot, Plot::Command(Method::Proposed));
    }

    #[test]
    fn paper_settings() {
        let fig09 = Scenario::get("fig09").unwrap();
        assert_eq!(fig09.methods, vec![Method::Rcf]);
        assert_eq!(fig09.twin.delay_samples, 0);
        assert_eq!(fig09.twin.noise_rad, 0.0);
        assert!(fig09.twin.disturbance.ou.is_none());
        for (n, m) in METHOD_FIGURES {
            let s = Scenario::get(&format!("fig{n}")).unwrap();
            assert_eq!((s.methods.clone(), s.plot), (vec![m], Plot::Angle(m)));
            assert_eq!(s.twin, TwinParams::default());
        }
        let fig18 = Scenario::get("fig18").unwrap();
        assert_eq!(fig18.plotted, PAPER_METHODS.to_vec());
        assert_eq!(fig18.methods.len(), 6);
        for (id, _, reg) in regulator_faults() {
            let s = Scenario::get(id).unwrap();
            assert_eq!(s.twin.regulator, reg);
            assert!(!reg.is_healthy() && s.twin.disturbance.ou.is_none());
        }
    }
}
