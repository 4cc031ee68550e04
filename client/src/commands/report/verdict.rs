//! The rule a comparative finding is judged by (`docs/MODEL.md` §14): the
//! method the paper calls better against the other, on four metrics of the
//! true angle, each *better*, *worse* or a *tie* by a margin of two seed
//! standard deviations; the verdict follows from the four directions.
//!
//! Pure functions on numbers, so that a test can feed the rule a tie and a
//! contrary metric without running anything.

use fingerlab_control::Method;
use fingerlab_control::score::Scores;
use fingerlab_control::sim::score_truth;

use crate::commands::compare::Entry;
use crate::report::{Stat, short};

/// A difference of at most this many seed standard deviations (the larger
/// of the two methods') is a tie.
pub const TIE_SDS: f64 = 2.0;

/// The metrics every comparative verdict weighs; lower is better for each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// RMSE of `r - θ` (rad).
    Rmse,
    /// Mean overshoot over the steps (% of the step).
    Overshoot,
    /// Mean 5 % settling time over the steps, an unsettled step counted as its hold's length (s).
    Settling,
    /// Vibration index of θ, TV(θ) - TV(r) (rad).
    Vibration,
}

/// Every metric, in the order they are printed.
pub const METRICS: [Metric; 4] = [Metric::Rmse, Metric::Overshoot, Metric::Settling, Metric::Vibration];

impl Metric {
    fn name(self) -> &'static str {
        match self {
            Self::Rmse => "RMSE",
            Self::Overshoot => "overshoot",
            Self::Settling => "settling",
            Self::Vibration => "vibration",
        }
    }

    fn unit(self) -> &'static str {
        match self {
            Self::Overshoot => "%",
            Self::Settling => "s",
            Self::Rmse | Self::Vibration => "rad",
        }
    }

    /// The metric of one run's scores against the truth (`None` if the run has no step).
    pub fn of(self, s: &Scores) -> Option<f64> {
        match self {
            Self::Rmse => Some(s.rmse_rad),
            Self::Overshoot => s.mean_overshoot_pct,
            Self::Settling => {
                let steps: Vec<f64> =
                    s.segments.iter().filter(|g| g.overshoot_pct.is_some()).map(|g| g.settling_time_s.unwrap_or(g.end_s - g.start_s)).collect();
                (!steps.is_empty()).then(|| steps.iter().sum::<f64>() / steps.len() as f64)
            }
            Self::Vibration => Some(s.vibration_rad),
        }
    }
}

/// Which way a metric goes for the method the paper calls better.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Lower than the other's by more than the margin.
    Better,
    /// Within the margin (or not defined for one of the two).
    Tie,
    /// Higher by more than the margin.
    Worse,
}

impl Direction {
    fn word(self) -> &'static str {
        match self {
            Self::Better => "better",
            Self::Tie => "tie",
            Self::Worse => "worse",
        }
    }
}

/// The tie margin of two seed statistics.
pub fn margin(a: Stat, b: Stat) -> f64 {
    TIE_SDS * a.sd.max(b.sd)
}

/// The direction of `claimed` against `other` (lower is better).
pub fn direction(claimed: Stat, other: Stat) -> Direction {
    let d = claimed.mean - other.mean;
    let m = margin(claimed, other);
    if !d.is_finite() || d.abs() <= m {
        Direction::Tie
    } else if d < 0.0 {
        Direction::Better
    } else {
        Direction::Worse
    }
}

/// How a finding fares in the twin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Better on at least one metric and worse on none (or, for a finding
    /// that is not a comparison, its stated test holds).
    Reproduced,
    /// Every metric a tie.
    Tie,
    /// Better on some metrics, worse on others (or, over several pairs, pairs that disagree).
    Mixed,
    /// A finding that is not a comparison whose stated test fails.
    NotReproduced,
    /// Worse on at least one metric and better on none.
    Reversed,
}

impl Verdict {
    /// Its text in the findings table.
    pub fn text(self) -> &'static str {
        match self {
            Self::Reproduced => "**reproduced**",
            Self::Tie => "**not reproduced** (a tie)",
            Self::Mixed => "**not reproduced** (mixed)",
            Self::NotReproduced => "**not reproduced**",
            Self::Reversed => "**reversed**",
        }
    }
}

/// The verdict of one comparison from its directions.
pub fn verdict(directions: &[Direction]) -> Verdict {
    let better = directions.contains(&Direction::Better);
    let worse = directions.contains(&Direction::Worse);
    match (better, worse) {
        (true, false) => Verdict::Reproduced,
        (false, true) => Verdict::Reversed,
        (false, false) => Verdict::Tie,
        (true, true) => Verdict::Mixed,
    }
}

/// The verdict of a finding that claims one method better than several:
/// the pairs' common verdict, a tie if every pair is, mixed otherwise.
pub fn combine(pairs: &[Verdict]) -> Verdict {
    match pairs.first() {
        Some(&v) if pairs.iter().all(|&p| p == v) => v,
        Some(_) => Verdict::Mixed,
        None => Verdict::Tie,
    }
}

/// One method's four metrics over its seeds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MethodStats {
    /// The method.
    pub method: Method,
    /// One statistic per metric of [`METRICS`].
    pub stats: [Stat; 4],
}

impl MethodStats {
    /// Over the runs of `m` in `entries` (scored against the truth).
    pub fn of(m: Method, entries: &[Entry]) -> Self {
        let scores: Vec<Scores> = entries.iter().filter(|e| e.method == Some(m)).map(|e| score_truth(&e.samples)).collect();
        let nan = Stat { mean: f64::NAN, sd: 0.0, n: 0 };
        Self { method: m, stats: METRICS.map(|k| Stat::of(scores.iter().map(|s| k.of(s))).unwrap_or(nan)) }
    }

    /// The statistic of one metric.
    pub fn get(&self, k: Metric) -> Stat {
        self.stats[METRICS.iter().position(|&x| x == k).unwrap_or(0)]
    }
}

/// One comparison: `claimed` (the method the paper calls better) against `other`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// The method the paper calls better.
    pub claimed: MethodStats,
    /// The other.
    pub other: MethodStats,
}

impl Comparison {
    /// The direction of each metric, in [`METRICS`] order.
    pub fn directions(&self) -> [Direction; 4] {
        METRICS.map(|k| direction(self.claimed.get(k), self.other.get(k)))
    }

    /// Its verdict.
    pub fn verdict(&self) -> Verdict {
        verdict(&self.directions())
    }

    /// `` `a` against `b`: RMSE 0.1157 vs 0.1163 rad (±3.80e-3) tie; ... ``
    pub fn text(&self) -> String {
        let parts: Vec<String> = METRICS
            .iter()
            .zip(self.directions())
            .map(|(&k, d)| {
                let (a, b) = (self.claimed.get(k), self.other.get(k));
                format!("{} {} vs {} {} (±{}) {}", k.name(), short(a.mean), short(b.mean), k.unit(), short(margin(a, b)), d.word())
            })
            .collect();
        format!("`{}` against `{}`: {}", self.claimed.method, self.other.method, parts.join(", "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stat(mean: f64, sd: f64) -> Stat {
        Stat { mean, sd, n: 5 }
    }

    fn stats(method: Method, v: [(f64, f64); 4]) -> MethodStats {
        MethodStats { method, stats: v.map(|(m, s)| stat(m, s)) }
    }

    #[test]
    fn a_difference_within_two_sd_is_a_tie() {
        // finding 6's numbers: 0.1157 against 0.1163 with sd 1.63e-3 and 1.90e-3
        assert_eq!(direction(stat(0.1157, 1.63e-3), stat(0.1163, 1.90e-3)), Direction::Tie);
        assert_eq!(direction(stat(0.1157, 1e-4), stat(0.1163, 1e-4)), Direction::Better);
        assert_eq!(direction(stat(0.1163, 1e-4), stat(0.1157, 1e-4)), Direction::Worse);
        // the margin is the larger sd's, either way round
        assert_eq!(direction(stat(1.0, 0.0), stat(1.3, 0.2)), Direction::Tie);
        assert_eq!(direction(stat(1.0, 0.2), stat(1.3, 0.0)), Direction::Tie);
        assert_eq!(direction(stat(1.0, 0.1), stat(1.3, 0.0)), Direction::Better);
        // a metric one method does not have is no evidence either way
        assert_eq!(direction(stat(f64::NAN, 0.0), stat(1.0, 0.0)), Direction::Tie);
    }

    #[test]
    fn a_contrary_metric_keeps_a_better_rmse_from_being_reproduced() {
        // better RMSE, a tie on overshoot and settling, worse vibration: mixed, not reproduced
        let a = stats(Method::HsCPdRcf, [(0.100, 1e-3), (20.0, 1.0), (2.0, 0.1), (3.0, 0.1)]);
        let b = stats(Method::CPdRcf, [(0.110, 1e-3), (20.5, 1.0), (2.1, 0.1), (1.5, 0.1)]);
        let c = Comparison { claimed: a, other: b };
        assert_eq!(c.directions(), [Direction::Better, Direction::Tie, Direction::Tie, Direction::Worse]);
        assert_eq!(c.verdict(), Verdict::Mixed);
        assert!(c.text().contains("vibration 3.0000 vs 1.5000 rad (±0.2000) worse"), "{}", c.text());
        // without the contrary metric it is reproduced; with every metric a tie, a tie
        let b_calm = stats(Method::CPdRcf, [(0.110, 1e-3), (20.5, 1.0), (2.1, 0.1), (3.0, 0.1)]);
        assert_eq!(Comparison { claimed: a, other: b_calm }.verdict(), Verdict::Reproduced);
        let same = stats(Method::CPdRcf, [(0.1005, 1e-3), (20.5, 1.0), (2.1, 0.1), (3.1, 0.1)]);
        assert_eq!(Comparison { claimed: a, other: same }.verdict(), Verdict::Tie);
        // contrary on every metric that differs: reversed
        assert_eq!(verdict(&[Direction::Worse, Direction::Tie, Direction::Tie, Direction::Worse]), Verdict::Reversed);
    }

    #[test]
    fn pairs_combine_only_when_they_agree() {
        assert_eq!(combine(&[Verdict::Reproduced, Verdict::Reproduced]), Verdict::Reproduced);
        assert_eq!(combine(&[Verdict::Reversed, Verdict::Reversed]), Verdict::Reversed);
        assert_eq!(combine(&[Verdict::Reproduced, Verdict::Tie]), Verdict::Mixed);
        assert_eq!(combine(&[Verdict::Tie, Verdict::Tie]), Verdict::Tie);
    }
}
