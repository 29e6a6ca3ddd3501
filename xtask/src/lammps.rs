//! `cargo xtask lammps`: our engine against LAMMPS on the same configuration.
//!
//! Needs the `lmp` binary (Debian: `apt-get install lammps`). A seeded, overlapping
//! configuration (relaxed only to F_max < 5, so forces are large) is written as a LAMMPS
//! data file by `amorph_io`, LAMMPS evaluates it with `pair_style
//! gran/hertz/history` and `fix wall/gran/region` (no damping, no friction), and three
//! numbers are compared: F_max over the mobile disks, the net force on the central disk,
//! and the virial pressure (LAMMPS divides by its box area 4 r_out², we by the annulus
//! area, docs/physics.md §1). Our side uses `WallReff::Lammps`.

use std::process::Command;

use amorph_contact::{ContactParams, WallReff, observe};
use amorph_fire::FireParams;
use amorph_packing::{bidisperse_disk_area, r_out_for_phi, random_placement, relax};
use anyhow::{Context, bail};

/// Arguments of `cargo xtask lammps`.
#[derive(clap::Args)]
pub struct LammpsArgs {
    /// Number of mobile disks.
    #[arg(long, default_value_t = 2000)]
    n: usize,
    /// Packing fraction Φ.
    #[arg(long, default_value_t = 0.9)]
    phi: f64,
    /// Seed of the placement.
    #[arg(long, default_value_t = 3)]
    seed: u64,
}

const INPUT: &str = "dimension 2
units lj
atom_style sphere
boundary f f p
comm_modify vel yes
newton off
read_data conf.data
pair_style gran/hertz/history 200000.0 NULL 0.0 NULL 0.0 0
pair_coeff * *
neighbor 0.3 bin
group mobile type 1
group central type 2
region wall cylinder z 0 0 ${rout} INF INF side in units box
fix w mobile wall/gran/region hertz/history 200000.0 NULL 0.0 NULL 0.0 0 region wall
variable fm atom sqrt(fx*fx+fy*fy)
compute fmax mobile reduce max v_fm
compute fin central reduce sum fx fy
compute p all pressure NULL virial
thermo_style custom step c_fmax c_fin[1] c_fin[2] c_p
thermo_modify format float %.17g norm no
run 0
";

/// Run the comparison and print the relative differences.
pub fn run(args: &LammpsArgs) -> anyhow::Result<()> {
    if Command::new("lmp").arg("-h").output().is_err() {
        bail!("`lmp` (LAMMPS) is not on PATH; on Debian: apt-get install lammps");
    }
    let dir = crate::root().join("target/lammps");
    std::fs::create_dir_all(&dir)?;
    let (r1, r2, r_in) = (0.45f64, 0.65f64, 0.65);
    let area = bidisperse_disk_area(args.n, (r1, r2));
    let r_out = r_out_for_phi(area, r_in, args.phi);
    let mut cfg = random_placement(args.n, (r1, r2), r_in, r_out, args.seed)?;
    let contact = ContactParams {
        wall_reff: WallReff::Lammps,
        ..ContactParams::default()
    };
    relax(
        &mut cfg,
        contact,
        &FireParams {
            f_tol: 5.0,
            ..FireParams::default()
        },
    )?;
    amorph_io::write_lammps_data(&dir.join("conf.data"), &cfg)?;
    std::fs::write(dir.join("in.check"), INPUT)?;
    let out = Command::new("lmp")
        .current_dir(&dir)
        .args([
            "-in",
            "in.check",
            "-log",
            "log.lammps",
            "-var",
            "rout",
            &format!("{r_out:?}"),
        ])
        .output()
        .context("running lmp")?;
    if !out.status.success() {
        bail!("LAMMPS failed: {}", String::from_utf8_lossy(&out.stdout));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("Step"))
        .nth(1)
        .context("no thermo line in the LAMMPS output")?;
    let v: Vec<f64> = line
        .split_whitespace()
        .map(|x| x.parse().unwrap_or(f64::NAN))
        .collect();
    let (obs, _) = observe(&cfg, contact)?;
    let box_p = obs.pressure * cfg.area() / (4.0 * r_out * r_out);
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-300);
    println!(
        "N = {}, Φ = {}, r_out = {r_out:.6}, seed {} (files in {})",
        args.n,
        args.phi,
        args.seed,
        dir.display()
    );
    println!("| quantity | amorph | LAMMPS | relative difference |\n|---|---|---|---|");
    println!(
        "| F_max (mobile) | {:.17e} | {:.17e} | {:.1e} |",
        obs.f_max,
        v[1],
        rel(obs.f_max, v[1])
    );
    println!(
        "| force on central disk, x | {:.17e} | {:.17e} | {:.1e} |",
        obs.inner_force_vec[0],
        v[2],
        rel(obs.inner_force_vec[0], v[2])
    );
    println!(
        "| force on central disk, y | {:.17e} | {:.17e} | {:.1e} |",
        obs.inner_force_vec[1],
        v[3],
        rel(obs.inner_force_vec[1], v[3])
    );
    println!(
        "| virial P × A/(4 r_out²) | {box_p:.17e} | {:.17e} | {:.1e} |",
        v[4],
        rel(box_p, v[4])
    );
    Ok(())
}
