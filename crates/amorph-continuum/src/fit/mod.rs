//! Fitting (κe, κo, s, λ̃) to a measured angle-averaged profile (physics.md §6).
//!
//! Objective: χ² = Σ_bins [(d_r^model − d_r)/err_r]² + [(d_θ^model − d_θ)/err_θ]², the model
//! being [`Solution`] with the imposed d0. The landscape is multimodal (oscillatory Bessel
//! functions), so the fit is
//!
//! 1. a global grid over (κe, σ, λ̃), with σ = s κo the signed odd screening (so that both
//!    chiralities are one continuous axis, through the even-only line σ = 0) and λ̃ on a
//!    logarithmic grid in λ̃ + 1;
//! 2. Nelder–Mead (argmin) from the best few grid points, in the unconstrained coordinates
//!    (κe, σ, ln(λ̃ + 1)) (the model is even in κe, so κe = |x₀|);
//! 3. a damped Gauss–Newton polish with a central-difference Jacobian, whose normal matrix
//!    at the optimum gives the parameter uncertainties.
//!
//! The elastic χ² (paper Eq. 2, d_θ = 0, no free parameter: d0 is imposed, Eq. 2 does not
//! depend on λ̃) is always reported, with a likelihood-ratio test of whether screening is
//! needed at all.
//!
//! One module per job: `grid` (step 1), `local` (steps 2 and 3), `stats` (the
//! uncertainties and the likelihood-ratio test); `objective` is the χ² they share (and the
//! Jacobian), `profile`, `options` and `result` the types in and out. This module chains
//! them, per boundary-condition choice, and picks the best choice.

mod grid;
mod local;
mod objective;
mod options;
mod profile;
mod result;
mod stats;

pub use objective::elastic_chi2;
pub use options::{BcChoice, FitOptions};
pub use profile::Profile;
pub use result::{BcFit, FitResult};

use crate::ContinuumError;
use crate::model::{Bc, Geometry, Params};
use local::{Local, nelder_mead, polish};
use objective::{BAD_CHI2, Objective, jacobian, params_of};
use stats::{chi2_sf3, uncertainties};

/// One fixed boundary-condition choice: the best parameters, χ² and bookkeeping.
struct BcOutcome {
    bc: Bc,
    params: Params,
    chi2: f64,
    iters: u64,
    converged: bool,
    evals: u64,
    errs: [Option<f64>; 3],
}

fn fit_one_bc(
    profile: &Profile,
    geom: &Geometry,
    bc: Bc,
    opts: &FitOptions,
) -> Result<BcOutcome, ContinuumError> {
    let obj = Objective {
        profile,
        geom,
        bc,
        slots: profile.slots(),
        evals: std::cell::Cell::new(0),
    };
    let (lmin, lmax) = opts.lambda_range;
    let t_range = ((lmin + 1.0).ln(), (lmax + 1.0).ln());
    // 1. Global grid.
    let grid = grid::search(&obj, opts, t_range);
    let (dk, dt) = (grid.dk, grid.dt);
    // 2. Local refinement from the best few grid points.
    let step = [0.5 * dk, 0.5 * dk, 0.5 * dt.max(0.1)];
    let mut best: Option<Local> = None;
    let mut total_iters = 0;
    for (_, x0) in grid.points.iter().take(opts.n_starts) {
        let loc = nelder_mead(&obj, *x0, step, opts, t_range)?;
        total_iters += loc.iters;
        if best.as_ref().is_none_or(|b| loc.chi2 < b.chi2) {
            best = Some(loc);
        }
    }
    let best = best.expect("n_starts >= 1");
    // 3. Polish and uncertainties.
    let p0 = params_of(&best.x);
    let (p, chi2) = polish(&obj, p0, best.chi2, opts.lambda_range);
    let errs = jacobian(&obj, &p, opts.lambda_range).map_or([None; 3], |j| uncertainties(&j));
    let _ = total_iters;
    Ok(BcOutcome {
        bc,
        params: p,
        chi2,
        iters: best.iters,
        converged: best.converged,
        evals: obj.evals.get() + grid.evals,
        errs,
    })
}

/// Fit with the boundary conditions chosen by `opts.bc`.
///
/// Errors: invalid geometry, profile or options; fewer usable residuals than
/// parameters + 1; a failure of every model evaluation.
pub fn fit(
    profile: &Profile,
    geom: &Geometry,
    opts: &FitOptions,
) -> Result<FitResult, ContinuumError> {
    geom.validate()?;
    profile.validate(geom)?;
    opts.validate()?;
    let n_res = profile.slots().len();
    if n_res < 4 {
        return Err(ContinuumError::InvalidProfile(format!(
            "only {n_res} usable residuals (bins with count > 0 and a positive standard error, \
             counting d_r and d_θ separately); the fit has 3 continuous parameters and needs at \
             least 4"
        )));
    }
    let bcs: Vec<Bc> = match opts.bc {
        BcChoice::Fixed(bc) => vec![bc],
        // free/free first so that exact ties (κo = 0) go to the frictionless walls
        BcChoice::Best => Bc::all().into_iter().rev().collect(),
    };
    let mut outcomes = Vec::new();
    for bc in bcs {
        outcomes.push(fit_one_bc(profile, geom, bc, opts)?);
    }
    let dof = n_res - 3;
    let bi = (0..outcomes.len())
        .min_by(|&a, &b| {
            let (ca, cb) = (outcomes[a].chi2, outcomes[b].chi2);
            // treat differences at round-off as ties (keep the earlier)
            if (ca - cb).abs() <= 1e-9 * ca.max(cb) {
                a.cmp(&b)
            } else {
                ca.total_cmp(&cb)
            }
        })
        .expect("at least one boundary condition");
    let best = &outcomes[bi];
    if best.chi2 >= BAD_CHI2 {
        return Err(ContinuumError::Numerical(
            "no model evaluation succeeded; check the geometry and the profile".into(),
        ));
    }
    let elastic = elastic_chi2(profile, geom)?;
    let delta = (elastic - best.chi2).max(0.0);
    let p_value = chi2_sf3(delta);
    let scale = (best.chi2 / dof as f64).max(1.0).sqrt();
    let p = best.params;
    Ok(FitResult {
        kappa_e: p.kappa_e,
        kappa_o: p.kappa_o,
        chirality: p.chirality,
        lambda: p.lambda,
        kappa_e_err: best.errs[0].map(|e| e * scale),
        kappa_o_err: best.errs[1].map(|e| e * scale),
        lambda_err: best.errs[2].map(|e| e * scale),
        chi2: best.chi2,
        dof,
        chi2_dof: best.chi2 / dof as f64,
        elastic_chi2: elastic,
        elastic_dof: n_res,
        elastic_chi2_dof: elastic / n_res as f64,
        delta_chi2: delta,
        elastic_p_value: p_value,
        screening_needed: p_value < opts.screening_p_value,
        bc_theta_in: best.bc.inner,
        bc_theta_out: best.bc.outer,
        bc_fits: outcomes
            .iter()
            .map(|o| BcFit {
                bc_theta_in: o.bc.inner,
                bc_theta_out: o.bc.outer,
                params: o.params,
                chi2: o.chi2,
                chi2_dof: o.chi2 / dof as f64,
            })
            .collect(),
        n_residuals: n_res,
        converged: best.converged,
        iterations: best.iters,
        evaluations: outcomes.iter().map(|o| o.evals).sum(),
        uncertainty_scale: scale,
    })
}

/// Fit with one fixed boundary-condition choice.
pub fn fit_fixed_bc(
    profile: &Profile,
    geom: &Geometry,
    bc: Bc,
    opts: &FitOptions,
) -> Result<FitResult, ContinuumError> {
    fit(
        profile,
        geom,
        &FitOptions {
            bc: BcChoice::Fixed(bc),
            ..opts.clone()
        },
    )
}

/// Fit with each of the four boundary-condition combinations; the result is the best, and
/// [`FitResult::bc_fits`] lists the χ² of each.
pub fn fit_all_bc(
    profile: &Profile,
    geom: &Geometry,
    opts: &FitOptions,
) -> Result<FitResult, ContinuumError> {
    fit(
        profile,
        geom,
        &FitOptions {
            bc: BcChoice::Best,
            ..opts.clone()
        },
    )
}
