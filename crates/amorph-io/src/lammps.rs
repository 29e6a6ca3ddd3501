//! LAMMPS data files, atom_style sphere.

use std::path::Path;

use amorph_contact::Config;
use glam::DVec2;

use crate::TOOL_VERSION;
use crate::atomic::{read_bytes, write_output};
use crate::check::{DiskNames, check_config, check_velocities};
use crate::error::IoError;

/// A position closer than this to the origin marks the central disk in a LAMMPS file.
pub const ORIGIN_TOL: f64 = 1e-9;

/// LAMMPS atom type of the mobile disks.
pub const MOBILE_TYPE: u32 = 1;
/// LAMMPS atom type of the central disk.
pub const CENTRAL_TYPE: u32 = 2;

/// What a LAMMPS data file held besides the configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct LammpsData {
    /// The configuration (mobile disks in atom-id order, central disk removed).
    pub config: Config,
    /// The title (first) line.
    pub title: String,
    /// Atom ids of the mobile disks, in the order of `config.pos`.
    pub ids: Vec<u64>,
    /// Atom id of the central disk.
    pub central_id: u64,
    /// Velocities of the mobile disks (the `Velocities` section's vx, vy), in the order of
    /// `config.pos`; `None` when the file has no `Velocities` section.
    pub velocities: Option<Vec<DVec2>>,
}

/// Sections a LAMMPS data file may contain (read_data docs); all but `Atoms` are skipped.
const SECTIONS: &[&str] = &[
    "Atoms",
    "Velocities",
    "Masses",
    "Ellipsoids",
    "Lines",
    "Triangles",
    "Bodies",
    "Bonds",
    "Angles",
    "Dihedrals",
    "Impropers",
    "Pair Coeffs",
    "PairIJ Coeffs",
    "Bond Coeffs",
    "Angle Coeffs",
    "Dihedral Coeffs",
    "Improper Coeffs",
    "BondBond Coeffs",
    "BondAngle Coeffs",
    "MiddleBondTorsion Coeffs",
    "EndBondTorsion Coeffs",
    "AngleTorsion Coeffs",
    "AngleAngleTorsion Coeffs",
    "BondBond13 Coeffs",
    "AngleAngle Coeffs",
    "Atom Type Labels",
    "Bond Type Labels",
    "Angle Type Labels",
    "Dihedral Type Labels",
    "Improper Type Labels",
];

/// The `r_out = X` note of a title line, if any.
pub(crate) fn title_r_out(title: &str) -> Option<f64> {
    let at = title.find("r_out")?;
    let rest = title[at + "r_out".len()..].trim_start();
    let rest = rest.strip_prefix('=')?.trim_start();
    let tok: String = rest
        .chars()
        .take_while(|c| c.is_ascii_digit() || matches!(c, '.' | '-' | '+' | 'e' | 'E'))
        .collect();
    tok.parse().ok()
}

struct Atom {
    line: usize,
    id: u64,
    kind: u32,
    diameter: f64,
    pos: [f64; 3],
}

struct Velocity {
    line: usize,
    id: u64,
    v: DVec2,
}

/// Parse a LAMMPS data file (`atom_style sphere`). `path` names the source in errors;
/// `r_out` is the wall radius (see the module docs for the fallback to the title line).
///
/// Robust to comments (`#`), blank lines, any header keywords, any other sections (which
/// are skipped) and atoms in any id order (they are sorted by id). The atom at the origin
/// is the central disk (r_in = its radius); all others are mobile disks.
pub fn parse_lammps_data(
    text: &str,
    path: &Path,
    r_out: Option<f64>,
) -> Result<LammpsData, IoError> {
    let err = |line: usize, msg: String| IoError::Lammps {
        path: path.to_path_buf(),
        line,
        msg,
    };
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    let title = match lines.next() {
        Some((_, t)) => t.trim().to_string(),
        None => {
            return Err(IoError::Empty {
                path: path.to_path_buf(),
            });
        }
    };
    #[derive(PartialEq)]
    enum Section {
        Header,
        Atoms,
        Velocities,
        Other,
    }
    let mut section = Section::Header;
    let mut seen_atoms_section = false;
    let mut n_atoms: Option<(usize, usize)> = None; // (count, line)
    // grown line by line, never pre-sized from the header's count: memory stays bounded
    // by the file's length whatever the header claims
    let mut atoms: Vec<Atom> = Vec::new();
    let mut velocities: Option<Vec<Velocity>> = None;
    for (ln, raw) in lines {
        let (content, comment) = match raw.find('#') {
            Some(i) => (&raw[..i], Some(raw[i + 1..].trim())),
            None => (raw, None),
        };
        let t = content.trim();
        if t.is_empty() {
            continue;
        }
        let numeric = t
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_digit() || matches!(c, '-' | '+' | '.'));
        if !numeric {
            let name = t.split_whitespace().collect::<Vec<_>>().join(" ");
            if !SECTIONS.contains(&name.as_str()) {
                return Err(err(
                    ln,
                    format!(
                        "unexpected line {t:?}: neither a known section name nor a numeric line"
                    ),
                ));
            }
            if name == "Atoms" {
                if seen_atoms_section {
                    return Err(err(ln, "a second Atoms section".into()));
                }
                if let Some(style) = comment.filter(|s| !s.is_empty()) {
                    if style != "sphere" {
                        return Err(err(
                            ln,
                            format!(
                                "Atoms section of atom_style {style:?}; amorph reads atom_style sphere only (write the file with `atom_style sphere`)"
                            ),
                        ));
                    }
                }
                seen_atoms_section = true;
                section = Section::Atoms;
            } else if name == "Velocities" {
                if velocities.is_some() {
                    return Err(err(ln, "a second Velocities section".into()));
                }
                velocities = Some(Vec::new());
                section = Section::Velocities;
            } else {
                section = Section::Other;
            }
            continue;
        }
        match section {
            Section::Header => {
                let tok: Vec<&str> = t.split_whitespace().collect();
                if tok.len() == 2 && tok[1] == "atoms" {
                    let n = tok[0].parse::<usize>().map_err(|_| {
                        err(ln, format!("bad atom count {:?} in the header", tok[0]))
                    })?;
                    n_atoms = Some((n, ln));
                }
                // other header keywords (atom types, box bounds, bonds, ...) are not needed
            }
            Section::Other => {}
            Section::Atoms => atoms.push(parse_atom_line(t, ln).map_err(|m| err(ln, m))?),
            Section::Velocities => {
                let v = parse_velocity_line(t, ln).map_err(|m| err(ln, m))?;
                if let Some(vs) = velocities.as_mut() {
                    vs.push(v);
                }
            }
        }
    }
    if !seen_atoms_section {
        return Err(err(
            0,
            "no Atoms section: not a LAMMPS data file with atoms".into(),
        ));
    }
    if let Some((n, ln)) = n_atoms {
        if n != atoms.len() {
            return Err(err(
                ln,
                format!(
                    "the header says {n} atoms but the Atoms section has {} lines; the file is truncated or inconsistent",
                    atoms.len()
                ),
            ));
        }
    } else {
        return Err(err(0, "no `N atoms` line in the header".into()));
    }
    atoms.sort_by_key(|a| a.id);
    for w in atoms.windows(2) {
        if w[0].id == w[1].id {
            return Err(err(
                w[1].line,
                format!(
                    "atom id {} appears twice (also on line {})",
                    w[1].id, w[0].line
                ),
            ));
        }
    }
    // type 2 is the central disk: at most one, and at the origin
    let mut central_type = None;
    for (k, a) in atoms.iter().enumerate() {
        if a.kind != CENTRAL_TYPE {
            continue;
        }
        if let Some(c) = central_type {
            let first: &Atom = &atoms[c];
            return Err(err(
                a.line,
                format!(
                    "atom {} is a second central disk (type {CENTRAL_TYPE}; atom {} is the first); a configuration has one central disk",
                    a.id, first.id
                ),
            ));
        }
        if DVec2::new(a.pos[0], a.pos[1]).length() >= ORIGIN_TOL {
            return Err(err(
                a.line,
                format!(
                    "atom {} has type {CENTRAL_TYPE} (the central disk) but sits at ({}, {}), not at the origin",
                    a.id, a.pos[0], a.pos[1]
                ),
            ));
        }
        central_type = Some(k);
    }
    let central: Vec<usize> = (0..atoms.len())
        .filter(|&k| DVec2::new(atoms[k].pos[0], atoms[k].pos[1]).length() < ORIGIN_TOL)
        .collect();
    let c = match central.as_slice() {
        [] => {
            return Err(IoError::NoCentralDisk {
                path: path.to_path_buf(),
            });
        }
        [c] => *c,
        [a, b, ..] => {
            return Err(err(
                atoms[*b].line,
                format!(
                    "atoms {} and {} are both at the origin; only the central disk may be there",
                    atoms[*a].id, atoms[*b].id
                ),
            ));
        }
    };
    let r_out = match r_out.or_else(|| title_r_out(&title)) {
        Some(r) => r,
        None => {
            return Err(IoError::MissingROut {
                path: path.to_path_buf(),
            });
        }
    };
    let r_in = 0.5 * atoms[c].diameter;
    let central_id = atoms[c].id;
    let mut pos = Vec::with_capacity(atoms.len() - 1);
    let mut radius = Vec::with_capacity(atoms.len() - 1);
    let mut ids = Vec::with_capacity(atoms.len() - 1);
    for (k, a) in atoms.iter().enumerate() {
        if k == c {
            continue;
        }
        pos.push(DVec2::new(a.pos[0], a.pos[1]));
        radius.push(0.5 * a.diameter);
        ids.push(a.id);
    }
    let config = Config::new(pos, radius, r_in, r_out).map_err(|error| IoError::InvalidConfig {
        path: path.to_path_buf(),
        error,
    })?;
    let implausible = |what: String| IoError::Implausible {
        path: path.to_path_buf(),
        what,
    };
    check_config(&config, &DiskNames::Ids(&ids)).map_err(implausible)?;
    let velocities = match velocities {
        None => None,
        Some(mut vs) => {
            if vs.len() != atoms.len() {
                return Err(err(
                    vs.first().map_or(0, |v| v.line),
                    format!(
                        "the Velocities section has {} lines for {} atoms; it needs one line per atom",
                        vs.len(),
                        atoms.len()
                    ),
                ));
            }
            vs.sort_by_key(|v| v.id);
            // both lists are sorted by id and of equal length: they must match one to one
            for (v, a) in vs.iter().zip(&atoms) {
                if v.id != a.id {
                    return Err(err(
                        v.line,
                        format!(
                            "Velocities line for atom {} but the atoms are {} (the id is missing or repeated in Velocities)",
                            v.id, a.id
                        ),
                    ));
                }
            }
            // the central disk does not move: its velocity is not kept
            Some(
                vs.iter()
                    .enumerate()
                    .filter(|&(k, _)| k != c)
                    .map(|(_, v)| v.v)
                    .collect::<Vec<_>>(),
            )
        }
    };
    Ok(LammpsData {
        config,
        title,
        ids,
        central_id,
        velocities,
    })
}

/// The id column of an Atoms or Velocities line: a positive integer.
fn parse_atom_id(t: &str) -> Result<u64, String> {
    t.parse()
        .ok()
        .filter(|&i| i > 0)
        .ok_or_else(|| format!("atom id {t:?} is not a positive integer"))
}

fn parse_atom_line(t: &str, ln: usize) -> Result<Atom, String> {
    let tok: Vec<&str> = t.split_whitespace().collect();
    if tok.len() != 7 && tok.len() != 10 {
        return Err(format!(
            "an atom_style sphere Atoms line has 7 or 10 columns (id type diameter density x y z [ix iy iz]), this one has {}: {t:?}",
            tok.len()
        ));
    }
    let id = parse_atom_id(tok[0])?;
    let kind = tok[1]
        .parse::<u32>()
        .ok()
        .filter(|&i| i == MOBILE_TYPE || i == CENTRAL_TYPE)
        .ok_or_else(|| {
            format!(
                "atom {id} has type {:?}; amorph knows type {MOBILE_TYPE} (mobile disk) and type {CENTRAL_TYPE} (the central disk) only",
                tok[1]
            )
        })?;
    let num = |k: usize, what: &str| -> Result<f64, String> {
        tok[k]
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{what} {:?} of atom {id} is not a finite number", tok[k]))
    };
    let diameter = num(2, "diameter")?;
    if diameter <= 0.0 {
        return Err(format!(
            "atom {id} has diameter {diameter}; every disk needs a positive diameter"
        ));
    }
    num(3, "density")?;
    let pos = [num(4, "x")?, num(5, "y")?, num(6, "z")?];
    if pos[2].abs() > ORIGIN_TOL {
        return Err(format!(
            "atom {id} has z = {}; amorph configurations are 2D (z = 0)",
            pos[2]
        ));
    }
    if tok.len() == 10 {
        for k in 7..10 {
            match tok[k].parse::<i64>() {
                Ok(0) => {}
                Ok(i) => {
                    return Err(format!(
                        "atom {id} has image flag {i}; the annulus is not periodic, image flags must be 0"
                    ));
                }
                Err(_) => return Err(format!("image flag {:?} is not an integer", tok[k])),
            }
        }
    }
    Ok(Atom {
        line: ln,
        id,
        kind,
        diameter,
        pos,
    })
}

fn parse_velocity_line(t: &str, ln: usize) -> Result<Velocity, String> {
    let tok: Vec<&str> = t.split_whitespace().collect();
    if tok.len() != 7 {
        return Err(format!(
            "an atom_style sphere Velocities line has 7 columns (id vx vy vz omegax omegay omegaz), this one has {}: {t:?}",
            tok.len()
        ));
    }
    let id = parse_atom_id(tok[0])?;
    let mut v = [0.0; 6];
    for (k, x) in v.iter_mut().enumerate() {
        *x = tok[k + 1]
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| {
                format!(
                    "velocity component {:?} of atom {id} is not a finite number",
                    tok[k + 1]
                )
            })?;
    }
    if v[2].abs() > ORIGIN_TOL {
        return Err(format!(
            "atom {id} has vz = {}; amorph configurations are 2D (vz = 0)",
            v[2]
        ));
    }
    // angular velocities are read and dropped: the disks are frictionless
    Ok(Velocity {
        line: ln,
        id,
        v: DVec2::new(v[0], v[1]),
    })
}

/// Read a LAMMPS data file (see [`parse_lammps_data`]).
pub fn read_lammps_data(path: &Path, r_out: Option<f64>) -> Result<LammpsData, IoError> {
    let bytes = read_bytes(path)?;
    parse_lammps_data(lammps_text(&bytes, path)?, path, r_out)
}

/// The text of a LAMMPS data file: a leading UTF-8 byte-order mark dropped, and a clear
/// error for bytes that are not UTF-8.
pub(crate) fn lammps_text<'a>(bytes: &'a [u8], path: &Path) -> Result<&'a str, IoError> {
    let body = bytes.strip_prefix(UTF8_BOM).unwrap_or(bytes);
    std::str::from_utf8(body).map_err(|e| IoError::Lammps {
        path: path.to_path_buf(),
        line: 0,
        msg: format!(
            "not UTF-8 text ({e}): neither an amorph configuration nor a LAMMPS data file"
        ),
    })
}

/// LAMMPS `atom_style sphere` density giving a disk of radius `r` mass 1
/// (read_data: mass = density · (4/3)π r³, also in 2D).
pub fn unit_mass_density(r: f64) -> f64 {
    3.0 / (4.0 * std::f64::consts::PI * r * r * r)
}

/// Format `cfg` as a LAMMPS data file (see the crate docs for the layout).
pub fn format_lammps_data(cfg: &Config) -> String {
    format_lammps_data_with(cfg, None)
}

/// Format `cfg` as a LAMMPS data file with, when given, a `Velocities` section (`id vx vy
/// 0 0 0 0`: atom_style sphere's `id vx vy vz omegax omegay omegaz`; the central disk at
/// rest). `velocities` has one entry per mobile disk.
pub fn format_lammps_data_with(cfg: &Config, velocities: Option<&[DVec2]>) -> String {
    use std::fmt::Write as _;
    let n = cfg.n();
    let r = cfg.r_out;
    let mut s = String::with_capacity(80 * (n + 12));
    let _ = writeln!(
        s,
        "LAMMPS data file (atom_style sphere) written by amorph {TOOL_VERSION}; r_out = {r:?} (outer wall radius, not part of the format); type 1 = mobile disks, type 2 = central disk; mass 1 each"
    );
    let _ = writeln!(s);
    let _ = writeln!(s, "{} atoms", n + 1);
    let _ = writeln!(s, "2 atom types");
    let _ = writeln!(s);
    let _ = writeln!(s, "{:?} {r:?} xlo xhi", -r);
    let _ = writeln!(s, "{:?} {r:?} ylo yhi", -r);
    let _ = writeln!(s, "-0.5 0.5 zlo zhi");
    let _ = writeln!(s);
    let _ = writeln!(s, "Atoms # sphere");
    let _ = writeln!(s);
    for (i, (p, &ri)) in cfg.pos.iter().zip(&cfg.radius).enumerate() {
        let _ = writeln!(
            s,
            "{} 1 {:?} {:?} {:?} {:?} 0.0 0 0 0",
            i + 1,
            2.0 * ri,
            unit_mass_density(ri),
            p.x,
            p.y
        );
    }
    let _ = writeln!(
        s,
        "{} 2 {:?} {:?} 0.0 0.0 0.0 0 0 0",
        n + 1,
        2.0 * cfg.r_in,
        unit_mass_density(cfg.r_in)
    );
    if let Some(v) = velocities {
        let _ = writeln!(s);
        let _ = writeln!(s, "Velocities");
        let _ = writeln!(s);
        for (i, vi) in v.iter().enumerate() {
            let _ = writeln!(s, "{} {:?} {:?} 0.0 0.0 0.0 0.0", i + 1, vi.x, vi.y);
        }
        let _ = writeln!(s, "{} 0.0 0.0 0.0 0.0 0.0 0.0", n + 1);
    }
    s
}

/// Write `cfg` as a LAMMPS data file (atomically; `-` is standard output).
pub fn write_lammps_data(path: &Path, cfg: &Config) -> Result<(), IoError> {
    write_lammps_data_with(path, cfg, None)
}

/// Write `cfg` with optional velocities (one per mobile disk) as a LAMMPS data file
/// (atomically; `-` is standard output).
pub fn write_lammps_data_with(
    path: &Path,
    cfg: &Config,
    velocities: Option<&[DVec2]>,
) -> Result<(), IoError> {
    if let Some(v) = velocities {
        check_velocities(v, cfg.n(), &DiskNames::Index).map_err(IoError::Encode)?;
    }
    write_output(
        path,
        format_lammps_data_with(cfg, velocities).as_bytes(),
        false,
    )
}

pub(crate) const UTF8_BOM: &[u8] = b"\xEF\xBB\xBF";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn title_note_parses() {
        assert_eq!(title_r_out("x; r_out = 12.5 (wall)"), Some(12.5));
        assert_eq!(title_r_out("r_out=3e1"), Some(30.0));
        assert_eq!(title_r_out("no note here"), None);
        assert_eq!(title_r_out("r_out is unknown"), None);
    }

    #[test]
    fn unit_mass() {
        for r in [0.45, 0.65, 1.0] {
            let m = unit_mass_density(r) * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
            assert!((m - 1.0).abs() < 1e-15, "{m}");
        }
    }
}
