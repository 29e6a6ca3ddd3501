//! Contract tests of the contact engine: analytic two-body values, forces = −∇E,
//! Newton's third law, neighbour list = brute force, thread-count determinism.

use amorph_contact::cross_check::{Kernel, brute_force_contacts};
use amorph_contact::{Config, ContactParams, ForceField, NormalDamping, WallReff, observe};
use glam::DVec2;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};

const KN: f64 = 2e5;

fn energy_and_forces(cfg: &Config, p: ContactParams) -> (f64, Vec<DVec2>) {
    let mut ff = ForceField::new(cfg, p).unwrap();
    let mut f = vec![DVec2::ZERO; cfg.n()];
    let t = ff.compute(&cfg.pos, &mut f);
    (t.energy, f)
}

#[test]
fn two_disks_analytic() {
    let (r1, r2, delta) = (0.45, 0.65, 0.02);
    let cfg = Config::new(
        vec![DVec2::new(3.0, 1.0), DVec2::new(3.0 + r1 + r2 - delta, 1.0)],
        vec![r1, r2],
        0.65,
        20.0,
    )
    .unwrap();
    let (e, f) = energy_and_forces(&cfg, ContactParams::default());
    let reff: f64 = r1 * r2 / (r1 + r2);
    let fm = KN * reff.sqrt() * delta.powf(1.5);
    assert!(
        (f[0].x + fm).abs() < 1e-9 * fm && f[0].y.abs() < 1e-12,
        "{:?}",
        f[0]
    );
    assert!((f[1].x - fm).abs() < 1e-9 * fm);
    assert!((e - 0.4 * KN * reff.sqrt() * delta.powf(2.5)).abs() < 1e-9 * e);
    let (obs, counts) = observe(&cfg, ContactParams::default()).unwrap();
    assert_eq!(obs.contacts, 1);
    assert_eq!(counts, vec![1, 1]);
    assert_eq!(obs.rattlers, 2);
    // virial: ℓ F / (2A)
    let area = cfg.area();
    assert!((obs.pressure - (r1 + r2 - delta) * fm / (2.0 * area)).abs() < 1e-12 * obs.pressure);
}

#[test]
fn disk_against_wall_both_conventions() {
    let (r, r_out, delta) = (0.65, 10.0, 0.01);
    let x = DVec2::new(0.6, 0.8) * (r_out - r + delta);
    let cfg = Config::new(vec![x], vec![r], 0.65, r_out).unwrap();
    for (conv, reff) in [
        (WallReff::Flat, r),
        (WallReff::Lammps, r * 2.0 * r_out / (2.0 * r_out - r)),
    ] {
        let p = ContactParams {
            wall_reff: conv,
            ..Default::default()
        };
        let (e, f) = energy_and_forces(&cfg, p);
        let fm = KN * f64::sqrt(reff) * delta.powf(1.5);
        // inward, along −x̂
        let want = -DVec2::new(0.6, 0.8) * fm;
        assert!(
            (f[0] - want).length() < 1e-9 * fm,
            "{conv:?}: {:?} vs {want:?}",
            f[0]
        );
        assert!((e - 0.4 * fm * delta).abs() < 1e-9 * e);
        let (obs, _) = observe(&cfg, p).unwrap();
        assert!((obs.p_wall - fm / (2.0 * std::f64::consts::PI * r_out)).abs() < 1e-12);
        assert_eq!(obs.pressure, 0.0, "wall contacts are not in the virial sum");
    }
}

/// A wall `wall_kn_factor` times stiffer than the grains (the research line's 5) scales
/// the wall contact's force and energy by that factor and leaves the central disk, a
/// grain, at k_n, in the minimiser's kernel and in the damped one alike.
#[test]
fn stiffer_wall_scales_wall_contacts_only() {
    let (r, r_in, r_out) = (0.65, 0.65, 10.0);
    let (dw, dc) = (0.01, 0.02);
    let xw = DVec2::new(0.6, 0.8) * (r_out - r + dw);
    let xc = DVec2::new(0.0, -(r + r_in - dc));
    let cfg = Config::new(vec![xw, xc], vec![r, r], r_in, r_out).unwrap();
    let soft = ContactParams::default();
    let stiff = ContactParams {
        wall_kn_factor: 5.0,
        ..Default::default()
    };
    let (e1, f1) = energy_and_forces(&cfg, soft);
    let (e5, f5) = energy_and_forces(&cfg, stiff);
    assert!((f5[0] - 5.0 * f1[0]).length() < 1e-9 * f1[0].length());
    assert_eq!(f5[1], f1[1], "the central disk keeps k_n");
    let ew = 0.4 * KN * r.sqrt() * dw.powf(2.5);
    assert!(
        (e5 - e1 - 4.0 * ew).abs() < 1e-9 * e5,
        "{e5} vs {e1} + 4 × {ew}"
    );
    // the damped kernel at rest gives the same elastic forces
    let mut ff = ForceField::new(&cfg, stiff).unwrap();
    let mut el = vec![DVec2::ZERO; 2];
    let mut dp = vec![DVec2::ZERO; 2];
    let t = ff.compute_damped(
        &cfg.pos,
        &[DVec2::ZERO; 2],
        NormalDamping {
            gamma_n: 50.0,
            limit_damping: false,
        },
        &mut el,
        &mut dp,
    );
    assert!((el[0] - f5[0]).length() < 1e-9 * f5[0].length());
    assert!((t.energy - e5).abs() < 1e-12 * e5);
    assert!(
        ContactParams {
            wall_kn_factor: 0.0,
            ..Default::default()
        }
        .validate()
        .is_err()
    );
    assert!(
        ContactParams {
            wall_kn_factor: f64::NAN,
            ..Default::default()
        }
        .validate()
        .is_err()
    );
}

#[test]
fn disk_against_central_disk() {
    let (r, r_in, delta) = (0.45, 0.8, 0.03);
    let cfg = Config::new(
        vec![DVec2::new(0.0, -(r + r_in - delta))],
        vec![r],
        r_in,
        10.0,
    )
    .unwrap();
    let (e, f) = energy_and_forces(&cfg, ContactParams::default());
    let reff: f64 = r * r_in / (r + r_in);
    let fm = KN * reff.sqrt() * delta.powf(1.5);
    assert!(
        (f[0] - DVec2::new(0.0, -fm)).length() < 1e-9 * fm,
        "pushed outward: {:?}",
        f[0]
    );
    assert!((e - 0.4 * fm * delta).abs() < 1e-9 * e);
    let (obs, _) = observe(&cfg, ContactParams::default()).unwrap();
    assert!((obs.p_in - fm / (2.0 * std::f64::consts::PI * r_in)).abs() < 1e-12);
    assert!((obs.inner_force_vec[1] - fm).abs() < 1e-9 * fm);
}

/// Random dense configuration: `n` disks near the central disk and the wall.
fn random_config(n: usize, seed: u64, r_out: f64) -> Config {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let r_in: f64 = 0.65;
    let mut pos = Vec::new();
    let mut radius = Vec::new();
    for i in 0..n {
        let r = if i % 2 == 0 { 0.45 } else { 0.65 };
        // allow overlaps with walls and each other
        let rho = rng
            .random_range((r_in * 0.7).powi(2)..(r_out + 0.1).powi(2))
            .sqrt();
        let th: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        pos.push(DVec2::new(rho * th.cos(), rho * th.sin()));
        radius.push(r);
    }
    Config::new(pos, radius, r_in, r_out).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// F = −∇E by central finite differences, including wall and central-disk contacts.
    #[test]
    fn forces_are_minus_energy_gradient(seed in 0u64..1000, n in 5usize..40, lammps in any::<bool>()) {
        let r_out = (n as f64 * 0.9).sqrt() + 1.5;
        let cfg = random_config(n, seed, r_out);
        let p = ContactParams { wall_reff: if lammps { WallReff::Lammps } else { WallReff::Flat }, ..Default::default() };
        let (_, f) = energy_and_forces(&cfg, p);
        let h = 1e-7;
        for i in 0..n {
            for dim in 0..2 {
                let mut plus = cfg.clone();
                let mut minus = cfg.clone();
                plus.pos[i][dim] += h;
                minus.pos[i][dim] -= h;
                let g = (energy_and_forces(&plus, p).0 - energy_and_forces(&minus, p).0) / (2.0 * h);
                let scale = 1.0 + f[i].length();
                prop_assert!((f[i][dim] + g).abs() < 2e-4 * scale, "disk {} dim {}: F {} vs -dE {}", i, dim, f[i][dim], -g);
            }
        }
    }

    /// Σ forces on mobile disks + force on wall + force on central disk = 0.
    #[test]
    fn newtons_third_law(seed in 0u64..1000, n in 5usize..200) {
        let r_out = (n as f64 * 0.9).sqrt() + 1.5;
        let cfg = random_config(n, seed, r_out);
        let mut ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
        let mut f = vec![DVec2::ZERO; n];
        let t = ff.compute(&cfg.pos, &mut f);
        let total: DVec2 = f.iter().copied().sum::<DVec2>() + t.wall_force_vec + t.inner_force_vec;
        let scale: f64 = f.iter().map(|v| v.length()).sum::<f64>() + 1.0;
        prop_assert!(total.length() < 1e-12 * scale, "net force {:?}", total);
    }

    /// After any sequence of moves, the list-based engine finds exactly the contacts of an
    /// O(N²) search, and the same energy as a freshly built engine.
    #[test]
    fn neighbour_list_equals_brute_force(seed in 0u64..1000, moves in prop::collection::vec(0.0f64..0.6, 1..12)) {
        let n = 150;
        let r_out = (n as f64 * 0.9).sqrt() + 1.5;
        let mut cfg = random_config(n, seed, r_out);
        let mut ff = ForceField::new(&cfg, ContactParams { skin: 0.2, ..Default::default() }).unwrap();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed ^ 0xabc);
        let mut f = vec![DVec2::ZERO; n];
        for amp in moves {
            for p in cfg.pos.iter_mut() {
                // moves both below and above half the skin
                *p += DVec2::new(rng.random_range(-amp..=amp), rng.random_range(-amp..=amp)) * 0.3;
            }
            let t = ff.compute(&cfg.pos, &mut f);
            let counts = ff.contact_counts(&cfg.pos);
            let brute = brute_force_contacts(&cfg.pos, &cfg.radius);
            let mut want = vec![0u32; n];
            for &(i, j) in &brute { want[i as usize] += 1; want[j as usize] += 1; }
            for i in 0..n {
                let l = cfg.pos[i].length();
                if l + cfg.radius[i] > cfg.r_out { want[i] += 1; }
                if l < cfg.radius[i] + cfg.r_in { want[i] += 1; }
            }
            prop_assert_eq!(&counts, &want);
            let fresh = energy_and_forces(&cfg, ContactParams { skin: 0.2, ..Default::default() }).0;
            prop_assert!((t.energy - fresh).abs() <= 1e-12 * fresh.max(1.0));
        }
    }
}

/// Contract: forces and sums are bitwise identical for 1 and 2 rayon threads.
#[test]
fn bitwise_identical_for_any_thread_count() {
    let cfg = random_config(5000, 3, 5000f64.sqrt() * 0.95);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
            let mut f = vec![DVec2::ZERO; cfg.n()];
            let t = ff.compute(&cfg.pos, &mut f);
            (t, f)
        })
    };
    let (t1, f1) = run(1);
    let (t2, f2) = run(2);
    assert_eq!(t1.energy.to_bits(), t2.energy.to_bits());
    assert_eq!(t1.virial.to_bits(), t2.virial.to_bits());
    assert!(
        f1.iter()
            .zip(&f2)
            .all(|(a, b)| a.x.to_bits() == b.x.to_bits() && a.y.to_bits() == b.y.to_bits())
    );
}

/// A hash of the bits of a force array.
fn bits(f: &[DVec2]) -> u64 {
    f.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, v| {
        (h ^ v.x.to_bits()).wrapping_mul(0x100_0000_01b3) ^ v.y.to_bits().rotate_left(17)
    })
}

/// The bits of every total.
fn totals_bits(t: &amorph_contact::Totals) -> [u64; 10] {
    [
        t.energy,
        t.virial,
        t.wall_force,
        t.inner_force,
        t.wall_force_vec.x,
        t.wall_force_vec.y,
        t.inner_force_vec.x,
        t.inner_force_vec.y,
        t.wall_moment,
        t.wall_de_dr_out,
    ]
    .map(f64::to_bits)
}

/// `compute_grouped` is `compute` to the bit (forces and every total) for any group size,
/// kernel and thread count, and each group's hook sees that group's final forces (its
/// central-disk and wall terms included: the disks are in random order, so the rim
/// disks are spread over every group); a group size that is no multiple of the kernel's
/// chunk, or an `out` of the wrong length, is refused before anything is computed.
#[test]
fn grouped_evaluation_is_compute_to_the_bit_and_hooks_see_final_forces() {
    let n = 5000;
    let cfg = random_config(n, 5, (n as f64).sqrt() * 0.95);
    let q = ForceField::GROUP_QUANTUM;
    for kernel in [Kernel::Half, Kernel::Radii] {
        let mut ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
        ff.set_kernel(kernel);
        let mut f_ref = vec![DVec2::ZERO; n];
        let t_ref = ff.compute(&cfg.pos, &mut f_ref);
        assert!(
            t_ref.wall_force > 0.0 && t_ref.inner_force > 0.0,
            "rim contacts exercised"
        );
        for threads in [1, 2] {
            for group in [q, 2 * q, 3 * q, 8 * q] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let (t, f, out) = pool.install(|| {
                    let mut ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
                    ff.set_kernel(kernel);
                    let mut f = vec![DVec2::ZERO; n];
                    let mut out = vec![(0usize, 0u64); n.div_ceil(group)];
                    let t = ff
                        .compute_grouped(&cfg.pos, &mut f, group, &mut out, &|g, fg| {
                            (g * group + fg.len(), bits(fg))
                        })
                        .expect("a multiple of the quantum");
                    (t, f, out)
                });
                let what = format!("{kernel:?}, {threads} threads, groups of {group}");
                assert_eq!(totals_bits(&t), totals_bits(&t_ref), "{what}: totals");
                assert_eq!(bits(&f), bits(&f_ref), "{what}: forces");
                for (g, &(end, h)) in out.iter().enumerate() {
                    let r = g * group..((g + 1) * group).min(n);
                    assert_eq!(end, r.end, "{what}: group {g}'s length");
                    assert_eq!(h, bits(&f_ref[r]), "{what}: group {g} saw other forces");
                }
            }
        }
    }
    let mut ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
    let mut f = vec![DVec2::splat(f64::NAN); n];
    for (group, slots) in [(0, 1), (q + 1, n.div_ceil(q + 1)), (2 * q, 2)] {
        let mut out = vec![0u8; slots];
        assert!(
            ff.compute_grouped(&cfg.pos, &mut f, group, &mut out, &|_, _| 1)
                .is_none(),
            "groups of {group}, {slots} slots"
        );
        assert!(f.iter().all(|v| v.x.is_nan()) && out.iter().all(|&o| o == 0));
    }
}

/// `compute_grouped_scaled(s, λ)` is `compute_grouped` at the placed positions x = s·λ
/// to the bit (forces, every total, the hooks' views, the list's rebuilds) over a run of
/// evaluations whose scale and reduced positions change, with rebuilds in it (moves past
/// half the skin, a wall moved outward), for both kernels and 1 and 2 threads. It fails
/// when the kernel reads a position unscaled, or scales the skin check's or a rim term's.
#[test]
fn scaled_evaluation_is_the_placed_one_to_the_bit() {
    let n = 5000;
    let cfg = random_config(n, 9, (n as f64).sqrt() * 0.95);
    let group = 2 * ForceField::GROUP_QUANTUM;
    // the reduced positions of the run's evaluations and their scales: small moves, a
    // move past half the skin (a rebuild), a wall moved out (another)
    let mut rng = rand_pcg::Pcg64::seed_from_u64(31);
    let mut steps = Vec::new();
    let mut s = cfg.pos.clone();
    for (k, lam) in [1.0, 0.9993, 1.0011, 1.0011, 1.004, 0.998, 1.05, 1.0501]
        .into_iter()
        .enumerate()
    {
        let amp = if k == 4 { 0.2 } else { 0.01 };
        for p in s.iter_mut() {
            *p += DVec2::new(rng.random_range(-amp..=amp), rng.random_range(-amp..=amp));
        }
        steps.push((s.clone(), lam));
    }
    for kernel in [Kernel::Half, Kernel::Radii] {
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut placed_ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
                let mut scaled_ff = placed_ff.clone();
                placed_ff.set_kernel(kernel);
                scaled_ff.set_kernel(kernel);
                let mut scratch = Vec::new();
                let mut hit_wall = false;
                for (k, (s, lam)) in steps.iter().enumerate() {
                    let what = format!("{kernel:?}, {threads} threads, evaluation {k}");
                    let r_out = cfg.r_out * lam;
                    let x: Vec<DVec2> = s.iter().map(|p| *p * *lam).collect();
                    let mut f_ref = vec![DVec2::ZERO; n];
                    let mut out_ref = vec![0u64; n.div_ceil(group)];
                    placed_ff.move_wall(r_out);
                    let t_ref = placed_ff
                        .compute_grouped(&x, &mut f_ref, group, &mut out_ref, &|_, fg| bits(fg))
                        .unwrap();
                    let mut f = vec![DVec2::ZERO; n];
                    let mut out = vec![0u64; n.div_ceil(group)];
                    scaled_ff.move_wall(r_out);
                    let t = scaled_ff
                        .compute_grouped_scaled(
                            s,
                            *lam,
                            &mut scratch,
                            &mut f,
                            group,
                            &mut out,
                            &|_, fg| bits(fg),
                        )
                        .unwrap();
                    assert_eq!(totals_bits(&t), totals_bits(&t_ref), "{what}: totals");
                    assert_eq!(bits(&f), bits(&f_ref), "{what}: forces");
                    assert_eq!(out, out_ref, "{what}: hooks");
                    assert_eq!(
                        scaled_ff.neighbour_list().builds(),
                        placed_ff.neighbour_list().builds(),
                        "{what}: list builds"
                    );
                    assert_eq!(
                        scaled_ff.neighbour_list().state(),
                        placed_ff.neighbour_list().state(),
                        "{what}: list state"
                    );
                    hit_wall |= t_ref.wall_force > 0.0 && t_ref.inner_force > 0.0;
                }
                assert!(hit_wall, "rim contacts exercised");
                assert!(
                    placed_ff.neighbour_list().builds() >= 3,
                    "rebuilds exercised ({} builds)",
                    placed_ff.neighbour_list().builds()
                );
            });
        }
    }
}

#[test]
fn inflation_invalidates_central_candidates() {
    // a disk just outside the central disk's reach comes into contact when r_in grows
    let cfg = Config::new(
        vec![DVec2::new(0.65 + 0.45 + 0.5, 0.0)],
        vec![0.45],
        0.65,
        10.0,
    )
    .unwrap();
    let mut ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
    let mut f = vec![DVec2::ZERO];
    assert_eq!(ff.compute(&cfg.pos, &mut f).energy, 0.0);
    ff.set_r_in(0.65 * 1.9);
    let t = ff.compute(&cfg.pos, &mut f);
    assert!(t.energy > 0.0 && f[0].x > 0.0);
}

/// Every kernel variant gives the same forces, energy and virial to rounding, and each is
/// bitwise identical for 1 and 2 threads; pairs give exactly opposite forces (full list,
/// same operations for (i, j) and (j, i)), including odd neighbour counts.
#[test]
fn kernel_variants_agree() {
    let cfg = random_config(3000, 9, 3000f64.sqrt() * 0.95);
    let run = |kernel: Kernel, threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let mut ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
                ff.set_kernel(kernel);
                assert_eq!(ff.kernel(), kernel);
                let mut f = vec![DVec2::ZERO; cfg.n()];
                let t = ff.compute(&cfg.pos, &mut f);
                let odd = (0..cfg.n())
                    .filter(|&i| ff.neighbour_list().neighbours(i).len() % 2 == 1)
                    .count();
                (t, f, odd)
            })
    };
    let (t0, f0, odd) = run(Kernel::Radii, 1);
    assert!(
        odd > 100,
        "the test must exercise odd neighbour counts ({odd})"
    );
    assert!(t0.energy > 0.0);
    let fscale = f0.iter().map(|v| v.length()).fold(0.0, f64::max);
    for kernel in [Kernel::Radii, Kernel::Half] {
        let (t1, f1, _) = run(kernel, 1);
        let (t2, f2, _) = run(kernel, 2);
        assert_eq!(t1.energy.to_bits(), t2.energy.to_bits(), "{kernel:?}");
        assert_eq!(t1.virial.to_bits(), t2.virial.to_bits(), "{kernel:?}");
        assert!(
            f1.iter()
                .zip(&f2)
                .all(|(a, b)| a.to_array().map(f64::to_bits) == b.to_array().map(f64::to_bits))
        );
        assert!(
            (t1.energy - t0.energy).abs() <= 1e-12 * t0.energy,
            "{kernel:?}"
        );
        assert!(
            (t1.virial - t0.virial).abs() <= 1e-12 * t0.virial,
            "{kernel:?}"
        );
        for (a, b) in f1.iter().zip(&f0) {
            assert!(
                (*a - *b).length() <= 1e-12 * fscale,
                "{kernel:?}: {a} vs {b}"
            );
        }
    }
    // two disks alone, with one (odd) and then two more neighbours (even): exact ±F
    for extra in [0usize, 1, 2] {
        let mut pos = vec![DVec2::new(3.0, 1.0), DVec2::new(4.05, 1.03)];
        let mut radius = vec![0.45, 0.65];
        for k in 0..extra {
            pos.push(DVec2::new(3.2 + 0.5 * k as f64, 1.95));
            radius.push(0.45);
        }
        let c = Config::new(pos, radius, 0.65, 20.0).unwrap();
        let mut ff = ForceField::new(&c, ContactParams::default()).unwrap();
        let mut f = vec![DVec2::ZERO; c.n()];
        ff.compute(&c.pos, &mut f);
        if extra == 0 {
            assert_eq!(f[0], -f[1]);
            assert!(f[0].x < 0.0);
        }
        let total: DVec2 = f.iter().copied().sum();
        assert!(total.length() <= 1e-12 * f[0].length(), "{extra}: {total}");
    }
}

/// A wall moved by `move_wall`: the list is kept while the wall has moved inward by less
/// than half the skin since the build, rebuilt otherwise, and in every case the energy,
/// the wall sums and the forces equal those of a freshly built engine at that wall
/// radius (a kept list misses no wall contact).
#[test]
fn a_moved_wall_keeps_the_list_only_while_it_is_safe() {
    let n = 400;
    let cfg = random_config(n, 11, (n as f64 * 0.9).sqrt() + 1.5);
    let p = ContactParams {
        skin: 0.2,
        wall_reff: WallReff::Lammps,
        ..Default::default()
    };
    let mut ff = ForceField::new(&cfg, p).unwrap();
    let mut f = vec![DVec2::ZERO; n];
    ff.compute(&cfg.pos, &mut f);
    let builds = ff.neighbour_list().builds();
    let r0 = cfg.r_out;
    // inward by 0.09 (< skin/2 = 0.1), outward, back: one list; then 0.11 inward: rebuilt
    for (dr, kept) in [
        (-0.05, true),
        (-0.09, true),
        (0.3, true),
        (0.0, true),
        (-0.11, false),
    ] {
        let before = ff.neighbour_list().builds();
        ff.move_wall(r0 + dr);
        let t = ff.compute(&cfg.pos, &mut f);
        assert_eq!(ff.neighbour_list().builds() == before, kept, "dr = {dr}");
        let mut c = cfg.clone();
        c.r_out = r0 + dr;
        let mut fresh = ForceField::new(&c, p).unwrap();
        let mut g = vec![DVec2::ZERO; n];
        let u = fresh.compute(&c.pos, &mut g);
        assert!((t.energy - u.energy).abs() <= 1e-12 * u.energy, "dr = {dr}");
        assert!(u.wall_force > 0.0 && u.wall_moment > 0.0);
        for (a, b) in [
            (t.wall_force, u.wall_force),
            (t.wall_moment, u.wall_moment),
            (t.wall_de_dr_out, u.wall_de_dr_out),
        ] {
            assert!((a - b).abs() <= 1e-12 * b.abs(), "dr = {dr}: {a} vs {b}");
        }
        for (a, b) in f.iter().zip(&g) {
            assert!((*a - *b).length() <= 1e-9 * (1.0 + b.length()), "dr = {dr}");
        }
    }
    assert_eq!(ff.neighbour_list().builds(), builds + 1);
}

/// ∂E/∂r_out at fixed positions (`wall_de_dr_out`) by a central finite difference in
/// r_out, for both wall conventions and a stiffer wall.
#[test]
fn the_wall_derivative_is_that_of_the_energy() {
    let n = 300;
    let cfg = random_config(n, 5, (n as f64 * 0.9).sqrt() + 1.5);
    for (wall_reff, wall_kn_factor) in [
        (WallReff::Flat, 1.0),
        (WallReff::Lammps, 1.0),
        (WallReff::Lammps, 5.0),
    ] {
        let p = ContactParams {
            wall_reff,
            wall_kn_factor,
            ..Default::default()
        };
        let at = |r: f64| {
            let mut c = cfg.clone();
            c.r_out = r;
            let mut ff = ForceField::new(&c, p).unwrap();
            let mut f = vec![DVec2::ZERO; n];
            ff.compute(&c.pos, &mut f)
        };
        let t = at(cfg.r_out);
        assert!(t.wall_force > 0.0);
        let h = 1e-6;
        let fd = (at(cfg.r_out + h).energy - at(cfg.r_out - h).energy) / (2.0 * h);
        assert!(
            (fd - t.wall_de_dr_out).abs() <= 1e-6 * t.wall_force,
            "{wall_reff:?} ×{wall_kn_factor}: {} vs finite difference {fd}",
            t.wall_de_dr_out
        );
    }
}

/// The curvature bound lies above the largest eigenvalue of the Hessian (central finite
/// differences of the forces, largest eigenvalue by power iteration), for pairs, wall
/// and central-disk contacts in both wall conventions and a stiffer wall, and is not
/// looser than the factor 4 a Gershgorin bound of a disordered packing can cost.
#[test]
fn the_curvature_bound_lies_above_the_hessian_spectrum() {
    for (seed, wall_reff, wall_kn_factor) in [
        (1, WallReff::Flat, 1.0),
        (2, WallReff::Lammps, 1.0),
        (3, WallReff::Flat, 5.0),
    ] {
        let cfg = random_config(40, seed, 3.6);
        let p = ContactParams {
            wall_reff,
            wall_kn_factor,
            ..ContactParams::default()
        };
        let mut ff = ForceField::new(&cfg, p).unwrap();
        let bound = ff.curvature_bound(&cfg.pos);
        let n = 2 * cfg.n();
        let h = 1e-7;
        // column k of the Hessian: −(F(x + h e_k) − F(x − h e_k))/(2h)
        let mut hess = vec![vec![0.0; n]; n];
        for k in 0..n {
            let mut col = vec![0.0; n];
            for (sign, scale) in [(1.0, -0.5 / h), (-1.0, 0.5 / h)] {
                let mut c = cfg.clone();
                let x: &mut [f64] = bytemuck::cast_slice_mut(&mut c.pos);
                x[k] += sign * h;
                let (_, f) = energy_and_forces(&c, p);
                let f: &[f64] = bytemuck::cast_slice(&f);
                for (a, b) in col.iter_mut().zip(f) {
                    *a += scale * b;
                }
            }
            for (row, v) in hess.iter_mut().zip(col) {
                row[k] = v;
            }
        }
        // power iteration on H + shift (the shift keeps the largest eigenvalue the
        // dominant one against the small negative ones of the tangential terms)
        let shift = 0.1 * bound;
        let mut v: Vec<f64> = (0..n).map(|i| 1.0 + (i % 7) as f64).collect();
        let mut lam = 0.0;
        for _ in 0..3000 {
            let w: Vec<f64> = hess
                .iter()
                .zip(&v)
                .map(|(row, vi)| row.iter().zip(&v).map(|(a, b)| a * b).sum::<f64>() + shift * vi)
                .collect();
            let norm = w.iter().map(|a| a * a).sum::<f64>().sqrt();
            lam = norm;
            v = w.into_iter().map(|a| a / norm).collect();
        }
        let lam_max = lam - shift;
        assert!(lam_max > 0.0, "seed {seed}: no positive curvature found");
        assert!(
            bound >= lam_max * (1.0 - 1e-4),
            "seed {seed}: bound {bound:.6e} below the largest eigenvalue {lam_max:.6e}"
        );
        assert!(
            bound <= 4.0 * lam_max,
            "seed {seed}: bound {bound:.6e} more than 4× the largest eigenvalue {lam_max:.6e}"
        );
        // the per-disk rows: their largest is the bound, bit for bit, and each lies above
        // its disk's block row of the Hessian, Σ_j ‖H_ij‖₂ ≥ Σ_j ‖H_ij‖_∞/√2 (the
        // ∞-norm of a 2×2 block over √2 is a lower bound of its 2-norm)
        let rows = ff.curvature_rows(&cfg.pos);
        assert_eq!(rows.iter().copied().fold(0.0, f64::max), bound);
        let mut rattlers = 0;
        for (i, &r) in rows.iter().enumerate() {
            let mut s = 0.0;
            for j in 0..cfg.n() {
                let b = |a: usize, c: usize| hess[2 * i + a][2 * j + c];
                s += (b(0, 0).abs() + b(0, 1).abs()).max(b(1, 0).abs() + b(1, 1).abs())
                    / std::f64::consts::SQRT_2;
            }
            assert!(
                s <= r * (1.0 + 1e-4) + 1e-3,
                "seed {seed}, disk {i}: row {r:.4e} below the Hessian's {s:.4e}"
            );
            rattlers += usize::from(r == 0.0);
        }
        assert!(
            rattlers < cfg.n() / 2,
            "seed {seed}: {rattlers} rows of zero"
        );
    }
}

/// Each disk's energy share: half of each pair, all of its wall and central-disk
/// contacts (analytic on three disks), and the shares add up to the total energy on
/// random dense configurations in both wall conventions and with a stiffer wall.
#[test]
fn disk_energies_split_the_total() {
    let (r1, r2, d) = (0.45, 0.65, 0.02);
    let (r_in, r_out) = (0.65, 10.0);
    // disk 0 touches the central disk (overlap d) and disk 1 (overlap d); disk 2 touches
    // only the wall (overlap d/2); no other contact
    let x0 = DVec2::new(r_in + r1 - d, 0.0);
    let x1 = x0 + DVec2::new(0.0, r1 + r2 - d);
    let x2 = DVec2::new(-(r_out - r2 + 0.5 * d), 0.0);
    let cfg = Config::new(vec![x0, x1, x2], vec![r1, r2, r2], r_in, r_out).unwrap();
    let p = ContactParams {
        wall_kn_factor: 5.0,
        ..Default::default()
    };
    let u = |kn: f64, reff: f64, delta: f64| 0.4 * kn * reff.sqrt() * delta.powf(2.5);
    let pair = u(KN, r1 * r2 / (r1 + r2), d);
    let central = u(KN, r1 * r_in / (r1 + r_in), d);
    let wall = u(5.0 * KN, r2, 0.5 * d);
    let mut ff = ForceField::new(&cfg, p).unwrap();
    let e = ff.disk_energies(&cfg.pos);
    for (got, want) in e.iter().zip([0.5 * pair + central, 0.5 * pair, wall]) {
        assert!((got - want).abs() < 1e-12 * want, "{e:?}");
    }
    for seed in 0..6u64 {
        let n = 300;
        let cfg = random_config(n, seed, (n as f64 * 0.9).sqrt() + 1.5);
        for (conv, factor) in [(WallReff::Flat, 1.0), (WallReff::Lammps, 5.0)] {
            let p = ContactParams {
                wall_reff: conv,
                wall_kn_factor: factor,
                ..Default::default()
            };
            let (total, _) = energy_and_forces(&cfg, p);
            let e = ForceField::new(&cfg, p).unwrap().disk_energies(&cfg.pos);
            let sum: f64 = e.iter().sum();
            assert!(total > 0.0 && e.iter().all(|&x| x >= 0.0));
            assert!(
                (sum - total).abs() < 1e-12 * total,
                "seed {seed}: Σ shares {sum} against E {total}"
            );
        }
    }
}
