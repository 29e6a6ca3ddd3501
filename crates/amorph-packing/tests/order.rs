//! Disk order (issue: any input runs as fast as amorph's own placement): a configuration
//! out of spatial order is relaxed in Morton order and handed back in its own order, to
//! the same minimum as the same disks given in Morton order.

use amorph_contact::{Config, ContactParams, observe};
use amorph_fire::FireParams;
use amorph_packing::{
    Dynamics, ORDER_THRESHOLD, PackParams, Target, pack, r_out_for_phi, random_placement, relax,
    relax_dynamics, spatially_ordered,
};
use rand::SeedableRng;
use rand::seq::SliceRandom;

/// Mean distance between disks adjacent in memory, in mean diameters.
fn hop(cfg: &Config) -> f64 {
    let d = 2.0 * cfg.radius.iter().sum::<f64>() / cfg.n() as f64;
    cfg.pos
        .windows(2)
        .map(|w| (w[1] - w[0]).length())
        .sum::<f64>()
        / (cfg.n() - 1) as f64
        / d
}

fn shuffled(cfg: &Config, seed: u64) -> (Config, Vec<usize>) {
    let mut perm: Vec<usize> = (0..cfg.n()).collect();
    perm.shuffle(&mut rand_pcg::Pcg64::seed_from_u64(seed));
    let mut c = cfg.clone();
    c.pos = perm.iter().map(|&i| cfg.pos[i]).collect();
    c.radius = perm.iter().map(|&i| cfg.radius[i]).collect();
    (c, perm)
}

/// amorph's placements and prepared packings are in order by the criterion, with a wide
/// margin; a shuffled one is far out of it.
#[test]
fn own_placements_are_ordered_and_shuffled_ones_are_not() {
    for n in [1000usize, 10_000, 50_000] {
        let area = std::f64::consts::PI
            * (n.div_ceil(2) as f64 * 0.45f64.powi(2) + (n / 2) as f64 * 0.65f64.powi(2));
        let cfg =
            random_placement(n, (0.45, 0.65), 0.65, r_out_for_phi(area, 0.65, 0.86), 1).unwrap();
        let h = hop(&cfg);
        eprintln!(
            "N = {n}: Morton order {h:.2} diameters, shuffled {:.1}",
            hop(&shuffled(&cfg, 1).0)
        );
        assert!(h < 0.5 * ORDER_THRESHOLD, "N = {n}: {h}");
        assert!(spatially_ordered(&cfg));
        assert!(!spatially_ordered(&shuffled(&cfg, 1).0));
    }
    let pk = pack(
        &PackParams {
            n: 1500,
            target: Target::Pressure {
                p: 2.0,
                rel_tol: 0.01,
            },
            ..PackParams::default()
        },
        &mut |_| {},
    )
    .unwrap();
    assert!(spatially_ordered(&pk.config), "{}", hop(&pk.config));
}

/// Relaxing the shuffled disks gives the same minimum as relaxing them in Morton order
/// (up to the rounding of a different summation order), in the input's order.
#[test]
fn a_shuffled_start_relaxes_to_the_same_state_in_its_own_order() {
    let n: usize = 2000;
    let area = std::f64::consts::PI
        * (n.div_ceil(2) as f64 * 0.45f64.powi(2) + (n / 2) as f64 * 0.65f64.powi(2));
    // far above jamming, so the minimum is unique enough to compare
    let start =
        random_placement(n, (0.45, 0.65), 0.65, r_out_for_phi(area, 0.65, 0.92), 5).unwrap();
    let contact = ContactParams::default();
    let fire = FireParams::default();
    let mut sorted = start.clone();
    relax(&mut sorted, contact, &fire).unwrap();
    let (mut mixed, perm) = shuffled(&start, 9);
    let radii = mixed.radius.clone();
    let (_, tally) = relax_dynamics(
        &mut mixed,
        contact,
        &fire,
        &Dynamics::Fire,
        "t",
        &mut |_| {},
    )
    .unwrap();
    assert!(tally.is_none());
    assert_eq!(mixed.radius, radii, "the disks keep their places in memory");
    let mut worst = 0.0f64;
    for (k, &i) in perm.iter().enumerate() {
        worst = worst.max((mixed.pos[k] - sorted.pos[i]).length());
    }
    let e_mixed = observe(&mixed, contact).unwrap().0;
    let e_sorted = observe(&sorted, contact).unwrap().0;
    eprintln!(
        "largest position difference {worst:.2e}, E {} vs {}",
        e_mixed.energy, e_sorted.energy
    );
    assert!(e_mixed.f_max < 1e-6);
    assert!(
        worst < 1e-3,
        "the two relaxations found different minima: {worst}"
    );
    assert!((e_mixed.energy - e_sorted.energy).abs() < 1e-6 * e_sorted.energy);
    // and deterministically so
    let (mut again, _) = shuffled(&start, 9);
    relax_dynamics(
        &mut again,
        contact,
        &fire,
        &Dynamics::Fire,
        "t",
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(again.pos, mixed.pos);
}
