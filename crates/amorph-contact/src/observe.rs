//! Observables of a configuration (physics.md §1).

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::annulus::{touches_central, touches_wall};
use crate::config::{Config, ContactError};
use crate::field::ForceField;
use crate::params::ContactParams;

/// A mobile disk with fewer contacts than this (disks, wall and central disk counted) is a
/// rattler: it carries no load and is left out of contact numbers and field statistics.
pub const RATTLER_CONTACTS: u32 = 3;

/// Whether a disk with `contacts` contacts is a rattler (fewer than [`RATTLER_CONTACTS`]).
#[inline]
pub fn is_rattler(contacts: u32) -> bool {
    contacts < RATTLER_CONTACTS
}

/// The observables of one configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observables {
    /// Number of mobile disks.
    pub n: usize,
    /// Central disk radius.
    pub r_in: f64,
    /// Wall radius.
    pub r_out: f64,
    /// Total elastic energy E.
    pub energy: f64,
    /// E / N.
    pub energy_per_disk: f64,
    /// Virial pressure P = Σ ℓ_c F_c / (2A), disk–disk and disk–central-disk contacts,
    /// A = π(r_out² − r_in²).
    pub pressure: f64,
    /// Σ wall forces / (2π r_out).
    pub p_wall: f64,
    /// Σ central-disk forces / (2π r_in).
    pub p_in: f64,
    /// Largest |total force| on a mobile disk.
    pub f_max: f64,
    /// Number of contacts (disk–disk pairs, disk–wall and disk–central-disk).
    pub contacts: usize,
    /// Number of rattlers: mobile disks with fewer than 3 contacts ([`is_rattler`]).
    pub rattlers: usize,
    /// Mean contact number of the non-rattlers (each disk–disk contact counts for both).
    pub z: f64,
    /// Packing fraction Φ = Σ π R_i² / A.
    pub phi: f64,
    /// Net force of the disks on the central disk (x, y).
    pub inner_force_vec: [f64; 2],
    /// Net force of the disks on the outer wall (x, y).
    pub wall_force_vec: [f64; 2],
}

/// Compute the observables of `cfg`, together with the per-disk contact counts.
pub fn observe(
    cfg: &Config,
    params: ContactParams,
) -> Result<(Observables, Vec<u32>), ContactError> {
    let mut ff = ForceField::new(cfg, params)?;
    let mut forces = vec![DVec2::ZERO; cfg.n()];
    let t = ff.compute(&cfg.pos, &mut forces);
    check_finite_forces(cfg, &forces)?;
    let counts = ff.contact_counts(&cfg.pos);
    let n = cfg.n();
    let area = cfg.area();
    let f_max = forces
        .iter()
        .map(|f| f.length_squared())
        .fold(0.0, f64::max)
        .sqrt();
    // disk–disk contacts are counted at both ends; wall and central contacts once
    let ends: usize = counts.iter().map(|&c| c as usize).sum();
    let single: usize = (0..n)
        .filter(|&i| touches_wall(cfg.pos[i], cfg.radius[i], cfg.r_out))
        .count()
        + (0..n)
            .filter(|&i| touches_central(cfg.pos[i], cfg.radius[i], cfg.r_in))
            .count();
    let contacts = (ends - single) / 2 + single;
    let rattlers = counts.iter().filter(|&&c| is_rattler(c)).count();
    let nonr: Vec<u32> = counts.iter().copied().filter(|&c| !is_rattler(c)).collect();
    let z = if nonr.is_empty() {
        0.0
    } else {
        nonr.iter().map(|&c| c as f64).sum::<f64>() / nonr.len() as f64
    };
    let obs = Observables {
        n,
        r_in: cfg.r_in,
        r_out: cfg.r_out,
        energy: t.energy,
        energy_per_disk: if n > 0 { t.energy / n as f64 } else { 0.0 },
        pressure: t.virial / (2.0 * area),
        p_wall: t.wall_force / (2.0 * std::f64::consts::PI * cfg.r_out),
        p_in: t.inner_force / (2.0 * std::f64::consts::PI * cfg.r_in),
        f_max,
        contacts,
        rattlers,
        z,
        phi: cfg.phi(),
        inner_force_vec: t.inner_force_vec.to_array(),
        wall_force_vec: t.wall_force_vec.to_array(),
    };
    Ok((obs, counts))
}

/// An error naming the disks whose force is not finite, and the disk sitting on the
/// first of them if there is one (the usual cause: two disks at the same position).
pub fn check_finite_forces(cfg: &Config, forces: &[DVec2]) -> Result<(), ContactError> {
    let bad: Vec<usize> = (0..forces.len())
        .filter(|&i| !forces[i].is_finite())
        .collect();
    let Some(&first) = bad.first() else {
        return Ok(());
    };
    let p = cfg.pos[first];
    let why = bad
        .iter()
        .copied()
        .find(|&j| j != first && cfg.pos[j] == p)
        .map_or_else(
            || {
                if p == DVec2::ZERO {
                    format!(": disk {first} is at the centre of the central disk")
                } else {
                    String::new()
                }
            },
            |j| {
                format!(
                    ": disks {first} and {j} are at the same position ({}, {})",
                    p.x, p.y
                )
            },
        );
    Err(ContactError::NonFiniteForces {
        count: bad.len(),
        first,
        why,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two disks at one place give 0/0 forces: `observe` refuses the state, naming both
    /// disks, instead of reporting an F_max that skipped the NaNs.
    #[test]
    fn non_finite_forces_are_an_error_naming_the_disks() {
        let at = DVec2::new(1.5, 0.0);
        let cfg = Config::new(
            vec![at, DVec2::new(-1.5, 0.2), at],
            vec![0.45; 3],
            0.65,
            3.0,
        )
        .unwrap();
        match observe(&cfg, ContactParams::default()) {
            Err(
                e @ ContactError::NonFiniteForces {
                    count: 2, first: 0, ..
                },
            ) => {
                let m = e.to_string();
                assert!(
                    m.contains("disks 0 and 2") && m.contains("same position"),
                    "{m}"
                );
            }
            other => panic!("expected NonFiniteForces, got {other:?}"),
        }
        let fine = Config::new(vec![at, DVec2::new(-1.5, 0.2)], vec![0.45; 2], 0.65, 3.0).unwrap();
        assert!(observe(&fine, ContactParams::default()).is_ok());
    }
}
