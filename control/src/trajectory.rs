//! Reference trajectories: the validated type and the presets (the CSV and
//! JSON file forms are `fingerlab_proto::trajectory`).
//!
//! A [`Trajectory`] cannot hold a NaN, a negative or non-increasing time, a
//! time beyond [`MAX_T_S`], or an angle outside `[0, limit]`, where the limit
//! is `min(pi, convergence bound)` (docs/MODEL.md §2 and §4.3; the paper states it just before eq. 16).
//! Points are checked one at a time by a [`TrajectoryBuilder`], so that a
//! parser can say on which line a point was refused.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Most points a trajectory may hold.
pub const MAX_POINTS: usize = 10_000_000;

/// Latest time a point may have (s): a day, the longest run a server accepts.
/// It keeps a run's planned sample count far from overflow at any loop rate.
pub const MAX_T_S: f64 = 86_400.0;

/// How the reference moves between points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Interpolation {
    /// Straight lines between points.
    #[default]
    Linear,
    /// Hold each point's angle until the next point (staircases).
    Step,
}

/// A validated reference trajectory (rad over s). Before the first point it
/// holds the first angle; after the last, the last.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trajectory {
    t: Vec<f64>,
    angle: Vec<f64>,
    interpolation: Interpolation,
}

/// What is wrong with a point, or with the set of points.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TrajectoryError {
    /// No points.
    #[error("the trajectory has no points; give at least one point (t_s, angle_rad)")]
    Empty,
    /// More than [`MAX_POINTS`] points.
    #[error("{0} points is more than the {MAX_POINTS} allowed")]
    TooManyPoints(usize),
    /// A value is NaN or infinite.
    #[error("'{0}' is not finite; NaN and infinities are not allowed")]
    NotFinite(f64),
    /// Time below zero.
    #[error("time {0} s is negative; times start at 0 or later")]
    TimeNegative(f64),
    /// Time after [`MAX_T_S`].
    #[error("time {0} s is beyond {MAX_T_S} s (a day, the longest run); split longer experiments into runs")]
    TimeOutOfRange(f64),
    /// Time not strictly above the previous point's.
    #[error("time {t_s} s does not come after the previous point's {previous_t_s} s; times must strictly increase")]
    TimeNotIncreasing {
        /// This point's time.
        t_s: f64,
        /// The previous point's time.
        previous_t_s: f64,
    },
    /// Angle outside `[0, limit]`.
    #[error("angle {angle_rad} rad is outside [0, {limit_rad:.4}] rad (the finger's range and the convergence bound, §4.3)")]
    AngleOutOfRange {
        /// The angle.
        angle_rad: f64,
        /// The limit.
        limit_rad: f64,
    },
}

impl TrajectoryError {
    /// Stable machine-readable code.
    pub fn code(&self) -> &'static str {
        match self {
            Self::Empty => "trajectory.empty",
            Self::TooManyPoints(_) => "trajectory.too_many_points",
            Self::NotFinite(_) => "trajectory.not_finite",
            Self::TimeNegative(_) => "trajectory.time_negative",
            Self::TimeOutOfRange(_) => "trajectory.time_out_of_range",
            Self::TimeNotIncreasing { .. } => "trajectory.time_not_increasing",
            Self::AngleOutOfRange { .. } => "trajectory.angle_out_of_range",
        }
    }

    /// Whether the error is about the point's angle (rather than its time):
    /// a parser points at that column.
    pub fn is_about_angle(&self) -> bool {
        matches!(self, Self::AngleOutOfRange { .. })
    }
}

/// Checks points one at a time, in order, and builds the [`Trajectory`].
#[derive(Debug, Clone)]
pub struct TrajectoryBuilder {
    t: Vec<f64>,
    angle: Vec<f64>,
    limit_rad: f64,
}

impl TrajectoryBuilder {
    /// A builder for angles within `[0, limit_rad]` (usually
    /// [`crate::gains::Gains::reference_limit`]), with room for `capacity` points.
    pub fn new(limit_rad: f64, capacity: usize) -> Self {
        let capacity = capacity.min(MAX_POINTS);
        Self { t: Vec::with_capacity(capacity), angle: Vec::with_capacity(capacity), limit_rad }
    }

    /// Adds a point after checking it against the previous one and the limit;
    /// a refused point is not added.
    pub fn push(&mut self, t: f64, angle: f64) -> Result<(), TrajectoryError> {
        if self.t.len() >= MAX_POINTS {
            return Err(TrajectoryError::TooManyPoints(self.t.len() + 1));
        }
        if !t.is_finite() {
            return Err(TrajectoryError::NotFinite(t));
        }
        if !angle.is_finite() {
            return Err(TrajectoryError::NotFinite(angle));
        }
        if t < 0.0 {
            return Err(TrajectoryError::TimeNegative(t));
        }
        if t > MAX_T_S {
            return Err(TrajectoryError::TimeOutOfRange(t));
        }
        if let Some(&previous_t_s) = self.t.last() {
            if t <= previous_t_s {
                return Err(TrajectoryError::TimeNotIncreasing { t_s: t, previous_t_s });
            }
        }
        if !(0.0..=self.limit_rad).contains(&angle) {
            return Err(TrajectoryError::AngleOutOfRange { angle_rad: angle, limit_rad: self.limit_rad });
        }
        self.t.push(t);
        self.angle.push(angle);
        Ok(())
    }

    /// The points so far.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether no point was added yet.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The trajectory of the points added; refused when there are none.
    pub fn finish(self, interpolation: Interpolation) -> Result<Trajectory, TrajectoryError> {
        if self.t.is_empty() {
            return Err(TrajectoryError::Empty);
        }
        Ok(Trajectory { t: self.t, angle: self.angle, interpolation })
    }
}

impl Trajectory {
    /// A trajectory from `(t_s, angle_rad)` points, each checked (a parser
    /// that reports where a point was refused uses [`TrajectoryBuilder`]).
    pub fn new(points: &[(f64, f64)], interpolation: Interpolation, limit_rad: f64) -> Result<Self, TrajectoryError> {
        if points.len() > MAX_POINTS {
            return Err(TrajectoryError::TooManyPoints(points.len()));
        }
        let mut b = TrajectoryBuilder::new(limit_rad, points.len());
        for &(t, a) in points {
            b.push(t, a)?;
        }
        b.finish(interpolation)
    }

    /// The number of points.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Never true: a trajectory has at least one point.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The time of the last point (s).
    pub fn duration(&self) -> f64 {
        self.t[self.t.len() - 1]
    }

    /// The largest angle (rad), to re-check against a new convergence bound.
    pub fn max_angle(&self) -> f64 {
        self.angle.iter().copied().fold(0.0, f64::max)
    }

    /// The interpolation.
    pub fn interpolation(&self) -> Interpolation {
        self.interpolation
    }

    /// The points as `(t_s, angle_rad)`.
    pub fn points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.t.iter().copied().zip(self.angle.iter().copied())
    }

    /// The reference at time `t` (s). Binary search: no allocation.
    pub fn sample(&self, t: f64) -> f64 {
        let n = self.t.len();
        if t <= self.t[0] {
            return self.angle[0];
        }
        if t >= self.t[n - 1] {
            return self.angle[n - 1];
        }
        // index of the first point with time > t; 1 <= i <= n-1
        let i = self.t.partition_point(|&x| x <= t);
        match self.interpolation {
            Interpolation::Step => self.angle[i - 1],
            Interpolation::Linear => {
                let (t0, t1, a0, a1) = (self.t[i - 1], self.t[i], self.angle[i - 1], self.angle[i]);
                a0 + (a1 - a0) * (t - t0) / (t1 - t0)
            }
        }
    }

    /// The preset `staircase`: 0.5, 1.0, 1.5, 1.0, 0.5, 0 rad, 10 s each (60 s).
    pub fn staircase() -> Self {
        let levels = [0.5, 1.0, 1.5, 1.0, 0.5, 0.0];
        let mut points: Vec<(f64, f64)> = levels.iter().enumerate().map(|(i, &a)| (10.0 * i as f64, a)).collect();
        points.push((60.0, 0.0));
        Self::new(&points, Interpolation::Step, std::f64::consts::PI).expect("staircase preset is valid")
    }

    /// The preset `sine`: `0.8 - 0.6 cos(2 pi t / 20 s)` for 60 s (0.2 to 1.4 rad),
    /// as points every 50 ms.
    pub fn sine() -> Self {
        let points: Vec<(f64, f64)> = (0..=1200)
            .map(|i| {
                let t = i as f64 * 0.05;
                (t, 0.8 - 0.6 * (2.0 * std::f64::consts::PI * t / 20.0).cos())
            })
            .collect();
        Self::new(&points, Interpolation::Linear, std::f64::consts::PI).expect("sine preset is valid")
    }

    /// The preset `ramp`: 0 to 1.5 rad over 30 s and back to 0 over 30 s.
    pub fn ramp() -> Self {
        Self::new(&[(0.0, 0.0), (30.0, 1.5), (60.0, 0.0)], Interpolation::Linear, std::f64::consts::PI).expect("ramp preset is valid")
    }

    /// The preset names.
    pub const PRESETS: [&'static str; 3] = ["staircase", "sine", "ramp"];

    /// A preset by name.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "staircase" => Some(Self::staircase()),
            "sine" => Some(Self::sine()),
            "ramp" => Some(Self::ramp()),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    const PI: f64 = std::f64::consts::PI;

    #[test]
    fn staircase_preset() {
        let s = Trajectory::staircase();
        assert_eq!(s.duration(), 60.0);
        let at = |t| s.sample(t);
        assert_eq!([at(0.0), at(9.9), at(10.0), at(25.0), at(35.0), at(45.0), at(55.0), at(70.0)], [0.5, 0.5, 1.0, 1.5, 1.0, 0.5, 0.0, 0.0]);
    }

    #[test]
    fn linear_interpolation_and_holds() {
        let tr = Trajectory::new(&[(1.0, 0.2), (3.0, 0.6)], Interpolation::Linear, PI).unwrap();
        assert_eq!(tr.sample(0.0), 0.2);
        assert!((tr.sample(2.0) - 0.4).abs() < 1e-15);
        assert_eq!(tr.sample(5.0), 0.6);
    }

    /// The index and code of the first refused point.
    fn err(points: &[(f64, f64)]) -> (Option<usize>, &'static str) {
        let mut b = TrajectoryBuilder::new(3.0, points.len());
        for (i, &(t, a)) in points.iter().enumerate() {
            if let Err(e) = b.push(t, a) {
                return (Some(i), e.code());
            }
        }
        (None, b.finish(Interpolation::Linear).unwrap_err().code())
    }

    #[test]
    fn bad_points_are_refused_with_their_index() {
        assert_eq!(err(&[(0.0, 0.1), (1.0, f64::NAN)]), (Some(1), "trajectory.not_finite"));
        assert_eq!(err(&[(0.0, 0.1), (0.0, 0.2)]), (Some(1), "trajectory.time_not_increasing"));
        assert_eq!(err(&[(0.0, 3.5)]), (Some(0), "trajectory.angle_out_of_range"));
        assert_eq!(err(&[(-1.0, 1.0)]), (Some(0), "trajectory.time_negative"));
        assert_eq!(err(&[(0.0, -0.1)]), (Some(0), "trajectory.angle_out_of_range"));
        assert_eq!(err(&[]), (None, "trajectory.empty"));
        // a day is the longest: 1e300 s would plan more samples than a u64 holds
        assert_eq!(err(&[(0.0, 0.0), (1e300, 0.5)]), (Some(1), "trajectory.time_out_of_range"));
        assert!(Trajectory::new(&[(0.0, 0.0), (MAX_T_S, 0.5)], Interpolation::Linear, 3.0).is_ok());
        let e = Trajectory::new(&[(0.0, 3.5)], Interpolation::Linear, 3.0).unwrap_err();
        assert!(e.to_string().contains("outside [0, 3.0000] rad"), "{e}");
    }

    #[test]
    fn a_refused_point_is_not_added() {
        let mut b = TrajectoryBuilder::new(PI, 4);
        b.push(0.0, 0.5).unwrap();
        assert!(b.push(0.0, 0.6).is_err());
        b.push(1.0, 0.7).unwrap();
        let t = b.finish(Interpolation::Step).unwrap();
        assert_eq!(t.points().collect::<Vec<_>>(), vec![(0.0, 0.5), (1.0, 0.7)]);
    }
}
