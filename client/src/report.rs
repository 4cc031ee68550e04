//! The comparison summary: `docs/MODEL.md` §8 scores per method, mean and
//! standard deviation over seeds, as Markdown, JSON and a terminal table.

use fingerlab_control::Method;
use fingerlab_control::score::{MIN_HOLD_S, MIN_STEP_RAD, Scores};
use serde::Serialize;

/// What the summary table's numbers are, for the line under its intro.
pub fn table_legend() -> String {
    format!(
        "Mean ± standard deviation over seeds; scores of docs/MODEL.md §8 against the measured angle (the last two \
         columns: against the twin's true angle θ). Overshoot, settling and the error after settling are over the holds that \
         follow a step of at least {MIN_STEP_RAD} rad and last at least {MIN_HOLD_S} s; `-` where a run has none."
    )
}

/// Mean and sample standard deviation of one metric over the seeds where it exists.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stat {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (0 for a single value).
    pub sd: f64,
    /// How many seeds had a value.
    pub n: usize,
}

impl Stat {
    /// Over the values present; `None` if there are none.
    pub fn of(values: impl IntoIterator<Item = Option<f64>>) -> Option<Self> {
        let v: Vec<f64> = values.into_iter().flatten().collect();
        if v.is_empty() {
            return None;
        }
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let sd = if n > 1 { (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt() } else { 0.0 };
        Some(Self { mean, sd, n })
    }
}

/// The metrics of the summary, in table order: (key, column title).
pub const METRICS: [(&str, &str); 9] = [
    ("rmse_rad", "RMSE (rad)"),
    ("iae_rad_s", "IAE (rad s)"),
    ("max_error_after_settling_rad", "max err. settled (rad)"),
    ("mean_overshoot_pct", "overshoot (%)"),
    ("mean_settling_time_s", "settling 5% (s)"),
    ("unsettled_steps", "unsettled steps"),
    ("vibration_rad", "vibration TV(y)-TV(r) (rad)"),
    ("truth_rmse_rad", "RMSE vs truth (rad)"),
    ("truth_vibration_rad", "vibration of θ (rad)"),
];

fn metric(key: &str, s: &Scores, truth: &Scores) -> Option<f64> {
    match key {
        "rmse_rad" => Some(s.rmse_rad),
        "iae_rad_s" => Some(s.iae_rad_s),
        "max_error_after_settling_rad" => s.max_error_after_settling_rad,
        "mean_overshoot_pct" => s.mean_overshoot_pct,
        "mean_settling_time_s" => s.mean_settling_time_s,
        "unsettled_steps" => Some(s.unsettled_steps as f64),
        "vibration_rad" => Some(s.vibration_rad),
        "truth_rmse_rad" => Some(truth.rmse_rad),
        "truth_vibration_rad" => Some(truth.vibration_rad),
        _ => None,
    }
}

/// One method's (or one recorded run group's) summary.
#[derive(Debug, Clone, Serialize)]
pub struct MethodSummary {
    /// Method id, or the name of a recorded run.
    pub method: String,
    /// The paper's name of the method, or what the run is.
    pub paper_name: String,
    /// Seeds run.
    pub seeds: Vec<u64>,
    /// key -> stat, in [`METRICS`] order.
    pub metrics: serde_json::Map<String, serde_json::Value>,
    /// Per-seed whole-run scores against the measurement.
    pub runs: Vec<SeedScores>,
}

/// The scores of one seed.
#[derive(Debug, Clone, Serialize)]
pub struct SeedScores {
    /// Seed.
    pub seed: u64,
    /// Against the measurement.
    pub scores: Scores,
    /// Against the twin's true angle.
    pub truth_scores: Scores,
}

impl MethodSummary {
    /// Summarises one method's runs `(seed, measured scores, truth scores)`.
    pub fn new(method: Method, runs: Vec<SeedScores>) -> Self {
        Self::named(method.id().to_string(), method.paper_name().to_string(), runs)
    }

    /// Summarises runs under any name.
    pub fn named(name: String, description: String, runs: Vec<SeedScores>) -> Self {
        let mut metrics = serde_json::Map::new();
        for (key, _) in METRICS {
            let stat = Stat::of(runs.iter().map(|r| metric(key, &r.scores, &r.truth_scores)));
            metrics.insert(key.to_string(), serde_json::to_value(stat).expect("stat serialises"));
        }
        Self { method: name, paper_name: description, seeds: runs.iter().map(|r| r.seed).collect(), metrics, runs }
    }

    /// The mean of metric `key` over the seeds where it exists.
    pub fn mean(&self, key: &str) -> Option<f64> {
        self.stat(key).map(|s| s.mean)
    }

    /// The stat of metric `key`.
    pub fn stat(&self, key: &str) -> Option<Stat> {
        let v = self.metrics.get(key)?;
        Some(Stat { mean: v.get("mean")?.as_f64()?, sd: v.get("sd")?.as_f64()?, n: v.get("n")?.as_u64()? as usize })
    }
}

/// A table cell: `mean ± sd` over several seeds, the value for one, `-` for none.
pub fn cell(stat: Option<Stat>) -> String {
    match stat {
        Some(s) if s.n > 1 => format!("{} ± {}", short(s.mean), short(s.sd)),
        Some(s) => short(s.mean),
        None => "-".into(),
    }
}

/// A number at the precision the tables print.
pub fn short(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else if x.abs() >= 100.0 {
        format!("{x:.1}")
    } else if x.abs() >= 0.01 {
        format!("{x:.4}")
    } else {
        format!("{x:.2e}")
    }
}

/// The Markdown table (also what the terminal shows).
pub fn markdown_table(summaries: &[MethodSummary]) -> String {
    let mut out = String::from("| method |");
    for (_, title) in METRICS {
        out.push_str(&format!(" {title} |"));
    }
    out.push_str("\n|---|");
    out.push_str(&"---|".repeat(METRICS.len()));
    out.push('\n');
    for s in summaries {
        out.push_str(&format!("| `{}` |", s.method));
        for (key, _) in METRICS {
            out.push_str(&format!(" {} |", cell(s.stat(key))));
        }
        out.push('\n');
    }
    out
}
