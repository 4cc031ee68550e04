//! The two file forms of a reference trajectory (docs/ARCHITECTURE.md: proto parses
//! trajectory files), read from text with the line and column of what is
//! wrong; reading files is the caller's job. The points themselves are
//! checked by [`fingerlab_control::TrajectoryBuilder`], so a parsed
//! trajectory holds the same invariants as one built in code.
//!
//! - CSV: header `t_s,angle_rad`, one point a line, linear interpolation;
//!   blank lines and lines starting with `#` are skipped.
//! - JSON: `{"schema": 1, "interpolation": "linear" | "step",
//!   "points": [{"t_s": 0, "angle_rad": 0.5}, ...]}`; an object that names a
//!   field twice is refused (`trajectory.duplicate_field`).

use fingerlab_control::{Interpolation, TrajectoryBuilder};
pub use fingerlab_control::{Trajectory, TrajectoryError, trajectory::MAX_POINTS, trajectory::MAX_T_S};
use serde::Deserialize;
use serde_json::value::RawValue;

use crate::json::strip_position;

/// What is wrong with a trajectory file.
#[derive(Debug, Clone, PartialEq)]
pub enum FileErrorKind {
    /// A point (or the set of points) is refused by the trajectory's rules.
    Point(TrajectoryError),
    /// The CSV header is not `t_s,angle_rad`.
    BadHeader(String),
    /// A CSV line does not have exactly two fields.
    FieldCount(usize),
    /// A field is not a number.
    BadNumber(String),
    /// JSON that does not parse or has the wrong shape.
    Syntax(String),
    /// A JSON object names a field twice.
    DuplicateField(String),
    /// A `schema` other than 1.
    WrongSchema(String),
}

/// A refused trajectory file, with where (1-based line and column) when known.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}{}", location(*line, *column), message(kind))]
pub struct TrajectoryFileError {
    /// What is wrong.
    pub kind: FileErrorKind,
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

fn message(kind: &FileErrorKind) -> String {
    match kind {
        FileErrorKind::Point(e) => e.to_string(),
        FileErrorKind::BadHeader(h) => format!("the header is '{h}'; it must be 't_s,angle_rad'"),
        FileErrorKind::FieldCount(n) => format!("{n} fields; each line must be 't_s,angle_rad' (two numbers)"),
        FileErrorKind::BadNumber(s) => format!("'{s}' is not a number"),
        FileErrorKind::Syntax(s) => format!("not a valid trajectory JSON document: {s}"),
        FileErrorKind::DuplicateField(f) => format!("the field '{f}' appears twice in one object; give each field once"),
        FileErrorKind::WrongSchema(s) => format!("schema {s} is not supported; this version reads schema 1"),
    }
}

impl TrajectoryFileError {
    fn at(kind: FileErrorKind, line: usize, column: usize) -> Self {
        Self { kind, line: Some(line), column: Some(column) }
    }

    fn whole(kind: FileErrorKind) -> Self {
        Self { kind, line: None, column: None }
    }

    /// Stable machine-readable code (`trajectory.*`).
    pub fn code(&self) -> &'static str {
        match &self.kind {
            FileErrorKind::Point(e) => e.code(),
            FileErrorKind::BadHeader(_) => "trajectory.bad_header",
            FileErrorKind::FieldCount(_) => "trajectory.field_count",
            FileErrorKind::BadNumber(_) => "trajectory.bad_number",
            FileErrorKind::Syntax(_) => "trajectory.syntax",
            FileErrorKind::DuplicateField(_) => "trajectory.duplicate_field",
            FileErrorKind::WrongSchema(_) => "trajectory.wrong_schema",
        }
    }
}

/// Parses the CSV or the JSON form, told apart by the first character that
/// is not white space (`{` for JSON); angles within `[0, limit_rad]`.
pub fn parse(text: &str, limit_rad: f64) -> Result<Trajectory, TrajectoryFileError> {
    if text.trim_start().starts_with('{') { parse_json(text, limit_rad) } else { parse_csv(text, limit_rad) }
}

/// Parses the CSV form.
pub fn parse_csv(text: &str, limit_rad: f64) -> Result<Trajectory, TrajectoryFileError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text.lines().enumerate().filter(|(_, l)| {
        let l = l.trim();
        !l.is_empty() && !l.starts_with('#')
    });
    let Some((header_index, header)) = lines.next() else {
        return Err(TrajectoryFileError::whole(FileErrorKind::Point(TrajectoryError::Empty)));
    };
    let fields: Vec<&str> = header.split(',').map(str::trim).collect();
    if fields != ["t_s", "angle_rad"] {
        return Err(TrajectoryFileError::at(FileErrorKind::BadHeader(header.trim().to_string()), header_index + 1, 1));
    }
    // a line is at least 4 bytes ("0,0\n"): a capacity that never over-reserves much
    let mut points = TrajectoryBuilder::new(limit_rad, text.len() / 8);
    for (index, line) in lines {
        let line_no = index + 1;
        let line = line.strip_suffix('\r').unwrap_or(line);
        let Some((a, b)) = line.split_once(',') else {
            return Err(TrajectoryFileError::at(FileErrorKind::FieldCount(1), line_no, 1));
        };
        if b.contains(',') {
            return Err(TrajectoryFileError::at(FileErrorKind::FieldCount(line.split(',').count()), line_no, 1));
        }
        let col_a = 1 + leading_ws(a);
        let col_b = a.len() + 2 + leading_ws(b);
        let t = number(a).map_err(|k| TrajectoryFileError::at(k, line_no, col_a))?;
        let angle = number(b).map_err(|k| TrajectoryFileError::at(k, line_no, col_b))?;
        points.push(t, angle).map_err(|e| {
            let column = if e.is_about_angle() { col_b } else { col_a };
            TrajectoryFileError::at(FileErrorKind::Point(e), line_no, column)
        })?;
    }
    points.finish(Interpolation::Linear).map_err(|e| TrajectoryFileError::whole(FileErrorKind::Point(e)))
}

/// serde's message for a repeated field of a struct (`duplicate field `x``);
/// a test below keeps this reading true for the serde in the lockfile.
fn duplicate_field(e: &serde_json::Error) -> Option<String> {
    let m = e.to_string();
    let rest = m.strip_prefix("duplicate field `")?;
    Some(rest[..rest.find('`')?].to_string())
}

fn json_error(e: &serde_json::Error, line: usize, column: usize) -> TrajectoryFileError {
    match duplicate_field(e) {
        Some(f) => TrajectoryFileError::at(FileErrorKind::DuplicateField(f), line, column),
        None => TrajectoryFileError::at(FileErrorKind::Syntax(strip_position(&e.to_string())), line, column),
    }
}

/// Parses the JSON form; errors carry the line and column of the point.
pub fn parse_json(text: &str, limit_rad: f64) -> Result<Trajectory, TrajectoryFileError> {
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
    let doc: Doc = serde_json::from_str(text).map_err(|e| json_error(&e, e.line(), e.column()))?;
    if doc.schema != serde_json::json!(1) {
        return Err(TrajectoryFileError::whole(FileErrorKind::WrongSchema(doc.schema.to_string())));
    }
    if doc.points.len() > MAX_POINTS {
        return Err(TrajectoryFileError::whole(FileErrorKind::Point(TrajectoryError::TooManyPoints(doc.points.len()))));
    }
    let mut points = TrajectoryBuilder::new(limit_rad, doc.points.len());
    let mut cursor = LineCursor::new(text);
    for raw in &doc.points {
        // a borrowed RawValue is a slice of `text`: its offset gives the position
        let offset = raw.get().as_ptr() as usize - text.as_ptr() as usize;
        let (line, column) = cursor.position(offset);
        let p: Point = serde_json::from_str(raw.get()).map_err(|e| json_error(&e, line, column))?;
        points.push(p.t_s, p.angle_rad).map_err(|e| TrajectoryFileError::at(FileErrorKind::Point(e), line, column))?;
    }
    points.finish(doc.interpolation).map_err(|e| TrajectoryFileError::whole(FileErrorKind::Point(e)))
}

/// The JSON form of a trajectory.
pub fn to_json(t: &Trajectory) -> String {
    let points: Vec<serde_json::Value> = t.points().map(|(t, a)| serde_json::json!({"t_s": t, "angle_rad": a})).collect();
    serde_json::json!({"schema": 1, "interpolation": t.interpolation(), "points": points}).to_string()
}

/// The CSV form (linear interpolation only: a step trajectory is written
/// with each jump 1 ms before the next point).
pub fn to_csv(t: &Trajectory) -> String {
    let mut out = String::from("t_s,angle_rad\n");
    let mut previous: Option<(f64, f64)> = None;
    for (time, a) in t.points() {
        if let (Interpolation::Step, Some((pt, pa))) = (t.interpolation(), previous) {
            let hold = (time - 1e-3).max((pt + time) / 2.0);
            out.push_str(&format!("{hold},{pa}\n"));
        }
        out.push_str(&format!("{time},{a}\n"));
        previous = Some((time, a));
    }
    out
}

fn leading_ws(s: &str) -> usize {
    s.len() - s.trim_start().len()
}

fn number(field: &str) -> Result<f64, FileErrorKind> {
    let s = field.trim();
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(v) => Err(FileErrorKind::Point(TrajectoryError::NotFinite(v))),
        Err(_) => Err(FileErrorKind::BadNumber(s.to_string())),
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
    fn json_and_csv_forms_round_trip() {
        for tr in [Trajectory::staircase(), Trajectory::sine(), Trajectory::ramp()] {
            let back = parse(&to_json(&tr), PI).unwrap();
            assert_eq!(back, tr);
            let csv = parse(&to_csv(&tr), PI).unwrap();
            for k in 0..600 {
                let t = k as f64 * 0.1;
                assert!((csv.sample(t) - tr.sample(t)).abs() < 1e-9, "t {t}");
            }
        }
    }

    fn err(text: &str) -> TrajectoryFileError {
        parse(text, 3.0).unwrap_err()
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
        let e = err("t_s,angle_rad\n0,0\n1e300,0.5\n");
        assert_eq!((e.code(), e.line, e.column), ("trajectory.time_out_of_range", Some(3), Some(1)));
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
        assert_eq!(
            err("{\"schema\": 1, \"points\": [{\"t_s\": 0, \"angle_rad\": 0}, {\"t_s\": 1e300, \"angle_rad\": 0.5}]}").code(),
            "trajectory.time_out_of_range"
        );
        let e = err("{\"schema\": 1,\n \"points\": [");
        assert_eq!((e.code(), e.line), ("trajectory.syntax", Some(2)));
    }

    #[test]
    fn repeated_fields_are_refused_not_read_as_the_last() {
        let e = err("{\"schema\": 1, \"points\": [\n  {\"t_s\": 0, \"t_s\": 5, \"angle_rad\": 0.1}]}");
        assert_eq!((e.code(), e.line), ("trajectory.duplicate_field", Some(2)), "{e}");
        assert!(e.to_string().contains("'t_s' appears twice"), "{e}");
        let e = err("{\"schema\": 1, \"points\": [{\"t_s\": 0, \"angle_rad\": 0.1}], \"points\": []}");
        assert_eq!(e.code(), "trajectory.duplicate_field", "{e}");
        let e = err("{\"schema\": 1, \"schema\": 1, \"points\": [{\"t_s\": 0, \"angle_rad\": 0.1}]}");
        assert_eq!(e.code(), "trajectory.duplicate_field", "{e}");
    }
}
