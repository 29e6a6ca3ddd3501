//! # amorph-io: amorph's file formats
//!
//! Everything that reads or writes one of amorph's files, in one crate: the CLI and xtask
//! depend on it for files, amorph-cycle for its checkpoints and outputs; the library crates
//! below (contact, fire, packing, continuum, dissipation) do no I/O. Modules by job:
//! `cbor` (configuration files, the versioned checkpoint envelope, checksums), `lammps`
//! (LAMMPS data files), `xyz` (extended XYZ output), `profile` (the cycle's CSV tables),
//! `atomic` (how files are written), `check` (plausibility), `error` ([`IoError`]).
//!
//! ## Invariants
//! - **Nothing half-written, nothing replaced that is not a file**: see *Writing* below.
//! - **Damage is detected**: every CBOR file amorph writes carries a CRC-32 of all its
//!   bytes; a damaged byte anywhere is refused ([`IoError::Damaged`], naming the file and
//!   saying to delete and re-create it), never decoded into wrong numbers.
//! - **What is read makes sense**: every configuration a reader returns passed
//!   `Config::validate` and [`check_config`] (each disk's centre inside the annulus, its
//!   diameter positive, finite and no wider than r_out − r_in) and, with velocities, one
//!   finite velocity per disk; the error names the disk (its atom id for LAMMPS files).
//! - **Readers are bounded**: nothing is pre-allocated from a count a file claims; memory
//!   follows the file's length, and no input makes a reader panic (property tests).
//! - **Round trips are exact**: floats are written in Rust's shortest round-trip form
//!   (text) or exactly (CBOR), so write → read is bitwise and write → read → write gives
//!   the same bytes.
//!
//! ## amorph configuration files (CBOR)
//! A [`ConfigFile`] is a CBOR map with a header — `magic` = [`CONFIG_MAGIC`] and
//! `format_version` = [`CONFIG_FORMAT_VERSION`] — the [`Config`](amorph_contact::Config) (positions, radii, r_in,
//! r_out), [`Metadata`] (seed, target, contact parameters, the tool version, free-form
//! provenance), optional `velocities` (one per mobile disk; absent, not null, when there
//! are none) and, last, the checksum. Reading checks the checksum, then the header,
//! *before* decoding the rest, so a damaged file says it is damaged and a file of another
//! kind or version says so, instead of a confusing field mismatch. Encoding is
//! deterministic (maps in declaration order, provenance in a `BTreeMap`).
//!
//! Checkpoints use the same envelope ([`write_cbor_atomic`], [`read_cbor_versioned`]):
//! any struct with `magic` and `format_version` fields.
//!
//! **Checksum.** The last entry of the top-level map is `"crc32"` → a 4-byte string, the
//! CRC-32 (IEEE, big-endian) of every byte of the file before those 4 bytes, so it covers
//! the header, every key and every value; CRC-32 detects every error within 32
//! consecutive bits, so a single damaged byte is always caught. The check runs on the raw
//! bytes before anything is decoded. **Files without a checksum** (written before it
//! existed; the format version did not change, since the entry is an addition older
//! builds ignore) are still read — runs under way and packings made earlier stay usable —
//! but only if every top-level field is one the target type knows: a file whose checksum
//! entry was damaged (e.g. its key) is thereby refused rather than taken for an old one.
//! Such old files are only as safe as they were; rewriting them (`amorph convert a.cbor
//! b.cbor`) adds the checksum.
//!
//! **No tree of the whole file in memory.** A value is encoded straight into bytes and
//! the map's head rewritten to count the checksum entry; a file is read by a syntax pass
//! over its bytes (module `scan`: every item well formed, text UTF-8, nesting within
//! ciborium's limit, nothing trailing; the top-level keys and where their values lie),
//! the header decoded alone, then the value decoded straight from the bytes. The bytes
//! are those of building the whole map as a `ciborium::Value` and encoding it, the way
//! files were written until 2026-12-25 ([`encode_cbor_checked_via_value`], the tests'
//! reference), and the syntax pass refuses what ciborium's `Value` decoder refused (a
//! property test on damaged files). The tree took about seven times the memory of the
//! numbers it held: a snapshot of 10⁶ disks added 550 MB to a run's peak
//! (docs/performance.md). A value of the wrong shape is decoded once more with
//! serde_path_to_error watching, so that its error names the field it is in
//! (`config.r_out: invalid type: string, expected float`).
//!
//! ## LAMMPS data files (`atom_style sphere`)
//! [`format_lammps_data`] writes a file that LAMMPS reads with `read_data` (2D: use
//! `dimension 2`, `boundary f f p`, `atom_style sphere`):
//! - atom type 1 = the mobile disks, ids 1..=N in configuration order; atom type 2 = the
//!   central disk, id N+1, at the origin (fix it in LAMMPS, e.g. exclude it from the
//!   integration group or `fix setforce 0 0 0`);
//! - box −r_out..r_out in x and y (the wall's bounding box), −0.5..0.5 in z, z = 0,
//!   image flags 0;
//! - with velocities ([`format_lammps_data_with`]), a `Velocities` section, `id vx vy 0 0
//!   0 0` (atom_style sphere's `id vx vy vz ωx ωy ωz`), the central disk at rest.
//!
//! The reader takes any header keywords, comments, sections in any order (unknown ones
//! skipped) and atoms in any id order (sorted by id). It refuses types other than 1 and 2,
//! a type-2 atom off the origin, a second central disk, and, through [`check_config`],
//! implausible disks, each by atom id. A `Velocities` section must have one line per atom
//! (as LAMMPS requires); the central disk's velocity and all angular velocities are
//! dropped (the disks are frictionless, the central disk is fixed).
//!
//! **Masses.** LAMMPS's `read_data` for `atom_style sphere` sets each atom's mass to
//! `density · (4/3)π r³` (r = diameter/2) — the sphere volume, also under `dimension 2`
//! (AtomVecSphere::data_atom_post; disks in 2D are still treated as spheres, see the
//! `dimension` command's docs). The model gives every disk mass 1 (physics.md §1), so the
//! writer sets `density = 3 / (4π r³)` per atom, giving mass 1 to round-off (the central
//! disk too; it does not move). The reader ignores the density: amorph's model has unit
//! masses by definition.
//!
//! **Wall radius.** r_out is not part of the LAMMPS format (the wall is a `fix
//! wall/gran/region` in the input script). Readers take it from the caller (the `r_out` argument);
//! failing that, from an `r_out = …` note in the title line, which [`format_lammps_data`]
//! writes so that amorph → LAMMPS → amorph is lossless; failing that, an error.
//!
//! ## Extended XYZ (output only)
//! [`format_xyz`] writes one frame for OVITO and other viewers: species (`1` mobile, `2`
//! central disk), position, radius and any named per-disk columns ([`XyzColumn`]:
//! scalars, 2-vectors written as 3-vectors, integers), with `Lattice`, `Origin`, `pbc` and
//! `Properties=species:S:1:pos:R:3:radius:R:1:…` in the comment line. amorph does not
//! read XYZ (no wall radius, no metadata); [`read_any`] says so.
//!
//! ## CSV tables
//! The cycle's angle-averaged profiles (`r,d_r,d_theta,err_r,err_theta,count`, the input of
//! `amorph fit`) and fitted curves (`r,d1_r_fit,d1_theta_fit,d2_r_fit,d2_theta_fit,
//! d_r_elastic`) are written and read only here ([`write_profile_csv`],
//! [`read_profile_csv`], [`write_fit_curves_csv`], [`read_fit_curves_csv`]); readers find
//! columns by name.
//!
//! ## Writing
//! [`write_atomic`] never leaves a half-written file: a regular file (or a new path) is
//! written to a fresh temporary file in the target's directory, fsynced, renamed over the
//! target, and the directory fsynced — readers see the old file or the new one, and an
//! interrupted run leaves at most a hidden `.NAME.*.tmp` file behind. It never replaces
//! what is not a regular file: a FIFO or a character device (`/dev/stdout`, a named pipe)
//! is written through, a symbolic link to a file keeps being a link (the file it names is
//! replaced), a directory or other special file is an error. [`write_output`] adds `-` for
//! standard output, which the format writers all accept. **Binary CBOR to `-`** is
//! written when standard output is a pipe or a file and refused on a terminal
//! ([`IoError::BinaryToTerminal`]), where it could only garble the screen; text formats go
//! to a terminal as well.

mod any;
mod atomic;
mod cbor;
mod check;
mod error;
mod lammps;
mod profile;
mod scan;
mod xyz;

// the types of this crate's signatures, so a user needs no other crate for them
pub use amorph_contact::{Config, ContactParams, DVec2};
pub use amorph_continuum::Profile;
pub use amorph_packing::Target;

pub use any::{Format, Loaded, read_any, write_any, write_any_with};
pub use atomic::{is_stdout, is_temporary_name, write_atomic, write_output};
pub use cbor::{
    CHECKSUM_KEY, CONFIG_FORMAT_VERSION, CONFIG_MAGIC, ConfigFile, Metadata, decode_cbor_versioned,
    decode_config, encode_cbor_checked, encode_cbor_checked_via_value, encode_config, read_cbor,
    read_cbor_versioned, read_config, to_cbor_bytes, write_cbor_atomic, write_config,
};
pub use check::{DiskNames, check_config, check_velocities};
pub use error::IoError;
pub use lammps::{
    CENTRAL_TYPE, LammpsData, MOBILE_TYPE, ORIGIN_TOL, format_lammps_data, format_lammps_data_with,
    parse_lammps_data, read_lammps_data, unit_mass_density, write_lammps_data,
    write_lammps_data_with,
};
pub use profile::{
    FIT_CURVE_COLUMNS, FitCurves, PROFILE_COLUMNS, format_fit_curves_csv, format_profile_csv,
    parse_fit_curves_csv, parse_profile_csv, read_fit_curves_csv, read_profile_csv,
    write_fit_curves_csv, write_profile_csv,
};
pub use xyz::{XyzColumn, XyzData, format_xyz, write_xyz};

/// Version of the crate that writes files (recorded in [`Metadata::created_by`]).
pub const TOOL_VERSION: &str = env!("CARGO_PKG_VERSION");
