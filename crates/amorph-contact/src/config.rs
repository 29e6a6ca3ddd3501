//! The configuration: mobile disks, the central disk and the outer wall.

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::annulus::Annulus;

/// Errors at the edges of the contact engine (bad input).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ContactError {
    /// Positions and radii have different lengths.
    #[error("configuration has {positions} positions but {radii} radii; give one radius per disk")]
    LengthMismatch {
        /// number of positions
        positions: usize,
        /// number of radii
        radii: usize,
    },
    /// A radius is not a positive finite number.
    #[error("disk {index} has radius {radius}; radii must be positive and finite")]
    BadRadius {
        /// disk index
        index: usize,
        /// offending radius
        radius: f64,
    },
    /// A position is NaN or infinite.
    #[error("disk {index} has a non-finite position ({x}, {y}); the configuration is corrupt")]
    BadPosition {
        /// disk index
        index: usize,
        /// x coordinate
        x: f64,
        /// y coordinate
        y: f64,
    },
    /// The annulus is empty or inverted.
    #[error("need 0 < r_in < r_out, got r_in = {r_in}, r_out = {r_out}")]
    BadGeometry {
        /// central disk radius
        r_in: f64,
        /// wall radius
        r_out: f64,
    },
    /// An annulus's radii are not 0 ≤ r_in < r_out, both finite.
    #[error("an annulus needs 0 <= r_in < r_out, both finite; got r_in = {r_in}, r_out = {r_out}")]
    BadAnnulus {
        /// inner radius
        r_in: f64,
        /// outer radius
        r_out: f64,
    },
    /// A contact parameter is out of range.
    #[error("bad contact parameter: {0}")]
    BadParameter(String),
    /// The forces are NaN or infinite (two disks at the same position, or a corrupt
    /// state): no observable of such a state means anything.
    #[error("non-finite forces on {count} disk(s), first disk {first} (0-based){why}")]
    NonFiniteForces {
        /// How many disks have a non-finite force.
        count: usize,
        /// The first of them (0-based).
        first: usize,
        /// What is known of the cause (e.g. ": disks 0 and 1 are at the same position").
        why: String,
    },
}

/// A configuration of N mobile disks in the annulus r_in < |x| < r_out.
///
/// The central disk (radius `r_in`) is fixed at the origin; the outer wall (radius
/// `r_out`) is fixed and rigid. All mobile disks have mass 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// Centres of the mobile disks.
    pub pos: Vec<DVec2>,
    /// Radii of the mobile disks.
    pub radius: Vec<f64>,
    /// Current radius of the central disk.
    pub r_in: f64,
    /// Radius of the outer wall.
    pub r_out: f64,
}

impl Config {
    /// A validated configuration.
    pub fn new(
        pos: Vec<DVec2>,
        radius: Vec<f64>,
        r_in: f64,
        r_out: f64,
    ) -> Result<Self, ContactError> {
        let c = Config {
            pos,
            radius,
            r_in,
            r_out,
        };
        c.validate()?;
        Ok(c)
    }

    /// Check lengths, finiteness, positive radii and 0 < r_in < r_out.
    pub fn validate(&self) -> Result<(), ContactError> {
        if self.pos.len() != self.radius.len() {
            return Err(ContactError::LengthMismatch {
                positions: self.pos.len(),
                radii: self.radius.len(),
            });
        }
        if !(self.r_in > 0.0 && self.r_out > self.r_in && self.r_out.is_finite()) {
            return Err(ContactError::BadGeometry {
                r_in: self.r_in,
                r_out: self.r_out,
            });
        }
        for (index, &radius) in self.radius.iter().enumerate() {
            if !(radius > 0.0 && radius.is_finite()) {
                return Err(ContactError::BadRadius { index, radius });
            }
        }
        for (index, p) in self.pos.iter().enumerate() {
            if !p.is_finite() {
                return Err(ContactError::BadPosition {
                    index,
                    x: p.x,
                    y: p.y,
                });
            }
        }
        Ok(())
    }

    /// Number of mobile disks.
    pub fn n(&self) -> usize {
        self.pos.len()
    }

    /// Container area A = π (r_out² − r_in²) ([`Annulus::area`]).
    pub fn area(&self) -> f64 {
        crate::annulus::area(self.r_in, self.r_out)
    }

    /// The container as an [`Annulus`] (an error if r_in, r_out are not a valid annulus).
    pub fn annulus(&self) -> Result<Annulus, ContactError> {
        Annulus::new(self.r_in, self.r_out)
    }

    /// Total area of the mobile disks, Σ π R_i².
    pub fn disk_area(&self) -> f64 {
        std::f64::consts::PI * self.radius.iter().map(|r| r * r).sum::<f64>()
    }

    /// Packing fraction Φ = Σ_mobile π R_i² / A (physics.md §1).
    pub fn phi(&self) -> f64 {
        self.disk_area() / self.area()
    }

    /// Rescale the container affinely: positions and r_out are multiplied by
    /// `r_out_new / r_out`; radii and r_in are unchanged.
    pub fn rescale_to(&mut self, r_out_new: f64) {
        let s = r_out_new / self.r_out;
        for p in &mut self.pos {
            *p *= s;
        }
        self.r_out = r_out_new;
    }

    /// Reorder the disks along a space-filling (Morton) curve of cells of side `cell`,
    /// which makes neighbour accesses cache-friendly. Returns the permutation applied:
    /// new disk k was old disk `perm[k]`.
    pub fn sort_spatially(&mut self, cell: f64) -> Vec<usize> {
        let key = |p: DVec2| -> u64 {
            let ix = (((p.x + self.r_out) / cell).max(0.0) as u64).min(0xffff_ffff);
            let iy = (((p.y + self.r_out) / cell).max(0.0) as u64).min(0xffff_ffff);
            interleave(ix) | (interleave(iy) << 1)
        };
        let mut perm: Vec<usize> = (0..self.n()).collect();
        perm.sort_by_key(|&i| (key(self.pos[i]), i));
        self.pos = perm.iter().map(|&i| self.pos[i]).collect();
        self.radius = perm.iter().map(|&i| self.radius[i]).collect();
        perm
    }
}

/// Spread the low 32 bits of `x` to the even bit positions.
fn interleave(mut x: u64) -> u64 {
    x &= 0xffff_ffff;
    x = (x | (x << 16)) & 0x0000_ffff_0000_ffff;
    x = (x | (x << 8)) & 0x00ff_00ff_00ff_00ff;
    x = (x | (x << 4)) & 0x0f0f_0f0f_0f0f_0f0f;
    x = (x | (x << 2)) & 0x3333_3333_3333_3333;
    x = (x | (x << 1)) & 0x5555_5555_5555_5555;
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_names_the_problem() {
        let e = Config::new(vec![DVec2::ZERO], vec![], 0.65, 5.0).unwrap_err();
        assert!(matches!(
            e,
            ContactError::LengthMismatch {
                positions: 1,
                radii: 0
            }
        ));
        let e = Config::new(vec![DVec2::new(2.0, 0.0)], vec![-1.0], 0.65, 5.0).unwrap_err();
        assert!(e.to_string().contains("radius -1"));
        let e = Config::new(vec![], vec![], 0.65, 0.5).unwrap_err();
        assert!(matches!(e, ContactError::BadGeometry { .. }));
        let e = Config::new(vec![DVec2::new(f64::NAN, 0.0)], vec![0.5], 0.65, 5.0).unwrap_err();
        assert!(matches!(e, ContactError::BadPosition { index: 0, .. }));
    }

    #[test]
    fn spatial_sort_is_a_permutation() {
        let pos: Vec<DVec2> = (0..50)
            .map(|i| DVec2::new((i * 7 % 13) as f64 - 6.0, (i * 3 % 11) as f64 - 5.0))
            .collect();
        let radius: Vec<f64> = (0..50).map(|i| 0.4 + 0.001 * i as f64).collect();
        let mut c = Config::new(pos.clone(), radius.clone(), 0.65, 20.0).unwrap();
        let perm = c.sort_spatially(1.5);
        let mut seen = perm.clone();
        seen.sort();
        assert_eq!(seen, (0..50).collect::<Vec<_>>());
        for (k, &i) in perm.iter().enumerate() {
            assert_eq!(c.pos[k], pos[i]);
            assert_eq!(c.radius[k], radius[i]);
        }
    }

    #[test]
    fn phi_and_rescale() {
        let mut c = Config::new(vec![DVec2::new(2.0, 0.0)], vec![1.0], 1.0, 3.0).unwrap();
        assert!((c.phi() - 1.0 / 8.0).abs() < 1e-15);
        c.rescale_to(6.0);
        assert_eq!(c.pos[0], DVec2::new(4.0, 0.0));
        assert_eq!(c.r_out, 6.0);
    }
}
