//! # amorph-io: amorph's file formats
//!
//! Everything that reads or writes a file of amorph's: amorph's CBOR configuration files and
//! the versioned CBOR envelope of checkpoints, LAMMPS data files, atomic writes. The library
//! crates below it (contact, fire, packing, continuum, dissipation) do no I/O.
//!
//!
//! ## amorph configuration files (CBOR)
//! A [`ConfigFile`] is a CBOR map with a header — `magic` = [`CONFIG_MAGIC`] and
//! `format_version` = [`CONFIG_FORMAT_VERSION`] — the [`Config`] (positions, radii, r_in,
//! r_out) and [`Metadata`] (seed, target, contact parameters, the tool version, free-form
//! provenance). Reading checks the header *before* decoding the rest, so a file of another
//! kind or version gets an error that says so instead of a confusing field mismatch.
//! Encoding is deterministic: write → read → write reproduces the same bytes (floats are
//! stored exactly, maps in declaration order, provenance in a `BTreeMap`).
//!
//! ## LAMMPS data files (`atom_style sphere`)
//! [`format_lammps_data`] writes a file that LAMMPS reads with `read_data` (2D: use
//! `dimension 2`, `boundary f f p`, `atom_style sphere`):
//! - atom type 1 = the mobile disks, ids 1..=N in configuration order; atom type 2 = the
//!   central disk, id N+1, at the origin (fix it in LAMMPS, e.g. exclude it from the
//!   integration group or `fix setforce 0 0 0`);
//! - box −r_out..r_out in x and y (the wall's bounding box), −0.5..0.5 in z, z = 0,
//!   image flags 0;
//! - floats in Rust's shortest round-trip representation, so write → read is bitwise.
//!
//! **Masses.** LAMMPS's `read_data` for `atom_style sphere` sets each atom's mass to
//! `density · (4/3)π r³` (r = diameter/2) — the sphere volume, also under `dimension 2`
//! (AtomVecSphere::data_atom_post; disks in 2D are still treated as spheres, see the
//! `dimension` command's docs). The model gives every disk mass 1 (physics.md §1), so the
//! writer sets `density = 3 / (4π r³)` per atom, giving mass 1 to round-off (the central
//! disk too; it does not move). The reader ignores the density: masses play no role in
//! energy minimisation, and amorph's model has unit masses by definition.
//!
//! **Wall radius.** r_out is not part of the LAMMPS format (the wall is a `fix
//! wall/gran/region` in the input script). Readers take it from the caller (`--r-out`);
//! failing that, from an `r_out = …` note in the title line, which [`format_lammps_data`]
//! writes so that amorph → LAMMPS → amorph is lossless; failing that, an error.
//!
//! ## Atomic writes
//! [`write_atomic`] writes to a fresh temporary file in the target's directory, fsyncs it,
//! renames it over the target and fsyncs the directory: readers see the old file or the new
//! one, never a half-written one, and an interrupted run leaves at most a hidden
//! `.NAME.*.tmp` file behind (never a truncated target).

mod any;
mod atomic;
mod cbor;
mod check;
mod error;
mod lammps;
mod profile;
mod xyz;

pub use any::{Format, Loaded, read_any, write_any, write_any_with};
pub use atomic::{is_stdout, write_atomic, write_output};
pub use cbor::{
    CHECKSUM_KEY, CONFIG_FORMAT_VERSION, CONFIG_MAGIC, ConfigFile, Metadata, decode_cbor_versioned,
    decode_config, encode_cbor_checked, encode_config, read_cbor, read_cbor_versioned, read_config,
    to_cbor_bytes, write_cbor_atomic, write_config,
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
