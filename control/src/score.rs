//! Scoring a run (`docs/MODEL.md` §8; the quantities behind the paper's Fig. 18).
//!
//! A pure function of recorded samples `(t, r, y)`, so that hardware runs and
//! twin runs are scored the same way.
//!
//! A run is cut into segments. A *hold* is a stretch where the reference keeps
//! one value for at least [`MIN_HOLD_S`] and at least [`MIN_HOLD_SAMPLES`]
//! samples (so that a ramp sampled slowly is not a staircase); everything
//! between holds is a *varying* segment. RMSE, IAE and the vibration index are defined for every
//! segment and every run. The step metrics (overshoot, 5 % settling time,
//! largest error after settling) are defined only for a hold that a *step* of
//! at least [`MIN_STEP_RAD`] leads into; elsewhere they are `None` (`null` in
//! JSON). Without that rule a ramp that ends in a hold, or a step of a
//! hundredth of a radian, would divide the overshoot by almost nothing.

use serde::{Deserialize, Serialize};

/// The smallest step into a hold that gets step metrics (rad; **D10**, `docs/MODEL.md` §8).
pub const MIN_STEP_RAD: f64 = 0.1;

/// The shortest time a reference must hold one value to be a hold (s).
pub const MIN_HOLD_S: f64 = 1.0;

/// The fewest samples a hold has.
pub const MIN_HOLD_SAMPLES: usize = 5;

/// The 5 % settling band of §8, relative to the step.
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
    /// The step into this hold (rad): from the previous sample's reference,
    /// or from the first output for a hold that starts the run; `None` for a
    /// varying segment.
    pub step_rad: Option<f64>,
    /// RMSE of `r - y` (rad).
    pub rmse_rad: f64,
    /// IAE: integral of `|r - y|` (rad s).
    pub iae_rad_s: f64,
    /// Largest `|r - y|` after settling (rad); `None` if it never settled or
    /// the segment is not a step.
    pub max_error_after_settling_rad: Option<f64>,
    /// Overshoot past the reference in the direction of the step, in % of
    /// the step; `None` unless the segment is a step.
    pub overshoot_pct: Option<f64>,
    /// Time from the segment start until `|r - y|` stays within 5 % of the
    /// step (s); `None` if it never settled or the segment is not a step.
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
    /// Largest error after settling over the steps that settled (rad).
    pub max_error_after_settling_rad: Option<f64>,
    /// Mean overshoot over the steps (%).
    pub mean_overshoot_pct: Option<f64>,
    /// Mean settling time over the steps that settled (s).
    pub mean_settling_time_s: Option<f64>,
    /// Segments that are steps (a hold after a step of at least [`MIN_STEP_RAD`]).
    pub steps: usize,
    /// Steps that never settled.
    pub unsettled_steps: usize,
    /// Vibration index of the whole run: TV(y) - TV(r) (rad).
    pub vibration_rad: f64,
    /// Per-segment scores.
    pub segments: Vec<SegmentScore>,
}

fn total_variation(v: &[f64]) -> f64 {
    v.windows(2).map(|w| (w[1] - w[0]).abs()).sum()
}

/// IAE by the rectangle rule, each sample held for one period `dt`.
fn iae(dt: f64, e: impl Iterator<Item = f64>) -> f64 {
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

/// The sample period of `t`: its mean spacing (0 for fewer than two samples).
fn period(t: &[f64]) -> f64 {
    if t.len() > 1 { (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64 } else { 0.0 }
}

/// Scores a run from sample times `t` (s), references `r` and outputs `y` (rad).
///
/// # Panics
/// If the three slices differ in length.
pub fn score(t: &[f64], r: &[f64], y: &[f64]) -> Scores {
    assert!(t.len() == r.len() && r.len() == y.len(), "t, r and y must have the same length");
    let n = t.len();
    let dt = period(t);
    let e = |i: usize| r[i] - y[i];
    let mut segments = Vec::new();
    let mut start = 0;
    let mut varying_start: Option<usize> = None;
    while start < n {
        let mut end = start + 1;
        while end < n && r[end] == r[start] {
            end += 1;
        }
        // a hold lasts as long as its samples are held: (end - start) periods
        let held = end - start;
        if dt > 0.0 && held >= MIN_HOLD_SAMPLES && held as f64 * dt >= MIN_HOLD_S * (1.0 - 1e-9) {
            if let Some(v) = varying_start.take() {
                segments.push(varying_segment(t, r, y, dt, v, start));
            }
            segments.push(hold_segment(t, r, y, dt, start, end));
        } else if varying_start.is_none() {
            varying_start = Some(start);
        }
        start = end;
    }
    if let Some(v) = varying_start {
        segments.push(varying_segment(t, r, y, dt, v, n));
    }
    let steps = || segments.iter().filter(|s| s.overshoot_pct.is_some());
    Scores {
        samples: n,
        rmse_rad: rmse((0..n).map(e)),
        iae_rad_s: iae(dt, (0..n).map(e)),
        max_abs_error_rad: (0..n).map(|i| e(i).abs()).fold(0.0, f64::max),
        max_error_after_settling_rad: steps().filter_map(|s| s.max_error_after_settling_rad).reduce(f64::max),
        mean_overshoot_pct: mean(steps().filter_map(|s| s.overshoot_pct)),
        mean_settling_time_s: mean(steps().filter_map(|s| s.settling_time_s)),
        steps: steps().count(),
        unsettled_steps: steps().filter(|s| s.settling_time_s.is_none()).count(),
        vibration_rad: total_variation(y) - total_variation(r),
        segments,
    }
}

fn varying_segment(t: &[f64], r: &[f64], y: &[f64], dt: f64, a: usize, b: usize) -> SegmentScore {
    let e = (a..b).map(|i| r[i] - y[i]);
    SegmentScore {
        start_s: t[a],
        end_s: t[b - 1],
        reference_rad: None,
        step_rad: None,
        rmse_rad: rmse(e.clone()),
        iae_rad_s: iae(dt, e),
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

fn hold_segment(t: &[f64], r: &[f64], y: &[f64], dt: f64, a: usize, b: usize) -> SegmentScore {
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
        iae_rad_s: iae(dt, e),
        max_error_after_settling_rad: None,
        overshoot_pct: None,
        settling_time_s: None,
        vibration_rad: vibration(r, y, a, b),
    };
    if step.abs() >= MIN_STEP_RAD {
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

    #[test]
    fn small_steps_and_short_holds_have_no_step_metrics() {
        // 0.05 rad steps held 2 s, then a 0.5 rad step held 0.5 s, then a 0.5 rad step held 2 s
        let dt = 0.1;
        let mut r = vec![0.5; 20];
        r.extend(vec![0.55; 20]);
        r.extend(vec![1.05; 5]);
        r.extend(vec![0.55; 20]);
        let t: Vec<f64> = (0..r.len()).map(|k| k as f64 * dt).collect();
        let y: Vec<f64> = r.iter().map(|v| v - 0.001).collect();
        let s = score(&t, &r, &y);
        let holds: Vec<_> = s.segments.iter().filter(|g| g.reference_rad.is_some()).collect();
        assert_eq!(holds.len(), 3, "{:?}", s.segments);
        // the first hold starts from y = 0.499: a step of 0.001 rad, too small
        assert!(holds.iter().take(2).all(|g| g.overshoot_pct.is_none() && g.settling_time_s.is_none()));
        // the 0.5 s hold is a varying segment; the last hold follows a -0.5 rad step
        assert_eq!(s.segments.iter().filter(|g| g.reference_rad.is_none()).count(), 1);
        assert_eq!(holds[2].step_rad, Some(0.55 - 1.05));
        assert!(holds[2].overshoot_pct.is_some());
        assert_eq!(s.steps, 1);
        assert!((s.iae_rad_s - 0.001 * dt * r.len() as f64).abs() < 1e-12);
    }

    use proptest::prelude::*;

    /// A reference of ramps, sines and steps of any size, as a sampled signal.
    fn mixed_reference() -> impl Strategy<Value = Vec<f64>> {
        prop::collection::vec((0u8..3, 0.0..1.5f64, 1usize..40), 1..12).prop_map(|parts| {
            let mut r = vec![];
            let mut last = 0.0;
            for (kind, level, len) in parts {
                for k in 0..len {
                    let x = k as f64 / len as f64;
                    let v = match kind {
                        0 => last + (level - last) * x,     // ramp
                        1 => level + 0.2 * (6.0 * x).sin(), // sine
                        _ => level,                         // step of any size
                    };
                    r.push(v);
                }
                last = *r.last().unwrap_or(&0.0);
            }
            r
        })
    }

    proptest! {
        #[test]
        fn scores_are_defined_for_any_reference(r in mixed_reference(), noise in prop::collection::vec(-0.3..0.3f64, 500)) {
            let dt = 0.1;
            let t: Vec<f64> = (0..r.len()).map(|k| k as f64 * dt).collect();
            let y: Vec<f64> = r.iter().zip(noise.iter().cycle()).map(|(v, n)| v + n).collect();
            let s = score(&t, &r, &y);
            prop_assert!(s.rmse_rad.is_finite() && s.iae_rad_s.is_finite() && s.vibration_rad.is_finite());
            let worst = s.max_abs_error_rad;
            for g in &s.segments {
                prop_assert!(g.rmse_rad.is_finite() && g.iae_rad_s.is_finite() && g.vibration_rad.is_finite());
                match g.overshoot_pct {
                    Some(o) => {
                        // only after a big enough step into a long enough hold, and bounded by the error
                        let step = g.step_rad.unwrap_or(0.0).abs();
                        prop_assert!(step >= MIN_STEP_RAD);
                        prop_assert!(g.end_s - g.start_s + dt >= MIN_HOLD_S * (1.0 - 1e-9));
                        prop_assert!((0.0..=100.0 * worst / MIN_STEP_RAD + 1e-9).contains(&o), "overshoot {o} %");
                    }
                    None => prop_assert!(g.settling_time_s.is_none() && g.max_error_after_settling_rad.is_none()),
                }
            }
            prop_assert_eq!(s.segments.iter().map(|g| (g.end_s - g.start_s) / dt + 1.0).sum::<f64>().round() as usize, r.len());
        }
    }
}
