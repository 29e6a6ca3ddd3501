//! CSV tables of the cycle: angle-averaged profiles and fitted curves.
//!
//! Both are comma-separated with a header line; floats are written in Rust's shortest
//! round-trip form (write → read is bitwise), NaN as `NaN`. Readers find columns by name
//! (any column order, extra columns ignored), so a profile made by hand or by another tool
//! reads as long as it has the named columns.

use std::path::Path;

use amorph_continuum::Profile;

use crate::atomic::{read_bytes, write_output};
use crate::error::IoError;

/// The columns of a profile CSV, in the order [`format_profile_csv`] writes them.
pub const PROFILE_COLUMNS: [&str; 6] = ["r", "d_r", "d_theta", "err_r", "err_theta", "count"];

/// The columns of a fit-curve CSV, in the order [`format_fit_curves_csv`] writes them.
pub const FIT_CURVE_COLUMNS: [&str; 6] = [
    "r",
    "d1_r_fit",
    "d1_theta_fit",
    "d2_r_fit",
    "d2_theta_fit",
    "d_r_elastic",
];

/// Fitted and elastic curves on a radial grid (the `…-fit.csv` of a run directory):
/// the screened fit of the inflation leg (d1) and of the deflation leg (d2), NaN where a
/// leg has no fit, and the elastic solution Eq. 2.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FitCurves {
    /// Radii.
    pub r: Vec<f64>,
    /// d_r of the inflation-leg fit.
    pub d1_r: Vec<f64>,
    /// d_θ of the inflation-leg fit.
    pub d1_theta: Vec<f64>,
    /// d_r of the deflation-leg fit.
    pub d2_r: Vec<f64>,
    /// d_θ of the deflation-leg fit.
    pub d2_theta: Vec<f64>,
    /// d_r of the elastic solution.
    pub d_r_elastic: Vec<f64>,
}

fn csv_err(path: &Path, line: usize, msg: String) -> IoError {
    IoError::Csv {
        path: path.to_path_buf(),
        line,
        msg,
    }
}

/// Format a profile as CSV (header [`PROFILE_COLUMNS`]).
pub fn format_profile_csv(p: &Profile) -> String {
    use std::fmt::Write as _;
    let mut s = PROFILE_COLUMNS.join(",");
    s.push('\n');
    for k in 0..p.r.len() {
        let _ = writeln!(
            s,
            "{:?},{:?},{:?},{:?},{:?},{}",
            p.r[k], p.d_r[k], p.d_theta[k], p.err_r[k], p.err_theta[k], p.count[k]
        );
    }
    s
}

/// Write a profile CSV (atomically; `-` is standard output).
pub fn write_profile_csv(path: &Path, p: &Profile) -> Result<(), IoError> {
    let n = p.r.len();
    let lens = [
        p.d_r.len(),
        p.d_theta.len(),
        p.err_r.len(),
        p.err_theta.len(),
        p.count.len(),
    ];
    if lens.iter().any(|&l| l != n) {
        return Err(IoError::Encode(format!(
            "profile columns of unequal lengths ({n} radii, {lens:?} values) for {}",
            path.display()
        )));
    }
    write_output(path, format_profile_csv(p).as_bytes(), false)
}

/// Format fitted curves as CSV (header [`FIT_CURVE_COLUMNS`]).
pub fn format_fit_curves_csv(c: &FitCurves) -> String {
    use std::fmt::Write as _;
    let mut s = FIT_CURVE_COLUMNS.join(",");
    s.push('\n');
    for k in 0..c.r.len() {
        let _ = writeln!(
            s,
            "{:?},{:?},{:?},{:?},{:?},{:?}",
            c.r[k], c.d1_r[k], c.d1_theta[k], c.d2_r[k], c.d2_theta[k], c.d_r_elastic[k]
        );
    }
    s
}

/// Write fitted curves as CSV (atomically; `-` is standard output).
pub fn write_fit_curves_csv(path: &Path, c: &FitCurves) -> Result<(), IoError> {
    let n = c.r.len();
    let lens = [
        c.d1_r.len(),
        c.d1_theta.len(),
        c.d2_r.len(),
        c.d2_theta.len(),
        c.d_r_elastic.len(),
    ];
    if lens.iter().any(|&l| l != n) {
        return Err(IoError::Encode(format!(
            "fit-curve columns of unequal lengths ({n} radii, {lens:?} values) for {}",
            path.display()
        )));
    }
    write_output(path, format_fit_curves_csv(c).as_bytes(), false)
}

/// The fields of the named columns of a CSV text, row by row (memory bounded by the
/// text's length).
fn read_columns<const N: usize>(
    text: &[u8],
    path: &Path,
    names: [&str; N],
    what: &str,
) -> Result<Vec<[String; N]>, IoError> {
    // a binary file (a CBOR configuration given where a profile belongs, say) is named
    // as such, not as a CSV parse error about UTF-8
    if std::str::from_utf8(text).is_err() {
        return Err(csv_err(
            path,
            1,
            format!(
                "not a {what} CSV: the file is binary (a configuration? {what} CSVs are text, with the header {})",
                names.join(",")
            ),
        ));
    }
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text);
    let headers = rdr
        .headers()
        .map_err(|e| csv_err(path, 1, format!("no CSV header: {e}")))?
        .clone();
    let mut at = [0usize; N];
    for (k, need) in names.iter().enumerate() {
        at[k] = headers.iter().position(|h| h == *need).ok_or_else(|| {
            csv_err(
                path,
                1,
                format!(
                    "column {need:?} missing; a {what} CSV has the header {}",
                    names.join(",")
                ),
            )
        })?;
    }
    let mut rows = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line() as usize);
            csv_err(path, line, format!("malformed data row: {e}"))
        })?;
        let line = rec.position().map_or(0, |p| p.line() as usize);
        let mut row: [String; N] = std::array::from_fn(|_| String::new());
        for k in 0..N {
            row[k] = rec
                .get(at[k])
                .ok_or_else(|| {
                    csv_err(
                        path,
                        line,
                        format!("row has no {:?} field (too few fields)", names[k]),
                    )
                })?
                .to_string();
        }
        rows.push(row);
    }
    Ok(rows)
}

fn num(path: &Path, row: usize, col: &str, s: &str) -> Result<f64, IoError> {
    s.parse::<f64>().map_err(|_| {
        csv_err(
            path,
            row + 2,
            format!(
                "malformed data row {}: {col} = {s:?} is not a number",
                row + 1
            ),
        )
    })
}

/// Parse a profile CSV (columns [`PROFILE_COLUMNS`] by name, any order). `path` names the
/// source in errors.
pub fn parse_profile_csv(text: &[u8], path: &Path) -> Result<Profile, IoError> {
    let rows = read_columns(text, path, PROFILE_COLUMNS, "profile")?;
    let mut p = Profile::default();
    for (i, row) in rows.iter().enumerate() {
        p.r.push(num(path, i, "r", &row[0])?);
        p.d_r.push(num(path, i, "d_r", &row[1])?);
        p.d_theta.push(num(path, i, "d_theta", &row[2])?);
        p.err_r.push(num(path, i, "err_r", &row[3])?);
        p.err_theta.push(num(path, i, "err_theta", &row[4])?);
        p.count.push(row[5].parse::<u64>().map_err(|_| {
            csv_err(
                path,
                i + 2,
                format!(
                    "malformed data row {}: count = {:?} is not a non-negative integer",
                    i + 1,
                    row[5]
                ),
            )
        })?);
    }
    Ok(p)
}

/// Read a profile CSV (see [`parse_profile_csv`]).
pub fn read_profile_csv(path: &Path) -> Result<Profile, IoError> {
    parse_profile_csv(&read_bytes(path)?, path)
}

/// Parse a fit-curve CSV (columns [`FIT_CURVE_COLUMNS`] by name, any order).
pub fn parse_fit_curves_csv(text: &[u8], path: &Path) -> Result<FitCurves, IoError> {
    let rows = read_columns(text, path, FIT_CURVE_COLUMNS, "fit-curve")?;
    let mut c = FitCurves::default();
    for (i, row) in rows.iter().enumerate() {
        let cols = [
            &mut c.r,
            &mut c.d1_r,
            &mut c.d1_theta,
            &mut c.d2_r,
            &mut c.d2_theta,
            &mut c.d_r_elastic,
        ];
        for (k, col) in cols.into_iter().enumerate() {
            col.push(num(path, i, FIT_CURVE_COLUMNS[k], &row[k])?);
        }
    }
    Ok(c)
}

/// Read a fit-curve CSV (see [`parse_fit_curves_csv`]).
pub fn read_fit_curves_csv(path: &Path) -> Result<FitCurves, IoError> {
    parse_fit_curves_csv(&read_bytes(path)?, path)
}
