//! Extended XYZ output (OVITO, ASE and most visualisers read it).
//!
//! One frame: the number of particles (N mobile disks + the central disk), a comment line
//! of `key=value` pairs, one line per particle. The comment line carries
//! - `Lattice="2R 0 0 0 2R 0 0 0 1"` and `Origin="-R -R -0.5"` (R = r_out): the wall's
//!   bounding box, like the LAMMPS box; `pbc="F F F"`: nothing is periodic;
//! - `Properties=species:S:1:pos:R:3:radius:R:1[:NAME:R:1|NAME:R:3|NAME:I:1 ...]`, the
//!   columns per the extended-XYZ convention (name:type:count; S string, R real, I
//!   integer);
//! - `r_in=…`, `r_out=…` and a `source="…"` note.
//!
//! Rows: species `1` for a mobile disk, `2` for the central disk (the LAMMPS atom types),
//! position with z = 0, radius, then the extra columns: each is given per mobile disk; the
//! central disk's row has zeros there. Vectors are written with three components (z = 0),
//! the form OVITO maps to vector properties (`velo` becomes OVITO's Velocity).
//! Floats are in Rust's shortest round-trip form.

use std::path::Path;

use amorph_contact::Config;
use glam::DVec2;

use crate::atomic::write_output;
use crate::error::IoError;

/// The values of one extra per-disk column (one entry per mobile disk).
#[derive(Clone, Copy, Debug)]
pub enum XyzData<'a> {
    /// A real number per disk (`NAME:R:1`), e.g. the energy dissipated by each disk.
    Scalar(&'a [f64]),
    /// A 2-vector per disk (`NAME:R:3`, z = 0), e.g. a displacement field.
    Vector(&'a [DVec2]),
    /// An integer per disk (`NAME:I:1`), e.g. a contact number or a mask.
    Int(&'a [i64]),
}

/// An extra named column of an extended XYZ file.
#[derive(Clone, Copy, Debug)]
pub struct XyzColumn<'a> {
    /// Column name: ASCII letters, digits and `_`, not starting with a digit, and none of
    /// the built-in `species`, `pos`, `radius`.
    pub name: &'a str,
    /// One value per mobile disk.
    pub data: XyzData<'a>,
}

impl<'a> XyzColumn<'a> {
    /// A scalar column.
    pub fn scalar(name: &'a str, v: &'a [f64]) -> Self {
        XyzColumn {
            name,
            data: XyzData::Scalar(v),
        }
    }

    /// A vector column.
    pub fn vector(name: &'a str, v: &'a [DVec2]) -> Self {
        XyzColumn {
            name,
            data: XyzData::Vector(v),
        }
    }

    /// An integer column.
    pub fn int(name: &'a str, v: &'a [i64]) -> Self {
        XyzColumn {
            name,
            data: XyzData::Int(v),
        }
    }

    fn len(&self) -> usize {
        match self.data {
            XyzData::Scalar(v) => v.len(),
            XyzData::Vector(v) => v.len(),
            XyzData::Int(v) => v.len(),
        }
    }

    fn property(&self) -> String {
        match self.data {
            XyzData::Scalar(_) => format!("{}:R:1", self.name),
            XyzData::Vector(_) => format!("{}:R:3", self.name),
            XyzData::Int(_) => format!("{}:I:1", self.name),
        }
    }
}

const BUILT_IN: [&str; 3] = ["species", "pos", "radius"];

fn check_columns(cfg: &Config, columns: &[XyzColumn]) -> Result<(), IoError> {
    let bad = |name: &str, msg: String| IoError::BadColumn {
        name: name.to_string(),
        msg,
    };
    for (k, c) in columns.iter().enumerate() {
        let ok_chars = c
            .name
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || ch == '_');
        if c.name.is_empty() || !ok_chars || c.name.starts_with(|ch: char| ch.is_ascii_digit()) {
            return Err(bad(
                c.name,
                "a column name is ASCII letters, digits and _, not starting with a digit".into(),
            ));
        }
        if BUILT_IN.iter().any(|b| b.eq_ignore_ascii_case(c.name)) {
            return Err(bad(c.name, "the name of a built-in column".into()));
        }
        if columns[..k]
            .iter()
            .any(|o| o.name.eq_ignore_ascii_case(c.name))
        {
            return Err(bad(c.name, "given twice".into()));
        }
        if c.len() != cfg.n() {
            return Err(bad(
                c.name,
                format!(
                    "{} values for {} mobile disks; give one per disk",
                    c.len(),
                    cfg.n()
                ),
            ));
        }
    }
    Ok(())
}

/// Format `cfg` and the extra `columns` as one extended XYZ frame (see the module docs).
/// `source` goes into the comment line (quotes and newlines are replaced).
pub fn format_xyz(cfg: &Config, columns: &[XyzColumn], source: &str) -> Result<String, IoError> {
    use std::fmt::Write as _;
    check_columns(cfg, columns)?;
    let n = cfg.n();
    let r = cfg.r_out;
    let mut props = String::from("species:S:1:pos:R:3:radius:R:1");
    for c in columns {
        props.push(':');
        props.push_str(&c.property());
    }
    let source: String = source
        .chars()
        .map(|ch| {
            if ch == '"' || ch.is_control() {
                '\''
            } else {
                ch
            }
        })
        .collect();
    let mut s = String::with_capacity(64 * (n + 2) * (1 + columns.len()));
    let _ = writeln!(s, "{}", n + 1);
    let _ = writeln!(
        s,
        "Lattice=\"{:?} 0.0 0.0 0.0 {:?} 0.0 0.0 0.0 1.0\" Origin=\"{:?} {:?} -0.5\" Properties={props} pbc=\"F F F\" r_in={:?} r_out={r:?} source=\"{source}\"",
        2.0 * r,
        2.0 * r,
        -r,
        -r,
        cfg.r_in
    );
    let row = |s: &mut String, species: u8, p: DVec2, radius: f64, i: Option<usize>| {
        let _ = write!(s, "{species} {:?} {:?} 0.0 {radius:?}", p.x, p.y);
        for c in columns {
            match (c.data, i) {
                (XyzData::Scalar(v), Some(i)) => {
                    let _ = write!(s, " {:?}", v[i]);
                }
                (XyzData::Vector(v), Some(i)) => {
                    let _ = write!(s, " {:?} {:?} 0.0", v[i].x, v[i].y);
                }
                (XyzData::Int(v), Some(i)) => {
                    let _ = write!(s, " {}", v[i]);
                }
                (XyzData::Scalar(_), None) => s.push_str(" 0.0"),
                (XyzData::Vector(_), None) => s.push_str(" 0.0 0.0 0.0"),
                (XyzData::Int(_), None) => s.push_str(" 0"),
            }
        }
        s.push('\n');
    };
    for i in 0..n {
        row(&mut s, 1, cfg.pos[i], cfg.radius[i], Some(i));
    }
    row(&mut s, 2, DVec2::ZERO, cfg.r_in, None);
    Ok(s)
}

/// Write an extended XYZ file (atomically; `-` is standard output).
pub fn write_xyz(
    path: &Path,
    cfg: &Config,
    columns: &[XyzColumn],
    source: &str,
) -> Result<(), IoError> {
    write_output(path, format_xyz(cfg, columns, source)?.as_bytes(), false)
}
