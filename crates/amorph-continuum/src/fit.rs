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

use crate::ContinuumError;
use crate::bessel::Solution;
use crate::model::{Bc, Chirality, Geometry, Params, ThetaBc, elastic_d_r};
use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;
use serde::{Deserialize, Serialize};

/// A measured angle-averaged profile: one entry per radial bin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Profile {
    /// Bin centre radius.
    pub r: Vec<f64>,
    /// Mean radial displacement.
    pub d_r: Vec<f64>,
    /// Mean tangential displacement.
    pub d_theta: Vec<f64>,
    /// Standard error of d_r.
    pub err_r: Vec<f64>,
    /// Standard error of d_θ.
    pub err_theta: Vec<f64>,
    /// Number of disks in the bin (bins with 0 are ignored).
    pub count: Vec<u64>,
}

impl Profile {
    /// Number of bins.
    pub fn len(&self) -> usize {
        self.r.len()
    }

    /// True when there are no bins.
    pub fn is_empty(&self) -> bool {
        self.r.is_empty()
    }

    /// Check lengths, finiteness and that every counted bin lies in the annulus.
    pub fn validate(&self, geom: &Geometry) -> Result<(), ContinuumError> {
        let n = self.r.len();
        for (name, len) in [
            ("d_r", self.d_r.len()),
            ("d_theta", self.d_theta.len()),
            ("err_r", self.err_r.len()),
            ("err_theta", self.err_theta.len()),
            ("count", self.count.len()),
        ] {
            if len != n {
                return Err(ContinuumError::InvalidProfile(format!(
                    "column {name} has {len} entries but r has {n}"
                )));
            }
        }
        let slack = 1e-9 * geom.r_out;
        for i in 0..n {
            if self.count[i] == 0 {
                continue;
            }
            let r = self.r[i];
            if !(r.is_finite() && r >= geom.r_in - slack && r <= geom.r_out + slack) {
                return Err(ContinuumError::InvalidProfile(format!(
                    "bin {i}: r = {r} is outside the annulus [{}, {}]",
                    geom.r_in, geom.r_out
                )));
            }
            if !(self.d_r[i].is_finite() && self.d_theta[i].is_finite()) {
                return Err(ContinuumError::InvalidProfile(format!(
                    "bin {i} (r = {r}): non-finite displacement in a bin with count {}",
                    self.count[i]
                )));
            }
        }
        Ok(())
    }

    /// The usable residual slots: (bin, component 0 = r / 1 = θ, 1/err).
    fn slots(&self) -> Vec<(usize, usize, f64)> {
        let mut out = Vec::new();
        for i in 0..self.len() {
            if self.count[i] == 0 {
                continue;
            }
            for (c, e) in [(0, self.err_r[i]), (1, self.err_theta[i])] {
                if e.is_finite() && e > 0.0 {
                    out.push((i, c, 1.0 / e));
                }
            }
        }
        out
    }
}

/// Which tangential boundary conditions to fit with.
///
/// Written as `"best"` or `{ fixed = { inner, outer } }`; read also from the spellings of
/// the CLI's `--bc` (`"best"`, `"free"`, `"dirichlet"`, `"INNER,OUTER"` such as
/// `"dirichlet,free"`, any case), so a run file and the command line take the same values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BcChoice {
    /// One fixed choice.
    Fixed(Bc),
    /// Try all four combinations and keep the best χ² (ties go to free/free).
    Best,
}

impl std::str::FromStr for BcChoice {
    type Err = ContinuumError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.trim().eq_ignore_ascii_case("best") {
            return Ok(BcChoice::Best);
        }
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        match parts.as_slice() {
            [one] => Ok(BcChoice::Fixed(Bc::both(one.parse()?))),
            [a, b] => Ok(BcChoice::Fixed(Bc {
                inner: a.parse()?,
                outer: b.parse()?,
            })),
            _ => Err(ContinuumError::InvalidGeometry(format!(
                "boundary conditions {s:?}: use best, free, dirichlet or INNER,OUTER (e.g. dirichlet,free)"
            ))),
        }
    }
}

impl<'de> Deserialize<'de> for BcChoice {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        /// The derived form, `"best"` or `{ fixed = { inner, outer } }`.
        #[derive(Deserialize)]
        #[serde(rename_all = "snake_case", deny_unknown_fields)]
        enum Tagged {
            Fixed(Bc),
            Best,
        }
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = BcChoice;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(
                    "\"best\", \"free\", \"dirichlet\", \"INNER,OUTER\" or { fixed = { inner, outer } }",
                )
            }
            fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<BcChoice, E> {
                s.parse().map_err(E::custom)
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<BcChoice, A::Error> {
                let t = Tagged::deserialize(serde::de::value::MapAccessDeserializer::new(map))?;
                Ok(match t {
                    Tagged::Fixed(bc) => BcChoice::Fixed(bc),
                    Tagged::Best => BcChoice::Best,
                })
            }
        }
        d.deserialize_any(V)
    }
}

/// Options of the fit. `Default` gives the settings used by the cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitOptions {
    /// Boundary conditions (default: choose by the data).
    pub bc: BcChoice,
    /// Upper end of the κe and |σ| = κo grid (default 0.5; the local search may go beyond).
    pub kappa_max: f64,
    /// Grid points along κe ∈ [0, kappa_max]; σ gets 2·n_kappa − 1 points in
    /// [−kappa_max, kappa_max] (default 9).
    pub n_kappa: usize,
    /// Bounds of λ̃ (default (−0.9, 20)); the search stays inside them.
    pub lambda_range: (f64, f64),
    /// Grid points along ln(λ̃ + 1) (default 5).
    pub n_lambda: usize,
    /// Number of best grid points refined locally (default 4).
    pub n_starts: usize,
    /// Iteration budget of each Nelder–Mead run (default 300).
    pub max_iters: u64,
    /// Nelder–Mead stops when the spread of χ² over the simplex is below this (default 1e-8).
    pub tol: f64,
    /// p-value below which the elastic model is rejected, i.e. screening is needed
    /// (likelihood-ratio test with 3 degrees of freedom; default 1e-3).
    pub screening_p_value: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            bc: BcChoice::Best,
            kappa_max: 0.5,
            n_kappa: 9,
            lambda_range: (-0.9, 20.0),
            n_lambda: 5,
            n_starts: 4,
            max_iters: 300,
            tol: 1e-8,
            screening_p_value: 1e-3,
        }
    }
}

impl FitOptions {
    /// Check the options (grid sizes, bounds), naming the first bad one: callers validate
    /// before any work, and [`fit`] checks again.
    pub fn validate(&self) -> Result<(), ContinuumError> {
        let bad = |name: &'static str, value: f64, reason: &'static str| {
            Err(ContinuumError::InvalidParameter {
                name,
                value,
                reason,
            })
        };
        if !(self.kappa_max.is_finite() && self.kappa_max > 0.0) {
            return bad("kappa_max", self.kappa_max, "must be finite and > 0");
        }
        let (lo, hi) = self.lambda_range;
        if !(lo > -1.0 && hi > lo && hi.is_finite()) {
            return bad(
                "lambda_range",
                lo,
                "need -1 < lambda_min < lambda_max < inf",
            );
        }
        if self.n_kappa < 2 || self.n_lambda < 1 || self.n_starts < 1 {
            return bad(
                "n_kappa",
                self.n_kappa as f64,
                "need n_kappa >= 2, n_lambda >= 1, n_starts >= 1",
            );
        }
        Ok(())
    }
}

/// The χ² of one boundary-condition choice (when several were tried).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BcFit {
    /// Tangential condition at r_in.
    pub bc_theta_in: ThetaBc,
    /// Tangential condition at r_out.
    pub bc_theta_out: ThetaBc,
    /// Best-fit parameters for this choice.
    pub params: Params,
    /// Best χ² for this choice.
    pub chi2: f64,
    /// χ²/dof.
    pub chi2_dof: f64,
}

/// The outcome of a fit. Serialisable (the cycle embeds it in results.json).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitResult {
    /// Best κe.
    pub kappa_e: f64,
    /// Best κo.
    pub kappa_o: f64,
    /// Best chirality (±1).
    pub chirality: Chirality,
    /// Best λ̃.
    pub lambda: f64,
    /// 1σ uncertainty of κe; `None` if the data do not constrain it (singular normal matrix).
    pub kappa_e_err: Option<f64>,
    /// 1σ uncertainty of κo; `None` if unconstrained (e.g. κo = 0, where χ² is flat in κo).
    pub kappa_o_err: Option<f64>,
    /// 1σ uncertainty of λ̃; `None` if unconstrained (e.g. κ = 0, where λ̃ drops out).
    pub lambda_err: Option<f64>,
    /// χ² at the optimum.
    pub chi2: f64,
    /// Degrees of freedom: residuals − 3 (κe, signed κo, λ̃).
    pub dof: usize,
    /// χ²/dof.
    pub chi2_dof: f64,
    /// χ² of the elastic solution (Eq. 2, d_θ = 0; no free parameter).
    pub elastic_chi2: f64,
    /// Degrees of freedom of the elastic fit (= number of residuals).
    pub elastic_dof: usize,
    /// elastic_chi2 / elastic_dof.
    pub elastic_chi2_dof: f64,
    /// elastic_chi2 − chi2 (≥ 0).
    pub delta_chi2: f64,
    /// p-value of the likelihood-ratio test elastic vs screened (χ² with 3 dof):
    /// small means the elastic model is rejected.
    pub elastic_p_value: f64,
    /// `elastic_p_value < FitOptions::screening_p_value`.
    pub screening_needed: bool,
    /// Chosen tangential condition at r_in.
    pub bc_theta_in: ThetaBc,
    /// Chosen tangential condition at r_out.
    pub bc_theta_out: ThetaBc,
    /// The χ² of every boundary-condition choice tried (one entry for a fixed choice).
    pub bc_fits: Vec<BcFit>,
    /// Residuals used (bins × components with a positive standard error).
    pub n_residuals: usize,
    /// True when the best local search converged (not stopped by its iteration budget).
    pub converged: bool,
    /// Iterations of the best local search.
    pub iterations: u64,
    /// Model evaluations in total.
    pub evaluations: u64,
    /// Uncertainties are scaled by √max(1, χ²/dof) (conservative when the model is imperfect).
    pub uncertainty_scale: f64,
}

impl FitResult {
    /// The best-fit parameters.
    pub fn params(&self) -> Params {
        Params {
            kappa_e: self.kappa_e,
            kappa_o: self.kappa_o,
            chirality: self.chirality,
            lambda: self.lambda,
        }
    }

    /// The chosen boundary conditions.
    pub fn bc(&self) -> Bc {
        Bc {
            inner: self.bc_theta_in,
            outer: self.bc_theta_out,
        }
    }
}

/// χ² of the elastic solution (paper Eq. 2 with d_θ = 0) against a profile.
pub fn elastic_chi2(profile: &Profile, geom: &Geometry) -> Result<f64, ContinuumError> {
    geom.validate()?;
    profile.validate(geom)?;
    Ok(profile
        .slots()
        .iter()
        .map(|&(i, c, w)| {
            let m = if c == 0 {
                elastic_d_r(geom, profile.r[i])
            } else {
                0.0
            };
            let d = if c == 0 {
                profile.d_r[i]
            } else {
                profile.d_theta[i]
            };
            ((m - d) * w).powi(2)
        })
        .sum())
}

/// Cost of a failed model evaluation (resonance): large but finite, so the search moves on.
const BAD_CHI2: f64 = 1e300;

/// The objective for one boundary-condition choice.
struct Objective<'a> {
    profile: &'a Profile,
    geom: &'a Geometry,
    bc: Bc,
    slots: Vec<(usize, usize, f64)>,
    evals: std::cell::Cell<u64>,
}

impl Objective<'_> {
    /// Weighted residuals, or None if the model cannot be built.
    fn residuals(&self, p: &Params) -> Option<Vec<f64>> {
        self.evals.set(self.evals.get() + 1);
        let sol = Solution::new(p, self.geom, self.bc).ok()?;
        let mut out = Vec::with_capacity(self.slots.len());
        let mut last = usize::MAX;
        let mut w = (0.0, 0.0);
        for &(i, c, wt) in &self.slots {
            if i != last {
                w = sol.displacement(self.profile.r[i]);
                last = i;
            }
            let (m, d) = if c == 0 {
                (w.0, self.profile.d_r[i])
            } else {
                (w.1, self.profile.d_theta[i])
            };
            out.push((m - d) * wt);
        }
        out.iter().all(|v| v.is_finite()).then_some(out)
    }

    fn chi2(&self, p: &Params) -> f64 {
        self.residuals(p)
            .map_or(BAD_CHI2, |r| r.iter().map(|v| v * v).sum())
    }
}

/// Unconstrained search coordinates x = (κe, σ, t), λ̃ = e^t − 1.
fn params_of(x: &[f64]) -> Params {
    Params {
        kappa_e: x[0].abs(),
        kappa_o: x[1].abs(),
        chirality: if x[1] < 0.0 {
            Chirality::Negative
        } else {
            Chirality::Positive
        },
        lambda: x[2].exp() - 1.0,
    }
}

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

struct Local {
    x: Vec<f64>,
    chi2: f64,
    iters: u64,
    converged: bool,
}

fn nelder_mead(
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

/// Central-difference Jacobian of the weighted residuals in (κe, κo, λ̃) at fixed s.
fn jacobian(obj: &Objective<'_>, p: &Params, lam_range: (f64, f64)) -> Option<Vec<[f64; 3]>> {
    let base = obj.residuals(p)?;
    let mut jac = vec![[0.0; 3]; base.len()];
    for k in 0..3 {
        let (mut pp, mut pm) = (*p, *p);
        let (hp, hm);
        match k {
            0 => {
                let h = 1e-5 * p.kappa_e.max(1e-2);
                pp.kappa_e += h;
                pm.kappa_e = (p.kappa_e - h).abs(); // the model is even in κe
                (hp, hm) = (h, h);
            }
            1 => {
                let h = 1e-5 * p.kappa_o.max(1e-2);
                pp.kappa_o += h;
                pm.kappa_o = (p.kappa_o - h).abs(); // even in κo at fixed s
                (hp, hm) = (h, h);
            }
            _ => {
                let h = 1e-5 * (p.lambda + 1.0);
                // stay inside the bounds with a one-sided difference at an edge
                hp = if p.lambda + h <= lam_range.1 { h } else { 0.0 };
                hm = if p.lambda - h >= lam_range.0 { h } else { 0.0 };
                pp.lambda += hp;
                pm.lambda -= hm;
            }
        }
        let rp = if hp > 0.0 {
            obj.residuals(&pp)?
        } else {
            base.clone()
        };
        let rm = if hm > 0.0 {
            obj.residuals(&pm)?
        } else {
            base.clone()
        };
        for i in 0..base.len() {
            jac[i][k] = (rp[i] - rm[i]) / (hp + hm);
        }
    }
    Some(jac)
}

/// Symmetric 3×3 eigen-decomposition by Jacobi rotations: (eigenvalues, eigenvectors as columns).
fn sym_eigen3(a: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut a = a;
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = a[0][1].powi(2) + a[0][2].powi(2) + a[1][2].powi(2);
        let diag = a[0][0].powi(2) + a[1][1].powi(2) + a[2][2].powi(2);
        if off <= 1e-30 * diag || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for k in 0..3 {
                let (vkp, vkq) = (v[k][p], v[k][q]);
                v[k][p] = c * vkp - s * vkq;
                v[k][q] = s * vkp + c * vkq;
            }
        }
    }
    ([a[0][0], a[1][1], a[2][2]], v)
}

/// 1σ uncertainties from JᵀJ; `None` for directions the data do not constrain.
fn uncertainties(jac: &[[f64; 3]]) -> [Option<f64>; 3] {
    let mut f = [[0.0; 3]; 3];
    for row in jac {
        for a in 0..3 {
            for b in 0..3 {
                f[a][b] += row[a] * row[b];
            }
        }
    }
    let (ev, v) = sym_eigen3(f);
    let emax = ev.iter().cloned().fold(0.0, f64::max);
    let null = |k: usize| !(ev[k] > 1e-12 * emax && ev[k] > 0.0);
    std::array::from_fn(|j| {
        let null_weight: f64 = (0..3).filter(|&k| null(k)).map(|k| v[j][k] * v[j][k]).sum();
        if emax <= 0.0 || null_weight > 1e-6 {
            return None;
        }
        let var: f64 = (0..3)
            .filter(|&k| !null(k))
            .map(|k| v[j][k] * v[j][k] / ev[k])
            .sum();
        Some(var.sqrt())
    })
}

/// Damped Gauss–Newton polish at fixed chirality; returns the improved parameters and χ².
fn polish(obj: &Objective<'_>, p: Params, chi2: f64, lam_range: (f64, f64)) -> (Params, f64) {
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

fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    if !(d.is_finite() && d != 0.0) {
        return None;
    }
    let mut x = [0.0; 3];
    for k in 0..3 {
        let mut m = a;
        for i in 0..3 {
            m[i][k] = b[i];
        }
        x[k] = det(m) / d;
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Survival function of χ² with 3 degrees of freedom: P(X > x).
fn chi2_sf3(x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    (erfc((x / 2.0).sqrt()) + (2.0 * x / std::f64::consts::PI).sqrt() * (-x / 2.0).exp()).min(1.0)
}

/// Complementary error function (Numerical Recipes' Chebyshev fit, relative error < 1.2e-7).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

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
    let nk = opts.n_kappa;
    let dk = opts.kappa_max / (nk - 1) as f64;
    let dt = if opts.n_lambda > 1 {
        (t_range.1 - t_range.0) / (opts.n_lambda - 1) as f64
    } else {
        t_range.1 - t_range.0
    };
    // 1. Global grid, on at most ~40 bins (it only picks the starting points).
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
        ..obj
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
    // 2. Local refinement from the best few grid points.
    let step = [0.5 * dk, 0.5 * dk, 0.5 * dt.max(0.1)];
    let mut best: Option<Local> = None;
    let mut total_iters = 0;
    for (_, x0) in grid.iter().take(opts.n_starts) {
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
        evals: obj.evals.get() + coarse.evals.get(),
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

#[cfg(test)]
mod tests {
    #[test]
    fn bc_choice_reads_the_cli_spellings_and_its_own_form() {
        use super::{Bc, BcChoice, ThetaBc};
        let fixed = |i, o| BcChoice::Fixed(Bc { inner: i, outer: o });
        let (d, f) = (ThetaBc::Dirichlet, ThetaBc::Free);
        for (text, want) in [
            ("\"best\"", BcChoice::Best),
            ("\"Best\"", BcChoice::Best),
            ("\"free\"", fixed(f, f)),
            ("\"Dirichlet\"", fixed(d, d)),
            ("\"dirichlet,free\"", fixed(d, f)),
            ("\"free , DIRICHLET\"", fixed(f, d)),
            (
                r#"{"fixed":{"inner":"dirichlet","outer":"free"}}"#,
                fixed(d, f),
            ),
            (
                r#"{"fixed":{"inner":"Free","outer":"traction-free"}}"#,
                fixed(f, f),
            ),
        ] {
            let got: BcChoice =
                serde_json::from_str(text).unwrap_or_else(|e| panic!("{text}: {e}"));
            assert_eq!(got, want, "{text}");
            // what is written reads back
            let back: BcChoice =
                serde_json::from_str(&serde_json::to_string(&got).unwrap()).unwrap();
            assert_eq!(back, got);
            if let Some(s) = text.strip_prefix('"').and_then(|t| t.strip_suffix('"')) {
                assert_eq!(s.parse::<BcChoice>().unwrap(), want);
            }
        }
        for bad in [
            "\"sticky\"",
            "\"free,free,free\"",
            r#"{"fixed":{"inner":"free","outer":"free","x":1}}"#,
            r#"{"loose":{}}"#,
        ] {
            assert!(serde_json::from_str::<BcChoice>(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn fit_options_refuse_unknown_keys_and_bad_sizes_by_name() {
        use super::FitOptions;
        let e = serde_json::from_str::<FitOptions>(r#"{"kapa_max":1}"#).unwrap_err();
        assert!(e.to_string().contains("kapa_max"), "{e}");
        let o = FitOptions {
            n_kappa: 0,
            ..FitOptions::default()
        };
        assert!(o.validate().unwrap_err().to_string().contains("n_kappa"));
        assert!(FitOptions::default().validate().is_ok());
    }

    use super::*;

    /// The χ²(3) survival function matches known quantiles (scipy.stats.chi2.sf).
    #[test]
    fn chi2_sf3_quantiles() {
        // sf(7.814727903, 3) = 0.05; sf(16.26623620, 3) = 0.001; sf(0, 3) = 1
        assert!((chi2_sf3(7.814_727_903) - 0.05).abs() < 1e-6);
        assert!((chi2_sf3(16.266_236_2) - 0.001).abs() < 1e-7);
        assert_eq!(chi2_sf3(0.0), 1.0);
    }

    /// Jacobi eigen-decomposition reconstructs the matrix.
    #[test]
    fn jacobi_reconstructs() {
        let a = [[4.0, 1.0, 0.5], [1.0, 3.0, -0.2], [0.5, -0.2, 1e-3]];
        let (e, v) = sym_eigen3(a);
        for i in 0..3 {
            for j in 0..3 {
                let s: f64 = (0..3).map(|k| v[i][k] * e[k] * v[j][k]).sum();
                assert!((s - a[i][j]).abs() < 1e-12, "{i}{j}: {s} vs {}", a[i][j]);
            }
        }
    }

    /// A direction the residuals do not depend on is reported as unconstrained.
    #[test]
    fn unconstrained_direction_is_none() {
        let jac: Vec<[f64; 3]> = (0..10).map(|i| [i as f64, 1.0, 0.0]).collect();
        let e = uncertainties(&jac);
        assert!(e[0].is_some() && e[1].is_some() && e[2].is_none());
    }
}
