//! CBOR: generic helpers, the versioned envelope, amorph configuration files.

use std::collections::BTreeMap;
use std::path::Path;

use amorph_contact::{Config, ContactParams};
use amorph_packing::Target;
use ciborium::Value;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::TOOL_VERSION;
use crate::atomic::{read_bytes, write_atomic};
use crate::error::IoError;

/// The `magic` string of an amorph configuration file.
pub const CONFIG_MAGIC: &str = "amorph-config";
/// The configuration file format version this build writes and reads.
pub const CONFIG_FORMAT_VERSION: u32 = 1;

/// Encode `value` as CBOR (deterministic for a given value).
pub fn to_cbor_bytes<T: Serialize + ?Sized>(value: &T) -> Result<Vec<u8>, IoError> {
    let mut buf = Vec::new();
    ciborium::into_writer(value, &mut buf).map_err(|e| IoError::Encode(e.to_string()))?;
    Ok(buf)
}

/// Encode `value` as CBOR and [`write_atomic`] it to `path`. Encoding happens fully in
/// memory first, so an encoding error never touches the file system.
pub fn write_cbor_atomic<T: Serialize + ?Sized>(path: &Path, value: &T) -> Result<(), IoError> {
    write_atomic(path, &to_cbor_bytes(value)?)
}

fn decode_error(path: &Path, e: ciborium::de::Error<std::io::Error>) -> IoError {
    use ciborium::de::Error as E;
    let detail = match e {
        E::Io(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            "the data ends in the middle of a value: truncated".to_string()
        }
        E::Io(io) => io.to_string(),
        E::Syntax(off) => format!("invalid CBOR syntax at byte {off}"),
        E::Semantic(off, msg) => match off {
            Some(off) => format!("{msg} at byte {off}"),
            None => msg,
        },
        E::RecursionLimitExceeded => "nesting too deep".to_string(),
    };
    IoError::Corrupt {
        path: path.to_path_buf(),
        detail,
    }
}

/// Decode exactly one CBOR value from `bytes` (trailing bytes are an error).
fn decode_value<T: DeserializeOwned>(bytes: &[u8], path: &Path) -> Result<T, IoError> {
    let mut rest = bytes;
    let v: T = ciborium::from_reader(&mut rest).map_err(|e| decode_error(path, e))?;
    if !rest.is_empty() {
        return Err(IoError::Corrupt {
            path: path.to_path_buf(),
            detail: format!("{} unexpected bytes after the end of the data", rest.len()),
        });
    }
    Ok(v)
}

/// Read a CBOR file into `T`. Undecodable CBOR is [`IoError::Corrupt`]; decodable CBOR of
/// the wrong shape is [`IoError::Malformed`] (kind `type_name::<T>()`).
pub fn read_cbor<T: DeserializeOwned>(path: &Path) -> Result<T, IoError> {
    let bytes = read_bytes(path)?;
    if bytes.is_empty() {
        return Err(IoError::Empty {
            path: path.to_path_buf(),
        });
    }
    let value: Value = decode_value(&bytes, path)?;
    value.deserialized().map_err(|e| IoError::Malformed {
        path: path.to_path_buf(),
        kind: std::any::type_name::<T>().to_string(),
        detail: e.to_string(),
    })
}

/// Decode CBOR `bytes` whose top-level map carries a `magic` = `kind` and a
/// `format_version` = `version` field (like [`ConfigFile`]; checkpoints can use the same
/// scheme). The header is checked before the rest is decoded. `path` names the source
/// in error messages.
pub fn decode_cbor_versioned<T: DeserializeOwned>(
    bytes: &[u8],
    path: &Path,
    kind: &str,
    version: u32,
) -> Result<T, IoError> {
    if bytes.is_empty() {
        return Err(IoError::Empty {
            path: path.to_path_buf(),
        });
    }
    let value: Value = decode_value(bytes, path)?;
    let not_ours = |found: String| IoError::NotAmorph {
        path: path.to_path_buf(),
        expected: kind.to_string(),
        found,
    };
    let Value::Map(entries) = &value else {
        return Err(not_ours("the top-level CBOR item is not a map".into()));
    };
    let field = |name: &str| {
        entries
            .iter()
            .find(|(k, _)| matches!(k, Value::Text(t) if t == name))
            .map(|(_, v)| v)
    };
    match field("magic") {
        Some(Value::Text(m)) if m == kind => {}
        Some(Value::Text(m)) => return Err(not_ours(format!("its magic is {m:?}"))),
        Some(_) => return Err(not_ours("its magic field is not a string".into())),
        None => return Err(not_ours("no magic field".into())),
    }
    let found = match field("format_version") {
        Some(Value::Integer(i)) => u64::try_from(*i).ok(),
        _ => None,
    };
    match found {
        Some(v) if v == u64::from(version) => {}
        Some(v) => {
            return Err(IoError::UnsupportedVersion {
                path: path.to_path_buf(),
                kind: kind.to_string(),
                found: v,
                supported: version,
            });
        }
        None => {
            return Err(IoError::Malformed {
                path: path.to_path_buf(),
                kind: kind.to_string(),
                detail: "no format_version (a non-negative integer) in the header".into(),
            });
        }
    }
    value.deserialized().map_err(|e| IoError::Malformed {
        path: path.to_path_buf(),
        kind: format!("{kind} version {version}"),
        detail: e.to_string(),
    })
}

/// [`decode_cbor_versioned`] on the contents of the file at `path`.
pub fn read_cbor_versioned<T: DeserializeOwned>(
    path: &Path,
    kind: &str,
    version: u32,
) -> Result<T, IoError> {
    decode_cbor_versioned(&read_bytes(path)?, path, kind, version)
}


/// Where a configuration came from. Every field is optional: a file converted from LAMMPS
/// knows none of them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Metadata {
    /// Seed of the random placement.
    pub seed: Option<u64>,
    /// Number of mobile disks asked for.
    pub n: Option<usize>,
    /// The packing target.
    pub target: Option<Target>,
    /// Contact parameters the configuration was relaxed with.
    pub contact: Option<ContactParams>,
    /// Force tolerance of the last relaxation.
    pub f_tol: Option<f64>,
    /// The tool that wrote the file, e.g. `"amorph 0.0.0"`.
    pub created_by: Option<String>,
    /// Free-form provenance (command lines, source files, notes), sorted by key.
    pub provenance: BTreeMap<String, String>,
}

impl Metadata {
    /// Empty metadata with `created_by` = `"amorph {TOOL_VERSION}"`.
    pub fn new() -> Self {
        Metadata {
            created_by: Some(format!("amorph {TOOL_VERSION}")),
            ..Metadata::default()
        }
    }
}

/// An amorph configuration file: header, configuration, metadata.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConfigFile {
    /// Always [`CONFIG_MAGIC`].
    pub magic: String,
    /// Always [`CONFIG_FORMAT_VERSION`] when written by this build.
    pub format_version: u32,
    /// The configuration.
    pub config: Config,
    /// Where it came from.
    pub meta: Metadata,
}

impl ConfigFile {
    /// A file of the current format version.
    pub fn new(config: Config, meta: Metadata) -> Self {
        ConfigFile {
            magic: CONFIG_MAGIC.to_string(),
            format_version: CONFIG_FORMAT_VERSION,
            config,
            meta,
        }
    }
}

/// Encode a configuration file (deterministic bytes).
pub fn encode_config(file: &ConfigFile) -> Result<Vec<u8>, IoError> {
    to_cbor_bytes(file)
}

/// Decode and validate a configuration file from `bytes` (`path` names it in errors).
pub fn decode_config(bytes: &[u8], path: &Path) -> Result<ConfigFile, IoError> {
    let file: ConfigFile = decode_cbor_versioned(bytes, path, CONFIG_MAGIC, CONFIG_FORMAT_VERSION)?;
    file.config
        .validate()
        .map_err(|error| IoError::InvalidConfig {
            path: path.to_path_buf(),
            error,
        })?;
    Ok(file)
}

/// Write a configuration file atomically.
pub fn write_config(path: &Path, file: &ConfigFile) -> Result<(), IoError> {
    write_atomic(path, &encode_config(file)?)
}

/// Read and validate a configuration file.
pub fn read_config(path: &Path) -> Result<ConfigFile, IoError> {
    decode_config(&read_bytes(path)?, path)
}
