//! The table of the paper's findings: each one judged by a rule on the
//! numbers written next to it, so that the verdict changes when the numbers
//! do (and the generation test then fails until someone reads the new
//! table). A finding that says one method is better than another is judged
//! by the rule of [`super::verdict`] (`docs/MODEL.md` §14): four metrics,
//! a tie within 2 seed sd; the others state their own test.

use fingerlab_control::Method;
use fingerlab_control::scenario::PAPER_METHODS;
use fingerlab_control::stability::{LinearLoop, OperatingPoint};
use fingerlab_control::{ControllerConfig, Method::*};

use super::claims::Holds;
use super::studies::{PlanRun, Studies};
use super::verdict::{Comparison, Direction, METRICS, MethodStats, Metric, combine};
use crate::report::short;

pub use super::verdict::Verdict;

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

fn radius(m: Method, delay: usize) -> f64 {
    LinearLoop::new(&ControllerConfig::paper(m), 0.1, 0.75, delay, OperatingPoint::default()).spectral_radius()
}

/// The comparison of `claimed` against `other` on `run` (§14's rule).
fn compare(run: &PlanRun, claimed: Method, other: Method) -> Comparison {
    Comparison { claimed: MethodStats::of(claimed, &run.entries), other: MethodStats::of(other, &run.entries) }
}

/// Several comparisons of one claim, metric by metric: "RMSE `rcf` 0.3661
/// against 0.1062-0.1187 rad: better for all 4".
fn summary(pairs: &[Comparison], worse_is_first: bool) -> String {
    let parts: Vec<String> = METRICS
        .iter()
        .enumerate()
        .map(|(i, _)| {
            let mine: Vec<f64> = pairs.iter().map(|c| c.claimed.stats[i].mean).collect();
            let theirs: Vec<f64> = pairs.iter().map(|c| c.other.stats[i].mean).collect();
            let dirs: Vec<Direction> = pairs.iter().map(|c| c.directions()[i]).collect();
            let range = |v: &[f64]| {
                let (lo, hi) = (v.iter().copied().fold(f64::INFINITY, f64::min), v.iter().copied().fold(f64::NEG_INFINITY, f64::max));
                if lo == hi { short(lo) } else { format!("{}-{}", short(lo), short(hi)) }
            };
            let way = if dirs.iter().all(|&d| d == dirs[0]) {
                format!("{} for all {}", word(dirs[0]), dirs.len())
            } else {
                let n = |d: Direction| dirs.iter().filter(|&&x| x == d).count();
                format!("better {}, tie {}, worse {}", n(Direction::Better), n(Direction::Tie), n(Direction::Worse))
            };
            let (a, b) = if worse_is_first { (range(&theirs), range(&mine)) } else { (range(&mine), range(&theirs)) };
            format!("{} {a} against {b} {}: {way}", metric_name(i), metric_unit(i))
        })
        .collect();
    parts.join("; ")
}

fn word(d: Direction) -> &'static str {
    match d {
        Direction::Better => "better",
        Direction::Tie => "tie",
        Direction::Worse => "worse",
    }
}

fn metric_name(i: usize) -> &'static str {
    ["RMSE", "overshoot", "settling", "vibration"][i]
}

fn metric_unit(i: usize) -> &'static str {
    ["rad", "%", "s", "rad"][i]
}

/// The methods of `run` by RMSE against the truth, best first, each with its RMSE.
fn ranking(run: &PlanRun, methods: &[Method]) -> Vec<(Method, f64)> {
    let mut v: Vec<(Method, f64)> = methods.iter().map(|&m| (m, run.mean(m, "truth_rmse_rad"))).collect();
    v.sort_by(|a, b| a.1.total_cmp(&b.1));
    v
}

fn ranking_text(r: &[(Method, f64)]) -> String {
    r.iter().map(|(m, x)| format!("`{m}` {}", short(*x))).collect::<Vec<_>>().join(" < ")
}

fn rank_of(r: &[(Method, f64)], m: Method) -> usize {
    1 + r.iter().position(|x| x.0 == m).unwrap_or(r.len())
}

/// The brake checks that hold, and how many there are.
pub fn brake_holds(s: &Studies) -> (usize, usize) {
    (s.brake.iter().filter(|b| b.holds()).count(), s.brake.len())
}

/// Every finding, judged.
pub fn findings(s: &Studies) -> Vec<Finding> {
    let fig18 = s.scenario("fig18");
    let clean = s.scenario("clean");
    let fig09 = s.scenario("fig09");
    let vib = |run: &PlanRun, m: Method| run.mean(m, "truth_vibration_rad");
    let rmse = |run: &PlanRun, m: Method| run.mean(m, "truth_rmse_rad");
    let with_f = [CPdRcf, HsCPdRcf, Proposed, ProposedInverse];
    let max_f = |run| with_f.iter().map(|&m| vib(run, m)).fold(f64::NEG_INFINITY, f64::max);
    let min_f = |run| with_f.iter().map(|&m| vib(run, m)).fold(f64::INFINITY, f64::min);

    let mut out = vec![];

    // 1. without F the output vibrates: every method with F against rcf
    let pairs: Vec<Comparison> = with_f.iter().map(|&m| compare(fig18, m, Rcf)).collect();
    out.push(Finding {
        claim: "Without the tracking controller F the output vibrates and hardly follows the reference (Fig. 12)",
        verdict: combine(&pairs.iter().map(Comparison::verdict).collect::<Vec<_>>()),
        numbers: format!(
            "`rcf` against the four methods with F (`c-pd-rcf`, `hs-c-pd-rcf`, `proposed`, `proposed-inverse`), `fig18`: {}. Without any disturbance the vibration of θ is still {} against {}-{} rad (`clean`)",
            summary(&pairs, true),
            short(vib(clean, Rcf)),
            short(min_f(clean)),
            short(max_f(clean))
        ),
        mechanism: format!(
            "not the disturbance: with one frame of delay the loop without F is marginally stable by structure, largest pole {} for any tau_p (§10, `poles`), so it rings at every step, disturbance or not; only motions small enough to see the play model's lower slope near a reversal die out (`poles`, last column). The methods with F range over {}-{} rad of vibration (`fig18`)",
            short(radius(Rcf, 1)),
            short(min_f(fig18)),
            short(max_f(fig18))
        ),
    });

    // 2. the Fig. 3 scheme tracks in simulation (not a comparison: a test of its own)
    let unsettled = fig09.mean(Rcf, "unsettled_steps");
    let f09 = MethodStats::of(Rcf, &fig09.entries);
    out.push(Finding {
        claim: "The RCF scheme of Fig. 3 (C, no F) makes the finger follow the reference (simulation, Figs. 9-10)",
        verdict: if unsettled <= 1.0 { Verdict::Reproduced } else { Verdict::NotReproduced },
        numbers: format!(
            "`fig09` (no delay, no disturbance, against the truth): RMSE {} rad, overshoot {} %, settling {} s, vibration {} rad; {} of 6 steps unsettled (the last, 0 rad, is below the floor). Not a comparison: the test is that every step the play model can reach settles",
            short(f09.get(Metric::Rmse).mean),
            short(f09.get(Metric::Overshoot).mean),
            short(f09.get(Metric::Settling).mean),
            short(f09.get(Metric::Vibration).mean),
            unsettled
        ),
        mechanism: format!(
            "without a frame of delay the same loop is well inside the unit circle (largest pole {}, §10); the paper's simulation has no camera",
            short(radius(Rcf, 0))
        ),
    });

    // 3. considering hysteresis helps (with PD)
    let c3 = compare(fig18, HsCPdRcf, CPdRcf);
    out.push(Finding {
        claim: "Considering the hysteresis (K_s in D~ and A) tracks better: Hs-C-PD-RCF against C-PD-RCF (Figs. 16-17)",
        verdict: c3.verdict(),
        numbers: format!("{} (`fig18`)", c3.text()),
        mechanism: "dividing by K_s = 1 instead of the twin's 0.75 under-drives the finger by 25 %: the loop gain g falls to 0.75, which damps the loop (less overshoot and vibration) and leaves the rest to the integrator, later; matching K_s gives the faster, less damped loop".into(),
    });

    // 4. ... and without F
    let c4 = compare(fig18, Rcf, CRcf);
    out.push(Finding {
        claim: "Considering the hysteresis tracks better without F too: RCF against C-RCF (Figs. 12, 15)",
        verdict: c4.verdict(),
        numbers: format!("{} (`fig18`)", c4.text()),
        mechanism: format!(
            "with K_s = 1 the loop gain is 0.75 of the matched one, which moves the poles of the F-free loop inside the circle (largest {} against {}, §10): the unaware method is the better damped one",
            short(radius(CRcf, 1)),
            short(radius(Rcf, 1))
        ),
    });

    // 5. C-RCF cannot follow (not a comparison: nearer rcf's error or the PD methods'?)
    let pd = [CPdRcf, HsCPdRcf, Proposed];
    let best_pd = pd.iter().map(|&m| rmse(fig18, m)).fold(f64::INFINITY, f64::min);
    let worst_pd = pd.iter().map(|&m| rmse(fig18, m)).fold(f64::NEG_INFINITY, f64::max);
    let c_rcf = rmse(fig18, CRcf);
    let follows = (c_rcf - best_pd).abs() < (rmse(fig18, Rcf) - c_rcf).abs();
    out.push(Finding {
        claim: "C-RCF's output cannot follow the reference (Fig. 15)",
        verdict: if follows { Verdict::NotReproduced } else { Verdict::Reproduced },
        numbers: format!(
            "RMSE against the truth {} rad (`c-rcf`) against {}-{} for the PD methods and {} for `rcf`, which the paper says is hard to follow (`fig18`). The test: `c-rcf`'s RMSE is nearer `rcf`'s than the best PD method's. It is not: `c-rcf` tracks almost as well as the PD methods; what it does worse is ring (overshoot {} %, vibration {} rad against at most {} % and {} rad for the PD methods)",
            short(c_rcf),
            short(best_pd),
            short(worst_pd),
            short(rmse(fig18, Rcf)),
            short(MethodStats::of(CRcf, &fig18.entries).get(Metric::Overshoot).mean),
            short(vib(fig18, CRcf)),
            short(pd.iter().map(|&m| MethodStats::of(m, &fig18.entries).get(Metric::Overshoot).mean).fold(f64::NEG_INFINITY, f64::max)),
            short(pd.iter().map(|&m| vib(fig18, m)).fold(f64::NEG_INFINITY, f64::max))
        ),
        mechanism: "the same lower loop gain as finding 4: `c-rcf`'s loop is stable with one frame of delay (§10), so it settles at every level, with a lightly damped ring".into(),
    });

    // 6. the improved PD vibrates and overshoots less than the conventional one
    let c6 = compare(fig18, Proposed, HsCPdRcf);
    let (held, cells) = brake_holds(s);
    out.push(Finding {
        claim: "The improved PD (K_F) reduces vibration and overshoot against the conventional PD: proposed against Hs-C-PD-RCF (Figs. 13, 17)",
        verdict: c6.verdict(),
        numbers: format!(
            "{} (`fig18`). Without noise or disturbance (`clean`, one deterministic run, so no seed spread to tie within) the direction is the same, vibration {} against {} rad, overshoot {} against {} %",
            c6.text(),
            short(vib(clean, Proposed)),
            short(vib(clean, HsCPdRcf)),
            short(MethodStats::of(Proposed, &clean.entries).get(Metric::Overshoot).mean),
            short(MethodStats::of(HsCPdRcf, &clean.entries).get(Metric::Overshoot).mean)
        ),
        mechanism: format!(
            "with Kp < 0, F is a brake on the loop's integrator (c0 = 1 + Kp = {}, §5.4), and K_F <= 1 only weakens it: the improved PD is the conventional one with a brake between Table 1's and K_F(0.5 rad) = {} of it. Predicted, and a check that could fail: its vibration lies between `hs-c-pd-rcf`'s and that of `hs-c-pd-rcf` with Kp, Kd x {}; it does in {held} of the {cells} cells of the sensitivity table, with and without delay (`sensitivity`). So no lag or delay of that table gives the paper's reduction in the twin, and the reversal does not need the delay; under the disturbance the seeds' spread hides the difference",
            short(1.0 + s.base.gains.kp()),
            short(fingerlab_control::tracking::k_f(s.base.gains.lambda(), s.base.gains.kp(), super::studies::LARGEST_STEP_RAD)),
            short(fingerlab_control::tracking::k_f(s.base.gains.lambda(), s.base.gains.kp(), super::studies::LARGEST_STEP_RAD)),
        ),
    });

    // 7. the proposed method is best of the five
    let others = [Rcf, CRcf, CPdRcf, HsCPdRcf];
    let pairs: Vec<Comparison> = others.iter().map(|&m| compare(fig18, Proposed, m)).collect();
    let (r1, r0) = (ranking(fig18, &Method::ALL), ranking(&s.fig18_d0, &Method::ALL));
    let (f1, f0) = (ranking(fig18, &PAPER_METHODS), ranking(&s.fig18_d0, &PAPER_METHODS));
    out.push(Finding {
        claim: "The proposed method tracks best of the five (Fig. 18)",
        verdict: combine(&pairs.iter().map(Comparison::verdict).collect::<Vec<_>>()),
        numbers: format!(
            "{}. By RMSE alone, with one frame of delay (`fig18`): {}, `proposed` {} of 6 and {} of the paper's five; with no delay (the paper's simulation condition, `fig18` with `--delay-samples 0`): {}, `proposed` {} of 6 and {} of five",
            pairs.iter().map(Comparison::text).collect::<Vec<_>>().join("; "),
            ranking_text(&r1),
            rank_of(&r1, Proposed),
            rank_of(&f1, Proposed),
            ranking_text(&r0),
            rank_of(&r0, Proposed),
            rank_of(&f0, Proposed)
        ),
        mechanism: format!(
            "at zero error K_F = 1, so `proposed` and `hs-c-pd-rcf` are the same linear loop (§10); with Kp = -0.63 K_F falls only to {} at a 0.5 rad error, so the two differ by less than the seeds do. Which method leads depends on the delay (`delay`, `sensitivity`)",
            short(fingerlab_control::tracking::k_f(s.base.gains.lambda(), s.base.gains.kp(), 0.5))
        ),
    });

    // 8. Fig. 17: vibrates especially when the reference decreases
    let holds: Vec<Holds> = PAPER_METHODS.iter().map(|&m| Holds::of(fig18, m)).collect();
    let hs = Holds::of(fig18, HsCPdRcf);
    let count = |v: Verdict| holds.iter().filter(|h| h.falling_verdict() == v).count();
    out.push(Finding {
        claim: "Hs-C-PD-RCF still vibrates when the reference changes, especially when it decreases (Fig. 17)",
        verdict: hs.falling_verdict(),
        numbers: format!(
            "vibration of θ in the holds after the rising 0.5 rad steps {} against the falling ones {} rad (`hs-c-pd-rcf`, `fig18`, margin {}); of the paper's five methods, {} vibrate more after falling steps, {} less, {} tie (`claims`). One metric: the claim is about vibration only",
            short(hs.rising.mean),
            short(hs.falling.mean),
            short(super::verdict::margin(hs.rising, hs.falling)),
            count(Verdict::Reproduced),
            count(Verdict::Reversed),
            count(Verdict::Tie)
        ),
        mechanism: "the twin is symmetric: its lag fills and vents at one rate (§7.1), the play model's loops are symmetric, and the loop is linear in the error, so a falling step rings about as a rising one of the same size does. A rig that rings more on falling steps has something the twin lacks, e.g. a regulator that vents slower or faster than it fills (D16)".into(),
    });

    // 9. Fig. 12: giant vibration around 1.5 rad
    let rcf = Holds::of(fig18, Rcf);
    out.push(Finding {
        claim: "Without F, giant vibration occurs around 1.5 rad (Fig. 12)",
        verdict: rcf.peak_at_1_5_verdict(),
        numbers: format!(
            "`rcf`'s ringing, peak-to-peak θ over the last 5 s of each hold: {} rad at 1.5 rad against {} at the other levels (`fig18`; the levels and sd in `claims`); the largest is at {}. The test: every other level rings less than 1.5 rad beyond the tie margin",
            short(rcf.amplitude[2].mean),
            rcf.amplitude.iter().enumerate().filter(|(i, _)| *i != 2).map(|(_, a)| short(a.mean)).collect::<Vec<_>>().join(", "),
            rcf.loudest()
        ),
        mechanism: "with K_s matched the loop gain g is 1 at every level (§10), so the marginal ring has no preferred level in the linear model; in the simulation the ring at 1.5 rad varies most from seed to seed. A rig that rings most at 1.5 rad has a loop gain that depends on the level, which one K_s cannot give".into(),
    });
    out
}

/// The findings table.
pub fn table(s: &Studies) -> String {
    let mut out = String::from(
        "Each verdict is a rule on the numbers beside it (`client/src/commands/report/findings.rs`). A finding that one method is \
         better than another is judged by docs/MODEL.md §14: on `fig18` (the paper's experiment: one frame of delay, the output \
         disturbance, 5 seeds), RMSE, overshoot, settling (an unsettled step counts as its 10 s hold) and vibration, all of the \
         true angle θ, each *better*, *worse* or a *tie* (a difference within ±2 seed sd, the margin printed) for the method the \
         paper calls better; *reproduced* if better on one or more and worse on none, *reversed* if worse on one or more and better \
         on none, otherwise *not reproduced* (a tie, or mixed). Means over the seeds, from `fingerlab compare --scenario ID` (the \
         tables below) and the analyses of `fingerlab report`.\n\n\
         | # | the paper | in the twin | numbers | mechanism |\n|---|---|---|---|---|\n",
    );
    for (i, f) in findings(s).iter().enumerate() {
        out.push_str(&format!("| {} | {} | {} | {} | {} |\n", i + 1, f.claim, f.verdict.text(), f.numbers, f.mechanism));
    }
    out
}
