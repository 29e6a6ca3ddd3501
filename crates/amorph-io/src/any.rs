//! Either configuration format: detection, reading and writing by format.

use std::path::Path;

use amorph_contact::Config;
use serde::{Deserialize, Serialize};

use crate::atomic::read_bytes;
use crate::cbor::{ConfigFile, Metadata, decode_config, write_config};
use crate::error::IoError;
use crate::lammps::{UTF8_BOM, lammps_text, parse_lammps_data, write_lammps_data};


/// A configuration file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// amorph's CBOR [`ConfigFile`].
    Cbor,
    /// LAMMPS data file, `atom_style sphere`.
    Lammps,
}

impl Format {
    /// The format named by a file's extension: `.cbor` → CBOR, `.data`/`.lmp` → LAMMPS.
    pub fn from_extension(path: &Path) -> Option<Format> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "cbor" => Some(Format::Cbor),
            "data" | "lmp" => Some(Format::Lammps),
            _ => None,
        }
    }

    /// Detect the format from a file's first bytes: amorph's CBOR starts with a map
    /// header (a byte ≥ 0x80), a LAMMPS data file with ASCII text.
    /// Text with a UTF-8 byte-order mark counts as text.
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
            }
            Ok(Loaded {
                config,
                meta: Some(file.meta),
                format: Format::Cbor,
            })
        }
        Some(Format::Lammps) => {
            let data = parse_lammps_data(lammps_text(&bytes, path)?, path, r_out)?;
            Ok(Loaded {
                config: data.config,
                meta: None,
                format: Format::Lammps,
            })
        }
    }
}

/// Write `cfg` in `format` (metadata is kept for CBOR only), atomically.
pub fn write_any(
    path: &Path,
    format: Format,
    cfg: &Config,
    meta: &Metadata,
) -> Result<(), IoError> {
    match format {
        Format::Cbor => write_config(path, &ConfigFile::new(cfg.clone(), meta.clone())),
        Format::Lammps => write_lammps_data(path, cfg),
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
