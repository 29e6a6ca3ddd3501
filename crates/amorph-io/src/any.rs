//! Either configuration format: detection, reading and writing by format.

use std::path::Path;

use amorph_contact::Config;
use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::TOOL_VERSION;
use crate::atomic::read_bytes;
use crate::cbor::{ConfigFile, Metadata, decode_config, write_config};
use crate::check::{DiskNames, check_config, check_velocities};
use crate::error::IoError;
use crate::lammps::{UTF8_BOM, lammps_text, parse_lammps_data, write_lammps_data_with};
use crate::xyz::{XyzColumn, write_xyz};

/// A configuration file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// amorph's CBOR [`ConfigFile`].
    Cbor,
    /// LAMMPS data file, `atom_style sphere`.
    Lammps,
    /// Extended XYZ (for OVITO and other viewers); written, never read.
    Xyz,
}

impl Format {
    /// The format named by a file's extension: `.cbor` → CBOR, `.data`/`.lmp` → LAMMPS,
    /// `.xyz` → extended XYZ.
    pub fn from_extension(path: &Path) -> Option<Format> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "cbor" => Some(Format::Cbor),
            "data" | "lmp" => Some(Format::Lammps),
            "xyz" => Some(Format::Xyz),
            _ => None,
        }
    }

    /// Detect the format from a file's first bytes: amorph's CBOR starts with a map
    /// header (a byte ≥ 0x80), a LAMMPS data file with ASCII text.
    /// Text with a UTF-8 byte-order mark counts as text. Never [`Format::Xyz`]: amorph does
    /// not read XYZ (it has no wall radius and no metadata); [`read_any`] says so.
    pub fn detect(bytes: &[u8]) -> Option<Format> {
        if bytes.starts_with(UTF8_BOM) {
            return Some(Format::Lammps);
        }
        match bytes.first()? {
            0x80.. => Some(Format::Cbor),
            _ => Some(Format::Lammps),
        }
    }
}

/// A configuration read by [`read_any`].
#[derive(Clone, Debug, PartialEq)]
pub struct Loaded {
    /// The configuration.
    pub config: Config,
    /// Its metadata (CBOR input only).
    pub meta: Option<Metadata>,
    /// Velocities of the mobile disks, when the file has them.
    pub velocities: Option<Vec<DVec2>>,
    /// The format it was read from.
    pub format: Format,
}

/// Read a configuration in either format, detected by content. `r_out`, when given, sets
/// the wall radius (required for LAMMPS files without amorph's title note; for CBOR files
/// it replaces the stored r_out, positions unchanged — no rescaling).
pub fn read_any(path: &Path, r_out: Option<f64>) -> Result<Loaded, IoError> {
    let bytes = read_bytes(path)?;
    match Format::detect(&bytes) {
        None => Err(IoError::Empty {
            path: path.to_path_buf(),
        }),
        Some(Format::Cbor) => {
            let file = decode_config(&bytes, path)?;
            let mut config = file.config;
            if let Some(r) = r_out {
                config.r_out = r;
                config.validate().map_err(|error| IoError::InvalidConfig {
                    path: path.to_path_buf(),
                    error,
                })?;
                check_config(&config, &DiskNames::Index).map_err(|what| {
                    IoError::ImplausibleROut {
                        path: path.to_path_buf(),
                        r_out: r,
                        what,
                    }
                })?;
            }
            Ok(Loaded {
                config,
                meta: Some(file.meta),
                velocities: file.velocities,
                format: Format::Cbor,
            })
        }
        Some(Format::Lammps | Format::Xyz) => {
            let text = lammps_text(&bytes, path)?;
            if text
                .lines()
                .nth(1)
                .is_some_and(|l| l.contains("Properties="))
            {
                return Err(IoError::Lammps {
                    path: path.to_path_buf(),
                    line: 2,
                    msg: "an extended XYZ file: amorph writes XYZ for viewers but does not read it (it has no metadata); read the CBOR or LAMMPS file it was made from".into(),
                });
            }
            let data = parse_lammps_data(text, path, r_out)?;
            Ok(Loaded {
                config: data.config,
                meta: None,
                velocities: data.velocities,
                format: Format::Lammps,
            })
        }
    }
}

/// Write `cfg` in `format` (metadata is kept for CBOR only), atomically; `-` is standard
/// output (for CBOR only when it is not a terminal).
pub fn write_any(
    path: &Path,
    format: Format,
    cfg: &Config,
    meta: &Metadata,
) -> Result<(), IoError> {
    write_any_with(path, format, cfg, meta, None)
}

/// [`write_any`] with optional velocities (one per mobile disk): the CBOR file's
/// `velocities`, the LAMMPS `Velocities` section, the XYZ `velo` column.
pub fn write_any_with(
    path: &Path,
    format: Format,
    cfg: &Config,
    meta: &Metadata,
    velocities: Option<&[DVec2]>,
) -> Result<(), IoError> {
    if let Some(v) = velocities {
        check_velocities(v, cfg.n(), &DiskNames::Index).map_err(IoError::Encode)?;
    }
    match format {
        Format::Cbor => write_config(
            path,
            &ConfigFile::new(cfg.clone(), meta.clone())
                .with_velocities(velocities.map(<[DVec2]>::to_vec)),
        ),
        Format::Lammps => write_lammps_data_with(path, cfg, velocities),
        Format::Xyz => {
            let cols: Vec<XyzColumn> = velocities
                .map(|v| XyzColumn::vector("velo", v))
                .into_iter()
                .collect();
            let source = meta
                .created_by
                .clone()
                .unwrap_or_else(|| format!("amorph {TOOL_VERSION}"));
            write_xyz(path, cfg, &cols, &source)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_from_extension() {
        assert_eq!(
            Format::from_extension(Path::new("a.DATA")),
            Some(Format::Lammps)
        );
        assert_eq!(
            Format::from_extension(Path::new("a.lmp")),
            Some(Format::Lammps)
        );
        assert_eq!(
            Format::from_extension(Path::new("a.cbor")),
            Some(Format::Cbor)
        );
        assert_eq!(
            Format::from_extension(Path::new("a.xyz")),
            Some(Format::Xyz)
        );
        assert_eq!(Format::from_extension(Path::new("a.txt")), None);
    }

    #[test]
    fn detection_by_content() {
        assert_eq!(Format::detect(b""), None);
        assert_eq!(Format::detect(b"LAMMPS data"), Some(Format::Lammps));
        assert_eq!(Format::detect(b"\xEF\xBB\xBFLAMMPS"), Some(Format::Lammps));
        assert_eq!(Format::detect(&[0xA4, 0x65]), Some(Format::Cbor));
    }
}
