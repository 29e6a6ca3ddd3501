//! `amorph fit`: fit κe, κo, chirality and λ̃ to a measured profile; print the fit as JSON.

use amorph_continuum::{BcChoice, FitOptions, Profile, fit};
use anyhow::Context;

use super::common;

/// Arguments of `amorph fit`.
#[derive(clap::Args, Debug)]
pub struct FitArgs {
    /// CSV file with the header `r,d_r,d_theta,err_r,err_theta,count`.
    pub profile: std::path::PathBuf,
    /// The annulus and the imposed inflation.
    #[command(flatten)]
    pub geometry: super::common::GeometryArgs,
    /// Tangential boundary conditions: `best` (try all four, keep the best χ²), `free`,
    /// `dirichlet`, or `INNER,OUTER` (e.g. `dirichlet,free`).
    #[arg(long, default_value = "best")]
    pub bc: String,
    /// Upper end of the κ grid of the global search.
    #[arg(long, default_value_t = FitOptions::default().kappa_max, allow_negative_numbers = true)]
    pub kappa_max: f64,
    /// Grid points along κe of the global search (κo gets 2·N − 1) [default: 9].
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub n_kappa: Option<usize>,
}

fn parse_bc(s: &str) -> anyhow::Result<BcChoice> {
    // the run file's `[fit] bc` takes the same spellings (amorph-continuum owns them)
    s.parse::<BcChoice>()
        .map_err(|e| anyhow::anyhow!("--bc {s:?}: {e}"))
}

/// Read a profile CSV (header `r,d_r,d_theta,err_r,err_theta,count`, any column order).
pub fn read_profile(path: &std::path::Path) -> anyhow::Result<Profile> {
    // amorph-io owns the format; its errors name the file and the line
    Ok(amorph_io::read_profile_csv(path)?)
}

/// Run `amorph fit`.
pub fn run(args: &FitArgs) -> anyhow::Result<()> {
    let geom = args.geometry.geometry()?;
    let profile = read_profile(&args.profile)?;
    let opts = FitOptions {
        bc: parse_bc(&args.bc)?,
        kappa_max: args.kappa_max,
        n_kappa: args.n_kappa.unwrap_or(FitOptions::default().n_kappa),
        ..FitOptions::default()
    };
    opts.validate()
        .map_err(|e| anyhow::anyhow!("{e} (flags --kappa-max, --n-kappa)"))?;
    // the global grid holds n_kappa (2 n_kappa − 1) n_lambda points of 32 bytes
    let nk = opts.n_kappa as f64;
    common::check_memory(
        &format!(
            "--n-kappa {}: a grid of {:.3e} points",
            opts.n_kappa,
            nk * (2.0 * nk - 1.0) * opts.n_lambda as f64
        ),
        nk * (2.0 * nk - 1.0) * opts.n_lambda as f64 * 32.0,
    )?;
    let result = fit(&profile, &geom, &opts)
        .with_context(|| format!("fitting {}", args.profile.display()))?;
    println!("{}", serde_json::to_string_pretty(&result)?);
    Ok(())
}
