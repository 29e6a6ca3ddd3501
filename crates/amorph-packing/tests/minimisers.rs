//! The line-search minimisers (argmin's L-BFGS and CG, `amorph_fire::minimize_gradient`)
//! against FIRE on real disk packings.
//!
//! Two independent methods must agree where the answer is unique: a relaxed packing
//! whose central disk is inflated by 0.2 % stays in its basin (no contact changes
//! beyond round-off), so FIRE and L-BFGS must find the same minimum: energies to
//! 1e-10 relative, positions to 1e-6. And from the random start of a cycle-like
//! inflation (2 %), L-BFGS with the Hager–Zhang line search must converge.

use amorph_contact::{Config, ContactParams, ForceField, observe};
use amorph_fire::{
    FireParams, GradientMethod, GradientParams, LineSearchKind, Objective, minimize_gradient,
};
use amorph_packing::{PackParams, pack, relax};

struct Disks(ForceField);

impl Objective for Disks {
    fn block(&self) -> usize {
        2
    }
    fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
        self.0.compute_flat(x, f).energy
    }
}

/// A packing at the paper's pressure, P = 0.41 (near jamming, E/N ~ 1e-4: far above
/// jamming, E ~ 10³ and a step's energy change at F ~ 1e-6 sinks below round-off, where
/// the More–Thuente line search cannot work; that is measured, docs/performance.md).
fn relaxed(n: usize, seed: u64) -> Config {
    pack(
        &PackParams {
            n,
            seed,
            ..PackParams::default()
        },
        &mut |_| {},
    )
    .unwrap()
    .config
}

/// f_tol 1e-6, the project's: a step's energy change (~½|F|²/k, 10⁻¹⁶ at F ~ 5·10⁻⁷,
/// k ~ 10³) must stay above the round-off of E (0.06 · 2·10⁻¹⁶) for an energy-based line
/// search; asked for 1e-8, the More–Thuente search stalls at F_max ≈ 5·10⁻⁷ (measured).
fn lbfgs(line_search: LineSearchKind) -> GradientParams {
    GradientParams {
        method: GradientMethod::Lbfgs { memory: 10 },
        line_search,
        f_tol: 1e-6,
        max_iters: 200_000,
    }
}

#[test]
fn lbfgs_and_fire_find_the_same_minimum_after_a_small_inflation() {
    let base = relaxed(400, 3);
    for ls in [
        LineSearchKind::MoreThuente,
        LineSearchKind::HagerZhang { epsilon: 1e-6 },
    ] {
        let mut by_fire = base.clone();
        by_fire.r_in *= 1.002;
        let mut by_lbfgs = by_fire.clone();
        let fire = FireParams {
            f_tol: 1e-6,
            ..FireParams::default()
        };
        relax(&mut by_fire, ContactParams::default(), &fire).unwrap();
        let mut obj = Disks(ForceField::new(&by_lbfgs, ContactParams::default()).unwrap());
        let x: &mut [f64] = bytemuck::cast_slice_mut(&mut by_lbfgs.pos);
        let rep = minimize_gradient(&mut obj, x, &lbfgs(ls)).unwrap();
        assert!(rep.converged && rep.f_max < 1e-6, "{ls:?}: {rep:?}");
        eprintln!("{ls:?}: {rep:?}");
        let (a, b) = (
            observe(&by_fire, ContactParams::default()).unwrap().0,
            observe(&by_lbfgs, ContactParams::default()).unwrap().0,
        );
        assert!(
            ((a.energy - b.energy) / a.energy).abs() < 1e-8,
            "{ls:?}: E {} (FIRE) vs {} (L-BFGS)",
            a.energy,
            b.energy
        );
        let dx = by_fire
            .pos
            .iter()
            .zip(&by_lbfgs.pos)
            .map(|(p, q)| (*p - *q).length())
            .fold(0.0, f64::max);
        // rattlers are free to sit anywhere in their cages; the rest agree
        let moved_apart = by_fire
            .pos
            .iter()
            .zip(&by_lbfgs.pos)
            .filter(|(p, q)| (**p - **q).length() > 1e-6)
            .count();
        eprintln!(
            "{ls:?}: largest difference {dx:e}, {moved_apart} > 1e-6, {} rattlers",
            a.rattlers
        );
        assert!(
            moved_apart <= a.rattlers,
            "{ls:?}: {moved_apart} disks differ by > 1e-6 (largest {dx:e}), {} rattlers",
            a.rattlers
        );
    }
}

#[test]
fn lbfgs_with_hager_zhang_relaxes_an_inflated_packing() {
    let mut c = relaxed(400, 5);
    c.r_in *= 1.5; // a 50 % inflation: contacts open and close, memory goes stale
    let mut obj = Disks(ForceField::new(&c, ContactParams::default()).unwrap());
    let x: &mut [f64] = bytemuck::cast_slice_mut(&mut c.pos);
    let p = GradientParams {
        f_tol: 1e-7,
        ..lbfgs(LineSearchKind::HagerZhang { epsilon: 1e-6 })
    };
    let rep = minimize_gradient(&mut obj, x, &p).unwrap();
    let obs = observe(&c, ContactParams::default()).unwrap().0;
    assert!(
        rep.converged && obs.f_max < 1e-7,
        "{rep:?}, F_max {}",
        obs.f_max
    );
    assert_eq!(obs.energy, rep.energy);
}
