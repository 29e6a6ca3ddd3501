//! CBOR: generic helpers, the versioned envelope, amorph configuration files.

use std::collections::BTreeMap;
use std::path::Path;

use amorph_contact::{Config, ContactParams};
use amorph_packing::Target;
use ciborium::Value;
use glam::DVec2;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::TOOL_VERSION;
use crate::atomic::{read_bytes, write_atomic, write_output};
use crate::check::{DiskNames, check_config, check_velocities};
use crate::error::IoError;
use crate::scan::Entry;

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

/// Encode `value` (a map: a struct) as CBOR with a checksum ([`encode_cbor_checked`]) and
/// [`write_atomic`] it to `path`. Encoding happens fully in memory first, so an encoding
/// error never touches the file system.
pub fn write_cbor_atomic<T: Serialize + ?Sized>(path: &Path, value: &T) -> Result<(), IoError> {
    write_atomic(path, &encode_cbor_checked(value)?)
}

/// Key of the checksum entry: the last entry of the top-level map of every CBOR file
/// amorph writes (configurations and checkpoints).
pub const CHECKSUM_KEY: &str = "crc32";

/// How the checksum entry ends an encoded file: the key (text of 5 bytes) and the head of
/// its value (bytes of length 4); the last 4 bytes of the file are the CRC-32 (IEEE,
/// big-endian) of everything before them.
const TRAILER_HEAD: [u8; 7] = [0x65, b'c', b'r', b'c', b'3', b'2', 0x44];
const TRAILER_LEN: usize = TRAILER_HEAD.len() + 4;

/// Encode `value` (which must serialise to a map) as CBOR with a checksum entry appended
/// as the map's last entry: `"crc32"` → 4 bytes, the CRC-32 of every byte of the file
/// before those 4. Deterministic for a given value.
///
/// The value is encoded straight into bytes, whose map head is then rewritten to count
/// the one more entry: the same bytes as building the map as a `ciborium::Value` and
/// encoding that (kept for a map of unknown length, and as the reference of the tests),
/// without the tree's memory, about seven times that of the numbers it holds.
pub fn encode_cbor_checked<T: Serialize + ?Sized>(value: &T) -> Result<Vec<u8>, IoError> {
    let mut buf = to_cbor_bytes(value)?;
    let Some(head) = map_head(&buf) else {
        return Err(not_map());
    };
    let Some((count, head_len)) = head else {
        // a map of unknown length (e.g. `#[serde(flatten)]`): the tree gives it a length
        return encode_cbor_checked_via_value(value);
    };
    // A top-level key "crc32" would be these bytes somewhere in the file; only if they
    // are (in a string or a number, by chance) does the syntax pass look at the keys.
    if memchr::memmem::find(&buf, &TRAILER_HEAD[..6]).is_some() {
        let entries = crate::scan::top_level(&buf)
            .map_err(|d| IoError::Encode(format!("ciborium wrote invalid CBOR: {d}")))?
            .ok_or_else(not_map)?;
        if entries
            .iter()
            .any(|e| e.key.as_deref() == Some(CHECKSUM_KEY))
        {
            return Err(duplicate_checksum_key());
        }
    }
    let mut new_head = Vec::with_capacity(9);
    ciborium_ll::Encoder::from(&mut new_head)
        .push(ciborium_ll::Header::Map(Some(count + 1)))
        .map_err(|e| IoError::Encode(e.to_string()))?;
    if new_head.len() == head_len {
        buf[..head_len].copy_from_slice(&new_head);
    } else {
        buf.splice(..head_len, new_head);
    }
    buf.reserve_exact(TRAILER_LEN);
    buf.extend_from_slice(&TRAILER_HEAD);
    let crc = crc32fast::hash(&buf);
    buf.extend_from_slice(&crc.to_be_bytes());
    Ok(buf)
}

fn not_map() -> IoError {
    IoError::Encode("only a value that serialises to a map can carry a checksum".into())
}

fn duplicate_checksum_key() -> IoError {
    IoError::Encode(format!(
        "the value already has a {CHECKSUM_KEY:?} field, the name of the checksum entry"
    ))
}

/// The head of encoded CBOR when it is a map: `Some((entries, head length))` for a map
/// of known length, `Some(None)` for one of unknown length; `None` when it is no map.
fn map_head(buf: &[u8]) -> Option<Option<(usize, usize)>> {
    let b0 = *buf.first()?;
    if b0 >> 5 != 5 {
        return None;
    }
    let arg = |k: usize| -> Option<usize> {
        let bytes = buf.get(1..1 + k)?;
        let v = bytes.iter().fold(0u64, |a, &b| (a << 8) | u64::from(b));
        usize::try_from(v).ok()
    };
    Some(match b0 & 0x1f {
        a @ 0..=23 => Some((usize::from(a), 1)),
        24 => Some((arg(1)?, 2)),
        25 => Some((arg(2)?, 3)),
        26 => Some((arg(4)?, 5)),
        27 => Some((arg(8)?, 9)),
        31 => None,
        _ => return None,
    })
}

/// [`encode_cbor_checked`] through a `ciborium::Value` tree: the map's entries with the
/// checksum entry pushed, encoded. The reference the direct encoding must equal byte for
/// byte (`direct_encoding_is_the_value_trees` in the tests), and the path for a map of
/// unknown length.
#[doc(hidden)]
pub fn encode_cbor_checked_via_value<T: Serialize + ?Sized>(value: &T) -> Result<Vec<u8>, IoError> {
    let v = Value::serialized(value).map_err(|e| IoError::Encode(e.to_string()))?;
    let Value::Map(mut entries) = v else {
        return Err(not_map());
    };
    if entries.iter().any(|(k, _)| is_checksum_key(k)) {
        return Err(duplicate_checksum_key());
    }
    entries.push((Value::Text(CHECKSUM_KEY.into()), Value::Bytes(vec![0; 4])));
    let mut buf = to_cbor_bytes(&Value::Map(entries))?;
    let n = buf.len();
    debug_assert_eq!(buf[n - TRAILER_LEN..n - 4], TRAILER_HEAD);
    let crc = crc32fast::hash(&buf[..n - 4]);
    buf[n - 4..].copy_from_slice(&crc.to_be_bytes());
    Ok(buf)
}

fn is_checksum_key(k: &Value) -> bool {
    matches!(k, Value::Text(t) if t == CHECKSUM_KEY)
}

fn damaged(path: &Path, detail: String) -> IoError {
    IoError::Damaged {
        path: path.to_path_buf(),
        detail,
    }
}

/// The raw check, before any decoding: a file that ends in a checksum entry must match it.
/// `true` when it does, `false` when the file does not end in a checksum entry.
fn raw_checksum_ok(bytes: &[u8], path: &Path) -> Result<bool, IoError> {
    let n = bytes.len();
    if n < TRAILER_LEN || bytes[n - TRAILER_LEN..n - 4] != TRAILER_HEAD {
        return Ok(false);
    }
    let stored = u32::from_be_bytes([bytes[n - 4], bytes[n - 3], bytes[n - 2], bytes[n - 1]]);
    let computed = crc32fast::hash(&bytes[..n - 4]);
    if stored != computed {
        return Err(damaged(
            path,
            format!("checksum mismatch (stored crc32 {stored:08x}, contents give {computed:08x})"),
        ));
    }
    Ok(true)
}

/// After the syntax pass: the checksum entry, when the raw check found one, must be the
/// last entry of the top-level map; without one, the file must be a legacy file (written
/// before checksums) whose every top-level field is a field of `T`, so that a damaged
/// checksum key cannot pass a file off as a legacy one.
fn check_checksum_entry<T: DeserializeOwned>(
    entries: &[Entry],
    bytes: &[u8],
    raw_ok: bool,
    path: &Path,
) -> Result<(), IoError> {
    let position = entries
        .iter()
        .position(|e| e.key.as_deref() == Some(CHECKSUM_KEY));
    if raw_ok {
        // its value is the last 5 bytes: the head of 4 bytes (0x44) and the CRC
        let n = bytes.len();
        return match (position, entries.last()) {
            (Some(p), Some(last)) if p + 1 == entries.len() && last.value == (n - 5..n) => Ok(()),
            _ => Err(damaged(
                path,
                "the checksum is not the last entry of the top-level map".into(),
            )),
        };
    }
    if position.is_some() {
        return Err(damaged(path, "its checksum entry is damaged".into()));
    }
    let Some(fields) = struct_fields::<T>() else {
        return Err(damaged(path, "it has no checksum".into()));
    };
    for e in entries {
        match &e.key {
            Some(t) if fields.contains(&t.as_str()) => {}
            _ => {
                let k: Value =
                    ciborium::from_reader(&bytes[e.key_bytes.clone()]).unwrap_or(Value::Null);
                return Err(damaged(
                    path,
                    format!(
                        "it has no checksum and an unknown top-level field {k:?} (or it was written by a newer amorph)"
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The field names of `T` when it deserialises as a struct (serde's derive passes them
/// to `deserialize_struct`), else `None`.
fn struct_fields<T: DeserializeOwned>() -> Option<&'static [&'static str]> {
    use serde::de::{Error as _, Visitor};
    struct Grab<'a>(&'a mut Option<&'static [&'static str]>);
    impl<'de> serde::Deserializer<'de> for Grab<'_> {
        type Error = serde::de::value::Error;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
            Err(Self::Error::custom("field names only"))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _name: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Self::Error> {
            *self.0 = Some(fields);
            Err(Self::Error::custom("field names only"))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes
            byte_buf option unit unit_struct newtype_struct seq tuple tuple_struct map enum
            identifier ignored_any
        }
    }
    let mut fields = None;
    let _ = T::deserialize(Grab(&mut fields));
    fields
}

/// The syntax pass over `bytes` ([`crate::scan::top_level`]): a file that is not one
/// well-formed CBOR item is [`IoError::Corrupt`].
fn syntax(bytes: &[u8], path: &Path) -> Result<Option<Vec<Entry>>, IoError> {
    crate::scan::top_level(bytes).map_err(|detail| IoError::Corrupt {
        path: path.to_path_buf(),
        detail,
    })
}

thread_local! {
    /// Where in the value the last [`Tracked`] decode on this thread failed (`config.r_out`).
    static FAILED_AT: std::cell::RefCell<Option<String>> = const { std::cell::RefCell::new(None) };
}

/// `T`, decoded with serde_path_to_error watching, so that a failure can name the field it
/// happened in; used to decode a failed file once more. (ciborium's deserializer is not
/// public, so the path goes out beside the error, in [`FAILED_AT`].)
struct Tracked<T>(T);

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Tracked<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let mut track = serde_path_to_error::Track::new();
        T::deserialize(serde_path_to_error::Deserializer::new(d, &mut track))
            .map(Tracked)
            .inspect_err(|_| {
                let at = track.path().to_string();
                FAILED_AT.with(|f| *f.borrow_mut() = (at != ".").then_some(at));
            })
    }
}

/// Deserialise `T` straight from `bytes`, which passed [`syntax`]: a value of the wrong
/// shape is [`IoError::Malformed`] (of `kind`), its detail led by the field it is in.
fn shape<T: DeserializeOwned>(bytes: &[u8], path: &Path, kind: String) -> Result<T, IoError> {
    use ciborium::de::Error as E;
    ciborium::from_reader(bytes).map_err(|e| match e {
        E::Semantic(off, msg) => IoError::Malformed {
            path: path.to_path_buf(),
            kind,
            detail: {
                // the failure is decoded once more, watched, for the field it is in
                // (watching every decode costs half again the time of one)
                FAILED_AT.with(|f| f.borrow_mut().take());
                let _ = ciborium::from_reader::<Tracked<T>, _>(bytes);
                let at = FAILED_AT
                    .with(|f| f.borrow_mut().take())
                    .map_or(String::new(), |p| format!("{p}: "));
                match off {
                    Some(off) => format!("{at}{msg} at byte {off}"),
                    None => format!("{at}{msg}"),
                }
            },
        },
        E::Io(io) => IoError::Corrupt {
            path: path.to_path_buf(),
            detail: io.to_string(),
        },
        E::Syntax(off) => IoError::Corrupt {
            path: path.to_path_buf(),
            detail: format!("invalid CBOR syntax at byte {off}"),
        },
        E::RecursionLimitExceeded => IoError::Corrupt {
            path: path.to_path_buf(),
            detail: "nesting too deep".to_string(),
        },
    })
}

/// Read a CBOR file into `T`, verifying its checksum (see the crate docs for files without
/// one). A checksum mismatch is [`IoError::Damaged`]; undecodable CBOR is
/// [`IoError::Corrupt`]; decodable CBOR of the wrong shape is [`IoError::Malformed`] (kind
/// `type_name::<T>()`).
pub fn read_cbor<T: DeserializeOwned>(path: &Path) -> Result<T, IoError> {
    let bytes = read_bytes(path)?;
    if bytes.is_empty() {
        return Err(IoError::Empty {
            path: path.to_path_buf(),
        });
    }
    let raw_ok = raw_checksum_ok(&bytes, path)?;
    if let Some(entries) = syntax(&bytes, path)? {
        check_checksum_entry::<T>(&entries, &bytes, raw_ok, path)?;
    }
    shape(&bytes, path, std::any::type_name::<T>().to_string())
}

/// Decode CBOR `bytes` whose top-level map carries a `magic` = `kind` and a
/// `format_version` = `version` field (like [`ConfigFile`]; checkpoints can use the same
/// scheme), and verify its checksum: the checksum first (any damaged byte is
/// [`IoError::Damaged`]), then the header, before the rest is decoded. `path` names the
/// source in error messages.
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
    let raw_ok = raw_checksum_ok(bytes, path)?;
    let not_ours = |found: String| IoError::NotAmorph {
        path: path.to_path_buf(),
        expected: kind.to_string(),
        found,
    };
    let Some(entries) = syntax(bytes, path)? else {
        return Err(not_ours("the top-level CBOR item is not a map".into()));
    };
    // the header's two fields, decoded alone (the first of a repeated key, as before)
    let field = |name: &str| {
        entries
            .iter()
            .find(|e| e.key.as_deref() == Some(name))
            .and_then(|e| ciborium::from_reader::<Value, _>(&bytes[e.value.clone()]).ok())
    };
    match field("magic").as_ref() {
        Some(Value::Text(m)) if m == kind => {}
        Some(Value::Text(m)) => return Err(not_ours(format!("its magic is {m:?}"))),
        Some(_) => return Err(not_ours("its magic field is not a string".into())),
        None => return Err(not_ours("no magic field".into())),
    }
    let found = match field("format_version") {
        Some(Value::Integer(i)) => u64::try_from(i).ok(),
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
    check_checksum_entry::<T>(&entries, bytes, raw_ok, path)?;
    shape(bytes, path, format!("{kind} version {version}"))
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
    /// Velocities of the mobile disks, one per disk (for molecular dynamics; a relaxed
    /// packing has none). Absent from files that have none, so older files read as `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocities: Option<Vec<DVec2>>,
}

impl ConfigFile {
    /// A file of the current format version.
    pub fn new(config: Config, meta: Metadata) -> Self {
        ConfigFile {
            magic: CONFIG_MAGIC.to_string(),
            format_version: CONFIG_FORMAT_VERSION,
            config,
            meta,
            velocities: None,
        }
    }

    /// The same file carrying `velocities` (one per mobile disk).
    pub fn with_velocities(mut self, velocities: Option<Vec<DVec2>>) -> Self {
        self.velocities = velocities;
        self
    }
}

/// Encode a configuration file (deterministic bytes, with a checksum).
pub fn encode_config(file: &ConfigFile) -> Result<Vec<u8>, IoError> {
    encode_cbor_checked(file)
}

/// Decode and validate a configuration file from `bytes` (`path` names it in errors):
/// checksum, header, the configuration's own validation, the plausibility checks of
/// [`check_config`], and one finite velocity per disk when there are velocities.
pub fn decode_config(bytes: &[u8], path: &Path) -> Result<ConfigFile, IoError> {
    let file: ConfigFile = decode_cbor_versioned(bytes, path, CONFIG_MAGIC, CONFIG_FORMAT_VERSION)?;
    file.config
        .validate()
        .map_err(|error| IoError::InvalidConfig {
            path: path.to_path_buf(),
            error,
        })?;
    check_config(&file.config, &DiskNames::Index).map_err(|what| IoError::Implausible {
        path: path.to_path_buf(),
        what,
    })?;
    if let Some(v) = &file.velocities {
        check_velocities(v, file.config.n(), &DiskNames::Index).map_err(|what| {
            IoError::Implausible {
                path: path.to_path_buf(),
                what,
            }
        })?;
    }
    Ok(file)
}

/// Write a configuration file (atomically; `-` is standard output unless it is a
/// terminal, see [`write_output`]).
pub fn write_config(path: &Path, file: &ConfigFile) -> Result<(), IoError> {
    write_output(path, &encode_config(file)?, true)
}

/// Read and validate a configuration file.
pub fn read_config(path: &Path) -> Result<ConfigFile, IoError> {
    decode_config(&read_bytes(path)?, path)
}
