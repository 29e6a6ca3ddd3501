//! `amorph pack`: make a relaxed packing (physics.md §3, steps 1–2).

use std::path::PathBuf;
use std::time::Instant;

use amorph_contact::ContactParams;
use amorph_io::Metadata;
use amorph_packing::{PackParams, Target, pack};

use super::common::{self, FormatArg, ProgressSink, WallReffArg};

/// The state to relax to: exactly one of a pressure, a packing fraction or a wall radius.
#[derive(clap::Args, Debug)]
#[group(required = true, multiple = false)]
pub struct TargetArgs {
    /// Target virial pressure P (the wall radius is searched for).
    #[arg(long, value_name = "P", allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub pressure: Option<f64>,
    /// Target packing fraction Φ, in (0, 1) (fixed wall radius).
    #[arg(long, value_name = "PHI", allow_negative_numbers = true, value_parser = common::unit_fraction)]
    pub phi: Option<f64>,
    /// Fixed wall radius r_out.
    #[arg(long, value_name = "R", allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub r_out: Option<f64>,
}

/// Arguments of `amorph pack`.
#[derive(clap::Args, Debug)]
pub struct PackArgs {
    /// Number of mobile disks (half R1 = 0.45, half R2 = 0.65).
    #[arg(long, value_name = "N", allow_negative_numbers = true, value_parser = common::at_least_one)]
    pub n: usize,
    /// What to relax to.
    #[command(flatten)]
    pub target: TargetArgs,
    /// Seed of the random placement.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub seed: u64,
    /// Output file: `.cbor` (or no extension) CBOR, `.data`/`.lmp` a LAMMPS data file,
    /// `.xyz` extended XYZ; another extension is refused unless --to is given. Written
    /// atomically.
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    /// Output format, overriding the extension.
    #[arg(long, value_enum)]
    pub to: Option<FormatArg>,
    /// Relative tolerance of the pressure search, |P − P_target| ≤ tol·P_target
    /// (with --pressure only) [default: 0.01].
    #[arg(long, value_name = "TOL", conflicts_with_all = ["phi", "r_out"], allow_negative_numbers = true, value_parser = common::unit_fraction)]
    pub pressure_tol: Option<f64>,
    /// Force tolerance: relaxed when every disk's force is below it.
    #[arg(long, value_name = "F", default_value_t = 1e-6, allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub f_tol: f64,
    /// FIRE step budget per relaxation [default: 1000000].
    #[arg(long, value_name = "STEPS", value_parser = clap::value_parser!(u64).range(1..), allow_negative_numbers = true)]
    pub max_steps: Option<u64>,
    /// `--adaptive-dt-max[=FRACTION]`.
    #[command(flatten)]
    pub adaptive: common::AdaptiveDtArg,
    /// FIRE's N_delay (downhill steps before the time step grows, default 20): 5 took a
    /// median 0.79 (0.62–1.05, 4 seeds) of the default's force evaluations to prepare
    /// N = 80,000 at P = 0.41 with --adaptive-dt-max (docs/performance.md); another
    /// trajectory, so another packing.
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u32).range(1..))]
    pub n_delay: Option<u32>,
    /// FIRE restarts by regions of K consecutive disks (compact patches of the packing's
    /// spatial order): on an uphill step only the regions going uphill stop, the rest
    /// keep their velocity. 1024 took a median 0.68 (0.53–0.71, 4 seeds) of the default's
    /// force evaluations to prepare N = 80,000 at P = 0.41 with --adaptive-dt-max
    /// (docs/performance.md); another trajectory, so another packing [default: FIRE
    /// 2.0's global restart].
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u32).range(1..))]
    pub restart_region: Option<u32>,
    /// Radius of the central disk.
    #[arg(long, value_name = "R", default_value_t = 0.65, allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub r_in: f64,
    /// Effective radius at the outer wall.
    #[arg(long, value_enum, default_value_t = WallReffArg::Flat)]
    pub wall_reff: WallReffArg,
    /// How the random placement is relaxed: FIRE (default) or the paper's damped dynamics
    /// (`--dynamics dem`, with a fixed --r-out or --phi; the pressure search uses FIRE).
    #[command(flatten)]
    pub dynamics: super::dynamics::DynamicsArgs,
    /// Stepwise compression, annealing, the wall's stiffness.
    #[command(flatten)]
    pub prep: super::prep::PrepArgs,
    /// Continue an interrupted preparation from its partial file, `OUTPUT.partial.cbor`:
    /// a preparation keeps its state there every `AMORPH_SNAPSHOT_SECS` seconds (default
    /// 300) and removes it when done, so a killed one resumes where it was, to the same
    /// packing. Without --resume a partial file left behind is an error, not overwritten.
    #[arg(long)]
    pub resume: bool,
    /// No progress output and no summary.
    #[arg(short, long)]
    pub quiet: bool,
}

/// Where `amorph pack -o OUTPUT` keeps an unfinished preparation (none for stdout).
pub fn partial_path(output: &std::path::Path) -> Option<PathBuf> {
    if amorph_io::is_stdout(output) {
        return None;
    }
    let mut name = output.as_os_str().to_os_string();
    name.push(".partial.cbor");
    Some(PathBuf::from(name))
}

/// Run `amorph pack`.
pub fn run(args: &PackArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let target = match (args.target.pressure, args.target.phi, args.target.r_out) {
        (Some(p), _, _) => Target::Pressure {
            p,
            rel_tol: args.pressure_tol.unwrap_or(0.01),
        },
        (_, Some(phi), _) => Target::Phi(phi),
        (_, _, Some(r)) => Target::ROut(r),
        _ => anyhow::bail!("give one of --pressure, --phi, --r-out"),
    };
    let contact = ContactParams {
        wall_reff: args.wall_reff.into(),
        ..ContactParams::default()
    };
    let mut params = PackParams {
        n: args.n,
        seed: args.seed,
        r_in: args.r_in,
        target,
        contact,
        fire: common::fire_params(args.f_tol, args.max_steps, &args.adaptive),
        dynamics: args.dynamics.apply(amorph_packing::Dynamics::Fire)?,
        ..PackParams::default()
    };
    args.prep.apply(&mut params);
    if let Some(k) = args.n_delay {
        params.fire.n_delay = k;
    }
    if let Some(k) = args.restart_region {
        params.fire.restart_region = Some(k);
    }
    let format = common::output_format(&args.output, args.to)?;
    // everything is checked before the work: the parameters, the memory, the output
    params.validate().map_err(|e| {
        anyhow::anyhow!(
            "packing N = {} disks (seed {}): {e}; nothing computed",
            args.n,
            args.seed
        )
    })?;
    common::check_memory(
        &format!("a packing of N = {} disks", args.n),
        params.memory_estimate() as f64,
    )?;
    common::check_output(&args.output)?;
    let partial = partial_path(&args.output);
    if args.resume && partial.is_none() {
        anyhow::bail!(
            "--resume needs an output file (its partial file sits beside it), not stdout"
        );
    }
    let mut progress = ProgressSink::new(args.quiet);
    let packing = match &partial {
        None => pack(&params, &mut |p| progress.update(p)).map_err(|e| {
            // the message is formatted here (not chained) because the packing error
            // already carries its cause in its own message
            anyhow::anyhow!(
                "packing N = {} disks (seed {}) failed, nothing written: {e}{}",
                args.n,
                args.seed,
                common::relax_advice(&e)
            )
        }),
        Some(path) => {
            let quiet = args.quiet;
            let mut note = |m: &str| {
                if !quiet {
                    eprintln!("{m}");
                }
            };
            amorph_cycle::pack_with_partial(&params, path, args.resume, &mut note, &mut |p| {
                progress.update(p)
            })
            .map_err(|e| match e {
                amorph_cycle::CycleError::Packing { error, .. } => anyhow::anyhow!(
                    "packing N = {} disks (seed {}) failed, nothing written: {error}{}",
                    args.n,
                    args.seed,
                    common::relax_advice(&error)
                ),
                e => anyhow::anyhow!(
                    "packing N = {} disks (seed {}): {e}; nothing computed",
                    args.n,
                    args.seed
                ),
            })
        }
    };
    progress.finish();
    let packing = packing?;
    let mut meta = Metadata {
        seed: Some(args.seed),
        n: Some(args.n),
        target: Some(target),
        contact: Some(params.contact),
        f_tol: Some(args.f_tol),
        ..Metadata::new()
    };
    meta.provenance
        .insert("pack".into(), common::command_line());
    common::write(&args.output, format, &packing.config, &meta)?;
    if !args.quiet {
        let o = &packing.observables;
        let fire: u64 = packing
            .relaxations
            .iter()
            .map(|r| r.fire.as_ref().map_or(0, |f| f.steps))
            .sum();
        let dem: u64 = packing
            .relaxations
            .iter()
            .map(|r| r.dem.as_ref().map_or(0, |d| d.steps))
            .sum();
        let evaluations: u64 = packing
            .relaxations
            .iter()
            .map(|r| r.fire.as_ref().map_or(0, |f| f.evaluations))
            .sum();
        let damped = if dem > 0 {
            format!(" after {dem} damped steps")
        } else {
            String::new()
        };
        eprintln!(
            "packed N = {}, r_out = {:.6}, Φ = {:.6}, P = {:.6e}, E = {:.6e}, F_max = {:.3e}; {} relaxations, {} FIRE steps ({evaluations} force evaluations){damped}, {:.2} s wall; wrote {} ({})",
            o.n,
            o.r_out,
            o.phi,
            o.pressure,
            o.energy,
            o.f_max,
            packing.relaxations.len(),
            fire,
            t0.elapsed().as_secs_f64(),
            args.output.display(),
            common::format_name(format)
        );
    }
    Ok(())
}
