//! Scoring a run (control.md section 8; the quantities behind the paper's Fig. 18).
//!
//! A pure function of recorded samples `(t, r, y)`, so that hardware runs and
//! twin runs are scored the same way. Segments are the stretches where the
//! reference holds one value (the steps of a staircase); a reference that
//! never holds still is one "varying" segment without step metrics.

use serde::{Deserialize, Serialize};

/// A segment shorter than this many samples is not a step of its own.
pub const MIN_STEP_SAMPLES: usize = 5;

/// The 5 % settling band of section 8.
pub const SETTLING_BAND: f64 = 0.05;

/// Scores of one segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentScore {
    /// Start time (s).
    pub start_s: f64,
    /// End time (s), the last sample's time.
    pub end_s: f64,
    /// The reference the segment holds (rad), `None` for a varying segment.
    pub reference_rad: Option<f64>,
    /// The step into this segment (rad), `None` for a varying segment.
    pub step_rad: Option<f64>,
    /// RMSE of `r - y` (rad).
    pub rmse_rad: f64,
    /// IAE: integral of `|r - y|` (rad s).
    pub iae_rad_s: f64,
    /// Largest `|r - y|` after settling (rad); `None` if it never settled.
    pub max_error_after_settling_rad: Option<f64>,
    /// Overshoot past the reference in the direction of the step, in % of the step.
    pub overshoot_pct: Option<f64>,
    /// Time from the segment start until `|r - y|` stays within 5 % of the step (s).
    pub settling_time_s: Option<f64>,
    /// Total variation of y minus total variation of r (rad).
    pub vibration_rad: f64,
}

/// Scores of a whole run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    /// Samples scored.
    pub samples: usize,
    /// RMSE of `r - y` (rad).
    pub rmse_rad: f64,
    /// IAE (rad s).
    pub iae_rad_s: f64,
    /// Largest `|r - y|` (rad).
    pub max_abs_error_rad: f64,
    /// Largest error after settling over the step segments that settled (rad).
    pub max_error_after_settling_rad: Option<f64>,
    /// Mean overshoot over step segments (%).
    pub mean_overshoot_pct: Option<f64>,
    /// Mean settling time over the step segments that settled (s).
    pub mean_settling_time_s: Option<f64>,
    /// Step segments that never settled.
    pub unsettled_steps: usize,
    /// Vibration index of the whole run: TV(y) - TV(r) (rad).
    pub vibration_rad: f64,
    /// Per-segment scores.
    pub segments: Vec<SegmentScore>,
}

fn total_variation(v: &[f64]) -> f64 {
    v.windows(2).map(|w| (w[1] - w[0]).abs()).sum()
}

fn iae(t: &[f64], e: impl Iterator<Item = f64>) -> f64 {
    // rectangle rule with each sample held for its own period
    let dt = if t.len() > 1 { (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64 } else { 0.0 };
    e.map(|x| x.abs() * dt).sum()
}

fn rmse(e: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = e.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    if n == 0 { 0.0 } else { (sum / n as f64).sqrt() }
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// Scores a run from sample times `t` (s), references `r` and outputs `y` (rad).
///
/// # Panics
/// If the three slices differ in length.
pub fn score(t: &[f64], r: &[f64], y: &[f64]) -> Scores {
    assert!(t.len() == r.len() && r.len() == y.len(), "t, r and y must have the same length");
    let n = t.len();
    let e = |i: usize| r[i] - y[i];
    let mut segments = Vec::new();
    let mut start = 0;
    let mut varying_start: Option<usize> = None;
    while start < n {
        let mut end = start + 1;
        while end < n && r[end] == r[start] {
            end += 1;
        }
        if end - start >= MIN_STEP_SAMPLES {
            if let Some(v) = varying_start.take() {
                segments.push(varying_segment(t, r, y, v, start));
            }
            segments.push(step_segment(t, r, y, start, end));
        } else if varying_start.is_none() {
            varying_start = Some(start);
        }
        start = end;
    }
    if let Some(v) = varying_start {
        segments.push(varying_segment(t, r, y, v, n));
    }
    let steps = || segments.iter().filter(|s| s.step_rad.is_some_and(|x| x != 0.0));
    Scores {
        samples: n,
        rmse_rad: rmse((0..n).map(e)),
        iae_rad_s: iae(t, (0..n).map(e)),
        max_abs_error_rad: (0..n).map(|i| e(i).abs()).fold(0.0, f64::max),
        max_error_after_settling_rad: steps().filter_map(|s| s.max_error_after_settling_rad).reduce(f64::max),
        mean_overshoot_pct: mean(steps().filter_map(|s| s.overshoot_pct)),
        mean_settling_time_s: mean(steps().filter_map(|s| s.settling_time_s)),
        unsettled_steps: steps().filter(|s| s.settling_time_s.is_none()).count(),
        vibration_rad: total_variation(y) - total_variation(r),
        segments,
    }
}

fn varying_segment(t: &[f64], r: &[f64], y: &[f64], a: usize, b: usize) -> SegmentScore {
    let e = (a..b).map(|i| r[i] - y[i]);
    SegmentScore {
        start_s: t[a],
        end_s: t[b - 1],
        reference_rad: None,
        step_rad: None,
        rmse_rad: rmse(e.clone()),
        iae_rad_s: iae(&t[a..b], e),
        max_error_after_settling_rad: None,
        overshoot_pct: None,
        settling_time_s: None,
        vibration_rad: vibration(r, y, a, b),
    }
}

/// TV(y) - TV(r) over the segment, including the sample before it so that
/// the step into the segment counts on both sides.
fn vibration(r: &[f64], y: &[f64], a: usize, b: usize) -> f64 {
    let from = a.saturating_sub(1);
    total_variation(&y[from..b]) - total_variation(&r[from..b])
}

fn step_segment(t: &[f64], r: &[f64], y: &[f64], a: usize, b: usize) -> SegmentScore {
    let target = r[a];
    // the step into the segment: from the previous reference, or from where the output starts
    let from = if a > 0 { r[a - 1] } else { y[a] };
    let step = target - from;
    let e = (a..b).map(|i| r[i] - y[i]);
    let mut seg = SegmentScore {
        start_s: t[a],
        end_s: t[b - 1],
        reference_rad: Some(target),
        step_rad: Some(step),
        rmse_rad: rmse(e.clone()),
        iae_rad_s: iae(&t[a..b], e),
        max_error_after_settling_rad: None,
        overshoot_pct: None,
        settling_time_s: None,
        vibration_rad: vibration(r, y, a, b),
    };
    if step != 0.0 {
        let band = SETTLING_BAND * step.abs();
        let over = (a..b).map(|i| (y[i] - target) * step.signum()).fold(0.0, f64::max);
        seg.overshoot_pct = Some(100.0 * over / step.abs());
        let last_out = (a..b).rev().find(|&i| (r[i] - y[i]).abs() > band);
        let settled_at = match last_out {
            None => Some(a),
            Some(i) if i + 1 < b => Some(i + 1),
            Some(_) => None,
        };
        if let Some(s) = settled_at {
            seg.settling_time_s = Some(t[s] - t[a]);
            seg.max_error_after_settling_rad = Some((s..b).map(|i| (r[i] - y[i]).abs()).fold(0.0, f64::max));
        }
    }
    seg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_metrics() {
        // step 0 -> 1 at t = 0 (from y = 0); y overshoots to 1.2 then settles at 1
        let t: Vec<f64> = (0..10).map(|k| k as f64 * 0.1).collect();
        let r = vec![1.0; 10];
        let y = vec![0.0, 0.5, 1.2, 1.1, 1.04, 1.01, 1.0, 1.0, 1.0, 1.0];
        let s = score(&t, &r, &y);
        assert_eq!(s.segments.len(), 1);
        let seg = &s.segments[0];
        assert!((seg.overshoot_pct.unwrap() - 20.0).abs() < 1e-9);
        assert!((seg.settling_time_s.unwrap() - 0.4).abs() < 1e-12);
        assert!((seg.max_error_after_settling_rad.unwrap() - 0.04).abs() < 1e-12);
        assert!((s.vibration_rad - (1.2 + 0.2)).abs() < 1e-12);
        let expected_rmse = (y.iter().map(|v| (1.0f64 - v).powi(2)).sum::<f64>() / 10.0).sqrt();
        assert!((s.rmse_rad - expected_rmse).abs() < 1e-12);
    }

    #[test]
    fn unsettled_and_varying() {
        let t: Vec<f64> = (0..20).map(|k| k as f64).collect();
        let mut r = vec![1.0; 10];
        r.extend((0..10).map(|k| 1.1 + 0.1 * k as f64));
        let y = vec![0.0; 20];
        let s = score(&t, &r, &y);
        assert_eq!(s.segments.len(), 2);
        assert_eq!(s.unsettled_steps, 1);
        assert!(s.segments[1].reference_rad.is_none());
        assert_eq!(s.segments[1].start_s, 10.0);
    }
}
