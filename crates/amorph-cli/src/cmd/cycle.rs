//! `amorph cycle`: the inflation–deflation cycle (physics.md §4, §6, §7).

use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::Instant;

use amorph_cycle::{CycleEvent, CycleParams, CycleResults, run_cycle};
use amorph_packing::Target;
use anyhow::Context;

use super::common::{self, ProgressSink, WallReffArg};

/// Arguments of `amorph cycle`. Command-line values override those of `--config`.
#[derive(clap::Args, Debug)]
pub struct CycleArgs {
    /// TOML run file with any fields of the run parameters (see README, "Run files").
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Number of mobile disks.
    #[arg(long, value_name = "N", value_parser = common::at_least_one, allow_negative_numbers = true)]
    pub n: Option<usize>,
    /// Target virial pressure of the prepared packing (the wall radius is searched for).
    #[arg(long, value_name = "P", conflicts_with = "r_out", allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub pressure: Option<f64>,
    /// Fixed wall radius instead of a target pressure.
    #[arg(long, value_name = "R", allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub r_out: Option<f64>,
    /// Relative tolerance of the pressure search.
    #[arg(long, value_name = "TOL", value_parser = common::unit_fraction, allow_negative_numbers = true)]
    pub pressure_tol: Option<f64>,
    /// Central disk radius.
    #[arg(long, value_name = "R", value_parser = common::positive_f64, allow_negative_numbers = true)]
    pub r_in: Option<f64>,
    /// Inflations ε as fractions, comma separated (0.05 = 5 %).
    #[arg(
        long,
        value_name = "E,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub inflation: Option<Vec<f64>>,
    /// Inflation applied in K relaxed sub-steps (1 = instantaneous, as in the paper).
    #[arg(long, value_name = "K", value_parser = common::at_least_one, allow_negative_numbers = true)]
    pub substeps: Option<usize>,
    /// Inflation–deflation cycles per inflation, each starting where the last ended;
    /// every cycle is recorded (results.json `per_cycle`, per-cycle.csv) [default: 1].
    #[arg(long, value_name = "M", value_parser = common::at_least_one, allow_negative_numbers = true)]
    pub cycles: Option<usize>,
    /// Radial bin width of the profiles.
    #[arg(long, value_name = "W", value_parser = common::positive_f64, allow_negative_numbers = true)]
    pub bin_width: Option<f64>,
    /// Seed of the random placement.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub seed: Option<u64>,
    /// Independent realisations: seeds S, S+1, …, each run into DIR/seed-S.
    #[arg(long, value_name = "R", default_value_t = 1, value_parser = common::at_least_one, allow_negative_numbers = true)]
    pub realisations: usize,
    /// Force tolerance of every relaxation.
    #[arg(long, value_name = "F", value_parser = common::positive_f64, allow_negative_numbers = true)]
    pub f_tol: Option<f64>,
    /// Effective radius at the outer wall.
    #[arg(long, value_enum)]
    pub wall_reff: Option<WallReffArg>,
    /// `--adaptive-dt-max[=FRACTION]`.
    #[command(flatten)]
    pub adaptive: common::AdaptiveDtArg,
    /// FIRE's N_delay in the preparation only (the cycle's relaxations keep theirs): 5
    /// took a median 0.79 (0.62–1.05, 4 seeds) of the default 20's force evaluations to
    /// prepare N = 80,000 at P = 0.41 with --adaptive-dt-max (docs/performance.md);
    /// another trajectory, so other packings [default: the run file's `[pack.fire]`,
    /// else 20].
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u32).range(1..))]
    pub prep_n_delay: Option<u32>,
    /// FIRE's regional restarts in the preparation only (`amorph pack --restart-region`;
    /// the cycle's relaxations keep FIRE 2.0's global restart): regions of K disks. 1024
    /// took a median 0.68 (0.53–0.71, 4 seeds) of the default's force evaluations to
    /// prepare N = 80,000 at P = 0.41 with --adaptive-dt-max (docs/performance.md);
    /// another trajectory, so other packings [default: the run file's `[pack.fire]`,
    /// else the global restart].
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u32).range(1..))]
    pub prep_restart_region: Option<u32>,
    /// After each radius change, run damped MD (a = F − γv) for this long before FIRE
    /// (inertial relaxation; default: FIRE alone).
    #[arg(long, value_name = "T", allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub inertial_time: Option<f64>,
    /// Damping rate γ of the damped-MD stage [default: 0.1].
    #[arg(long, value_name = "G", requires = "inertial_time", allow_negative_numbers = true, value_parser = common::non_negative_f64)]
    pub inertial_gamma: Option<f64>,
    /// The relaxation after each radius change: FIRE (default) or damped dynamics.
    #[command(flatten)]
    pub dynamics: super::dynamics::DynamicsArgs,
    /// The preparation's relaxation: fire (with the pressure search) or dem (the paper's
    /// route: random placement at a fixed --r-out, then damped dynamics with the cycle's
    /// damped-dynamics parameters) [default: fire, or the run file's].
    #[arg(long, value_enum)]
    pub prep_dynamics: Option<super::dynamics::DynamicsKind>,
    /// Stepwise compression, annealing, the wall's stiffness.
    #[command(flatten)]
    pub prep: super::prep::PrepArgs,
    /// Output directory (results.json, profiles/, configs/, checkpoints/).
    #[arg(long, short, value_name = "DIR")]
    pub out: PathBuf,
    /// Continue an interrupted run from its checkpoints.
    #[arg(long)]
    pub resume: bool,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The run parameters from the run file and the flags.
pub fn params_from(args: &CycleArgs) -> anyhow::Result<CycleParams> {
    let mut p = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading run file {}", path.display()))?;
            toml::from_str::<CycleParams>(&text).map_err(|e| {
                anyhow::anyhow!(
                    "run file {} is not a valid amorph run file: {}",
                    path.display(),
                    run_file_error(&text, &e)
                )
            })?
        }
        None => CycleParams::default(),
    };
    if let Some(n) = args.n {
        p.pack.n = n;
    }
    if let Some(r) = args.r_in {
        p.pack.r_in = r;
    }
    if let Some(s) = args.seed {
        p.pack.seed = s;
    }
    if let Some(f) = args.f_tol {
        p.pack.fire.f_tol = f;
    }
    if let Some(a) = args.adaptive.get() {
        p.pack.fire.adaptive_dt_max = Some(a);
    }
    if let Some(w) = args.wall_reff {
        p.pack.contact.wall_reff = w.into();
    }
    if args.prep_n_delay.is_some() || args.prep_restart_region.is_some() {
        // the cycle's relaxations keep the FIRE they had (`pack.fire`'s, unless set apart)
        if p.fire.is_none() {
            p.fire = Some(p.pack.fire.clone());
        }
        if let Some(k) = args.prep_n_delay {
            p.pack.fire.n_delay = k;
        }
        if let Some(k) = args.prep_restart_region {
            p.pack.fire.restart_region = Some(k);
        }
    }
    let tol = match p.pack.target {
        Target::Pressure { rel_tol, .. } => rel_tol,
        _ => 0.01,
    };
    if let Some(pr) = args.pressure {
        p.pack.target = Target::Pressure {
            p: pr,
            rel_tol: args.pressure_tol.unwrap_or(tol),
        };
    } else if let Some(r) = args.r_out {
        p.pack.target = Target::ROut(r);
    } else if let (Some(t), Target::Pressure { p: pr, .. }) = (args.pressure_tol, p.pack.target) {
        p.pack.target = Target::Pressure { p: pr, rel_tol: t };
    }
    if let Some(e) = &args.inflation {
        p.inflations = e.clone();
    }
    if let Some(k) = args.substeps {
        p.substeps = k;
    }
    if let Some(w) = args.bin_width {
        p.bin_width = w;
    }
    if let Some(m) = args.cycles {
        p.cycles = m;
    }
    p.dynamics = args.dynamics.apply(p.dynamics)?;
    args.prep.apply(&mut p.pack);
    match args.prep_dynamics {
        None => {}
        Some(super::dynamics::DynamicsKind::Fire) => {
            p.pack.dynamics = amorph_packing::Dynamics::Fire
        }
        Some(super::dynamics::DynamicsKind::Lbfgs) => {
            anyhow::bail!(
                "--prep-dynamics lbfgs: the preparation relaxes with FIRE or damped dynamics; L-BFGS is for the cycle's relaxations (--dynamics lbfgs)"
            );
        }
        Some(super::dynamics::DynamicsKind::Dem) => {
            p.pack.dynamics = match p.dynamics {
                d @ amorph_packing::Dynamics::Dem(_) => d,
                amorph_packing::Dynamics::Fire | amorph_packing::Dynamics::Lbfgs(_) => {
                    amorph_packing::Dynamics::Dem(Default::default())
                }
            };
            if matches!(p.pack.target, Target::Pressure { .. })
                && p.pack.route == amorph_packing::Route::Random
            {
                anyhow::bail!(
                    "--prep-dynamics dem is the paper's route at a fixed wall radius: give --r-out, or compress stepwise with --compress (the pressure search relaxes with FIRE)"
                );
            }
        }
    }
    if let Some(t) = args.inertial_time {
        let mut ip = p.inertial.unwrap_or_default();
        ip.time = t;
        if let Some(g) = args.inertial_gamma {
            ip.gamma = g;
        }
        p.inertial = Some(ip);
    }
    Ok(p)
}

/// A TOML error with where it is: the section (`[pack.fire]`, or the top level), the line,
/// and the inline table it is in, if any; then the parser's message (which names the key).
pub fn run_file_error(text: &str, e: &toml::de::Error) -> String {
    let msg = e.message().trim();
    let Some(span) = e.span() else {
        return msg.to_string();
    };
    let start = span.start.min(text.len());
    let before = &text[..start];
    let line_no = before.matches('\n').count() + 1;
    let line = text[before.rfind('\n').map_or(0, |i| i + 1)..]
        .lines()
        .next()
        .unwrap_or("");
    let section = before
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .and_then(|l| l.split(']').next())
        .map(|l| format!("section [{}]", l.trim_start_matches('[').trim()))
        .unwrap_or_else(|| "the top level".to_string());
    let inline = line
        .split_once('=')
        .filter(|(_, v)| v.contains('{'))
        .map(|(k, _)| format!(", in `{}`", k.trim()))
        .unwrap_or_default();
    format!("{section}{inline} (line {line_no}): {msg}")
}

/// Print the results table on stdout.
pub fn print_table(r: &CycleResults) {
    println!(
        "{:>6} {:>10} {:>8} {:>10} {:>8} {:>8} {:>7} {:>7} {:>3} {:>7} {:>8} {:>10} {:>10} {:>10}",
        "ε",
        "E_b",
        "P_b",
        "E_f",
        "P_f",
        "ΔE %",
        "κe",
        "κo",
        "s",
        "λ̃",
        "χ²/dof",
        "I",
        "κo²I",
        "ΔE/A"
    );
    for row in &r.rows {
        println!(
            "{:>6.3} {:>10.4} {:>8.4} {:>10.4} {:>8.4} {:>8.3} {:>7.4} {:>7.4} {:>3} {:>7.3} {:>8.3} {:>10.3e} {:>10.3e} {:>10.3e}",
            row.inflation,
            row.e_b,
            row.p_b,
            row.e_f,
            row.p_f,
            row.delta_e_percent,
            row.kappa_e,
            row.kappa_o,
            row.chirality,
            row.lambda,
            row.chi2_dof,
            row.dissipation_integral,
            row.kappa_o2_i,
            row.delta_e_per_area
        );
    }
    if !r.per_cycle.is_empty() {
        println!(
            "\n{:>6} {:>6} {:>12} {:>12} {:>10} {:>12} {:>10}",
            "ε", "cycle", "E_start", "E_f", "ΔE % E_b", "cumul. ΔE %", "rearr."
        );
        for c in &r.per_cycle {
            println!(
                "{:>6.3} {:>6} {:>12.6} {:>12.6} {:>10.4} {:>12.4} {:>10.4}",
                c.inflation,
                c.cycle,
                c.e_start,
                c.row.e_f,
                c.delta_e_percent_of_e_b,
                c.cumulative_delta_e_percent,
                c.rearranged_fraction
            );
        }
    }
}

/// Run `amorph cycle`.
pub fn run(args: &CycleArgs) -> anyhow::Result<()> {
    let params = params_from(args)?;
    // everything is checked before any work or any directory is made
    amorph_cycle::validate(&params)?;
    common::check_memory(
        &format!("a cycle of N = {} disks", params.pack.n),
        params.pack.memory_estimate() as f64,
    )?;
    if args.realisations == 1 {
        return run_one(&params, &args.out, args);
    }
    check_realisations_dir(&args.out)?;
    // the seeds must fit: S + R − 1 ≤ u64::MAX
    if params
        .pack
        .seed
        .checked_add(args.realisations as u64 - 1)
        .is_none()
    {
        anyhow::bail!(
            "--seed {} with --realisations {} runs past the largest seed",
            params.pack.seed,
            args.realisations
        );
    }
    for k in 0..args.realisations as u64 {
        let mut p = params.clone();
        p.pack.seed = params.pack.seed + k;
        let dir = args.out.join(format!("seed-{}", p.pack.seed));
        if !args.quiet {
            eprintln!(
                "realisation {} of {}: seed {} → {}",
                k + 1,
                args.realisations,
                p.pack.seed,
                dir.display()
            );
        }
        run_one(&p, &dir, args)?;
    }
    Ok(())
}

/// `--realisations R` writes `DIR/seed-S` directories: `DIR` must not be a single run's
/// directory, nor a directory of other files.
fn check_realisations_dir(out: &std::path::Path) -> anyhow::Result<()> {
    if amorph_cycle::is_run_directory(out) {
        anyhow::bail!(
            "{} holds a single run (checkpoints/ or results.json), but --realisations writes one directory per seed (DIR/seed-S) into --out: choose another --out",
            out.display()
        );
    }
    if let Ok(entries) = std::fs::read_dir(out) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let is_seed_dir = name
                .strip_prefix("seed-")
                .is_some_and(|s| s.parse::<u64>().is_ok())
                && e.path().is_dir();
            if !is_seed_dir {
                anyhow::bail!(
                    "{} holds {name:?}, which is not a realisation's directory (seed-S): choose a new or empty --out",
                    out.display()
                );
            }
        }
    }
    Ok(())
}

fn run_one(params: &CycleParams, out: &std::path::Path, args: &CycleArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let mut sink = ProgressSink::new(args.quiet);
    let quiet = args.quiet;
    let results = run_cycle(params, out, args.resume, &mut |ev| {
        match ev {
            CycleEvent::Relax(p) => sink.update(p),
            CycleEvent::Stage(s) if !quiet => eprintln!("stage {s} ..."),
            CycleEvent::Resumed(s) if !quiet => eprintln!("stage {s}: taken from its checkpoint"),
            CycleEvent::Done(s, secs) if !quiet => eprintln!("stage {s} done in {secs:.1} s"),
            // notes (a stale lock taken over, temporary files removed) show even with -q
            CycleEvent::Note(m) => eprintln!("note: {m}"),
            _ => {}
        }
        ControlFlow::Continue(())
    });
    sink.finish();
    // formatted here (not chained): the cycle error carries its cause in its own message
    let results = results.map_err(|e| anyhow::anyhow!("{e}{}", common::cycle_advice(&e)))?;
    print_table(&results);
    if !quiet {
        eprintln!(
            "wrote {}/results.json, profiles/, configs/ in {:.1} s",
            out.display(),
            t0.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
