//! Reading run CSVs (the format is `fingerlab_proto::run_csv`, shared with
//! the server's recorder).

use std::path::Path;

pub use fingerlab_proto::run_csv::{COLUMNS, to_csv};

use crate::failure::Failure;

/// Named numeric columns read from a run CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column names.
    pub header: Vec<String>,
    /// Rows of numbers.
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// The values of column `name`, or a bad-file failure naming what is there.
    pub fn column(&self, path: &Path, name: &str) -> Result<Vec<f64>, Failure> {
        let i = self.header.iter().position(|h| h == name).ok_or_else(|| {
            Failure::bad_file(path, "run.missing_column", format!("line 1: no column '{name}' (found: {})", self.header.join(", ")))
        })?;
        Ok(self.rows.iter().map(|r| r[i]).collect())
    }
}

/// Parses a run CSV: a header, then rows of finite numbers of the same width.
pub fn parse(path: &Path, text: &str) -> Result<Table, Failure> {
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(Failure::bad_file(path, "run.empty", "the file is empty; a run CSV has a header and one row per sample"));
    };
    let header: Vec<String> = header.split(',').map(|h| h.trim().to_string()).collect();
    let mut rows = Vec::new();
    for (index, line) in lines {
        let mut row = Vec::with_capacity(header.len());
        let mut column = 1;
        for field in line.split(',') {
            let value: f64 = field.trim().parse().map_err(|_| {
                Failure::bad_file(path, "run.bad_number", format!("line {}, column {column}: '{}' is not a number", index + 1, field.trim()))
            })?;
            if !value.is_finite() {
                return Err(Failure::bad_file(path, "run.not_finite", format!("line {}, column {column}: '{}' is not finite", index + 1, field.trim())));
            }
            row.push(value);
            column += field.len() + 1;
        }
        if row.len() != header.len() {
            return Err(Failure::bad_file(
                path,
                "run.field_count",
                format!("line {}: {} fields, the header has {}", index + 1, row.len(), header.len()),
            ));
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(Failure::bad_file(path, "run.empty", "the file has a header but no samples"));
    }
    Ok(Table { header, rows })
}

#[cfg(test)]
mod tests {
    use super::*;
    use fingerlab_control::sim::Sample;

    #[test]
    fn round_trip_and_errors() {
        let s = Sample { t_s: 0.1, command_pa: 12_345.0, angle_rad: 0.5, seq: 1, ..Sample::default() };
        let text = to_csv(&[s]);
        assert!(text.starts_with("t_s,reference_rad,angle_rad,nominal_rad,error_rad,f_rad,command_kpa,pressure_kpa,true_angle_rad,disturbance_rad,"));
        let p = Path::new("x.csv");
        let t = parse(p, &text).unwrap();
        assert_eq!(t.column(p, "command_kpa").unwrap(), vec![12.345]);
        assert_eq!(t.column(p, "nope").unwrap_err().code, "run.missing_column");
        let e = parse(p, "a,b\n1,x\n").unwrap_err();
        assert_eq!((e.code.as_str(), e.message.as_str()), ("run.bad_number", "x.csv: line 2, column 3: 'x' is not a number"));
        assert_eq!(parse(p, "a,b\n1\n").unwrap_err().code, "run.field_count");
        assert_eq!(parse(p, "a,b\n1,NaN\n").unwrap_err().code, "run.not_finite");
        assert_eq!(parse(p, "").unwrap_err().code, "run.empty");
    }
}
