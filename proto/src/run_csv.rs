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

/// Appends one row (with its newline).
pub fn push_row(out: &mut String, s: &Sample) {
    let _ = writeln!(
        out,
        "{},{},{},{},{},{},{},{},{},{},{},{}",
        s.t_s,
        s.reference_rad,
        s.angle_rad,
        s.nominal_rad,
        s.error_rad,
        s.f_rad,
        s.command_pa / 1e3,
        s.pressure_pa / 1e3,
        s.true_angle_rad,
        s.disturbance_rad,
        s.r_a_rad,
        s.seq
    );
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
