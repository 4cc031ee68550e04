//! The run CSV: the format of every recorded or simulated run, one row per
//! sample, units in the column names. The CLI writes it for `sim`, the
//! server's recorder for every run, so both are scored and plotted alike.
//!
//! The first ten columns are fixed and in this order; more may follow.
//! Numbers are written in Rust's shortest round-trip form, so the same run
//! gives the same bytes.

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
