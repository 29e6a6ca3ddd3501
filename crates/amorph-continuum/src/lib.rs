//! # amorph-continuum: screened elasticity in the annulus
//!
//! One job: solve the mesoscopic theory of the paper (its Eq. 3, physics.md §5) for the
//! axisymmetric displacement d = d_r(r) r̂ + d_θ(r) θ̂ of an annulus r_in ≤ r ≤ r_out whose
//! inner wall is pushed out by d0, and fit the screening parameters to a measured radial
//! profile. This crate knows nothing about particles: its input is a radial profile. It
//! takes one type from amorph-contact, [`Annulus`], the one owner of the annulus's
//! geometry and area ([`Geometry::new`]).
//!
//! ## Conventions
//!
//! * Lengths (r, d, 1/κ) are in the paper's units (disk radii of order 0.5); f64 throughout.
//! * The equation is Δd + (λ̃+1)∇(∇·d) + Γd = 0 with Γ = κe² 1 + s κo² J,
//!   J = [[0, −1], [1, 0]] (rotation by +90°), s = ±1 the [`Chirality`]. Flipping s flips
//!   d_θ and leaves d_r unchanged.
//! * Stresses are returned in units of the shear modulus μ: σ_rr/μ = (λ̃+2) d_r' + λ̃ d_r/r,
//!   σ_θθ/μ = λ̃ d_r' + (λ̃+2) d_r/r, σ_rθ/μ = d_θ' − d_θ/r. The body force per μ is Γd.
//! * Boundary conditions: d_r(r_in) = d0, d_r(r_out) = 0, and at each wall independently
//!   either d_θ = 0 ([`ThetaBc::Dirichlet`]) or σ_rθ = 0 ([`ThetaBc::Free`]).
//!
//! ## Tutorial
//!
//! ```
//! use amorph_continuum::{Bc, Chirality, Geometry, Params, Solution, ThetaBc};
//!
//! let params = Params { kappa_e: 0.07, kappa_o: 0.14, chirality: Chirality::Positive, lambda: 1.0 };
//! let geom = Geometry { r_in: 0.65, r_out: 60.0, d0: 0.1 };
//! let sol = Solution::new(&params, &geom, Bc::both(ThetaBc::Free))?;
//! let p = sol.eval(5.0);
//! assert!(p.d_r.is_finite() && p.d_theta.is_finite());
//! assert!((sol.eval(0.65).d_r - 0.1).abs() < 1e-12); // the imposed inflation
//! # Ok::<(), amorph_continuum::ContinuumError>(())
//! ```
//!
//! Fitting a measured profile ([`Profile`]) returns a serialisable [`FitResult`]:
//! [`fit`] (one boundary-condition choice or all four, see [`FitOptions::bc`]),
//! [`fit_fixed_bc`], [`fit_all_bc`]. The result includes the elastic (κ = 0, paper Eq. 2)
//! χ² so that one sees whether screening is needed at all.
//!
//! ## Invariants
//!
//! * The returned profiles are real; the Bessel construction works in complex arithmetic
//!   and checks that the imaginary residue is round-off ([`Solution::imag_residue`]).
//! * No NaN is passed on: singular or failing cases are errors ([`ContinuumError`]).
//! * The result is linear in d0.
//! * [`CollocationSolution`] is an independent solver (Chebyshev collocation with faer)
//!   that shares no code with the Bessel path; tests hold the two to ~1e-8 relative.
//!
//! ## What this crate is not for
//!
//! No particles, no I/O, no file formats (the CLI and the cycle crate do those), no
//! non-axisymmetric fields, and no "selection principle" for κ^Th (physics.md §6, Open).

mod bessel;
mod collocation;
mod error;
mod fit;
mod linalg;
mod model;

pub use bessel::{MAX_CONDITION, Method, Solution};
pub use collocation::CollocationSolution;
pub use error::ContinuumError;
pub use fit::{
    BcChoice, BcFit, FitOptions, FitResult, Profile, elastic_chi2, fit, fit_all_bc, fit_fixed_bc,
};
pub use model::{Bc, Chirality, Geometry, Params, Point, ThetaBc, elastic_d_r, elastic_dd_r};

/// The annulus (amorph-contact's, the one owner of its geometry and area), re-exported so
/// that a user of this crate needs no other for [`Geometry::new`].
pub use amorph_contact::Annulus;
