//! Reference trajectories: validated points, presets, and the CSV and JSON
//! file forms (parsed from text; reading files is the caller's job).
//!
//! A [`Trajectory`] cannot hold a NaN, a non-increasing time or an angle
//! outside `[0, limit]`, where the limit is `min(pi, convergence bound)`
//! (control.md sections 2 and 4, eq. 16).
//!
//! CSV form: header `t_s,angle_rad`, one point a line, linear interpolation.
//! JSON form: `{"schema": 1, "interpolation": "linear" | "step",
//! "points": [{"t_s": 0, "angle_rad": 0.5}, ...]}`.

use serde::{Deserialize, Serialize};
use serde_json::value::RawValue;
use thiserror::Error;

/// Most points a trajectory may hold.
pub const MAX_POINTS: usize = 10_000_000;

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

/// What is wrong with a trajectory.
#[derive(Debug, Clone, PartialEq)]
pub enum TrajectoryErrorKind {
    /// No points.
    Empty,
    /// More than [`MAX_POINTS`] points.
    TooManyPoints(usize),
    /// The CSV header is not `t_s,angle_rad`.
    BadHeader(String),
    /// A CSV line does not have exactly two fields.
    FieldCount(usize),
    /// A field is not a number.
    BadNumber(String),
    /// A value is NaN or infinite.
    NotFinite(String),
    /// Time below zero.
    TimeNegative(f64),
    /// Time not strictly above the previous point's.
    TimeNotIncreasing {
        /// This point's time.
        t_s: f64,
        /// The previous point's time.
        previous_t_s: f64,
    },
    /// Angle outside `[0, limit]`.
    AngleOutOfRange {
        /// The angle.
        angle_rad: f64,
        /// The limit.
        limit_rad: f64,
    },
    /// JSON that does not parse or has the wrong shape.
    Syntax(String),
    /// A `schema` other than 1.
    WrongSchema(String),
}

/// A refused trajectory, with where (1-based line and column) when known.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{}{}", location(*line, *column), message(kind))]
pub struct TrajectoryError {
    /// What is wrong.
    pub kind: TrajectoryErrorKind,
    /// 1-based line.
    pub line: Option<usize>,
    /// 1-based column.
    pub column: Option<usize>,
}

fn location(line: Option<usize>, column: Option<usize>) -> String {
    match (line, column) {
        (Some(l), Some(c)) => format!("line {l}, column {c}: "),
        (Some(l), None) => format!("line {l}: "),
        _ => String::new(),
    }
}

fn message(kind: &TrajectoryErrorKind) -> String {
    use TrajectoryErrorKind::*;
    match kind {
        Empty => "the trajectory has no points; give at least one point (t_s, angle_rad)".into(),
        TooManyPoints(n) => format!("{n} points is more than the {MAX_POINTS} allowed"),
        BadHeader(h) => format!("the header is '{h}'; it must be 't_s,angle_rad'"),
        FieldCount(n) => format!("{n} fields; each line must be 't_s,angle_rad' (two numbers)"),
        BadNumber(s) => format!("'{s}' is not a number"),
        NotFinite(s) => format!("'{s}' is not finite; NaN and infinities are not allowed"),
        TimeNegative(t) => format!("time {t} s is negative; times start at 0 or later"),
        TimeNotIncreasing { t_s, previous_t_s } => {
            format!("time {t_s} s does not come after the previous point's {previous_t_s} s; times must strictly increase")
        }
        AngleOutOfRange { angle_rad, limit_rad } => format!(
            "angle {angle_rad} rad is outside [0, {limit_rad:.4}] rad (the finger's range and the convergence bound of eq. 16)"
        ),
        Syntax(s) => format!("not a valid trajectory JSON document: {s}"),
        WrongSchema(s) => format!("schema {s} is not supported; this version reads schema 1"),
    }
}

impl TrajectoryError {
    fn at(kind: TrajectoryErrorKind, line: usize, column: usize) -> Self {
        Self { kind, line: Some(line), column: Some(column) }
    }

    /// Stable machine-readable code.
    pub fn code(&self) -> &'static str {
        use TrajectoryErrorKind::*;
        match self.kind {
            Empty => "trajectory.empty",
            TooManyPoints(_) => "trajectory.too_many_points",
            BadHeader(_) => "trajectory.bad_header",
            FieldCount(_) => "trajectory.field_count",
            BadNumber(_) => "trajectory.bad_number",
            NotFinite(_) => "trajectory.not_finite",
            TimeNegative(_) => "trajectory.time_negative",
            TimeNotIncreasing { .. } => "trajectory.time_not_increasing",
            AngleOutOfRange { .. } => "trajectory.angle_out_of_range",
            Syntax(_) => "trajectory.syntax",
            WrongSchema(_) => "trajectory.wrong_schema",
        }
    }
}

/// Checks one point against the previous one and the limit.
fn check_point(t: f64, angle: f64, previous_t: Option<f64>, limit: f64) -> Result<(), TrajectoryErrorKind> {
    if !t.is_finite() {
        return Err(TrajectoryErrorKind::NotFinite(t.to_string()));
    }
    if !angle.is_finite() {
        return Err(TrajectoryErrorKind::NotFinite(angle.to_string()));
    }
    if t < 0.0 {
        return Err(TrajectoryErrorKind::TimeNegative(t));
    }
    if let Some(p) = previous_t {
        if t <= p {
            return Err(TrajectoryErrorKind::TimeNotIncreasing { t_s: t, previous_t_s: p });
        }
    }
    if !(0.0..=limit).contains(&angle) {
        return Err(TrajectoryErrorKind::AngleOutOfRange { angle_rad: angle, limit_rad: limit });
    }
    Ok(())
}

impl Trajectory {
    /// A trajectory from `(t_s, angle_rad)` points, each checked; `limit_rad`
    /// is usually [`crate::gains::Gains::reference_limit`].
    pub fn new(points: &[(f64, f64)], interpolation: Interpolation, limit_rad: f64) -> Result<Self, TrajectoryError> {
        if points.is_empty() {
            return Err(TrajectoryError { kind: TrajectoryErrorKind::Empty, line: None, column: None });
        }
        if points.len() > MAX_POINTS {
            return Err(TrajectoryError { kind: TrajectoryErrorKind::TooManyPoints(points.len()), line: None, column: None });
        }
        let mut previous = None;
        for (i, &(t, a)) in points.iter().enumerate() {
            check_point(t, a, previous, limit_rad)
                .map_err(|kind| TrajectoryError { kind, line: Some(i + 1), column: None })?;
            previous = Some(t);
        }
        Ok(Self { t: points.iter().map(|p| p.0).collect(), angle: points.iter().map(|p| p.1).collect(), interpolation })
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
        Self::new(&[(0.0, 0.0), (30.0, 1.5), (60.0, 0.0)], Interpolation::Linear, std::f64::consts::PI)
            .expect("ramp preset is valid")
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

    /// Parses the CSV or the JSON form, told apart by the first character
    /// that is not white space (`{` for JSON).
    pub fn parse(text: &str, limit_rad: f64) -> Result<Self, TrajectoryError> {
        if text.trim_start().starts_with('{') { Self::parse_json(text, limit_rad) } else { Self::parse_csv(text, limit_rad) }
    }

    /// Parses the CSV form (header `t_s,angle_rad`; linear interpolation).
    /// Blank lines and lines starting with `#` are skipped.
    pub fn parse_csv(text: &str, limit_rad: f64) -> Result<Self, TrajectoryError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text.lines().enumerate().filter(|(_, l)| {
            let l = l.trim();
            !l.is_empty() && !l.starts_with('#')
        });
        let Some((header_index, header)) = lines.next() else {
            return Err(TrajectoryError { kind: TrajectoryErrorKind::Empty, line: None, column: None });
        };
        let fields: Vec<&str> = header.split(',').map(str::trim).collect();
        if fields != ["t_s", "angle_rad"] {
            return Err(TrajectoryError::at(TrajectoryErrorKind::BadHeader(header.trim().to_string()), header_index + 1, 1));
        }
        let mut t = Vec::new();
        let mut angle = Vec::new();
        for (index, line) in lines {
            let line_no = index + 1;
            let line = line.strip_suffix('\r').unwrap_or(line);
            let Some((a, b)) = line.split_once(',') else {
                return Err(TrajectoryError::at(TrajectoryErrorKind::FieldCount(1), line_no, 1));
            };
            if b.contains(',') {
                return Err(TrajectoryError::at(TrajectoryErrorKind::FieldCount(line.split(',').count()), line_no, 1));
            }
            let col_b = a.len() + 2;
            let tv = parse_number(a).map_err(|k| TrajectoryError::at(k, line_no, 1 + leading_ws(a)))?;
            let av = parse_number(b).map_err(|k| TrajectoryError::at(k, line_no, col_b + leading_ws(b)))?;
            if t.len() >= MAX_POINTS {
                return Err(TrajectoryError::at(TrajectoryErrorKind::TooManyPoints(t.len() + 1), line_no, 1));
            }
            check_point(tv, av, t.last().copied(), limit_rad).map_err(|kind| {
                let column = match kind {
                    TrajectoryErrorKind::AngleOutOfRange { .. } => col_b + leading_ws(b),
                    TrajectoryErrorKind::NotFinite(_) if tv.is_finite() => col_b + leading_ws(b),
                    _ => 1 + leading_ws(a),
                };
                TrajectoryError::at(kind, line_no, column)
            })?;
            t.push(tv);
            angle.push(av);
        }
        if t.is_empty() {
            return Err(TrajectoryError { kind: TrajectoryErrorKind::Empty, line: None, column: None });
        }
        Ok(Self { t, angle, interpolation: Interpolation::Linear })
    }

    /// Parses the JSON form; errors carry the line and column of the point.
    pub fn parse_json(text: &str, limit_rad: f64) -> Result<Self, TrajectoryError> {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Doc<'a> {
            schema: serde_json::Value,
            #[serde(default)]
            interpolation: Interpolation,
            #[serde(borrow)]
            points: Vec<&'a RawValue>,
        }
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Point {
            t_s: f64,
            angle_rad: f64,
        }
        let syntax = |e: serde_json::Error| {
            TrajectoryError::at(TrajectoryErrorKind::Syntax(strip_position(&e.to_string())), e.line(), e.column())
        };
        let doc: Doc = serde_json::from_str(text).map_err(syntax)?;
        if doc.schema != serde_json::json!(1) {
            return Err(TrajectoryError { kind: TrajectoryErrorKind::WrongSchema(doc.schema.to_string()), line: None, column: None });
        }
        if doc.points.is_empty() {
            return Err(TrajectoryError { kind: TrajectoryErrorKind::Empty, line: None, column: None });
        }
        if doc.points.len() > MAX_POINTS {
            return Err(TrajectoryError { kind: TrajectoryErrorKind::TooManyPoints(doc.points.len()), line: None, column: None });
        }
        let mut t = Vec::with_capacity(doc.points.len());
        let mut angle = Vec::with_capacity(doc.points.len());
        let mut cursor = LineCursor::new(text);
        for raw in &doc.points {
            // a borrowed RawValue is a slice of `text`: its offset gives the position
            let offset = raw.get().as_ptr() as usize - text.as_ptr() as usize;
            let (line, column) = cursor.position(offset);
            let p: Point = serde_json::from_str(raw.get()).map_err(|e| {
                TrajectoryError::at(TrajectoryErrorKind::Syntax(strip_position(&e.to_string())), line, column)
            })?;
            check_point(p.t_s, p.angle_rad, t.last().copied(), limit_rad)
                .map_err(|kind| TrajectoryError::at(kind, line, column))?;
            t.push(p.t_s);
            angle.push(p.angle_rad);
        }
        Ok(Self { t, angle, interpolation: doc.interpolation })
    }

    /// The JSON form of this trajectory.
    pub fn to_json(&self) -> String {
        let points: Vec<serde_json::Value> =
            self.points().map(|(t, a)| serde_json::json!({"t_s": t, "angle_rad": a})).collect();
        serde_json::json!({"schema": 1, "interpolation": self.interpolation, "points": points}).to_string()
    }

    /// The CSV form (linear interpolation only: a step trajectory is written
    /// with each jump 1 ms before the next point).
    pub fn to_csv(&self) -> String {
        let mut out = String::from("t_s,angle_rad\n");
        let mut previous: Option<(f64, f64)> = None;
        for (t, a) in self.points() {
            if let (Interpolation::Step, Some((pt, pa))) = (self.interpolation, previous) {
                let hold = (t - 1e-3).max((pt + t) / 2.0);
                out.push_str(&format!("{hold},{pa}\n"));
            }
            out.push_str(&format!("{t},{a}\n"));
            previous = Some((t, a));
        }
        out
    }
}

fn leading_ws(s: &str) -> usize {
    s.len() - s.trim_start().len()
}

fn parse_number(field: &str) -> Result<f64, TrajectoryErrorKind> {
    let s = field.trim();
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(TrajectoryErrorKind::NotFinite(s.to_string())),
        Err(_) => Err(TrajectoryErrorKind::BadNumber(s.to_string())),
    }
}

/// serde_json appends " at line L column C"; we report the position ourselves.
fn strip_position(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(i) => message[..i].to_string(),
        None => message.to_string(),
    }
}

/// Turns increasing byte offsets into 1-based (line, column) in one pass.
struct LineCursor<'a> {
    text: &'a str,
    offset: usize,
    line: usize,
    line_start: usize,
}

impl<'a> LineCursor<'a> {
    fn new(text: &'a str) -> Self {
        Self { text, offset: 0, line: 1, line_start: 0 }
    }

    fn position(&mut self, offset: usize) -> (usize, usize) {
        let bytes = self.text.as_bytes();
        while self.offset < offset {
            if bytes[self.offset] == b'\n' {
                self.line += 1;
                self.line_start = self.offset + 1;
            }
            self.offset += 1;
        }
        (self.line, self.text[self.line_start..offset].chars().count() + 1)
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
        assert_eq!([at(0.0), at(9.9), at(10.0), at(25.0), at(35.0), at(45.0), at(55.0), at(70.0)], [
            0.5, 0.5, 1.0, 1.5, 1.0, 0.5, 0.0, 0.0
        ]);
    }

    #[test]
    fn linear_interpolation_and_holds() {
        let tr = Trajectory::parse("t_s,angle_rad\n1,0.2\n3,0.6\n", PI).unwrap();
        assert_eq!(tr.sample(0.0), 0.2);
        assert!((tr.sample(2.0) - 0.4).abs() < 1e-15);
        assert_eq!(tr.sample(5.0), 0.6);
    }

    #[test]
    fn json_and_csv_forms_round_trip() {
        for tr in [Trajectory::staircase(), Trajectory::sine(), Trajectory::ramp()] {
            let back = Trajectory::parse(&tr.to_json(), PI).unwrap();
            assert_eq!(back, tr);
            let csv = Trajectory::parse(&tr.to_csv(), PI).unwrap();
            for k in 0..600 {
                let t = k as f64 * 0.1;
                assert!((csv.sample(t) - tr.sample(t)).abs() < 1e-9, "t {t}");
            }
        }
    }

    fn err(text: &str) -> TrajectoryError {
        Trajectory::parse(text, 3.0).unwrap_err()
    }

    #[test]
    fn bad_csv_is_refused_with_line_and_column() {
        let e = err("t_s,angle_rad\n0,0.1\n1,nan\n");
        assert_eq!((e.code(), e.line, e.column), ("trajectory.not_finite", Some(3), Some(3)));
        let e = err("t_s,angle_rad\n0,0.1\n0,0.2\n");
        assert_eq!((e.code(), e.line, e.column), ("trajectory.time_not_increasing", Some(3), Some(1)));
        let e = err("t_s,angle_rad\n0, 3.5\n");
        assert_eq!((e.code(), e.line, e.column), ("trajectory.angle_out_of_range", Some(2), Some(4)));
        assert!(e.to_string().contains("outside [0, 3.0000] rad"), "{e}");
        assert_eq!(err("").code(), "trajectory.empty");
        assert_eq!(err("t_s,angle_rad\n").code(), "trajectory.empty");
        assert_eq!(err("time,angle\n0,1\n").code(), "trajectory.bad_header");
        assert_eq!(err("t_s,angle_rad\n0,1,2\n").code(), "trajectory.field_count");
        assert_eq!(err("t_s,angle_rad\n0\n").code(), "trajectory.field_count");
        assert_eq!(err("t_s,angle_rad\nzero,1\n").code(), "trajectory.bad_number");
        assert_eq!(err("t_s,angle_rad\ninf,1\n").code(), "trajectory.not_finite");
        assert_eq!(err("t_s,angle_rad\n-1,1\n").code(), "trajectory.time_negative");
        assert_eq!(err("t_s,angle_rad\n0,-0.1\n").code(), "trajectory.angle_out_of_range");
    }

    #[test]
    fn bad_json_is_refused_with_line_and_column() {
        let text = "{\"schema\": 1, \"points\": [\n  {\"t_s\": 0, \"angle_rad\": 0.1},\n  {\"t_s\": 0, \"angle_rad\": 0.2}\n]}";
        let e = err(text);
        assert_eq!((e.code(), e.line, e.column), ("trajectory.time_not_increasing", Some(3), Some(3)));
        assert_eq!(err("{\"schema\": 2, \"points\": [{\"t_s\": 0, \"angle_rad\": 0.1}]}").code(), "trajectory.wrong_schema");
        assert_eq!(err("{\"schema\": 1, \"points\": []}").code(), "trajectory.empty");
        assert_eq!(err("{\"schema\": 1, \"points\": [{\"t_s\": NaN, \"angle_rad\": 0.1}]}").code(), "trajectory.syntax");
        assert_eq!(err("{\"schema\": 1, \"points\": [{\"t_s\": \"0\", \"angle_rad\": 0.1}]}").code(), "trajectory.syntax");
        assert_eq!(err("{\"schema\": 1, \"points\": [{\"t_s\": 1e999, \"angle_rad\": 0.1}]}").code(), "trajectory.syntax");
        assert_eq!(err("{\"schema\": 1, \"points\": [{\"t_s\": 0, \"angle_rad\": 9}]}").code(), "trajectory.angle_out_of_range");
        let e = err("{\"schema\": 1,\n \"points\": [");
        assert_eq!((e.code(), e.line), ("trajectory.syntax", Some(2)));
    }
}
