//! The global grid over (κe, σ, ln(λ̃ + 1)) that picks the local searches' starting points.

use super::FitOptions;
use super::objective::{Objective, params_of};

/// The grid's points sorted by χ² (best first), its spacings and its cost.
pub(super) struct Grid {
    /// (χ² on the coarse bins, x = (κe, σ, t)), sorted by χ².
    pub(super) points: Vec<(f64, [f64; 3])>,
    /// Spacing in κe and σ.
    pub(super) dk: f64,
    /// Spacing in t = ln(λ̃ + 1).
    pub(super) dt: f64,
    /// Model evaluations spent on the grid.
    pub(super) evals: u64,
}

/// Evaluate χ² on the grid, on at most ~40 bins (it only picks the starting points).
pub(super) fn search(obj: &Objective<'_>, opts: &FitOptions, t_range: (f64, f64)) -> Grid {
    let nk = opts.n_kappa;
    let dk = opts.kappa_max / (nk - 1) as f64;
    let dt = if opts.n_lambda > 1 {
        (t_range.1 - t_range.0) / (opts.n_lambda - 1) as f64
    } else {
        t_range.1 - t_range.0
    };
    let n_bins = obj
        .slots
        .iter()
        .map(|s| s.0)
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    let stride = n_bins.div_ceil(40).max(1);
    let coarse = Objective {
        slots: obj
            .slots
            .iter()
            .copied()
            .filter(|s| s.0 % stride == 0)
            .collect(),
        evals: std::cell::Cell::new(0),
        ..*obj
    };
    let mut grid: Vec<(f64, [f64; 3])> = Vec::new();
    for ie in 0..nk {
        for is in 0..(2 * nk - 1) {
            let ke = ie as f64 * dk;
            let sigma = (is as f64 - (nk - 1) as f64) * dk;
            if ke == 0.0 && sigma == 0.0 {
                // λ̃ drops out of the elastic point: evaluate it once.
                let x = [0.0, 0.0, (t_range.0 + t_range.1) / 2.0];
                grid.push((coarse.chi2(&params_of(&x)), x));
                continue;
            }
            for il in 0..opts.n_lambda {
                let t = if opts.n_lambda > 1 {
                    t_range.0 + il as f64 * dt
                } else {
                    (t_range.0 + t_range.1) / 2.0
                };
                let x = [ke, sigma, t];
                grid.push((coarse.chi2(&params_of(&x)), x));
            }
        }
    }
    grid.sort_by(|a, b| a.0.total_cmp(&b.0));
    Grid {
        points: grid,
        dk,
        dt,
        evals: coarse.evals.get(),
    }
}
