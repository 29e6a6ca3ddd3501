//! The objective: weighted residuals of the model against a profile, χ², the search
//! coordinates and the Jacobian; and the elastic χ² (no free parameter).

use super::Profile;
use crate::ContinuumError;
use crate::bessel::Solution;
use crate::model::{Bc, Chirality, Geometry, Params, elastic_d_r};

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
pub(super) const BAD_CHI2: f64 = 1e300;

/// The objective for one boundary-condition choice.
pub(super) struct Objective<'a> {
    pub(super) profile: &'a Profile,
    pub(super) geom: &'a Geometry,
    pub(super) bc: Bc,
    pub(super) slots: Vec<(usize, usize, f64)>,
    pub(super) evals: std::cell::Cell<u64>,
}

impl Objective<'_> {
    /// Weighted residuals, or None if the model cannot be built.
    pub(super) fn residuals(&self, p: &Params) -> Option<Vec<f64>> {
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

    pub(super) fn chi2(&self, p: &Params) -> f64 {
        self.residuals(p)
            .map_or(BAD_CHI2, |r| r.iter().map(|v| v * v).sum())
    }
}

/// Unconstrained search coordinates x = (κe, σ, t), λ̃ = e^t − 1.
pub(super) fn params_of(x: &[f64]) -> Params {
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

/// Central-difference Jacobian of the weighted residuals in (κe, κo, λ̃) at fixed s.
pub(super) fn jacobian(
    obj: &Objective<'_>,
    p: &Params,
    lam_range: (f64, f64),
) -> Option<Vec<[f64; 3]>> {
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
