//! The run CSV: the format of every recorded or simulated run, one row per
//! sample, units in the column names. The CLI writes it for `sim`, the
//! server's recorder for every run, so both are scored and plotted alike.
//!
//! The first ten columns are fixed and in this order; more may follow.
//! Numbers are written in Rust's shortest round-trip form, so the same run
//! gives the same bytes. [`Table::parse`] reads any run CSV back — the CLI's
//! `compare --runs`, the server's scores, anyone's — with the line and column
//! of what is wrong.

use std::fmt::Write as _;

use fingerlab_control::sim::Sample;

/// The header, in order.
pub const COLUMNS: [&str; 12] = [
    "t_s",
    "reference_rad",
    "angle_rad",
    "nominal_rad",
    "error_rad",
    "f_rad",
    "command_kpa",
    "pressure_kpa",
    "true_angle_rad",
    "disturbance_rad",
    "r_a_rad",
    "seq",
];

/// The header line, with its newline.
pub fn header() -> String {
    let mut h = COLUMNS.join(",");
    h.push('\n');
    h
}

/// One sample as the run CSV's columns hold it: the values the file has, in
/// its units (kPa, not Pa), so that CSV and MCAP carry the same numbers and
/// either converts to the other without a rounding (`fingerlab export`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Row {
    /// Time since the run started (s).
    pub t_s: f64,
    /// Reference r (rad).
    pub reference_rad: f64,
    /// Measured angle y (rad).
    pub angle_rad: f64,
    /// Nominal output y_a (rad).
    pub nominal_rad: f64,
    /// r - y (rad).
    pub error_rad: f64,
    /// f (rad).
    pub f_rad: f64,
    /// Applied command (kPa).
    pub command_kpa: f64,
    /// Measured pressure (kPa).
    pub pressure_kpa: f64,
    /// The twin's true angle (rad).
    pub true_angle_rad: f64,
    /// Output disturbance (rad).
    pub disturbance_rad: f64,
    /// r_a (rad).
    pub r_a_rad: f64,
    /// Step of the run.
    pub seq: u64,
}

impl Row {
    /// The row of `s`.
    pub fn of(s: &Sample) -> Self {
        Self {
            t_s: s.t_s,
            reference_rad: s.reference_rad,
            angle_rad: s.angle_rad,
            nominal_rad: s.nominal_rad,
            error_rad: s.error_rad,
            f_rad: s.f_rad,
            command_kpa: s.command_pa / 1e3,
            pressure_kpa: s.pressure_pa / 1e3,
            true_angle_rad: s.true_angle_rad,
            disturbance_rad: s.disturbance_rad,
            r_a_rad: s.r_a_rad,
            seq: s.seq,
        }
    }

    /// The row of a parsed table's line `values` (the table must have the [`COLUMNS`]).
    pub fn from_table(table: &Table, values: &[f64]) -> Result<Self, RunCsvError> {
        let mut at = [0usize; 12];
        for (k, name) in COLUMNS.iter().enumerate() {
            at[k] = table
                .header
                .iter()
                .position(|h| h == name)
                .ok_or_else(|| csv_error("run.missing_column", format!("line 1: no column '{name}' (found: {})", table.header.join(", "))))?;
        }
        let v = |k: usize| values[at[k]];
        let seq = v(11);
        if seq < 0.0 || seq.fract() != 0.0 {
            return Err(csv_error("run.bad_number", format!("seq {seq} is not a step number")));
        }
        Ok(Self {
            t_s: v(0),
            reference_rad: v(1),
            angle_rad: v(2),
            nominal_rad: v(3),
            error_rad: v(4),
            f_rad: v(5),
            command_kpa: v(6),
            pressure_kpa: v(7),
            true_angle_rad: v(8),
            disturbance_rad: v(9),
            r_a_rad: v(10),
            seq: seq as u64,
        })
    }

    /// Every row of a parsed table.
    pub fn all(table: &Table) -> Result<Vec<Self>, RunCsvError> {
        table.rows.iter().map(|r| Self::from_table(table, r)).collect()
    }

    /// Back to a sample (Pa from kPa: exact only up to that rounding; the
    /// formats themselves carry the kPa).
    pub fn sample(&self) -> Sample {
        Sample {
            t_s: self.t_s,
            reference_rad: self.reference_rad,
            angle_rad: self.angle_rad,
            nominal_rad: self.nominal_rad,
            error_rad: self.error_rad,
            f_rad: self.f_rad,
            command_pa: self.command_kpa * 1e3,
            pressure_pa: self.pressure_kpa * 1e3,
            true_angle_rad: self.true_angle_rad,
            disturbance_rad: self.disturbance_rad,
            r_a_rad: self.r_a_rad,
            seq: self.seq,
        }
    }
}

/// Appends one row (with its newline).
pub fn push_row(out: &mut String, s: &Sample) {
    push(out, &Row::of(s));
}

/// Appends one [`Row`] (with its newline).
pub fn push(out: &mut String, r: &Row) {
    let _ = writeln!(
        out,
        "{},{},{},{},{},{},{},{},{},{},{},{}",
        r.t_s,
        r.reference_rad,
        r.angle_rad,
        r.nominal_rad,
        r.error_rad,
        r.f_rad,
        r.command_kpa,
        r.pressure_kpa,
        r.true_angle_rad,
        r.disturbance_rad,
        r.r_a_rad,
        r.seq
    );
}

/// The CSV text of `rows`.
pub fn rows_to_csv(rows: &[Row]) -> String {
    let mut out = String::with_capacity(rows.len() * 160 + 200);
    out.push_str(&header());
    for r in rows {
        push(&mut out, r);
    }
    out
}

/// The CSV text of `samples`.
pub fn to_csv(samples: &[Sample]) -> String {
    let mut out = String::with_capacity(samples.len() * 160 + 200);
    out.push_str(&header());
    for s in samples {
        push_row(&mut out, s);
    }
    out
}

/// A run CSV that cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct RunCsvError {
    /// Stable code: `run.empty`, `run.bad_number`, `run.not_finite`, `run.field_count`, `run.missing_column`.
    pub code: &'static str,
    /// What is wrong and where (`line L, column C: ...`).
    pub message: String,
}

fn csv_error(code: &'static str, message: String) -> RunCsvError {
    RunCsvError { code, message }
}

/// Named numeric columns read from a run CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column names.
    pub header: Vec<String>,
    /// Rows of numbers, each as wide as the header.
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// Parses a run CSV: a header, then rows of finite numbers of the same width.
    pub fn parse(text: &str) -> Result<Self, RunCsvError> {
        let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
        let Some((_, header)) = lines.next() else {
            return Err(csv_error("run.empty", "the file is empty; a run CSV has a header and one row per sample".into()));
        };
        let header: Vec<String> = header.split(',').map(|h| h.trim().to_string()).collect();
        let mut rows = Vec::new();
        for (index, line) in lines {
            let mut row = Vec::with_capacity(header.len());
            let mut column = 1;
            for field in line.split(',') {
                let value: f64 = field
                    .trim()
                    .parse()
                    .map_err(|_| csv_error("run.bad_number", format!("line {}, column {column}: '{}' is not a number", index + 1, field.trim())))?;
                if !value.is_finite() {
                    return Err(csv_error("run.not_finite", format!("line {}, column {column}: '{}' is not finite", index + 1, field.trim())));
                }
                row.push(value);
                column += field.len() + 1;
            }
            if row.len() != header.len() {
                return Err(csv_error("run.field_count", format!("line {}: {} fields, the header has {}", index + 1, row.len(), header.len())));
            }
            rows.push(row);
        }
        if rows.is_empty() {
            return Err(csv_error("run.empty", "the file has a header but no samples".into()));
        }
        Ok(Self { header, rows })
    }

    /// The values of column `name`, or an error naming the columns there are.
    pub fn column(&self, name: &str) -> Result<Vec<f64>, RunCsvError> {
        let i = self
            .header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| csv_error("run.missing_column", format!("line 1: no column '{name}' (found: {})", self.header.join(", "))))?;
        Ok(self.rows.iter().map(|r| r[i]).collect())
    }

    /// Whether the table has column `name`.
    pub fn has(&self, name: &str) -> bool {
        self.header.iter().any(|h| h == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() {
        let s = Sample { t_s: 0.1, command_pa: 12_345.0, angle_rad: 0.5, seq: 1, ..Sample::default() };
        let text = to_csv(&[s]);
        assert!(text.starts_with("t_s,reference_rad,angle_rad,nominal_rad,error_rad,f_rad,command_kpa,pressure_kpa,true_angle_rad,disturbance_rad,"));
        let t = Table::parse(&text).unwrap();
        assert_eq!(t.column("command_kpa").unwrap(), vec![12.345]);
        assert_eq!(t.column("nope").unwrap_err().code, "run.missing_column");
        let e = Table::parse("a,b\n1,x\n").unwrap_err();
        assert_eq!((e.code, e.message.as_str()), ("run.bad_number", "line 2, column 3: 'x' is not a number"));
        assert_eq!(Table::parse("a,b\n1\n").unwrap_err().code, "run.field_count");
        assert_eq!(Table::parse("a,b\n1,NaN\n").unwrap_err().code, "run.not_finite");
        assert_eq!(Table::parse("").unwrap_err().code, "run.empty");
    }
}
