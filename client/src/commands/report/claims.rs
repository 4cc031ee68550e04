//! The paper's qualitative claims about its experiment figures, measured on
//! the staircase's holds: Fig. 17's "vibrates ... especially when it
//! decreases" (vibration of θ in the holds after falling steps against
//! rising ones) and Fig. 12's "giant vibration occurs around 1.5 rad" (the
//! ringing amplitude at each level).

use fingerlab_control::Method;
use fingerlab_control::sim::score_truth;

use super::studies::PlanRun;
use super::verdict::{Direction, Verdict, combine, direction, margin, verdict};
use crate::report::{Stat, short};

/// The holds of the staircase, in order: (label, reference).
pub const LEVELS: [(&str, f64); 6] = [("0.5 (first)", 0.5), ("1.0 rising", 1.0), ("1.5", 1.5), ("1.0 falling", 1.0), ("0.5 falling", 0.5), ("0", 0.0)];

/// The last part of a hold over which the ringing amplitude is measured (s):
/// the second half of a 10 s hold, after the step's own transient.
pub const AMPLITUDE_WINDOW_S: f64 = 5.0;

/// One method's holds, each a statistic over the seeds.
#[derive(Debug, Clone)]
pub struct Holds {
    /// The method.
    pub method: Method,
    /// Vibration of θ in the holds after the two rising 0.5 rad steps (to 1.0 and 1.5), mean of the two.
    pub rising: Stat,
    /// The same after the two falling ones (to 1.0 and 0.5): the same levels and step sizes, downwards.
    pub falling: Stat,
    /// Peak-to-peak θ over the last [`AMPLITUDE_WINDOW_S`] of each hold of [`LEVELS`] (rad).
    pub amplitude: Vec<Stat>,
}

impl Holds {
    /// Over the runs of `m` in `run` (every seed).
    pub fn of(run: &PlanRun, m: Method) -> Self {
        let (mut rising, mut falling, mut amplitude) = (vec![], vec![], vec![vec![]; LEVELS.len()]);
        for e in run.runs(m) {
            let holds: Vec<_> = score_truth(&e.samples).segments.into_iter().filter(|g| g.reference_rad.is_some()).collect();
            let mean = |v: Vec<f64>| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
            rising.push(mean(holds.iter().filter(|g| g.start_s > 0.0 && g.step_rad.unwrap_or(0.0) > 0.0).map(|g| g.vibration_rad).collect()));
            falling.push(mean(
                holds.iter().filter(|g| g.step_rad.unwrap_or(0.0) < 0.0 && g.reference_rad.unwrap_or(0.0) > 0.0).map(|g| g.vibration_rad).collect(),
            ));
            for (i, g) in holds.iter().enumerate().take(LEVELS.len()) {
                let theta = e.samples.iter().filter(|x| x.t_s >= g.end_s - AMPLITUDE_WINDOW_S && x.t_s <= g.end_s).map(|x| x.true_angle_rad);
                let (lo, hi) = theta.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
                amplitude[i].push((hi >= lo).then_some(hi - lo));
            }
        }
        let nan = Stat { mean: f64::NAN, sd: 0.0, n: 0 };
        Self {
            method: m,
            rising: Stat::of(rising).unwrap_or(nan),
            falling: Stat::of(falling).unwrap_or(nan),
            amplitude: amplitude.into_iter().map(|a| Stat::of(a).unwrap_or(nan)).collect(),
        }
    }

    /// Does it vibrate more after falling steps? `Reproduced` if the rising
    /// holds vibrate less than the falling ones beyond the tie margin.
    pub fn falling_verdict(&self) -> Verdict {
        verdict(&[direction(self.rising, self.falling)])
    }

    /// Is the ringing largest at 1.5 rad? Each other level against it; the
    /// claim holds if every other level rings less beyond the tie margin.
    pub fn peak_at_1_5_verdict(&self) -> Verdict {
        let at = self.amplitude[2];
        let pairs: Vec<Verdict> = self.amplitude.iter().enumerate().filter(|(i, _)| *i != 2).map(|(_, &a)| verdict(&[direction(a, at)])).collect();
        combine(&pairs)
    }

    /// The level with the largest mean amplitude.
    pub fn loudest(&self) -> &'static str {
        let i = (0..LEVELS.len()).max_by(|&a, &b| self.amplitude[a].mean.total_cmp(&self.amplitude[b].mean)).unwrap_or(0);
        LEVELS[i].0
    }
}

fn pm(s: Stat) -> String {
    format!("{} ± {}", short(s.mean), short(s.sd))
}

/// The word for a one-metric direction of "falling vibrates more".
fn falling_word(h: &Holds) -> &'static str {
    match direction(h.rising, h.falling) {
        Direction::Better => "more after falling steps",
        Direction::Worse => "less after falling steps",
        Direction::Tie => "a tie",
    }
}

/// The block: both claims for every method of `run`.
pub fn block(run: &PlanRun) -> String {
    let holds: Vec<Holds> = run.plan.methods.iter().map(|&m| Holds::of(run, m)).collect();
    let mut out = String::from(
        "From the 5 seeds of `fig18` (`fingerlab compare --scenario fig18 --out out/fig18`, then its runs' true angle θ), mean ± sd \
         over the seeds. Fig. 17's claim: the vibration of θ (TV(θ) - TV(r), docs/MODEL.md §8) in the holds after the two rising \
         0.5 rad steps (to 1.0 and 1.5 rad) against the two falling ones (to 1.0 and 0.5 rad), which have the same levels and step \
         sizes; the first hold (from rest) and the last (to 0, the floor) are left out. A difference within 2 sd is a tie \
         (docs/MODEL.md §14).\n\n| method | rising (rad) | falling (rad) | margin (rad) | vibrates |\n|---|---|---|---|---|\n",
    );
    for h in &holds {
        out.push_str(&format!("| `{}` | {} | {} | {} | {} |\n", h.method, pm(h.rising), pm(h.falling), short(margin(h.rising, h.falling)), falling_word(h)));
    }
    out.push_str(&format!(
        "\nFig. 12's claim: peak-to-peak θ over the last {AMPLITUDE_WINDOW_S} s of each 10 s hold (the ringing left after the step's \
         own transient), rad:\n\n| method |"
    ));
    for (name, _) in LEVELS {
        out.push_str(&format!(" {name} |"));
    }
    out.push_str(" largest at |\n|---|");
    out.push_str(&"---|".repeat(LEVELS.len() + 1));
    out.push('\n');
    for h in &holds {
        out.push_str(&format!("| `{}` |", h.method));
        for a in &h.amplitude {
            out.push_str(&format!(" {} |", pm(*a)));
        }
        out.push_str(&format!(" {} |\n", h.loudest()));
    }
    out
}
