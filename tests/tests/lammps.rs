//! Cross-check of the damped dynamics against LAMMPS: from one data file, inflate the
//! central disk and run the same 1000 steps in LAMMPS (gran/hertz/history,
//! wall/gran/region, fix freeze, nve/sphere, fix viscous) and in amorph-dynamics.
//! Needs `lmp` (Debian: `apt-get install lammps`; .ci/run installs it); without it the
//! test says so and passes.

use amorph_contact::{ContactParams, WallReff};
use amorph_cycle::lammps::{lmp_available, md_deck, parse_dump, run_lmp};
use amorph_dynamics::{Dem, DemParams};
use amorph_fire::FireParams;
use amorph_packing::{bidisperse_disk_area, r_out_for_phi, random_placement, relax};

/// Largest position and velocity differences after the same trajectory in both engines,
/// and the largest speed (the scale of the velocity difference).
fn trajectory_difference(
    n: usize,
    p: DemParams,
    wall_kn_factor: f64,
    steps: u64,
    tag: &str,
) -> (f64, f64, f64) {
    let contact = ContactParams {
        wall_reff: WallReff::Lammps,
        wall_kn_factor,
        ..ContactParams::default()
    };
    let area = bidisperse_disk_area(n, (0.45, 0.65));
    let r_out = r_out_for_phi(area, 0.65, 0.86);
    let mut cfg = random_placement(n, (0.45, 0.65), 0.65, r_out, 3).unwrap();
    relax(&mut cfg, contact, &FireParams::default()).unwrap();
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("lammps-md-{tag}"));
    std::fs::create_dir_all(&dir).unwrap();
    amorph_io::write_lammps_data(&dir.join("conf.data"), &cfg).unwrap();
    let r_in = 0.65 * 1.15;
    run_lmp(
        &dir,
        "in.md",
        &md_deck("conf.data", &contact, &p, r_out, r_in, steps),
    )
    .unwrap();
    let atoms = parse_dump(&std::fs::read_to_string(dir.join("traj.dump")).unwrap()).unwrap();
    assert_eq!(atoms.len(), n);

    cfg.r_in = r_in;
    let mut dem = Dem::new(&cfg, contact, p).unwrap();
    dem.run(&mut cfg, steps, &mut |_| {}).unwrap();
    let (mut dx, mut dv, mut vmax) = (0.0f64, 0.0f64, 0.0f64);
    for a in &atoms {
        let i = a.id - 1;
        let (x, v) = (cfg.pos[i], dem.velocities()[i]);
        dx = dx.max((x.x - a.x[0]).abs().max((x.y - a.x[1]).abs()));
        dv = dv.max((v.x - a.v[0]).abs().max((v.y - a.v[1]).abs()));
        vmax = vmax.max(v.length());
    }
    (dx, dv, vmax)
}

#[test]
fn damped_trajectories_equal_lammps() {
    if !lmp_available() {
        eprintln!(
            "SKIPPED damped_trajectories_equal_lammps: `lmp` is not on PATH (apt-get install lammps)"
        );
        return;
    }
    // contact damping (γ_n = 50, the LAMMPS documentation's value), viscous only, and the
    // research line's γ_n = 500 with γ_v = 0.9 against a wall 5× stiffer than the grains.
    // (`limit_damping` is not cross-checked: Debian 12's LAMMPS, 29 Sep 2021, refuses it
    // in fix wall/gran; amorph-dynamics' tests check the clipping itself.)
    for (tag, p, wall) in [
        (
            "gamma-n",
            DemParams {
                dt: 1e-4,
                gamma_n: 50.0,
                gamma_viscous: 0.0,
                limit_damping: false,
            },
            1.0,
        ),
        (
            "viscous",
            DemParams {
                dt: 1e-4,
                gamma_n: 0.0,
                gamma_viscous: 1.0,
                limit_damping: false,
            },
            1.0,
        ),
        (
            "research-wall5",
            DemParams {
                dt: 1e-4,
                gamma_n: 500.0,
                gamma_viscous: 0.9,
                limit_damping: false,
            },
            5.0,
        ),
    ] {
        let (dx, dv, vmax) = trajectory_difference(400, p, wall, 1000, tag);
        eprintln!("{tag}: max |Δx| = {dx:.2e}, max |Δv| = {dv:.2e} (max speed {vmax:.2e})");
        assert!(
            vmax > 1e-3,
            "{tag}: the inflation should set the disks moving"
        );
        // round-off growth only: positions are O(10), velocities O(vmax)
        assert!(dx < 1e-11, "{tag}: positions differ by {dx:e}");
        assert!(
            dv < 1e-9 * vmax.max(1.0),
            "{tag}: velocities differ by {dv:e}"
        );
    }
}
