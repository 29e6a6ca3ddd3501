//! `amorph relax`: relax a configuration to F_max < f_tol (physics.md §2).

use std::path::PathBuf;
use std::time::Instant;

use amorph_contact::observe;
use amorph_io::{Metadata, TOOL_VERSION};
use amorph_packing::{Dynamics, relax_dynamics};
use anyhow::Context;

use super::common::{self, FormatArg, ProgressSink, WallReffArg};

/// Arguments of `amorph relax`.
#[derive(clap::Args, Debug)]
pub struct RelaxArgs {
    /// Input configuration (amorph CBOR or LAMMPS data file, detected by content).
    #[arg(value_name = "IN")]
    pub input: PathBuf,
    /// Output file: `.cbor` (or no extension) CBOR, `.data`/`.lmp` a LAMMPS data file,
    /// `.xyz` extended XYZ; another extension is refused unless --to is given. Written
    /// atomically; may be the input file.
    #[arg(short, long, value_name = "OUT")]
    pub output: PathBuf,
    /// Output format, overriding the extension.
    #[arg(long, value_enum)]
    pub to: Option<FormatArg>,
    /// Force tolerance: relaxed when every disk's force is below it.
    #[arg(long, value_name = "F", default_value_t = 1e-6, allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub f_tol: f64,
    /// FIRE step budget [default: 1000000].
    #[arg(long, value_name = "STEPS", value_parser = clap::value_parser!(u64).range(1..), allow_negative_numbers = true)]
    pub max_steps: Option<u64>,
    /// `--adaptive-dt-max[=FRACTION]`.
    #[command(flatten)]
    pub adaptive: common::AdaptiveDtArg,
    /// Wall radius: required for LAMMPS data files (unless written by amorph); for CBOR
    /// input it replaces the stored one (positions are not rescaled).
    #[arg(long, value_name = "R", allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub r_out: Option<f64>,
    /// Move the wall to R before relaxing and scale every disk's position with it about
    /// the centre (an affine compression or dilation; radii and r_in unchanged), e.g. to
    /// measure the bulk modulus K = −A dP/dA from two relaxations.
    #[arg(long, value_name = "R", conflicts_with = "r_out", allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub scale_to: Option<f64>,
    /// Effective radius at the outer wall [default: the file's, else flat].
    #[arg(long, value_enum)]
    pub wall_reff: Option<WallReffArg>,
    /// The relaxation: FIRE (default) or damped dynamics (`--dynamics dem`).
    #[command(flatten)]
    pub dynamics: super::dynamics::DynamicsArgs,
    /// No progress output and no summary.
    #[arg(short, long)]
    pub quiet: bool,
}

/// Run `amorph relax`.
pub fn run(args: &RelaxArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let dynamics = args.dynamics.apply(Dynamics::Fire)?;
    let loaded = common::load(&args.input, args.r_out)?;
    let contact = common::contact_params(loaded.meta.as_ref(), args.wall_reff);
    let fire = common::fire_params(args.f_tol, args.max_steps, &args.adaptive);
    let format = common::output_format(&args.output, args.to)?;
    common::check_output(&args.output)?;
    let mut cfg = loaded.config;
    if let Some(r) = args.scale_to {
        anyhow::ensure!(
            r > cfg.r_in,
            "--scale-to {r}: the wall must stay outside the central disk (r_in = {}); give a radius above it",
            cfg.r_in
        );
        cfg.rescale_to(r);
    }
    let (before, _) =
        observe(&cfg, contact).with_context(|| format!("evaluating {}", args.input.display()))?;
    let mut progress = ProgressSink::new(args.quiet);
    let report = relax_dynamics(&mut cfg, contact, &fire, &dynamics, "relax", &mut |p| {
        progress.update(p)
    })
    .map(|(r, _)| r);
    progress.finish();
    let report = report.map_err(|e| {
        anyhow::anyhow!(
            "relaxing {} failed, nothing written: {e}{}",
            args.input.display(),
            common::relax_advice(&e)
        )
    })?;
    let (after, _) = observe(&cfg, contact)?;
    let mut meta = loaded.meta.unwrap_or_else(|| {
        let mut m = Metadata::new();
        m.provenance
            .insert("source".into(), args.input.display().to_string());
        m
    });
    meta.contact = Some(contact);
    meta.f_tol = Some(args.f_tol);
    meta.created_by = Some(format!("amorph {TOOL_VERSION}"));
    meta.provenance
        .insert("relax".into(), common::command_line());
    common::write(&args.output, format, &cfg, &meta)?;
    if !args.quiet {
        eprintln!(
            "relaxed N = {} with {}: F_max {:.3e} -> {:.3e}, E {:.6e} -> {:.6e}, P = {:.6e}, Φ = {:.6}; {} FIRE steps{}, {:.2} s wall; wrote {} ({})",
            after.n,
            super::dynamics::describe(&dynamics),
            before.f_max,
            after.f_max,
            before.energy,
            after.energy,
            after.pressure,
            after.phi,
            report.fire.as_ref().map_or(0, |f| f.steps),
            report.dem.map_or(String::new(), |d| format!(
                " after {} damped steps (kinetic energy at stop {:.3e}, dissipated {:.6e} by dashpots + {:.6e} viscous)",
                d.steps, d.kinetic_energy, d.dissipated_normal, d.dissipated_viscous
            )),
            t0.elapsed().as_secs_f64(),
            args.output.display(),
            common::format_name(format)
        );
    }
    Ok(())
}
