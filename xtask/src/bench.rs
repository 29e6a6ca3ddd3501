//! `cargo xtask bench`: paper-scale performance figures for this machine.
//!
//! 1. µs per disk-step (force + neighbour upkeep + FIRE update) on a relaxed packing
//!    perturbed by a 15 % inflation of the central disk, for N = 10,000 and 80,000, with
//!    1 and 2 rayon threads. The relaxed packings are cached under `target/bench/`.
//! 2. Relaxation of N = 10,000 disks from a random start at Φ = 0.85 (central disk
//!    counted, over π r_out², i.e. r_out = 60.638 as in the LAMMPS reference) to
//!    F_max < 1e-6: FIRE steps, force evaluations, wall time.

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
}

fn kernel_by_name(name: &str) -> anyhow::Result<Kernel> {
    Ok(match name {
        "half" => Kernel::Half,
        "radii" => Kernel::Radii,
        _ => anyhow::bail!("unknown kernel {name:?}: use half or radii"),
    })
}

struct Disks<'a>(&'a mut ForceField);

impl Objective for Disks<'_> {
    fn block(&self) -> usize {
        2
    }
    fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
        self.0.compute_flat(x, f).energy
    }
}

/// r_out for Φ = 0.85 with the central disk counted over π r_out² (the LAMMPS reference).
fn r_out_lammps_phi(n: usize, r_in: f64, phi: f64) -> f64 {
    let area = bidisperse_disk_area(n, (0.45, 0.65)) / std::f64::consts::PI + r_in * r_in;
    (area / phi).sqrt()
}

fn relaxed_packing(n: usize) -> anyhow::Result<Config> {
    let dir = crate::root().join("target/bench");
    std::fs::create_dir_all(&dir)?;
    let path = dir.join(format!("relaxed-{n}.json"));
    if let Ok(s) = std::fs::read_to_string(&path) {
        if let Ok(c) = serde_json::from_str::<Config>(&s) {
            return Ok(c);
        }
    }
    eprintln!(
        "bench: relaxing a packing of N = {n} (cached in {})",
        path.display()
    );
    let mut cfg = random_placement(n, (0.45, 0.65), 0.65, r_out_lammps_phi(n, 0.65, 0.85), 1)?;
    let t0 = Instant::now();
    let rep = relax(&mut cfg, ContactParams::default(), &FireParams::default())?;
    eprintln!(
        "bench:   {} FIRE steps in {:.1} s",
        rep.steps(),
        t0.elapsed().as_secs_f64()
    );
    cfg.sort_spatially(1.3);
    std::fs::write(&path, serde_json::to_string(&cfg)?)?;
    Ok(cfg)
}

fn per_step(
    cfg: &Config,
    threads: usize,
    steps: u64,
    contact: ContactParams,
    kernel: Kernel,
) -> anyhow::Result<f64> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    pool.install(|| {
        let mut c = cfg.clone();
        let mut ff = ForceField::new(&c, contact)?;
        ff.set_kernel(kernel);
        ff.set_r_in(c.r_in * 1.15);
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
        let us = t0.elapsed().as_secs_f64() * 1e6 / (steps as f64 * cfg.n() as f64);
        let list = ff.neighbour_list();
        eprintln!(
            "bench:   {threads} threads: {} list builds in {steps} steps, {:.2} list entries per disk",
            list.builds(),
            list.len() as f64 / cfg.n() as f64
        );
        Ok(us)
    })
}

/// Run the benchmarks and print the figures.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    let contact = ContactParams {
        skin: args.skin,
        ..ContactParams::default()
    };
    let kernel = kernel_by_name(&args.kernel)?;
    println!("kernel {kernel:?}, skin {}", args.skin);
    println!("| N | threads | µs per disk-step |");
    println!("|---|---|---|");
    for &n in &args.n {
        let cfg = relaxed_packing(n)?;
        for threads in [1, 2] {
            let us = per_step(&cfg, threads, args.steps, contact, kernel)?;
            println!("| {n} | {threads} | {us:.4} |");
        }
    }
    if !args.no_relax {
        let n = 10_000;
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
