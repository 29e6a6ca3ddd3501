//! What a fit returns (serialisable: the cycle embeds it in results.json).

use crate::model::{Bc, Chirality, Params, ThetaBc};
use serde::{Deserialize, Serialize};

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
