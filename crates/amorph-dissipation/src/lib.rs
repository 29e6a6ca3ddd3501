//! The dissipation integral I of one inflate–deflate cycle and the cycle's energy
//! bookkeeping.
//!
//! This crate's one job: turn the measured (or fitted) angle-averaged displacement
//! fields of the two legs into the predicted dissipation ΔE/A = κo² I (physics.md §7),
//! and keep the cycle's energies honest ([`CycleEnergies`]). It knows nothing about
//! particles or fits: fields come in as sampled profiles or as closures.
//!
//! ```
//! use amorph_dissipation::{Annulus, Chirality, DissipationIntegral, predicted_delta_e_total};
//!
//! let annulus = Annulus::new(0.65, 172.0).unwrap();
//! let integral = DissipationIntegral::new(annulus, 2.0, Chirality::Positive).unwrap();
//! // d1 = (a/r, 0), d2 = (0, b r)  ⇒  I = s μ a b exactly
//! let (a, b) = (0.1, 1e-3);
//! let i = integral.continuous(|r| (a / r, 0.0), |r| (0.0, b * r)).unwrap();
//! assert!((i - 2.0 * a * b).abs() < 1e-12 * i.abs());
//! let delta_e = predicted_delta_e_total(0.14, i, &annulus); // energy, to compare with E_b − E_f
//! # let _ = delta_e;
//! ```
//!
//! # Definition
//!
//! With d1 the inflation field (X_1 − X_b), d2 the deflation field (X_f − X_1), both
//! angle-averaged, in polar components (d_r, d_θ) at radius r, s = ±1 the chirality and
//! μ the shear modulus,
//!
//! ```text
//! I ≡ (s μ / A) ∫_Ω (d1 × d2)·ẑ dA = (2π s μ / A) ∫_{r_in}^{r_out} (d1_r d2_θ − d1_θ d2_r) r dr,
//! A = π (r_out² − r_in²),         ΔE/A = κo² I,         ΔE = κo² I A.
//! ```
//!
//! I is returned **without** κo²; [`predicted_delta_e_per_area`] and
//! [`predicted_delta_e_total`] apply it. I = 0 exactly when d2 = −d1 (an elastic cycle),
//! I is odd under s → −s and under d1 ↔ d2.
//!
//! # Derivation (summary; full version in `docs/physics.md` §7)
//!
//! The screened equation (paper Eq. 3) times μ is the force balance ∇·σ + b = 0 with
//! the body force b = μ Γ d, Γ = κe² 1 + s κo² J, J = [[0, −1], [1, 0]] (J d = ẑ × d).
//! Along a path of fields d(t), b does the work ∫dt ∫_Ω b·ḋ dA.
//! * Even part: μκe² d·ḋ = d/dt (½ μ κe² |d|²), a potential: conservative, it depends
//!   on the end points only.
//! * Odd part: s μ κo² (ẑ × d)·ḋ = s μ κo² ẑ·(d × ḋ): it depends on the path.
//!   On the path 0 → d1 → d1 + d2 (each leg linear) it is zero on the first leg
//!   (d ∥ ḋ), s μ κo² (d1 × d2)·ẑ on the second, and zero on the straight line back from
//!   d1 + d2 to 0; so W_odd = s μ κo² ∫ (d1 × d2)·ẑ dA = κo² I A.
//!
//! physics.md §7 identifies W_odd with the measured ΔE = E_b − E_f. The paper's printed
//! Eq. 7 is a quadratic form in one field, ∫ d·(Γᵀ − Γ) d, which vanishes identically; the
//! sound version is the bilinear ½ μ ∫ d2·(Γ − Γᵀ) d1 dA above. The overall sign of the
//! identification is a convention to be checked against the data (see the docs).
//!
//! # Numerics
//!
//! * Sampled profiles: trapezoid rule on r·(d1 × d2)·ẑ, either over the sampled range
//!   ([`DissipationIntegral::sampled`], data only) or extended to the walls with given
//!   wall values ([`DissipationIntegral::sampled_with_walls`], O(h²) overall).
//! * Continuous fields (e.g. fitted solutions): globally adaptive Gauss–Kronrod 7/15 to
//!   10⁻¹² relative ([`DissipationIntegral::continuous`]).
//!
//! # Units
//!
//! Lengths (r, d) in the paper's units (disk radii 0.45, 0.65); μ in force/length (2D);
//! κo in 1/length; I in energy (force × length); ΔE/A in energy/length²; energies in the
//! contact law's units (the same as E_b, E_f).
//!
//! # What it is not for
//!
//! Not a fitter (κo, s and μ come from `amorph-continuum` and the cycle); no profile
//! binning or error propagation of the bin statistics; no file I/O.

mod energies;
mod error;
mod integral;
mod quadrature;

pub use energies::CycleEnergies;
pub use error::DissipationError;
pub use integral::{
    Annulus, Chirality, DissipationIntegral, SampledProfiles, WallValues, cross_moment_continuous,
    cross_moment_sampled, predicted_delta_e_per_area, predicted_delta_e_total,
};
pub use quadrature::{Estimate, QuadratureOptions};
