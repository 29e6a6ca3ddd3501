//! Local refinement: Nelder–Mead (argmin) from a grid point, then a damped Gauss–Newton
//! polish at fixed chirality.

use super::FitOptions;
use super::objective::{Objective, jacobian, params_of};
use crate::ContinuumError;
use crate::model::Params;
use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;
use faer::Mat;
use faer::linalg::solvers::Solve;

struct NmProblem<'a, 'b> {
    obj: &'a Objective<'b>,
    t_range: (f64, f64),
}

impl CostFunction for NmProblem<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, x: &Self::Param) -> Result<f64, argmin::core::Error> {
        let (lo, hi) = self.t_range;
        let t = x[2].clamp(lo, hi);
        let excess = (x[2] - t).abs();
        let c = self.obj.chi2(&params_of(&[x[0], x[1], t]));
        // A smooth wall outside the λ̃ bounds keeps the simplex inside.
        Ok(c + 1e6 * excess * excess * (1.0 + c))
    }
}

pub(super) struct Local {
    pub(super) x: Vec<f64>,
    pub(super) chi2: f64,
    pub(super) iters: u64,
    pub(super) converged: bool,
}

pub(super) fn nelder_mead(
    obj: &Objective<'_>,
    x0: [f64; 3],
    step: [f64; 3],
    opts: &FitOptions,
    t_range: (f64, f64),
) -> Result<Local, ContinuumError> {
    let mut simplex = vec![x0.to_vec()];
    for k in 0..3 {
        let mut v = x0.to_vec();
        // step towards the interior in t
        v[k] += if k == 2 && x0[2] + step[2] > t_range.1 {
            -step[k]
        } else {
            step[k]
        };
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(opts.tol)
        .map_err(|e| ContinuumError::Numerical(format!("Nelder-Mead setup: {e}")))?;
    let res = Executor::new(NmProblem { obj, t_range }, solver)
        .configure(|s| s.max_iters(opts.max_iters))
        .run()
        .map_err(|e| ContinuumError::Numerical(format!("Nelder-Mead: {e}")))?;
    let st = res.state();
    let x = st.get_best_param().cloned().unwrap_or_else(|| x0.to_vec());
    let mut x = x;
    x[2] = x[2].clamp(t_range.0, t_range.1);
    let converged = matches!(
        st.get_termination_reason(),
        Some(argmin::core::TerminationReason::SolverConverged)
    );
    Ok(Local {
        chi2: obj.chi2(&params_of(&x)),
        x,
        iters: st.get_iter(),
        converged,
    })
}

/// Damped Gauss–Newton polish at fixed chirality; returns the improved parameters and χ².
pub(super) fn polish(
    obj: &Objective<'_>,
    p: Params,
    chi2: f64,
    lam_range: (f64, f64),
) -> (Params, f64) {
    let (mut p, mut chi2) = (p, chi2);
    let mut damping = 1e-3;
    for _ in 0..8 {
        let Some(jac) = jacobian(obj, &p, lam_range) else {
            break;
        };
        let Some(res) = obj.residuals(&p) else { break };
        let mut f = [[0.0; 3]; 3];
        let mut g = [0.0; 3];
        for (row, r) in jac.iter().zip(&res) {
            for a in 0..3 {
                g[a] += row[a] * r;
                for b in 0..3 {
                    f[a][b] += row[a] * row[b];
                }
            }
        }
        let mut improved = false;
        for _ in 0..6 {
            let mut fd = f;
            for a in 0..3 {
                fd[a][a] += damping * f[a][a].max(1e-300);
            }
            let Some(step) = solve3(fd, g) else { break };
            let cand = Params {
                kappa_e: (p.kappa_e - step[0]).abs(),
                kappa_o: (p.kappa_o - step[1]).abs(),
                chirality: p.chirality,
                lambda: (p.lambda - step[2]).clamp(lam_range.0, lam_range.1),
            };
            let c = obj.chi2(&cand);
            if c < chi2 {
                let rel = (chi2 - c) / chi2.max(1e-300);
                p = cand;
                chi2 = c;
                damping = (damping * 0.3).max(1e-9);
                improved = rel > 1e-12;
                break;
            }
            damping *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (p, chi2)
}

/// Solve the 3×3 system `a x = b` (LU with full pivoting, faer); `None` when the matrix is
/// singular or the solution is not finite.
fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let m = Mat::from_fn(3, 3, |i, j| a[i][j]);
    let rhs = Mat::from_fn(3, 1, |i, _| b[i]);
    let x = m.full_piv_lu().solve(&rhs);
    let x = [x[(0, 0)], x[(1, 0)], x[(2, 0)]];
    x.iter().all(|v| v.is_finite()).then_some(x)
}
