//! Tests of amorph-packing: seeded placement, FIRE relaxation, the pressure search,
//! thread-count determinism and parameter checks (physics.md §1–3).

use amorph_contact::{Config, observe};
use amorph_fire::{FireError, FireParams};
use amorph_packing::{
    PackParams, Packing, PackingError, PressureSearch, Target, pack, random_placement,
};

const R1: f64 = 0.45;
const R2: f64 = 0.65;
const R_IN: f64 = 0.65;

fn bits(c: &Config) -> Vec<u64> {
    c.pos
        .iter()
        .flat_map(|p| [p.x.to_bits(), p.y.to_bits()])
        .chain(c.radius.iter().map(|r| r.to_bits()))
        .chain([c.r_in.to_bits(), c.r_out.to_bits()])
        .collect()
}

fn pack_ok(params: &PackParams) -> Packing {
    pack(params, &mut |_| {}).unwrap_or_else(|e| panic!("pack({params:?}) failed: {e}"))
}

// ---------------------------------------------------------------- random placement

#[test]
fn placement_is_deterministic_per_seed_and_differs_between_seeds() {
    let a = random_placement(1000, (R1, R2), R_IN, 20.0, 7).unwrap();
    let b = random_placement(1000, (R1, R2), R_IN, 20.0, 7).unwrap();
    let c = random_placement(1000, (R1, R2), R_IN, 20.0, 8).unwrap();
    assert_eq!(bits(&a), bits(&b), "same seed must give the same bits");
    let same = a.pos.iter().zip(&c.pos).filter(|(p, q)| p == q).count();
    assert!(same < 10, "seeds 7 and 8 share {same} of 1000 positions");
}

#[test]
fn placement_respects_the_annulus_and_the_size_mix() {
    for &(n, r_out, seed) in &[
        (1000usize, 20.0, 1u64),
        (501, 14.0, 2),
        (1, 3.0, 3),
        (2, 3.0, 4),
    ] {
        let cfg = random_placement(n, (R1, R2), R_IN, r_out, seed).unwrap();
        assert_eq!(cfg.n(), n);
        assert_eq!(cfg.radius.len(), n);
        assert_eq!((cfg.r_in, cfg.r_out), (R_IN, r_out));
        for (i, (p, &r)) in cfg.pos.iter().zip(&cfg.radius).enumerate() {
            let d = p.length();
            // rounding of sqrt and cos/sin: allow a few ulps of r_out
            let eps = 1e-12 * r_out;
            assert!(
                d >= R_IN + r - eps && d <= r_out - r + eps,
                "n={n}: disk {i} (R={r}) at |x| = {d}, outside [{}, {}]",
                R_IN + r,
                r_out - r
            );
        }
        let small = cfg.radius.iter().filter(|&&r| r == R1).count();
        let large = cfg.radius.iter().filter(|&&r| r == R2).count();
        assert_eq!(small, n.div_ceil(2), "n={n}: N odd → one more small");
        assert_eq!(small + large, n, "only the two radii");
    }
}

#[test]
fn placement_is_morton_ordered_and_loses_no_disk() {
    let n = 2001;
    let cfg = random_placement(n, (R1, R2), R_IN, 30.0, 11).unwrap();
    // no disk lost or duplicated by the reordering: all positions distinct, mix kept
    let mut keys: Vec<(u64, u64)> = cfg
        .pos
        .iter()
        .map(|p| (p.x.to_bits(), p.y.to_bits()))
        .collect();
    keys.sort_unstable();
    keys.dedup();
    assert_eq!(keys.len(), n, "duplicated positions after the Morton sort");
    assert_eq!(
        cfg.radius.iter().filter(|&&r| r == R1).count(),
        n.div_ceil(2)
    );
    // already in Morton order with the cell the placement uses (2 R2): sorting again is
    // the identity permutation
    let mut again = cfg.clone();
    let perm = again.sort_spatially(2.0 * R2);
    assert_eq!(perm, (0..n).collect::<Vec<_>>(), "not in Morton order");
    // and the order is spatially local: consecutive disks are near each other on average
    let mean_step: f64 = cfg
        .pos
        .windows(2)
        .map(|w| (w[1] - w[0]).length())
        .sum::<f64>()
        / (n - 1) as f64;
    assert!(
        mean_step < 5.0,
        "mean distance between consecutive disks {mean_step} (r_out 30): not local"
    );
}

// ---------------------------------------------------------------- relaxation

#[test]
fn fire_converges_on_a_small_packing() {
    let params = PackParams {
        n: 500,
        seed: 3,
        target: Target::Phi(0.88),
        ..PackParams::default()
    };
    let pk = pack_ok(&params);
    assert_eq!(pk.relaxations.len(), 1);
    assert!(pk.relaxations[0].fire.as_ref().unwrap().converged);
    assert!(pk.search.is_empty());
    assert!(
        (pk.config.phi() - 0.88).abs() < 1e-12,
        "Φ = {}",
        pk.config.phi()
    );
    // independent of the FIRE report: a fresh force evaluation on the returned config
    let (obs, counts) = observe(&pk.config, params.contact).unwrap();
    assert!(obs.f_max < 1e-6, "F_max = {:e}", obs.f_max);
    assert!(obs.pressure > 0.0 && obs.energy > 0.0, "Φ = 0.88 is jammed");
    assert_eq!(counts.len(), 500);
    assert_eq!(obs, pk.observables);
}

#[test]
fn non_convergence_is_reported_with_f_max() {
    let params = PackParams {
        n: 500,
        seed: 3,
        target: Target::Phi(0.88),
        fire: FireParams {
            max_steps: 5,
            ..FireParams::default()
        },
        ..PackParams::default()
    };
    match pack(&params, &mut |_| {}) {
        Err(PackingError::Relax {
            stage,
            error:
                FireError::NotConverged {
                    steps,
                    f_max,
                    f_tol,
                    ref report,
                    ..
                },
        }) => {
            assert_eq!(stage, "initial");
            assert_eq!(steps, 5);
            assert_eq!(f_tol, 1e-6);
            assert!(f_max.is_finite() && f_max >= f_tol, "F_max = {f_max}");
            assert!(
                f_max > 1.0,
                "5 steps from random cannot be near relaxed: {f_max}"
            );
            assert!(!report.converged && report.steps == 5 && report.f_max == f_max);
        }
        other => panic!("expected Relax(NotConverged), got {other:?}"),
    }
    let e = pack(&params, &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("did not converge") && e.contains("F_max"), "{e}");
}

// ---------------------------------------------------------------- pressure search

/// Check the search result and the virial/wall pressure relation.
///
/// In equilibrium Σ_i x_i·F_i = 0 summed over mobile disks gives the exact identity
/// Σ_contacts ℓ_c F_c = Σ_wall |x_i| F_i^wall (the central disk sits at the origin, so
/// its contacts appear in the virial with ℓ = |x_i|). Hence
/// 2A P = Σ_wall (r_out − ρ_i) F_i^wall with ρ_i = R_i − δ_i, and
/// ρ̄ ≡ r_out (1 − (P/P_wall)(1 − r_in²/r_out²)) is the wall-force–weighted mean of ρ_i,
/// which must lie in [R1 − δ_max, R2]. So (P_wall − P)/P ≈ ρ̄/r_out ≈ ⟨R⟩/r_out, the
/// O(⟨R⟩/r_out) correction (measured: 0.027–0.042 for N = 500–1000, matching ⟨R⟩/r_out
/// to 5 %). The bound used: ρ̄ ∈ [R1 − 0.02, R2 + 0.001] (δ ≲ 4·10⁻³ at P = 30; the
/// residual F_max < 10⁻⁶ changes ρ̄ by far less than 10⁻³).
fn check_pressure(pk: &Packing, method: PressureSearch, p: f64, rel_tol: f64) {
    let obs = &pk.observables;
    assert!(
        (obs.pressure - p).abs() <= rel_tol * p,
        "P = {} vs target {p} ± {}",
        obs.pressure,
        rel_tol * p
    );
    assert!(obs.f_max < 1e-6, "F_max = {:e}", obs.f_max);
    let last = pk
        .search
        .last()
        .expect("a pressure search records its steps");
    assert_eq!(last.r_out, pk.config.r_out);
    // the bracket: one relaxation per step (the first is the initial one); the enthalpy
    // route: a minimisation and a relaxation at fixed r_out per step after the start
    let per_step = match method {
        PressureSearch::Bracket => pk.search.len(),
        PressureSearch::Enthalpy => 1 + 2 * (pk.search.len() - 1),
    };
    assert_eq!(per_step, pk.relaxations.len());
    let (r_in, r_out) = (pk.config.r_in, pk.config.r_out);
    let rho = r_out * (1.0 - (obs.pressure / obs.p_wall) * (1.0 - (r_in / r_out).powi(2)));
    assert!(
        rho > R1 - 0.02 && rho < R2 + 1e-3,
        "virial P = {} and wall P = {} imply a mean wall-disk radius {rho}, outside [R1, R2]",
        obs.pressure,
        obs.p_wall
    );
    let rel = (obs.p_wall - obs.pressure) / obs.pressure;
    let r_mean = pk.config.radius.iter().sum::<f64>() / pk.config.n() as f64;
    assert!(
        rel > 0.0 && rel < R2 / r_out + 0.01,
        "(P_wall − P)/P = {rel}, ⟨R⟩/r_out = {}",
        r_mean / r_out
    );
}

const METHODS: [PressureSearch; 2] = [PressureSearch::Bracket, PressureSearch::Enthalpy];

#[test]
fn pressure_search_reaches_p30() {
    for pressure_search in METHODS {
        let params = PackParams {
            n: 800,
            seed: 1,
            target: Target::Pressure {
                p: 30.0,
                rel_tol: 0.01,
            },
            pressure_search,
            ..PackParams::default()
        };
        let pk = pack_ok(&params);
        check_pressure(&pk, pressure_search, 30.0, 0.01);
    }
}

#[test]
fn pressure_search_reaches_p2_near_jamming() {
    for pressure_search in METHODS {
        let params = PackParams {
            n: 800,
            seed: 2,
            target: Target::Pressure {
                p: 2.0,
                rel_tol: 0.01,
            },
            pressure_search,
            ..PackParams::default()
        };
        let pk = pack_ok(&params);
        check_pressure(&pk, pressure_search, 2.0, 0.01);
        // closer to jamming than P = 30 from the same start: a lower Φ
        assert!(
            pk.config.phi() < params.phi_start,
            "Φ = {}",
            pk.config.phi()
        );
    }
}

// ---------------------------------------------------------------- determinism

#[test]
fn pack_is_bitwise_identical_for_1_and_2_threads() {
    // N = 7000: 7 contact chunks (CHUNK = 1024 disks) and 7 FIRE chunks of 2048
    // coordinates' worth ≥ 4, so both run their parallel paths with 2 threads.
    let params = PackParams {
        n: 7000,
        seed: 5,
        target: Target::Phi(0.86),
        fire: FireParams {
            f_tol: 1e-3,
            ..FireParams::default()
        },
        ..PackParams::default()
    };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| pack_ok(&params))
    };
    let (a, b) = (run(1), run(2));
    assert!(
        a.relaxations[0].list_builds > 1,
        "the test should rebuild the list"
    );
    assert_eq!(bits(&a.config), bits(&b.config));
    assert_eq!(a.observables, b.observables);
    assert_eq!(a.relaxations[0].fire, b.relaxations[0].fire);
}

// ---------------------------------------------------------------- parameters

fn bad(params: PackParams) -> String {
    match pack(&params, &mut |_| {}) {
        Err(PackingError::BadParameter(msg)) => msg,
        other => panic!("expected BadParameter for {params:?}, got {other:?}"),
    }
}

#[test]
fn bad_parameters_name_the_problem() {
    let m = bad(PackParams {
        n: 0,
        ..PackParams::default()
    });
    assert!(m.contains("n must be"), "{m}");
    for phi in [1.0, 1.5, 0.0, -0.2, f64::NAN] {
        let m = bad(PackParams {
            target: Target::Phi(phi),
            ..PackParams::default()
        });
        assert!(m.contains("Φ"), "Φ = {phi}: {m}");
    }
    for p in [-1.0, 0.0, f64::INFINITY] {
        let m = bad(PackParams {
            target: Target::Pressure { p, rel_tol: 0.01 },
            ..PackParams::default()
        });
        assert!(
            m.contains("pressure") && m.contains("positive"),
            "p = {p}: {m}"
        );
    }
    let m = bad(PackParams {
        target: Target::Pressure {
            p: 1.0,
            rel_tol: 0.0,
        },
        ..PackParams::default()
    });
    assert!(m.contains("tolerance"), "{m}");
    // a wall too close for any disk
    let m = bad(PackParams {
        target: Target::ROut(1.0),
        ..PackParams::default()
    });
    assert!(m.contains("no room"), "{m}");
    match random_placement(10, (-0.45, 0.65), R_IN, 10.0, 1) {
        Err(PackingError::BadParameter(m)) => assert!(m.contains("radii"), "{m}"),
        other => panic!("negative radius accepted: {other:?}"),
    }
}

/// Progress reaches the caller's (non-Send) callback from either path of `relax_with`:
/// called from outside the rayon pool (the minimisation runs as one pool job) and from
/// inside it; both give the same bits.
#[test]
fn relax_reports_progress_inside_and_outside_the_pool() {
    use amorph_packing::relax_with;
    use std::cell::RefCell;
    let start = random_placement(600, (R1, R2), R_IN, 15.0, 4).unwrap();
    let run = || {
        let seen = RefCell::new(Vec::new());
        let mut cfg = start.clone();
        let rep = relax_with(
            &mut cfg,
            Default::default(),
            &FireParams::default(),
            "t",
            &mut |p| {
                seen.borrow_mut()
                    .push((p.stage.to_string(), p.step, p.f_max))
            },
        )
        .unwrap();
        (cfg, rep, seen.into_inner())
    };
    let (c1, r1, s1) = run();
    let (c2, r2, s2) = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(run);
    assert_eq!(bits(&c1), bits(&c2));
    assert_eq!(r1.fire, r2.fire);
    assert_eq!(s1, s2);
    assert!(
        r1.steps() > 1000,
        "needs a mid-run sample: {} steps",
        r1.steps()
    );
    let steps: Vec<u64> = s1.iter().map(|s| s.1).collect();
    assert_eq!(steps[0], 0);
    assert_eq!(*steps.last().unwrap(), r1.steps());
    assert!(steps[1..steps.len() - 1].iter().all(|s| s % 1000 == 0));
    assert_eq!(
        steps.len() as u64,
        r1.steps() / 1000 + 2 - u64::from(r1.steps() % 1000 == 0)
    );
    assert!(s1.iter().all(|s| s.0 == "t"));
    assert!(s1.last().unwrap().2 < 1e-6);
}

/// Every parameter is checked before any work or allocation, with the reason in terms of
/// what the user gave (issue 10: Φ > 1 after a fixed r_out, too few disks for an annulus,
/// an unreachable pressure, an N whose memory cannot exist).
#[test]
fn pack_params_are_validated_with_reasons() {
    use amorph_packing::{MAX_DISKS, PackParams, Target, pack};
    let msg = |p: &PackParams| p.validate().unwrap_err().to_string();
    assert!(PackParams::default().validate().is_ok());
    let p = PackParams {
        n: 100,
        target: Target::ROut(3.0),
        ..PackParams::default()
    };
    let m = msg(&p);
    assert!(m.contains("Φ = ") && m.contains("cannot fit"), "{m}");
    // pack refuses it before placing a disk
    assert!(
        pack(&p, &mut |_| {})
            .unwrap_err()
            .to_string()
            .contains("cannot fit")
    );
    for n in [1, 3, 5] {
        let m = msg(&PackParams {
            n,
            ..PackParams::default()
        });
        assert!(m.contains("too few") && !m.contains("r_out ="), "{m}");
    }
    let m = msg(&PackParams {
        target: Target::Pressure {
            p: 1e12,
            rel_tol: 0.01,
        },
        ..PackParams::default()
    });
    assert!(m.contains("Hertz") && !m.contains("tol"), "{m}");
    for n in [MAX_DISKS + 1, usize::MAX] {
        let p = PackParams {
            n,
            ..PackParams::default()
        };
        assert!(msg(&p).contains("memory"));
        // no capacity overflow, no abort: an error
        assert!(pack(&p, &mut |_| {}).is_err());
    }
}
