//! Run CSVs in the CLI: the format and its reader are
//! `fingerlab_proto::run_csv` (shared with the server's recorder and its
//! scores); this module only names the file in what goes wrong.

use std::path::Path;

pub use fingerlab_proto::run_csv::{COLUMNS, to_csv};

use crate::failure::Failure;

/// Named numeric columns read from a run CSV file.
#[derive(Debug, Clone, PartialEq)]
pub struct Table(pub fingerlab_proto::run_csv::Table);

impl Table {
    /// The values of column `name`, or a bad-file failure naming what is there.
    pub fn column(&self, path: &Path, name: &str) -> Result<Vec<f64>, Failure> {
        self.0.column(name).map_err(|e| Failure::bad_file(path, e.code, e.message))
    }
}

/// Parses a run CSV read from `path`.
pub fn parse(path: &Path, text: &str) -> Result<Table, Failure> {
    fingerlab_proto::run_csv::Table::parse(text).map(Table).map_err(|e| Failure::bad_file(path, e.code, e.message))
}

#[cfg(test)]
mod tests {
    use super::*;
    use fingerlab_control::sim::Sample;

    #[test]
    fn failures_name_the_file() {
        let p = Path::new("x.csv");
        let t = parse(p, &to_csv(&[Sample { command_pa: 12_345.0, ..Sample::default() }])).unwrap();
        assert_eq!(t.column(p, "command_kpa").unwrap(), vec![12.345]);
        let e = parse(p, "a,b\n1,x\n").unwrap_err();
        assert_eq!((e.code.as_str(), e.message.as_str()), ("run.bad_number", "x.csv: line 2, column 3: 'x' is not a number"));
        assert_eq!(t.column(p, "nope").unwrap_err().code, "run.missing_column");
    }
}
