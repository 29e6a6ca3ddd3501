//! Disk order and the cost of a step: the pair loop reads the positions of each disk's
//! neighbours, so disks that are neighbours in space should be neighbours in memory.
//! amorph's own placements are sorted along a Morton curve; a file written by another
//! tool (a LAMMPS data file, atoms in creation order) need not be, and then a step costs
//! about twice as much (docs/performance.md). Relaxations therefore work on a Morton-
//! ordered copy of such a configuration and hand the result back in the input's order.

use amorph_contact::Config;

/// Mean distance between disks adjacent in memory, in units of the mean diameter, above
/// which a configuration counts as out of spatial order. Along a Morton curve of cells
/// of two large radii it is 1.43–1.46 (measured on amorph's placements, N = 10³–5·10⁴,
/// `tests/order.rs`); shuffled, 15 at N = 10³, 49 at 10⁴ and 110 at 5·10⁴ (∝ r_out).
pub const ORDER_THRESHOLD: f64 = 8.0;

/// Whether the disks of `cfg` are in spatial order: the mean distance between disks
/// adjacent in memory is below [`ORDER_THRESHOLD`] mean diameters. Deterministic (it
/// depends on the configuration only), so the same input always takes the same path.
pub fn spatially_ordered(cfg: &Config) -> bool {
    let n = cfg.n();
    if n < 3 {
        return true;
    }
    let mean_d = 2.0 * cfg.radius.iter().sum::<f64>() / n as f64;
    let hops: f64 = cfg.pos.windows(2).map(|w| (w[1] - w[0]).length()).sum();
    hops / ((n - 1) as f64) < ORDER_THRESHOLD * mean_d
}

/// Run `f` on `cfg` in spatial order: directly if it is ordered, else on a Morton-sorted
/// copy whose result (positions, r_in, r_out) is written back in `cfg`'s own order.
/// Returns `f`'s value and the permutation used (new disk k was `cfg`'s disk `perm[k]`),
/// if one was.
pub(crate) fn in_spatial_order<T>(
    cfg: &mut Config,
    f: impl FnOnce(&mut Config) -> T,
) -> (T, Option<Vec<usize>>) {
    if spatially_ordered(cfg) {
        return (f(cfg), None);
    }
    let mut work = cfg.clone();
    let cell = 2.0 * cfg.radius.iter().copied().fold(0.0, f64::max);
    let perm = work.sort_spatially(cell);
    let out = f(&mut work);
    for (k, &i) in perm.iter().enumerate() {
        cfg.pos[i] = work.pos[k];
    }
    cfg.r_in = work.r_in;
    cfg.r_out = work.r_out;
    (out, Some(perm))
}
