//! # amorph-packing: jammed packings of bidisperse disks in an annulus
//!
//! One job: make the relaxed starting configuration of the cycle (physics.md §3, steps
//! 1–2) — seeded random placement of N bidisperse disks between a fixed central disk and
//! a fixed outer wall, relaxation to F_max < f_tol (FIRE, or the paper's damped dynamics
//! from amorph-dynamics, or damped dynamics handing off to FIRE: [`Dynamics`],
//! [`relax_dynamics`]), and, for a target pressure, the search over the wall radius r_out
//! (affine rescaling + FIRE re-relaxation).
//!
//! ```no_run
//! use amorph_packing::{PackParams, Target, pack};
//! let params = PackParams { n: 2000, seed: 1, target: Target::Pressure { p: 30.0, rel_tol: 0.01 }, ..PackParams::default() };
//! let packing = pack(&params, &mut |_| {}).unwrap();
//! println!("r_out = {}, P = {}", packing.config.r_out, packing.observables.pressure);
//! ```
//!
//! ## Conventions
//! Units and the contact law as in amorph-contact. Φ is Σ_mobile π R_i² over the annulus
//! area π(r_out² − r_in²). Half the disks are small (R1 = 0.45), half large (R2 = 0.65),
//! one more small when N is odd; the central disk has r_in = R2 = 0.65 by default.
//! After placement the disks are ordered along a Morton curve (cache locality); that
//! order is then kept for the rest of the configuration's life, so disk identities are
//! stable through relaxations and the cycle.
//!
//! ## Invariants
//! - Deterministic: the same [`PackParams`] give bitwise the same packing, whatever the
//!   rayon thread count (the contact engine and FIRE both reduce in fixed chunk order).
//! - Never a silent failure: a relaxation that does not reach f_tol, or a pressure search
//!   that cannot bracket or converge, is a [`PackingError`] that says how far it got.
//! - No I/O: progress goes to a caller-supplied callback.

mod dynamics;
mod enthalpy;
mod order;
mod relax;
mod search;

pub use amorph_contact::{Config, ContactError, ContactParams, DVec2, Observables};
pub use amorph_dynamics::{
    DemParams, DemReport, DemSnapshot, ForceMeasure, InertialParams, MdReport,
};
pub use amorph_fire::{FireError, FireParams, FireReport, FireState, GradientReport};
pub use dynamics::{
    DemRelax, Dynamics, Handoff, LbfgsRelax, SnapshotStore, relax_dynamics,
    relax_dynamics_resumable,
};
pub use enthalpy::{MAX_ROUNDS, enthalpy, enthalpy_steps};
pub use order::{ORDER_THRESHOLD, spatially_ordered};
pub use relax::{FireSnapshot, Progress, RelaxReport, fused_disk_forces, relax, relax_with};
pub use search::{
    Anneal, AnnealStep, BYTES_PER_DISK, MAX_DISKS, MAX_PRESSURE_PER_KN, PackParams, PackSnapshot,
    PackStore, Packing, PressureSearch, PressureStep, Route, Target, bidisperse_disk_area,
    bidisperse_radius, pack, pack_resumable, r_out_for_phi, random_placement,
};

/// Errors of packing preparation.
#[derive(Debug, Clone, thiserror::Error)]
#[non_exhaustive]
pub enum PackingError {
    /// Bad configuration or contact parameter.
    #[error(transparent)]
    Contact(#[from] amorph_contact::ContactError),
    /// The minimiser did not reach the force tolerance.
    #[error("relaxation ({stage}) did not converge: {error}")]
    Relax {
        /// Which stage was relaxing.
        stage: String,
        /// The minimiser's error, with the F_max it reached.
        error: amorph_fire::FireError,
    },
    /// The damped dynamics failed (bad parameter, budget, non-finite state).
    #[error("{stage}: {error}")]
    Dynamics {
        /// Which stage was relaxing.
        stage: String,
        /// What went wrong, with the state it reached.
        error: amorph_dynamics::DynamicsError,
    },
    /// A parameter is out of range.
    #[error("bad packing parameter: {0}")]
    BadParameter(String),
    /// A relaxation's snapshot could not be kept (disk full, directory removed): the
    /// relaxation stops rather than run on without one.
    #[error("{stage}: cannot keep the snapshot of the relaxation: {reason}")]
    Snapshot {
        /// Which stage was relaxing.
        stage: String,
        /// What went wrong.
        reason: String,
    },
    /// The pressure search could not bracket or reach the target.
    #[error(
        "pressure search failed after {iterations} relaxations: {reason}; last P = {last_p:.6} at r_out = {last_r_out:.6} (target {target}); loosen the pressure target's tolerance `rel_tol`, or change `seed`"
    )]
    PressureSearch {
        /// Relaxations performed.
        iterations: usize,
        /// What went wrong.
        reason: String,
        /// Last measured pressure.
        last_p: f64,
        /// Last wall radius.
        last_r_out: f64,
        /// The target pressure.
        target: f64,
    },
}
