//! # amorph-cycle: the inflation–deflation cycle
//!
//! One job: run the protocol of physics.md §4 on one packing and explain it — prepare
//! (target pressure or fixed geometry), inflate the central disk by ε, relax, deflate,
//! relax — then measure the displacement fields and their angle-averaged profiles, fit
//! both legs with screened elasticity (amorph-continuum), estimate μ from the force on
//! the central disk, and evaluate the dissipation integral I (amorph-dissipation).
//! It writes its outputs (checkpoints, results, profiles) through amorph-io, re-exported as
//! [`io`] for the code that reached the formats here before they had their own crate.
//!
//! ```no_run
//! use amorph_cycle::{CycleParams, run_cycle};
//! let params = CycleParams::default(); // N = 2000, P = 0.41, ε = 5, 10, 15, 25 %
//! let results = run_cycle(&params, std::path::Path::new("runs/demo"), false, &mut |_| std::ops::ControlFlow::Continue(())).unwrap();
//! for row in &results.rows {
//!     println!("ε = {}: ΔE = {:.2} %, κe = {:.3}, κo = {:.3}", row.inflation, row.delta_e_percent, row.kappa_e, row.kappa_o);
//! }
//! ```
//!
//! ## Outputs (in the run directory)
//! - `results.json`: parameters, versions, and a `rows` array, one object per inflation
//!   (the keys are a stable interface, see [`Row`]). It contains no wall times, so a
//!   resumed run writes the same bytes as an uninterrupted one; `timing.json` has those.
//! - `profiles/eps-E-inflation.csv`, `...-deflation.csv` (`r,d_r,d_theta,err_r,err_theta,count`,
//!   the input format of `amorph fit`), `...-fit.csv` (fitted and elastic curves).
//! - `configs/*.cbor`: the relaxed configurations (readable by `amorph eval`).
//! - `checkpoints/*.cbor`: one per finished stage; `--resume` continues from them.
//!
//! ## Invariants
//! - Deterministic: same parameters → same bytes of `results.json`, for any thread count,
//!   and whether or not the run was interrupted and resumed (each stage starts from a
//!   stored configuration with a fresh force field and a fresh minimiser).
//! - Every stage's relaxation converged to F_max < f_tol, or the run stops with an error
//!   that says which stage and how far it got; checkpoints of finished stages are kept.

pub mod analysis;
pub mod fields;
pub mod handoff;
pub mod lammps;
pub mod lock;
pub mod loss;
mod run;

/// The file formats (the `amorph-io` crate).
pub use amorph_io as io;

pub use analysis::{
    CycleAnalysis, LegFit, LegRelaxation, RelaxedState, Row, STABLE_ROW_KEYS, analyse_cycle,
};
// the types of this crate's signatures, so a user needs no other crate for them
pub use amorph_contact::{Config, DVec2, Observables};
pub use amorph_continuum::{Chirality, FitOptions, FitResult, Geometry, Profile, ThetaBc};
pub use amorph_dissipation::CycleEnergies;
pub use amorph_packing::{
    Dynamics, InertialParams, PackParams, Packing, PackingError, Progress, RelaxReport, Target,
};

pub use fields::{Fields, polar_profile, rattler_mask};
pub use run::{
    CycleError, CycleEvent, CycleParams, CycleRecord, CycleResults, MAX_CYCLES, REARRANGED_RADII,
    branch_preparation, is_run_directory, pack_with_partial, rearranged_distance,
    rearranged_fraction, run_cycle, stage_tag, validate,
};
