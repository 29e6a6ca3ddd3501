//! `amorph md`: exactly S steps of the paper's damped dynamics (docs/physics.md §2.1).

use std::path::PathBuf;
use std::time::Instant;

use amorph_contact::observe;
use amorph_dynamics::{Dem, DemParams};
use amorph_io::{Metadata, TOOL_VERSION};
use anyhow::Context;

use super::common::{self, FormatArg, WallReffArg};
use super::dynamics::DemArgs;

/// Arguments of `amorph md`.
#[derive(clap::Args, Debug)]
pub struct MdArgs {
    /// Input configuration (amorph CBOR or LAMMPS data file). Velocities stored in it (a
    /// CBOR `velocities` field or a LAMMPS `Velocities` section) are the start; else rest.
    #[arg(value_name = "IN")]
    pub input: PathBuf,
    /// Output: CBOR with velocities (`.cbor` or no extension), or a LAMMPS data file with a
    /// `Velocities` section (`.data`/`.lmp`), or extended XYZ (`.xyz`, for OVITO); another
    /// extension is refused unless --to is given. Written atomically.
    #[arg(short, long, value_name = "OUT")]
    pub output: PathBuf,
    /// Output format, overriding the extension.
    #[arg(long, value_enum)]
    pub to: Option<FormatArg>,
    /// Number of steps to run (exactly).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub steps: u64,
    #[command(flatten)]
    pub dem: DemArgs,
    /// Set the central disk's radius first (an inflation or deflation).
    #[arg(long, value_name = "R", allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub r_in: Option<f64>,
    /// Wall radius: required for LAMMPS data files (unless written by amorph).
    #[arg(long, value_name = "R", allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub r_out: Option<f64>,
    /// Effective radius at the outer wall [default: the file's, else flat].
    #[arg(long, value_enum)]
    pub wall_reff: Option<WallReffArg>,
    /// No progress output and no summary.
    #[arg(short, long)]
    pub quiet: bool,
}

/// Run `amorph md`.
pub fn run(args: &MdArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let params = args.dem.apply(DemParams::default())?;
    let loaded = common::load(&args.input, args.r_out)?;
    let contact = common::contact_params(loaded.meta.as_ref(), args.wall_reff);
    let format = common::output_format(&args.output, args.to)?;
    common::check_output(&args.output)?;
    let mut cfg = loaded.config;
    if let Some(r) = args.r_in {
        cfg.r_in = r;
        cfg.validate()
            .with_context(|| format!("with --r-in {r}, {}", args.input.display()))?;
    }
    let (before, _) =
        observe(&cfg, contact).with_context(|| format!("evaluating {}", args.input.display()))?;
    let mut dem = Dem::new(&cfg, contact, params)?;
    if let Some(v) = &loaded.velocities {
        dem.set_velocities(v)
            .with_context(|| format!("velocities of {}", args.input.display()))?;
    }
    let quiet = args.quiet;
    let mut last = Instant::now();
    let rep = dem
        .run(&mut cfg, args.steps, &mut |p| {
            if !quiet && last.elapsed().as_secs_f64() > 5.0 {
                eprintln!(
                    "md: step {}/{}, E {:.6e}, KE {:.3e}, F_max {:.3e}",
                    p.step, args.steps, p.energy, p.kinetic_energy, p.f_max
                );
                last = Instant::now();
            }
        })
        .map_err(|e| {
            anyhow::anyhow!(
                "damped dynamics of {} failed, nothing written: {e}",
                args.input.display()
            )
        })?;
    let mut meta = loaded.meta.unwrap_or_else(|| {
        let mut m = Metadata::new();
        m.provenance
            .insert("source".into(), args.input.display().to_string());
        m
    });
    meta.contact = Some(contact);
    meta.created_by = Some(format!("amorph {TOOL_VERSION}"));
    meta.provenance.insert("md".into(), common::command_line());
    common::write_with(&args.output, format, &cfg, &meta, Some(dem.velocities()))?;
    if !quiet {
        eprintln!(
            "md N = {}: {} steps of dt {:e} (γ_n {}, γ_v {}{}); E {:.6e} -> {:.6e}, kinetic energy {:.6e}, dissipated {:.6e} (dashpots) + {:.6e} (viscous); F_max {:.3e} (elastic), {:.3e} (total); {:.2} s; wrote {} ({})",
            cfg.n(),
            rep.steps,
            params.dt,
            params.gamma_n,
            params.gamma_viscous,
            if params.limit_damping {
                ", limit_damping"
            } else {
                ""
            },
            before.energy,
            rep.energy,
            rep.kinetic_energy,
            rep.dissipated_normal,
            rep.dissipated_viscous,
            rep.f_max,
            rep.f_max_total,
            t0.elapsed().as_secs_f64(),
            args.output.display(),
            common::format_name(format)
        );
    }
    Ok(())
}
