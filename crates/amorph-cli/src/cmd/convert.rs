//! `amorph convert`: between amorph CBOR and LAMMPS data files, and to extended XYZ.

use std::path::PathBuf;

use amorph_io::{Format, Metadata};

use super::common::{self, FormatArg};

/// Arguments of `amorph convert`.
#[derive(clap::Args, Debug)]
pub struct ConvertArgs {
    /// Input configuration (amorph CBOR or LAMMPS data file, detected by content).
    #[arg(value_name = "IN")]
    pub input: PathBuf,
    /// Output file; the format follows the extension (`.cbor`, `.data`/`.lmp` for LAMMPS,
    /// `.xyz` for extended XYZ) unless --to is given. Written atomically; `-` is standard
    /// output (give --to; CBOR only when standard output is not a terminal). Velocities in
    /// the input are kept.
    #[arg(value_name = "OUT")]
    pub output: PathBuf,
    /// Output format, overriding the extension.
    #[arg(long, value_enum)]
    pub to: Option<FormatArg>,
    /// Wall radius: required for LAMMPS data files (unless written by amorph); for CBOR
    /// input it replaces the stored one (positions are not rescaled).
    #[arg(long, value_name = "R", allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub r_out: Option<f64>,
}

/// Run `amorph convert`.
pub fn run(args: &ConvertArgs) -> anyhow::Result<()> {
    let format = match args.to {
        Some(f) => Format::from(f),
        None => Format::from_extension(&args.output).ok_or_else(|| {
            anyhow::anyhow!(
                "cannot tell the output format of {}: use the extension .cbor, .data, .lmp or .xyz, or --to lammps|cbor|xyz",
                args.output.display()
            )
        })?,
    };
    let loaded = common::load(&args.input, args.r_out)?;
    let meta = loaded.meta.unwrap_or_else(|| {
        let mut m = Metadata::new();
        m.provenance.insert(
            "converted_from".into(),
            format!(
                "{} ({})",
                args.input.display(),
                common::format_name(loaded.format)
            ),
        );
        m
    });
    common::write_with(
        &args.output,
        format,
        &loaded.config,
        &meta,
        loaded.velocities.as_deref(),
    )
}
