//! The table of the paper's findings: each one judged *reproduced*, *not
//! reproduced* or *reversed* by a rule on the numbers written next to it, so
//! that the verdict changes when the numbers do (and the generation test
//! then fails until someone reads the new table).

use fingerlab_control::Method;
use fingerlab_control::scenario::PAPER_METHODS;
use fingerlab_control::stability::{LinearLoop, OperatingPoint};
use fingerlab_control::{ControllerConfig, Method::*};

use super::studies::Studies;
use crate::report::short;

/// How a finding fares in the twin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The twin shows it.
    Reproduced,
    /// The twin does not show it, nor its opposite.
    NotReproduced,
    /// The twin shows the opposite.
    Reversed,
}

impl Verdict {
    fn text(self) -> &'static str {
        match self {
            Self::Reproduced => "**reproduced**",
            Self::NotReproduced => "**not reproduced**",
            Self::Reversed => "**reversed**",
        }
    }
}

/// One row.
#[derive(Debug, Clone)]
pub struct Finding {
    /// What the paper finds.
    pub claim: &'static str,
    /// The verdict.
    pub verdict: Verdict,
    /// The numbers it rests on.
    pub numbers: String,
    /// Why (with the section of docs/MODEL.md or the block of RESULTS.md).
    pub mechanism: String,
}

/// "Vibrates less" in the grid: by more than 1 %, since equal loops print equal vibrations.
pub fn vibrates_less(a: f64, b: f64) -> bool {
    a < 0.99 * b
}

/// The grid cells where `proposed` vibrates less than `hs-c-pd-rcf`.
pub fn improved_pd_wins(s: &Studies) -> Vec<&fingerlab_control::robustness::GridCell> {
    s.grid
        .iter()
        .filter(|c| c.method == Proposed)
        .filter(|c| s.cell(HsCPdRcf, c.delay, c.tau_p_s, c.ratio).is_some_and(|h| vibrates_less(c.vibration_rad, h.vibration_rad)))
        .collect()
}

fn radius(m: Method, delay: usize) -> f64 {
    LinearLoop::new(&ControllerConfig::paper(m), 0.1, 0.75, delay, OperatingPoint::default()).spectral_radius()
}

/// Every finding, judged.
pub fn findings(s: &Studies) -> Vec<Finding> {
    let fig18 = s.scenario("fig18");
    let clean = s.scenario("clean");
    let fig09 = s.scenario("fig09");
    let vib = |run: &super::studies::PlanRun, m: Method| run.mean(m, "truth_vibration_rad");
    let rmse = |run: &super::studies::PlanRun, m: Method| run.mean(m, "truth_rmse_rad");
    let over = |run: &super::studies::PlanRun, m: Method| run.mean(m, "mean_overshoot_pct");
    let with_f = [CPdRcf, HsCPdRcf, Proposed];
    let max_f = |run| with_f.iter().map(|&m| vib(run, m)).fold(f64::NEG_INFINITY, f64::max);
    let min_f = |run| with_f.iter().map(|&m| vib(run, m)).fold(f64::INFINITY, f64::min);

    let mut out = vec![];

    // 1. without F the output vibrates
    let rings = vib(fig18, Rcf) > 2.0 * max_f(fig18) && vib(clean, Rcf) > 2.0 * max_f(clean);
    out.push(Finding {
        claim: "Without the tracking controller F the output vibrates (Fig. 12)",
        verdict: if rings { Verdict::Reproduced } else { Verdict::NotReproduced },
        numbers: format!(
            "vibration of θ: `rcf` {} rad against {}-{} rad for the methods with F (`fig18`); without any disturbance still {} against {}-{} (`clean`)",
            short(vib(fig18, Rcf)),
            short(min_f(fig18)),
            short(max_f(fig18)),
            short(vib(clean, Rcf)),
            short(min_f(clean)),
            short(max_f(clean))
        ),
        mechanism: format!(
            "not the disturbance: with one frame of delay the loop without F is marginally stable by structure, largest pole {} for any tau_p (§10, `poles`), so it rings at every step, disturbance or not; only motions small enough to see the play model's lower slope near a reversal die out (`poles`, last column)",
            short(radius(Rcf, 1))
        ),
    });

    // 2. the Fig. 3 scheme tracks in simulation
    let unsettled = fig09.mean(Rcf, "unsettled_steps");
    out.push(Finding {
        claim: "The RCF scheme of Fig. 3 (C, no F) makes the finger follow the reference (simulation, Figs. 9-10)",
        verdict: if unsettled <= 1.0 { Verdict::Reproduced } else { Verdict::NotReproduced },
        numbers: format!(
            "`fig09` (no delay, no disturbance): RMSE {} rad against the truth, {} of 6 steps unsettled (the last, 0 rad, is below the floor)",
            short(rmse(fig09, Rcf)),
            unsettled
        ),
        mechanism: format!(
            "without a frame of delay the same loop is well inside the unit circle (largest pole {}, §10); the paper's simulation has no camera",
            short(radius(Rcf, 0))
        ),
    });

    // 3. considering hysteresis helps (with PD)
    let (c, h) = (rmse(fig18, CPdRcf), rmse(fig18, HsCPdRcf));
    let (sc, sh) = (clean.mean(CPdRcf, "mean_settling_time_s"), clean.mean(HsCPdRcf, "mean_settling_time_s"));
    out.push(Finding {
        claim: "Considering the hysteresis (K_s in D~ and A) tracks better: Hs-C-PD-RCF against C-PD-RCF (Figs. 16-17)",
        verdict: if h < c && sh < sc {
            Verdict::Reproduced
        } else if h > c && sh > sc {
            Verdict::Reversed
        } else {
            Verdict::NotReproduced
        },
        numbers: format!(
            "RMSE against the truth {} (`hs-c-pd-rcf`) against {} (`c-pd-rcf`) rad (`fig18`); mean 5 % settling {} against {} s (`clean`)",
            short(h),
            short(c),
            short(sh),
            short(sc)
        ),
        mechanism: "dividing by K_s = 1 instead of the twin's 0.75 under-drives the finger by 25 %; the loop's integrator makes up the rest, later".into(),
    });

    // 4. ... and without F
    let (c, r) = (rmse(fig18, CRcf), rmse(fig18, Rcf));
    out.push(Finding {
        claim: "Considering the hysteresis tracks better without F too: RCF against C-RCF (Figs. 12, 15)",
        verdict: if r < c { Verdict::Reproduced } else { Verdict::Reversed },
        numbers: format!("RMSE against the truth {} (`rcf`) against {} (`c-rcf`) rad (`fig18`)", short(r), short(c)),
        mechanism: format!(
            "with K_s = 1 the loop gain is 0.75 of the matched one, which moves the poles of the F-free loop inside the circle (largest {} against {}, §10): the unaware method is the better damped one",
            short(radius(CRcf, 1)),
            short(radius(Rcf, 1))
        ),
    });

    // 5. the improved PD vibrates and overshoots less than the conventional one
    let (vp, vh, op, oh) = (vib(clean, Proposed), vib(clean, HsCPdRcf), over(clean, Proposed), over(clean, HsCPdRcf));
    let (vp18, vh18) = (vib(fig18, Proposed), vib(fig18, HsCPdRcf));
    out.push(Finding {
        claim: "The improved PD (K_F) reduces vibration and overshoot against the conventional PD: proposed against Hs-C-PD-RCF (Figs. 13, 17)",
        verdict: if vp < vh && op < oh {
            Verdict::Reproduced
        } else if vp > vh && op > oh {
            Verdict::Reversed
        } else {
            Verdict::NotReproduced
        },
        numbers: format!(
            "`clean`: vibration of θ {} against {} rad, overshoot {} against {} %; `fig18`: vibration {} against {} rad (`c-pd-rcf`: {} rad, {} % clean)",
            short(vp),
            short(vh),
            short(op),
            short(oh),
            short(vp18),
            short(vh18),
            short(vib(clean, CPdRcf)),
            short(over(clean, CPdRcf))
        ),
        mechanism: format!(
            "with Kp < 0, F subtracts from the loop's integrator (c0 = 1 + Kp = {}, §5.4); K_F < 1 at a large error scales F down, so c0 rises toward the marginal loop's 1: with one frame of delay or more that moves the largest pole out (`poles`, K_F table), with none it leaves it at sqrt(a). `proposed` vibrates less in {} of the grid's {} plants (`improved-pd`)",
            short(1.0 + s.base.gains.kp()),
            improved_pd_wins(s).len(),
            s.grid.iter().filter(|c| c.method == Proposed).count()
        ),
    });

    // 6. the proposed method is best
    let best = PAPER_METHODS.iter().copied().min_by(|&a, &b| rmse(fig18, a).total_cmp(&rmse(fig18, b))).unwrap_or(Proposed);
    let second = PAPER_METHODS.iter().copied().filter(|&m| m != Proposed).min_by(|&a, &b| rmse(fig18, a).total_cmp(&rmse(fig18, b))).unwrap_or(HsCPdRcf);
    let paired: Vec<bool> = fig18
        .runs(Proposed)
        .zip(fig18.runs(second))
        .map(|(p, o)| {
            let score = |e: &crate::commands::compare::Entry| fingerlab_control::sim::score_truth(&e.samples).rmse_rad;
            score(p) < score(o)
        })
        .collect();
    let sd = fig18.summaries.iter().find(|x| x.method == Proposed.id()).and_then(|x| x.stat("truth_rmse_rad")).map(|x| x.sd).unwrap_or(f64::NAN);
    let d2_best = PAPER_METHODS
        .iter()
        .copied()
        .filter_map(|m| s.cell(m, 2, 0.1, 1.0).map(|c| (m, c.rmse_rad)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|x| x.0)
        .unwrap_or(Proposed);
    out.push(Finding {
        claim: "The proposed method tracks best of the five (Fig. 18)",
        verdict: if best == Proposed && paired.iter().all(|&b| b) { Verdict::Reproduced } else { Verdict::NotReproduced },
        numbers: format!(
            "RMSE against the truth {} (`proposed`) against {} (`{second}`, the next) rad, seed-to-seed sd {}; lower on {} of {} seeds (`fig18`). With two frames of delay the best of the five is `{d2_best}` (`delay`)",
            short(rmse(fig18, Proposed)),
            short(rmse(fig18, second)),
            short(sd),
            paired.iter().filter(|&&b| b).count(),
            paired.len()
        ),
        mechanism: format!(
            "at zero error K_F = 1, so `proposed` and `hs-c-pd-rcf` are the same linear loop (§10); with Kp = -0.63 K_F falls only to {} at a 0.5 rad error, so the two differ little. Which method wins depends on the delay (`delay`)",
            short(fingerlab_control::tracking::k_f(s.base.gains.lambda(), s.base.gains.kp(), 0.5))
        ),
    });
    out
}

/// The findings table.
pub fn table(s: &Studies) -> String {
    let mut out = String::from(
        "Each verdict is a rule on the numbers beside it (`client/src/commands/report/findings.rs`); all numbers are means over \
         the scenario's seeds, from `fingerlab compare --scenario ID` (the tables below) and the analyses of `fingerlab report`.\n\n\
         | # | the paper | in the twin | numbers | mechanism |\n|---|---|---|---|---|\n",
    );
    for (i, f) in findings(s).iter().enumerate() {
        out.push_str(&format!("| {} | {} | {} | {} | {} |\n", i + 1, f.claim, f.verdict.text(), f.numbers, f.mechanism));
    }
    out
}
