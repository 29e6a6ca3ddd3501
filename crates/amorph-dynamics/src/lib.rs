//! # amorph-dynamics: damped Newtonian dynamics of the disks, as LAMMPS's DEM runs it
//!
//! One job: integrate Newton's equations of the mobile disks with the damped contact law
//! of LAMMPS `gran/hertz/history` (amorph-contact's [`ForceField::compute_damped`]),
//! optional viscous damping (`fix viscous`), the central disk frozen and the outer wall
//! fixed, and keep the books of where the energy goes.
//!
//! ```
//! use amorph_contact::{Config, ContactParams};
//! use amorph_dynamics::{Dem, DemParams, Stop};
//! use glam::DVec2;
//! // two overlapping disks fly apart and come to rest under viscous damping
//! let mut cfg = Config::new(
//!     vec![DVec2::new(10.0, 0.0), DVec2::new(11.29, 0.0)], vec![0.65, 0.65], 0.65, 30.0,
//! ).unwrap();
//! let params = DemParams { dt: 1e-3, gamma_n: 50.0, gamma_viscous: 2.0, ..DemParams::default() };
//! let mut dem = Dem::new(&cfg, ContactParams::default(), params).unwrap();
//! let rep = dem.relax(&mut cfg, &Stop::default(), &mut |_| {}).unwrap();
//! assert!(rep.f_max < 1e-6 && rep.dissipated() > 0.0);
//! ```
//!
//! ## The scheme (identical to LAMMPS `fix nve/sphere` + `fix viscous`)
//! Unit masses. One step of length dt:
//! 1. v ← v + ½ dt F;  x ← x + dt v   (F of the previous step)
//! 2. F ← F_el(x) + F_dash(x, v) − γ_v v   (v is the half-step velocity, as in LAMMPS)
//! 3. v ← v + ½ dt F
//!
//! Frictionless disks never spin, so the rotational part of `nve/sphere` is left out.
//! A `run` starts by evaluating F at the current (x, v), as LAMMPS's `run` does in its
//! setup, so a sequence of runs is the same trajectory as LAMMPS's sequence of `run`s.
//!
//! ## Energy books
//! Each half kick changes disk i's kinetic energy by exactly ½ dt F_i·(v_a + v_b)/2 (v_a,
//! v_b before and after the kick); that sum is split by force: the elastic part is −ΔU
//! to O(dt²), the dashpot and viscous parts are tallied, per disk, as the energy those
//! channels removed. So U + K + D_normal + D_viscous is conserved to O(dt²) (a test),
//! and the per-disk tallies say where in the annulus a relaxation dissipates. The tally
//! of a disk is the work the dampers did on *that* disk; a contact's dashpot loss is
//! shared by its two disks, and one share may be negative while the sum is not.
//!
//! ## Stopping
//! [`Dem::relax`] stops at the first step where F_max < f_tol (checked every step),
//! with F_max over the mobile disks of either the elastic force (the default,
//! [`ForceMeasure::Elastic`]: the state is a mechanical equilibrium of the Hertz energy,
//! the same criterion FIRE's states meet) or the total force, dampers included
//! ([`ForceMeasure::Total`]: LAMMPS's `fmax`, the paper's "resultant force"). A
//! viscous force can balance the elastic one on a disk that still moves, so the total
//! criterion can stop early; both F_max and the kinetic energy are always reported. An
//! optional bound on the kinetic energy per disk makes a second criterion.
//!
//! ## Invariants
//! - Deterministic: bitwise the same trajectory for any rayon thread count (per-disk
//!   updates; the kinetic energy is reduced per chunk in chunk order).
//! - Never a silent failure: a step budget that runs out is [`DynamicsError::NotConverged`]
//!   carrying the report; a non-finite state is [`DynamicsError::NonFinite`].
//! - Resumable: a [`DemSnapshot`] holds the whole state (the neighbour list's included),
//!   and a relaxation resumed from one is bitwise the uninterrupted relaxation.
//! - No I/O (snapshots go to a caller's function).

mod dem;
mod inertial;

pub use dem::{
    Dem, DemParams, DemReport, DemSnapshot, ForceMeasure, Progress, Snapshots, Stop, instant_ago,
};
pub use inertial::{InertialParams, MdReport, damped_md};

pub use amorph_contact::{Config, ContactError, ContactParams, DVec2, ForceField, NormalDamping};

/// Errors of the dynamics.
#[derive(Debug, Clone, thiserror::Error)]
#[non_exhaustive]
pub enum DynamicsError {
    /// Bad configuration or contact parameter.
    #[error(transparent)]
    Contact(#[from] ContactError),
    /// A parameter is out of range.
    #[error("bad dynamics parameter: {0}")]
    BadParameter(String),
    /// The step budget ran out before the stopping criterion was met.
    #[error(
        "damped dynamics did not come to rest in {} steps: F_max = {:.3e} (elastic), {:.3e} (total), kinetic energy {:.3e}",
        report.steps, report.f_max, report.f_max_total, report.kinetic_energy
    )]
    NotConverged {
        /// Where it got to (boxed: keeps the error small).
        report: Box<DemReport>,
    },
    /// Positions, velocities or energies became non-finite (the time step is too large
    /// for the stiffest contact or damper).
    #[error(
        "the dynamics became non-finite at step {step} (dt = {dt}); the time step is too large for the stiffest contact or damper: lower dt"
    )]
    NonFinite {
        /// Step at which it was detected.
        step: u64,
        /// The time step.
        dt: f64,
    },
    /// A snapshot of a long run could not be saved.
    #[error("could not save a snapshot of the damped run: {0}")]
    Snapshot(String),
}
