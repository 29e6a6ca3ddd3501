//! The crate's error type.

/// Everything that can go wrong in this crate.
///
/// Each message says what was wrong and, where it helps, what to do about it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ContinuumError {
    /// A model parameter is outside its allowed range.
    #[error("invalid parameter {name} = {value:?}: {reason}")]
    InvalidParameter {
        /// The parameter's name as in the docs (e.g. `lambda`).
        name: &'static str,
        /// The offending value.
        value: f64,
        /// What the allowed range is.
        reason: &'static str,
    },
    /// The annulus or the inflation is not usable.
    #[error("invalid geometry: {0}")]
    InvalidGeometry(String),
    /// A measured profile is malformed (lengths differ, non-finite values, too few bins, ...).
    #[error("invalid profile: {0}")]
    InvalidProfile(String),
    /// The boundary-value problem is (numerically) singular: μ sits on an eigenvalue of the
    /// annulus, so the solution has a pole there.
    #[error(
        "the boundary-value problem is singular (condition number {condition:.3e}): the screening \
         parameters put an eigenvalue of M on a resonance of the annulus; perturb κe, κo or λ̃"
    )]
    Resonance {
        /// Estimated 1-norm condition number of the equilibrated 4×4 boundary system.
        condition: f64,
    },
    /// A numerical step failed (special function overflow, non-real result, ...).
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// The requested radius is outside the annulus.
    #[error("radius {r} is outside the annulus [{r_in}, {r_out}]")]
    OutOfDomain {
        /// Requested radius.
        r: f64,
        /// Inner radius.
        r_in: f64,
        /// Outer radius.
        r_out: f64,
    },
}
