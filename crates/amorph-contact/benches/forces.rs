//! Force-kernel benchmarks on a dense lattice-like packing (seeded, no I/O).
//! Whole relaxations and per-disk-step figures: `cargo xtask bench`.

use amorph_contact::cross_check::Kernel;
use amorph_contact::{Config, ContactParams, ForceField};
use glam::DVec2;
use rand::{Rng, SeedableRng};

fn main() {
    divan::main();
}

/// Disks on a jittered triangular lattice of spacing 1.08 filling the annulus.
fn packing(n: usize) -> Config {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let a = 1.08;
    let r_out = (n as f64 * a * a * 3f64.sqrt() / 2.0 / std::f64::consts::PI).sqrt() + 2.0;
    let mut pos = Vec::new();
    let rows = (2.0 * r_out / (a * 3f64.sqrt() / 2.0)) as i64 + 2;
    'outer: for row in -rows..=rows {
        for col in -rows..=rows {
            let p = DVec2::new(
                col as f64 * a + 0.5 * a * (row & 1) as f64,
                row as f64 * a * 3f64.sqrt() / 2.0,
            );
            let l = p.length();
            if l > 1.4 && l < r_out - 0.7 {
                pos.push(
                    p + DVec2::new(rng.random_range(-0.05..0.05), rng.random_range(-0.05..0.05)),
                );
                if pos.len() == n {
                    break 'outer;
                }
            }
        }
    }
    let radius = (0..pos.len())
        .map(|i| if i % 2 == 0 { 0.45 } else { 0.65 })
        .collect();
    let mut c = Config::new(pos, radius, 0.65, r_out).unwrap();
    c.sort_spatially(1.6);
    c
}

fn bench_kernel(bencher: divan::Bencher, n: usize, kernel: Kernel) {
    let cfg = packing(n);
    let mut ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
    ff.set_kernel(kernel);
    let mut f = vec![DVec2::ZERO; cfg.n()];
    ff.compute(&cfg.pos, &mut f);
    bencher
        .counter(divan::counter::ItemsCount::new(cfg.n()))
        .bench_local(|| ff.compute(&cfg.pos, &mut f));
}

/// The default kernel (10⁶: arrays far beyond the caches).
#[divan::bench(args = [10_000, 80_000, 1_000_000])]
fn compute_forces(bencher: divan::Bencher, n: usize) {
    bench_kernel(bencher, n, Kernel::default());
}

/// Reference variant: neighbour radius gathered, R_eff and its √ per entry.
#[divan::bench(args = [10_000, 80_000])]
fn kernel_radii(bencher: divan::Bencher, n: usize) {
    bench_kernel(bencher, n, Kernel::Radii);
}

/// Over a half list inside each chunk (local pairs once, scattered), two entries at a
/// time (packed √ and ÷).
#[divan::bench(args = [10_000, 80_000])]
fn kernel_half(bencher: divan::Bencher, n: usize) {
    bench_kernel(bencher, n, Kernel::Half);
}

#[divan::bench(args = [10_000, 80_000])]
fn rebuild_list(bencher: divan::Bencher, n: usize) {
    let cfg = packing(n);
    let mut list = amorph_contact::NeighbourList::new(0.3);
    bencher
        .counter(divan::counter::ItemsCount::new(cfg.n()))
        .bench_local(|| list.build(&cfg.pos, &cfg.radius, cfg.r_in, cfg.r_out));
}

/// The curvature bound of FIRE's adaptive dt_max (evaluated once per 100 FIRE steps):
/// against `compute_forces`, what it adds to a step.
#[divan::bench(args = [10_000, 80_000])]
fn curvature_bound(bencher: divan::Bencher, n: usize) {
    let cfg = packing(n);
    let mut ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
    let mut f = vec![DVec2::ZERO; cfg.n()];
    ff.compute(&cfg.pos, &mut f);
    bencher
        .counter(divan::counter::ItemsCount::new(cfg.n()))
        .bench_local(|| ff.curvature_bound(&cfg.pos));
}

/// The damped contact law (γ_n = 500, LAMMPS `gran/hertz/history`) at random velocities
/// of order 10⁻²: elastic and dashpot forces into two arrays. Against `compute_forces`,
/// what the dashpot adds to a force evaluation of the damped dynamics.
#[divan::bench(args = [10_000, 80_000])]
fn compute_damped(bencher: divan::Bencher, n: usize) {
    let cfg = packing(n);
    let mut ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
    let vel: Vec<DVec2> = (0..cfg.n())
        .map(|_| DVec2::new(rng.random_range(-0.01..0.01), rng.random_range(-0.01..0.01)))
        .collect();
    let damping = amorph_contact::NormalDamping {
        gamma_n: 500.0,
        limit_damping: false,
    };
    let (mut fe, mut fd) = (vec![DVec2::ZERO; cfg.n()], vec![DVec2::ZERO; cfg.n()]);
    ff.compute_damped(&cfg.pos, &vel, damping, &mut fe, &mut fd);
    bencher
        .counter(divan::counter::ItemsCount::new(cfg.n()))
        .bench_local(|| ff.compute_damped(&cfg.pos, &vel, damping, &mut fe, &mut fd));
}
