//! The error type of every reader and writer.

use std::path::{Path, PathBuf};

use amorph_contact::ContactError;

use crate::TOOL_VERSION;
use crate::lammps::ORIGIN_TOL;

/// Errors reading or writing files.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IoError {
    /// The operating system refused a read, write or rename.
    #[error("cannot {action} {}: {error}", path.display())]
    Io {
        /// What was being done ("read", "write", "rename", ...).
        action: &'static str,
        /// The file concerned.
        path: PathBuf,
        /// The operating system's error.
        error: std::io::Error,
    },
    /// The file is empty.
    #[error("{} is empty: neither an amorph configuration nor a LAMMPS data file", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// A CBOR file whose header does not name the expected kind.
    #[error(
        "{} is not an {expected} file ({found}); give a file written by amorph (or a LAMMPS data file)",
        path.display()
    )]
    NotAmorph {
        /// The file.
        path: PathBuf,
        /// The kind (magic string) that was expected.
        expected: String,
        /// What was found instead, in words.
        found: String,
    },
    /// The right kind of file, but a format version this build does not read.
    #[error(
        "{} is an {kind} file of format version {found}, but this build (amorph {TOOL_VERSION}) reads version {supported} only; use the amorph version that wrote it (e.g. to `amorph convert` it to a LAMMPS data file)",
        path.display()
    )]
    UnsupportedVersion {
        /// The file.
        path: PathBuf,
        /// The file kind (magic string).
        kind: String,
        /// The version in the file.
        found: u64,
        /// The version this build reads.
        supported: u32,
    },
    /// Not decodable as CBOR: truncated or damaged.
    #[error(
        "{}: truncated or corrupt CBOR ({detail}); the file is incomplete or damaged, re-generate it",
        path.display()
    )]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What the decoder found.
        detail: String,
    },
    /// Valid CBOR with the right header, but the content does not match the format.
    #[error("{}: the content does not match the {kind} format: {detail}", path.display())]
    Malformed {
        /// The file.
        path: PathBuf,
        /// The expected kind.
        kind: String,
        /// The decoder's complaint.
        detail: String,
    },
    /// The file decodes, but the configuration in it is invalid.
    #[error("{}: invalid configuration: {error}", path.display())]
    InvalidConfig {
        /// The file.
        path: PathBuf,
        /// The contact engine's validation error.
        error: ContactError,
    },
    /// A LAMMPS data file has a line that cannot be read.
    #[error("{}:{line}: {msg}", path.display())]
    Lammps {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0: the file as a whole).
        line: usize,
        /// What is wrong and what to do.
        msg: String,
    },
    /// A LAMMPS data file without an atom at the origin.
    #[error(
        "{}: no atom at the origin (|x| < {ORIGIN_TOL:e}); amorph needs the central disk as an atom at (0, 0, 0) whose diameter is 2·r_in (amorph writes it as atom type 2): add it, or translate the configuration so the central disk sits at the origin",
        path.display()
    )]
    NoCentralDisk {
        /// The file.
        path: PathBuf,
    },
    /// A LAMMPS data file was read without a wall radius.
    #[error(
        "{}: the wall radius r_out is not in this file (a LAMMPS data file does not hold it, and this one has no `r_out = …` note in its title line); pass it to the reader",
        path.display()
    )]
    MissingROut {
        /// The file.
        path: PathBuf,
    },
    /// A CBOR file whose checksum does not match its contents: damaged after writing.
    #[error(
        "{} is damaged: {detail}; its contents are not what amorph wrote. Delete it and make it again (rerun what wrote it; for a run's checkpoint, resuming the run recomputes the deleted stage)",
        path.display()
    )]
    Damaged {
        /// The file.
        path: PathBuf,
        /// What the check found.
        detail: String,
    },
    /// The file decodes, but the configuration in it makes no physical sense (a disk
    /// outside the wall, an absurd diameter, a second central disk, ...).
    #[error("{}: {what}; not a configuration amorph can use", path.display())]
    Implausible {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the disk (LAMMPS: its atom id).
        what: String,
    },
    /// The configuration in a file makes no physical sense with the wall radius the
    /// caller gave the reader in place of the stored one (e.g. the wall cuts through disks).
    #[error(
        "{}: with the wall radius r_out = {r_out} given to the reader: {what}; not a configuration amorph can use",
        path.display()
    )]
    ImplausibleROut {
        /// The file.
        path: PathBuf,
        /// The wall radius given to the reader.
        r_out: f64,
        /// What is wrong, naming the disk.
        what: String,
    },
    /// A CSV table (profile, fitted curves) that cannot be read.
    #[error("{}:{line}: {msg}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0: unknown).
        line: usize,
        /// What is wrong.
        msg: String,
    },
    /// The output path exists and is neither a regular file, a FIFO nor a character
    /// device: it is never replaced.
    #[error(
        "{} is a {kind}; refusing to replace it: give the path of a file (or `-` for standard output)",
        path.display()
    )]
    NotWritable {
        /// The path.
        path: PathBuf,
        /// What it is.
        kind: &'static str,
    },
    /// Binary output (CBOR) to standard output on a terminal.
    #[error(
        "refusing to write binary CBOR to a terminal: redirect standard output (`> FILE`, `| CMD`), give a file name, or write a text format (LAMMPS data or extended XYZ)"
    )]
    BinaryToTerminal,
    /// An extra column of an extended XYZ file is unusable.
    #[error("extended XYZ column {name:?}: {msg}")]
    BadColumn {
        /// The column name.
        name: String,
        /// What is wrong.
        msg: String,
    },
    /// A value could not be encoded (CBOR, or columns of unequal lengths).
    #[error("cannot encode: {0}")]
    Encode(String),
}

pub(crate) fn io_err<'a>(
    action: &'static str,
    path: &'a Path,
) -> impl FnOnce(std::io::Error) -> IoError + 'a {
    move |error| IoError::Io {
        action,
        path: path.to_path_buf(),
        error,
    }
}
