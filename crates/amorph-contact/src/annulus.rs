//! The annulus r_in ≤ r ≤ r_out: the one home of its geometry and area, and of the
//! tests of whether a disk touches the central disk or the outer wall.

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::config::ContactError;

/// The annulus r_in ≤ r ≤ r_out (lengths in the paper's units), with 0 ≤ r_in < r_out.
///
/// The one owner of the annulus's area: [`Config::area`](crate::Config::area), the
/// continuum solver's `Geometry` and the dissipation integral all take it from here.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Annulus {
    r_in: f64,
    r_out: f64,
}

impl Annulus {
    /// Checks 0 ≤ r_in < r_out, both finite.
    pub fn new(r_in: f64, r_out: f64) -> Result<Self, ContactError> {
        if !(r_in.is_finite() && r_out.is_finite() && r_in >= 0.0 && r_out > r_in) {
            return Err(ContactError::BadAnnulus { r_in, r_out });
        }
        Ok(Annulus { r_in, r_out })
    }

    /// Inner radius (the central disk's).
    pub fn r_in(&self) -> f64 {
        self.r_in
    }

    /// Outer wall radius.
    pub fn r_out(&self) -> f64 {
        self.r_out
    }

    /// A = π (r_out² − r_in²).
    pub fn area(&self) -> f64 {
        area(self.r_in, self.r_out)
    }
}

/// A = π (r_out² − r_in²), for the radii of a configuration that may not be validated.
pub(crate) fn area(r_in: f64, r_out: f64) -> f64 {
    std::f64::consts::PI * (r_out * r_out - r_in * r_in)
}

/// Whether a disk of radius `r` at `p` overlaps the central disk of radius `r_in` at the
/// origin (the test of the force kernel: |p|² < (r + r_in)²).
#[inline]
pub fn touches_central(p: DVec2, r: f64, r_in: f64) -> bool {
    let s = r + r_in;
    p.length_squared() < s * s
}

/// Whether a disk of radius `r` at `p` overlaps the outer wall of radius `r_out`
/// (|p| + r > r_out, the overlap the force kernel uses).
#[inline]
pub fn touches_wall(p: DVec2, r: f64, r_out: f64) -> bool {
    p.length() + r > r_out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_annulus_is_checked_and_knows_its_area() {
        let a = Annulus::new(1.0, 3.0).unwrap();
        assert!((a.area() - 8.0 * std::f64::consts::PI).abs() < 1e-14);
        assert!(Annulus::new(0.0, 1.0).is_ok());
        for (r_in, r_out) in [
            (2.0, 1.0),
            (-1.0, 1.0),
            (1.0, f64::INFINITY),
            (f64::NAN, 1.0),
        ] {
            assert!(Annulus::new(r_in, r_out).is_err(), "{r_in}, {r_out}");
        }
    }

    #[test]
    fn touching_is_overlap() {
        assert!(touches_central(DVec2::new(1.0, 0.0), 0.5, 0.6));
        assert!(!touches_central(DVec2::new(1.2, 0.0), 0.5, 0.6));
        assert!(touches_wall(DVec2::new(0.0, 2.6), 0.5, 3.0));
        assert!(!touches_wall(DVec2::new(0.0, 2.4), 0.5, 3.0));
    }
}
