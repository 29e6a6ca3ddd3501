//! # amorph-contact: the Hertzian contact engine
//!
//! One job: given a configuration of frictionless disks in an annulus (mobile disks,
//! a fixed central disk at the origin, a fixed rigid outer circular wall), compute
//! forces, elastic energy, virial and wall pressures, fast, deterministically, and
//! without I/O.
//!
//! ```
//! use amorph_contact::{Config, ContactParams, ForceField};
//! use glam::DVec2;
//! // two touching disks between the central disk (r_in = 0.65) and a wall at r_out = 5
//! let cfg = Config::new(
//!     vec![DVec2::new(2.0, 0.0), DVec2::new(3.05, 0.0)],
//!     vec![0.45, 0.65],
//!     0.65,
//!     5.0,
//! ).unwrap();
//! let mut ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
//! let mut f = vec![DVec2::ZERO; 2];
//! let totals = ff.compute(&cfg.pos, &mut f);
//! assert!(totals.energy > 0.0);
//! // Newton's third law between the pair:
//! assert!((f[0] + f[1]).length() < 1e-12);
//! ```
//!
//! ## Model and units (docs/physics.md §1)
//! Lengths in the paper's units (disk radii 0.45 and 0.65), mass 1, `f64` throughout,
//! positions as [`glam::DVec2`]. Normal Hertz force in the LAMMPS `gran/hertz/history`
//! convention: overlap δ = R_i + R_j − ℓ, R_eff = R_i R_j/(R_i + R_j),
//! F = k_n √R_eff δ^{3/2}, U = (2/5) k_n √R_eff δ^{5/2}, k_n = 2·10^5 by default.
//! The outer wall has δ = |x_i| + R_i − r_out with R_eff = R_i ([`WallReff::Flat`]) or
//! LAMMPS's concave-cylinder value R_i·2r_out/(2r_out − R_i) ([`WallReff::Lammps`]).
//! The central disk is an ordinary pair partner of radius r_in fixed at the origin.
//!
//! ## Invariants
//! - No I/O, no allocation in the per-step kernel ([`ForceField::compute`]) once the
//!   neighbour list has reached its working size.
//! - Results are bitwise identical for any rayon thread count: work is split in chunks of
//!   a fixed number of disks ([`CHUNK`]); a chunk writes only its own disks' forces, in
//!   a fixed order (pairs inside a chunk once, added to both disks; pairs across chunks
//!   from both sides, [`Kernel::Half`](cross_check::Kernel::Half)), and partial sums are reduced in chunk order.
//! - The neighbour list is rebuilt exactly when some disk has moved more than half the
//!   skin since the last build (or r_in/r_out changed), so it never misses a contact.
//!
//! ## Damping
//! [`ForceField::compute_damped`] adds the normal dashpot of LAMMPS `gran/hertz/history`,
//! F = √(R_eff δ)(k_n δ − m_eff γ_n v_n) n, with unit disk mass and the central disk
//! frozen ([`NormalDamping`]); it returns the elastic and the dashpot parts apart.
//!
//! ## Not for
//! Integrating equations of motion (amorph-dynamics), minimising (amorph-fire), the
//! protocol (amorph-packing, amorph-cycle); friction, tangential forces, polydisperse
//! walls or periodic boxes.

pub mod cross_check;

/// The 2-vector of positions and forces (glam's), re-exported so a user needs no glam.
pub use glam::DVec2;

mod annulus;
mod config;
mod damped;
mod field;
mod hertz;
mod hessian;
mod neighbour;
mod observe;
mod params;

pub use annulus::{Annulus, touches_central, touches_wall};
pub use config::{Config, ContactError};
pub use damped::{DISK_MASS, NormalDamping};
pub use field::{CURVATURE_BOUND_DT_FRACTION, ForceField, Totals, place};
pub use hertz::{hertz_energy, hertz_force};
pub use hessian::Hessian;
pub use neighbour::{CHUNK, ListState, NeighbourList};
pub use observe::{Observables, RATTLER_CONTACTS, check_finite_forces, is_rattler, observe};
pub use params::{ContactParams, WallReff};

/// Run `f` as one job on the rayon pool. Called from outside the pool, every parallel loop
/// of the force field (several per step of a minimiser or an integrator) would otherwise be
/// a cross-thread hand-over; inside the pool `f` runs directly.
pub fn on_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    if rayon::current_thread_index().is_some() {
        return f();
    }
    let mut out = None;
    rayon::in_place_scope(|s| {
        let out = &mut out;
        s.spawn(move |_| *out = Some(f()));
    });
    out.expect("the job ran")
}
