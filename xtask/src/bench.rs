//! `cargo xtask bench`: paper-scale performance figures for this machine.
//!
//! 1. µs per disk-step (force + neighbour upkeep + FIRE update) on a relaxed packing
//!    perturbed by a 15 % inflation of the central disk, for N = 10,000 and 80,000, with
//!    1 and 2 rayon threads. The relaxed packings are cached under `target/bench/`.
//! 2. Relaxation of N = 10,000 disks from a random start at Φ = 0.85 (central disk
//!    counted, over π r_out², i.e. r_out = 60.638 as in the LAMMPS reference) to
//!    F_max < 1e-6: FIRE steps, force evaluations, wall time.
//! 3. With `--dem`: the damped dynamics' step (contact-damped and viscous) against a FIRE
//!    step on the packings of 1, back to back.
//! 4. With `--enthalpy`: the preparation's enthalpy minimisation step (sums in the force
//!    pass, and FIRE's own pass) against a FIRE step on the packings of 1, back to back.

use std::time::Instant;

use amorph_contact::cross_check::Kernel;
use amorph_contact::{Config, ContactParams, ForceField};
use amorph_fire::{FireError, FireParams, Objective, minimize};
use amorph_packing::{bidisperse_disk_area, random_placement, relax};

/// Arguments of `cargo xtask bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// FIRE steps timed per measurement.
    #[arg(long, default_value_t = 2000)]
    steps: u64,
    /// Disk counts for the per-step figure.
    #[arg(long, value_delimiter = ',', default_value = "10000,80000")]
    n: Vec<usize>,
    /// Verlet skin of the contact engine.
    #[arg(long, default_value_t = ContactParams::default().skin)]
    skin: f64,
    /// Skip the relaxation-from-random measurement.
    #[arg(long)]
    no_relax: bool,
    /// Disk–disk kernel variant: half (default) or radii (the reference).
    #[arg(long, default_value = "half")]
    kernel: String,
    /// Instead of the figures above: relax one random start with amorph and with LAMMPS
    /// (FIRE, `min_modify norm max`, 2 MPI ranks; needs `lmp` and `mpirun`), back to
    /// back, and print the ratio of wall times.
    #[arg(long)]
    vs_lammps: bool,
    /// Also time the damped dynamics of the protocol study (contact-damped and viscous
    /// steps) against a FIRE step on the same packings, back to back.
    #[arg(long)]
    dem: bool,
    /// Also time the preparation's enthalpy minimisation (the wall radius a degree of
    /// freedom): its FIRE step with FIRE's sums in the force pass (the preparation's
    /// path) and with FIRE's own pass, against the fixed-wall FIRE step, back to back.
    #[arg(long)]
    enthalpy: bool,
    /// N of the relaxation from random (and of the LAMMPS comparison).
    #[arg(long, default_value_t = 10_000)]
    relax_n: usize,
    /// Time the per-step figure on this configuration (any file amorph reads, e.g. a
    /// cycle's `configs/prepared.cbor`) instead of the cached relaxed packings of `--n`.
    #[arg(long)]
    config: Option<std::path::PathBuf>,
}

/// The packings the per-step figures are timed on: `--config`'s, or those of `--n`.
fn packings(args: &BenchArgs) -> anyhow::Result<Vec<Config>> {
    match &args.config {
        Some(p) => Ok(vec![
            amorph_io::read_any(p, None)
                .map_err(|e| anyhow::anyhow!("--config {}: {e}", p.display()))?
                .config,
        ]),
        None => args.n.iter().map(|&n| relaxed_packing(n)).collect(),
    }
}

fn kernel_by_name(name: &str) -> anyhow::Result<Kernel> {
    Ok(match name {
        "half" => Kernel::Half,
        "radii" => Kernel::Radii,
        _ => anyhow::bail!("unknown kernel {name:?}: use half or radii"),
    })
}

pub(crate) struct Disks<'a>(pub(crate) &'a mut ForceField);

impl Objective for Disks<'_> {
    fn block(&self) -> usize {
        2
    }
    fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
        self.0.compute_flat(x, f).energy
    }
    fn curvature_bound(&mut self, x: &[f64]) -> Option<f64> {
        Some(self.0.curvature_bound(bytemuck::cast_slice(x)))
    }
    /// FIRE's sums in the force pass, as the packing's own objective takes them.
    fn evaluate_fused(
        &mut self,
        x: &[f64],
        forces: &mut [f64],
        sums: amorph_fire::FusedSums<'_>,
        out: &mut [amorph_fire::ChunkSums],
    ) -> Option<f64> {
        amorph_packing::fused_disk_forces(self.0, x, forces, sums, out).map(|t| t.energy)
    }
}

/// r_out for Φ = 0.85 with the central disk counted over π r_out² (the LAMMPS reference).
pub(crate) fn r_out_lammps_phi(n: usize, r_in: f64, phi: f64) -> f64 {
    let area = bidisperse_disk_area(n, (0.45, 0.65)) / std::f64::consts::PI + r_in * r_in;
    (area / phi).sqrt()
}

/// The configuration cached as JSON at `path`, or `make`'s, which is then cached there
/// (an unreadable cache is remade). `what` names it in the message printed when making it.
pub(crate) fn cached_config(
    path: &std::path::Path,
    what: &str,
    make: impl FnOnce() -> anyhow::Result<Config>,
) -> anyhow::Result<Config> {
    if let Ok(s) = std::fs::read_to_string(path) {
        if let Ok(c) = serde_json::from_str::<Config>(&s) {
            return Ok(c);
        }
    }
    eprintln!("{what} (cached in {})", path.display());
    let cfg = make()?;
    std::fs::create_dir_all(path.parent().expect("a file in a directory"))?;
    std::fs::write(path, serde_json::to_string(&cfg)?)?;
    Ok(cfg)
}

fn relaxed_packing(n: usize) -> anyhow::Result<Config> {
    let path = crate::root().join(format!("target/bench/relaxed-{n}.json"));
    cached_config(
        &path,
        &format!("bench: relaxing a packing of N = {n}"),
        || {
            let mut cfg =
                random_placement(n, (0.45, 0.65), 0.65, r_out_lammps_phi(n, 0.65, 0.85), 1)?;
            let t0 = Instant::now();
            let rep = relax(&mut cfg, ContactParams::default(), &FireParams::default())?;
            eprintln!(
                "bench:   {} FIRE steps in {:.1} s",
                rep.steps(),
                t0.elapsed().as_secs_f64()
            );
            cfg.sort_spatially(1.3);
            Ok(cfg)
        },
    )
}

/// Inflation of the central disk that perturbs the relaxed packing before a timing.
const BENCH_INFLATION: f64 = 1.15;

/// `timed` on a fresh copy of `cfg`, in a pool of `threads` rayon threads; it returns the
/// seconds its `steps` steps took, and this the µs per disk-step.
fn us_per_disk_step(
    cfg: &Config,
    threads: usize,
    steps: u64,
    timed: impl FnOnce(Config) -> anyhow::Result<f64> + Send,
) -> anyhow::Result<f64> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let secs = pool.install(|| timed(cfg.clone()))?;
    Ok(secs * 1e6 / (steps as f64 * cfg.n() as f64))
}

/// µs per disk-step of `steps` FIRE steps (force kernel, FIRE update, list upkeep,
/// convergence check) on `cfg` with the central disk inflated by 15 %.
fn per_step(
    cfg: &Config,
    threads: usize,
    steps: u64,
    contact: ContactParams,
    kernel: Kernel,
) -> anyhow::Result<f64> {
    us_per_disk_step(cfg, threads, steps, |mut c| {
        let mut ff = ForceField::new(&c, contact)?;
        ff.set_kernel(kernel);
        ff.set_r_in(c.r_in * BENCH_INFLATION);
        let fire = FireParams {
            f_tol: 0.0,
            max_steps: steps,
            ..FireParams::default()
        };
        let x: &mut [f64] = bytemuck::cast_slice_mut(&mut c.pos);
        let t0 = Instant::now();
        match minimize(&mut Disks(&mut ff), x, &fire) {
            Err(FireError::NotConverged { .. }) | Ok(_) => {}
            Err(e) => return Err(e.into()),
        }
        let secs = t0.elapsed().as_secs_f64();
        let list = ff.neighbour_list();
        eprintln!(
            "bench:   {threads} threads: {} list builds in {steps} steps, {:.2} list entries per disk",
            list.builds(),
            list.len() as f64 / c.n() as f64
        );
        Ok(secs)
    })
}

/// µs per disk-step of `steps` damped-dynamics steps (`amorph_dynamics::Dem::run`, from
/// rest) on the same perturbed packing as [`per_step`]: velocity Verlet, the damped contact
/// law, list upkeep, the dampers' tallies and the sums a relaxation's stop test reads.
fn per_step_dem(
    cfg: &Config,
    threads: usize,
    steps: u64,
    contact: ContactParams,
    params: amorph_dynamics::DemParams,
) -> anyhow::Result<f64> {
    us_per_disk_step(cfg, threads, steps, |mut c| {
        c.r_in *= BENCH_INFLATION;
        let mut dem = amorph_dynamics::Dem::new(&c, contact, params)?;
        let t0 = Instant::now();
        dem.run(&mut c, steps, &mut |_| {})?;
        Ok(t0.elapsed().as_secs_f64())
    })
}

/// The damped dynamics of the protocol study against a FIRE step, back to back on one
/// packing: contact damping (γ_n = 500, γ_v = 0.5, the tallies of both channels on) and the
/// viscous protocol (`visc-1`: γ_n = 0, γ_v = 1, whose step skips the dashpot), dt = 5·10⁻⁴.
fn dem_table(args: &BenchArgs, contact: ContactParams, kernel: Kernel) -> anyhow::Result<()> {
    let damped = amorph_dynamics::DemParams {
        dt: 5e-4,
        gamma_n: 500.0,
        gamma_viscous: 0.5,
        limit_damping: false,
    };
    let viscous = amorph_dynamics::DemParams {
        gamma_n: 0.0,
        gamma_viscous: 1.0,
        ..damped
    };
    println!("\nDamped dynamics against FIRE (µs per disk-step; target: damped ≤ 1.3 × FIRE)");
    println!(
        "| N | threads | FIRE | damped (γ_n 500, γ_v 0.5) | viscous (γ_v 1) | damped / FIRE | viscous / FIRE |"
    );
    println!("|---|---|---|---|---|---|---|");
    for cfg in packings(args)? {
        let n = cfg.n();
        for threads in [1, 2] {
            let fire = per_step(&cfg, threads, args.steps, contact, kernel)?;
            let d = per_step_dem(&cfg, threads, args.steps, contact, damped)?;
            let v = per_step_dem(&cfg, threads, args.steps, contact, viscous)?;
            println!(
                "| {n} | {threads} | {fire:.4} | {d:.4} | {v:.4} | {:.2} | {:.2} |",
                d / fire,
                v / fire
            );
        }
    }
    Ok(())
}

/// µs per disk-step of `steps` steps of the preparation's enthalpy minimisation
/// (`amorph_packing::enthalpy_steps`) on `cfg`, its enthalpy pressure half the packing's
/// virial pressure, so the wall moves out and every disk with it.
fn per_step_enthalpy(
    cfg: &Config,
    threads: usize,
    steps: u64,
    contact: ContactParams,
    fused: bool,
) -> anyhow::Result<f64> {
    let (obs, _) = amorph_contact::observe(cfg, contact)?;
    us_per_disk_step(cfg, threads, steps, |c| {
        let fire = FireParams {
            f_tol: 0.0,
            max_steps: steps,
            ..FireParams::default()
        };
        let t0 = Instant::now();
        let (rep, _) =
            amorph_packing::enthalpy_steps(&c, contact, &fire, 0.5 * obs.pressure, fused)?;
        anyhow::ensure!(
            rep.steps == steps,
            "the enthalpy run stopped after {} steps",
            rep.steps
        );
        Ok(t0.elapsed().as_secs_f64())
    })
}

/// The preparation's enthalpy step, fused and not, against the fixed-wall FIRE step.
fn enthalpy_table(args: &BenchArgs, contact: ContactParams, kernel: Kernel) -> anyhow::Result<()> {
    println!(
        "\nThe preparation's enthalpy minimisation against a fixed-wall FIRE step (µs per disk-step)"
    );
    println!(
        "| N | threads | FIRE | enthalpy, sums in the force pass | enthalpy, FIRE's own pass | fused / FIRE | fused / own pass |"
    );
    println!("|---|---|---|---|---|---|---|");
    for cfg in packings(args)? {
        let n = cfg.n();
        for threads in [1, 2] {
            let fire = per_step(&cfg, threads, args.steps, contact, kernel)?;
            // A B B A, each the mean of its two, so that neither gains from running first
            let mut plain = per_step_enthalpy(&cfg, threads, args.steps, contact, false)?;
            let mut fused = per_step_enthalpy(&cfg, threads, args.steps, contact, true)?;
            fused = 0.5 * (fused + per_step_enthalpy(&cfg, threads, args.steps, contact, true)?);
            plain = 0.5 * (plain + per_step_enthalpy(&cfg, threads, args.steps, contact, false)?);
            println!(
                "| {n} | {threads} | {fire:.4} | {fused:.4} | {plain:.4} | {:.2} | {:.2} |",
                fused / fire,
                fused / plain
            );
        }
    }
    Ok(())
}

/// The benchmark's sizes and step count, checked before any measurement: `--n 0` used to
/// print the table's header, then fail inside the packing with an annulus message.
fn check_args(args: &BenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.steps >= 1, "--steps must be at least 1");
    for &n in args.n.iter().chain([&args.relax_n]) {
        anyhow::ensure!(
            n >= 1,
            "--n and --relax-n must be at least 1 disk, got {n} (e.g. --n 10000,80000)"
        );
    }
    anyhow::ensure!(
        args.skin > 0.0 && args.skin.is_finite(),
        "--skin {} must be a positive length, e.g. 0.3",
        args.skin
    );
    Ok(())
}

/// Run the benchmarks and print the figures.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    check_args(args)?;
    let contact = ContactParams {
        skin: args.skin,
        ..ContactParams::default()
    };
    if args.vs_lammps {
        return vs_lammps(args.relax_n, contact);
    }
    let kernel = kernel_by_name(&args.kernel)?;
    let cfgs = packings(args)?;
    println!("kernel {kernel:?}, skin {}", args.skin);
    println!("| N | threads | µs per disk-step |");
    println!("|---|---|---|");
    for cfg in cfgs {
        let n = cfg.n();
        for threads in [1, 2] {
            let us = per_step(&cfg, threads, args.steps, contact, kernel)?;
            println!("| {n} | {threads} | {us:.4} |");
        }
    }
    if args.dem {
        dem_table(args, contact, kernel)?;
    }
    if args.enthalpy {
        enthalpy_table(args, contact, kernel)?;
    }
    if !args.no_relax {
        let n = args.relax_n;
        let r_out = r_out_lammps_phi(n, 0.65, 0.85);
        let mut cfg = random_placement(n, (0.45, 0.65), 0.65, r_out, 1)?;
        let t0 = Instant::now();
        let rep = relax(&mut cfg, contact, &FireParams::default())?;
        let secs = t0.elapsed().as_secs_f64();
        let (obs, _) = amorph_contact::observe(&cfg, ContactParams::default())?;
        println!(
            "\nrelax N = {n} from random, r_out = {r_out:.3}: {} FIRE steps, {} force evaluations, {secs:.2} s \
             (LAMMPS reference: 34,769 steps, 51 s); P_wall = {:.2}, E = {:.1}, F_max = {:.2e}, list builds {}",
            rep.steps(),
            rep.fire.as_ref().map_or(0, |f| f.evaluations),
            obs.p_wall,
            obs.energy,
            obs.f_max,
            rep.list_builds
        );
    }
    Ok(())
}

/// The LAMMPS deck of the comparison: the model of `amorph_cycle::lammps::model_deck`
/// without damping, minimised by LAMMPS's FIRE with amorph's FIRE parameters to
/// ‖F‖_max < f_tol. `fix wall/gran/region` and `fix freeze` act in runs only (a
/// minimisation with them loses the disks through the wall), so here the wall is the
/// same Hertz law with LAMMPS's R_eff = R·2r_out/(2r_out − R) written as `fix addforce`
/// of atom-style variables (which minimisation honours, with the energy it requires), and the
/// central disk is held by `fix setforce`.
fn lammps_fire_deck(contact: &ContactParams, r_out: f64, fire: &FireParams) -> String {
    let undamped = amorph_packing::DemParams {
        gamma_n: 0.0,
        ..Default::default()
    };
    let mut s = amorph_cycle::lammps::model_head("start.data", contact, &undamped);
    s.push_str(&format!(
        "variable R equal {r_out:?}
variable kw equal {kw:?}
compute rad all property/atom radius
variable rr atom sqrt(x*x+y*y)
variable dl atom (v_rr+c_rad-v_R)*((v_rr+c_rad-v_R)>0)
variable re atom c_rad*2.0*v_R/(2.0*v_R-c_rad)
variable fw atom -v_kw*sqrt(v_re*v_dl)*v_dl/v_rr
variable fx atom v_fw*x
variable fy atom v_fw*y
variable ew atom 0.4*v_kw*sqrt(v_re*v_dl)*v_dl*v_dl
fix wallf mobile addforce v_fx v_fy 0.0 energy v_ew
fix_modify wallf energy yes
fix hold central setforce 0.0 0.0 0.0
fix twod all enforce2d
timestep {dt:?}
thermo 5000
min_style fire
min_modify norm max tmax {tmax:?} tmin {tmin:?} delaystep {delay} dtgrow {grow:?} dtshrink {shrink:?} alpha0 {a0:?} alphashrink {ashrink:?} halfstepback yes integrator eulerimplicit
minimize 0.0 {ftol:e} 10000000 20000000
write_dump mobile custom relaxed.dump id x y vx vy modify sort id format float %.17g
",
        kw = contact.wall_kn(),
        dt = fire.dt_start,
        tmax = fire.dt_max / fire.dt_start,
        tmin = fire.dt_min / fire.dt_start,
        delay = fire.n_delay,
        grow = fire.f_inc,
        shrink = fire.f_dec,
        a0 = fire.alpha_start,
        ashrink = fire.f_alpha,
        ftol = fire.f_tol,
    ));
    s
}

/// `--vs-lammps`: the same random start relaxed by amorph (2 threads) and by LAMMPS
/// (2 MPI ranks), back to back, with the LAMMPS wall convention.
fn vs_lammps(n: usize, contact: ContactParams) -> anyhow::Result<()> {
    anyhow::ensure!(
        amorph_cycle::lammps::lmp_available(),
        "--vs-lammps needs LAMMPS: apt-get install lammps"
    );
    let contact = ContactParams {
        wall_reff: amorph_contact::WallReff::Lammps,
        ..contact
    };
    let r_out = r_out_lammps_phi(n, 0.65, 0.85);
    let start = random_placement(n, (0.45, 0.65), 0.65, r_out, 1)?;
    let fire = FireParams::default();
    let dir = crate::root().join("target/bench/vs-lammps");
    std::fs::create_dir_all(&dir)?;
    amorph_io::write_lammps_data(&dir.join("start.data"), &start)?;

    let mut cfg = start.clone();
    let t0 = Instant::now();
    let rep = relax(&mut cfg, contact, &fire)?;
    let ours = t0.elapsed().as_secs_f64();
    let (obs, _) = amorph_contact::observe(&cfg, contact)?;

    let deck = lammps_fire_deck(&contact, r_out, &fire);
    std::fs::write(dir.join("in.relax"), &deck)?;
    let t0 = Instant::now();
    let out = std::process::Command::new("mpirun")
        .current_dir(&dir)
        .args(["--allow-run-as-root", "--oversubscribe", "-np", "2", "lmp"])
        .args(["-in", "in.relax", "-log", "log.lammps", "-nocite"])
        .output()
        .map_err(|e| {
            anyhow::anyhow!("cannot run mpirun (apt-get install lammps brings Open MPI): {e}")
        })?;
    let theirs = t0.elapsed().as_secs_f64();
    let log = String::from_utf8_lossy(&out.stdout);
    anyhow::ensure!(
        out.status.success(),
        "LAMMPS failed ({}); see {}/log.lammps",
        out.status,
        dir.display()
    );
    // "Iterations, force evaluations = 26000 26542" and the final max force component
    let field = |key: &str| {
        log.lines()
            .find(|l| l.trim_start().starts_with(key))
            .and_then(|l| l.split('=').nth(1))
            .map(|v| v.split_whitespace().map(str::to_string).collect::<Vec<_>>())
            .unwrap_or_default()
    };
    let iters = field("Iterations, force evaluations");
    let fmax = field("Force max component initial, final");
    let theirs_dump = std::fs::read_to_string(dir.join("relaxed.dump"))?;
    let mut relaxed = start.clone();
    for a in amorph_cycle::lammps::parse_dump(&theirs_dump).map_err(|e| anyhow::anyhow!(e))? {
        if a.id >= 1 && a.id <= n {
            relaxed.pos[a.id - 1] = amorph_contact::DVec2::new(a.x[0], a.x[1]);
        }
    }
    let (obs_l, _) = amorph_contact::observe(&relaxed, contact)?;
    println!(
        "\nRelaxation from random, N = {n}, Φ = 0.85 (r_out = {r_out:.3}), to F_max < {:e}, \
         LAMMPS's wall convention (start in {}):\n",
        fire.f_tol,
        dir.display()
    );
    println!(
        "| engine | wall time | FIRE steps | force evaluations | F_max at the end (amorph's measure) | E at the end |"
    );
    println!("|---|---|---|---|---|---|");
    println!(
        "| amorph, {} threads | {ours:.2} s | {} | {} | {:.2e} | {:.4} |",
        rayon::current_num_threads(),
        rep.steps(),
        rep.fire.as_ref().map_or(0, |f| f.evaluations),
        obs.f_max,
        obs.energy
    );
    println!(
        "| LAMMPS, 2 MPI ranks | {theirs:.2} s | {} | {} | {:.2e} (LAMMPS: max component {}) | {:.4} |",
        iters.first().map_or("?", String::as_str),
        iters.get(1).map_or("?", String::as_str),
        obs_l.f_max,
        fmax.get(1).map_or("?", String::as_str),
        obs_l.energy
    );
    // LAMMPS's own breakdown: "Pair | min | avg | max | %varavg | %total"
    let section = |name: &str| {
        log.lines()
            .find(|l| l.starts_with(name) && l.contains('|'))
            .and_then(|l| l.split('|').nth(2))
            .and_then(|v| v.trim().parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    let (pair, neigh, comm, modify, other) = (
        section("Pair"),
        section("Neigh"),
        section("Comm"),
        section("Modify"),
        section("Other"),
    );
    println!(
        "\nLAMMPS's breakdown (avg over ranks): Pair {pair:.2} s, Neigh {neigh:.2} s, Comm {comm:.2} s, \
         Modify {modify:.2} s (the wall as atom-style variables), Other {other:.2} s"
    );
    println!(
        "ratio (LAMMPS / amorph wall time): {:.2}; without LAMMPS's wall (its Modify share): {:.2}",
        theirs / ours,
        (theirs - modify) / ours
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        b: super::BenchArgs,
    }

    #[test]
    fn sizes_steps_and_skin_are_checked_before_any_measurement() {
        let parse = |a: &[&str]| Cli::try_parse_from([&["bench"][..], a].concat()).unwrap().b;
        for (a, want) in [
            (&["--n", "10000,0"][..], "got 0"),
            (&["--relax-n", "0"][..], "got 0"),
            (&["--steps", "0"][..], "--steps"),
            (&["--skin", "0"][..], "--skin 0"),
            // an unreadable configuration is named before any table is printed
            (
                &["--no-relax", "--config", "/nonexistent/p.cbor"][..],
                "--config /nonexistent/p.cbor: cannot read",
            ),
        ] {
            let e = super::run(&parse(a)).unwrap_err().to_string();
            assert!(e.contains(want), "{a:?}: {e}");
        }
        assert!(super::check_args(&parse(&[])).is_ok());
    }
}
