//! `amorph profile`: evaluate the screened-elasticity solution and print it as CSV.

use amorph_continuum::{Bc, Chirality, Params, Solution, ThetaBc};
use anyhow::Context;

use super::common;

/// Arguments of `amorph profile`.
#[derive(clap::Args, Debug)]
#[command(group(clap::ArgGroup::new("where").required(true).args(["points", "r"])))]
pub struct ProfileArgs {
    /// Even screening κe ≥ 0.
    #[arg(long, allow_hyphen_values = true)]
    pub kappa_e: f64,
    /// Odd screening κo ≥ 0.
    #[arg(long, allow_hyphen_values = true)]
    pub kappa_o: f64,
    /// Chirality s of the odd term: 1 or -1.
    #[arg(long, allow_hyphen_values = true, default_value_t = 1)]
    pub chirality: i32,
    /// λ̃ = λ/μ > -1.
    #[arg(long = "lambda", allow_hyphen_values = true)]
    pub lambda: f64,
    /// The annulus and the imposed inflation.
    #[command(flatten)]
    pub geometry: super::common::GeometryArgs,
    /// Tangential condition at r_in: dirichlet (d_θ = 0) or free (σ_rθ = 0).
    #[arg(long, default_value = "free")]
    pub bc_theta_in: String,
    /// Tangential condition at r_out: dirichlet or free.
    #[arg(long, default_value = "free")]
    pub bc_theta_out: String,
    /// Number of equally spaced radii from r_in to r_out (inclusive).
    #[arg(long)]
    pub points: Option<usize>,
    /// Explicit radii, comma separated.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub r: Option<Vec<f64>>,
}

/// Run `amorph profile`.
pub fn run(args: &ProfileArgs) -> anyhow::Result<()> {
    let chirality = Chirality::from_sign(args.chirality).context("--chirality")?;
    let params = Params {
        kappa_e: args.kappa_e,
        kappa_o: args.kappa_o,
        chirality,
        lambda: args.lambda,
    };
    let geom = args.geometry.geometry()?;
    let bc = Bc {
        inner: args
            .bc_theta_in
            .parse::<ThetaBc>()
            .context("--bc-theta-in")?,
        outer: args
            .bc_theta_out
            .parse::<ThetaBc>()
            .context("--bc-theta-out")?,
    };
    let sol =
        Solution::new(&params, &geom, bc).context("cannot solve the boundary-value problem")?;
    if let Some(n) = args.points {
        // the radii are held in memory, 8 bytes each
        common::check_memory(&format!("--points {n}"), n as f64 * 8.0)?;
    }
    let radii: Vec<f64> = match (&args.r, args.points) {
        (Some(r), _) => r.clone(),
        (None, Some(0)) => anyhow::bail!("--points must be at least 1"),
        (None, Some(1)) => vec![geom.r_in],
        (None, Some(n)) => (0..n)
            .map(|i| geom.r_in + (geom.r_out - geom.r_in) * i as f64 / (n - 1) as f64)
            .collect(),
        (None, None) => anyhow::bail!("give --points N or --r R1,R2,..."),
    };
    let mut out = csv::Writer::from_writer(std::io::stdout().lock());
    out.write_record(["r", "d_r", "d_theta", "sigma_rr", "sigma_tt", "sigma_rt"])?;
    for &r in &radii {
        let p = sol
            .try_eval(r)
            .with_context(|| format!("evaluating at r = {r}"))?;
        out.write_record(
            [p.r, p.d_r, p.d_theta, p.sigma_rr, p.sigma_tt, p.sigma_rt].map(|v| format!("{v:?}")),
        )?;
    }
    out.flush()?;
    Ok(())
}
