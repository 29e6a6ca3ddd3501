//! Cost of one damped-dynamics step against one FIRE step on the same packing: N disks
//! at Φ = 0.86, relaxed, then the central disk inflated by 15 % (so contacts are loaded
//! and the list is live). Items per iteration = disks × steps: divan's throughput reads as
//! disk-steps per second. The target is a damped step ≤ 1.3 × a FIRE step.

use amorph_contact::{Config, ContactParams};
use amorph_dynamics::{Dem, DemParams};
use amorph_fire::FireParams;
use amorph_packing::{bidisperse_disk_area, r_out_for_phi, random_placement, relax};
use divan::counter::ItemsCount;

const STEPS: u64 = 200;

fn main() {
    divan::main();
}

fn packing(n: usize) -> Config {
    let area = bidisperse_disk_area(n, (0.45, 0.65));
    let mut cfg =
        random_placement(n, (0.45, 0.65), 0.65, r_out_for_phi(area, 0.65, 0.86), 1).unwrap();
    relax(
        &mut cfg,
        ContactParams::default(),
        &FireParams {
            f_tol: 1e-3,
            ..FireParams::default()
        },
    )
    .unwrap();
    cfg.r_in *= 1.15;
    cfg
}

/// `STEPS` damped steps with `gamma_n`, `gamma_viscous` (dt = 5·10⁻⁴) on the packing.
fn bench_dem(bencher: divan::Bencher, n: usize, gamma_n: f64, gamma_viscous: f64) {
    let cfg0 = packing(n);
    let p = DemParams {
        dt: 5e-4,
        gamma_n,
        gamma_viscous,
        limit_damping: false,
    };
    bencher
        .counter(ItemsCount::new(n * STEPS as usize))
        .with_inputs(|| cfg0.clone())
        .bench_local_values(|mut cfg| {
            let mut dem = Dem::new(&cfg, ContactParams::default(), p).unwrap();
            dem.run(&mut cfg, STEPS, &mut |_| {}).unwrap().steps
        });
}

#[divan::bench(args = [10_000, 80_000], sample_count = 5)]
fn dem_step(bencher: divan::Bencher, n: usize) {
    bench_dem(bencher, n, 500.0, 0.5);
}

/// The viscous protocol (`visc-1`: γ_v = 1, no contact damping), whose step skips the
/// dashpot.
#[divan::bench(args = [10_000, 80_000], sample_count = 5)]
fn dem_step_viscous(bencher: divan::Bencher, n: usize) {
    bench_dem(bencher, n, 0.0, 1.0);
}

#[divan::bench(args = [10_000, 80_000], sample_count = 5)]
fn fire_step(bencher: divan::Bencher, n: usize) {
    let cfg0 = packing(n);
    bencher
        .counter(ItemsCount::new(n * STEPS as usize))
        .with_inputs(|| cfg0.clone())
        .bench_local_values(|mut cfg| {
            // `relax` runs the minimisation as one job on the pool, as `Dem::run` does
            let params = FireParams {
                f_tol: 1e-300,
                max_steps: STEPS,
                ..FireParams::default()
            };
            relax(&mut cfg, ContactParams::default(), &params).is_err()
        });
}
