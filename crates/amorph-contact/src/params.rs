//! The parameters of the contact law: stiffness, wall convention, Verlet skin.

use serde::{Deserialize, Serialize};

use crate::config::ContactError;

/// Effective radius of a disk–outer-wall contact.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum WallReff {
    /// R_eff = R_i, the flat-wall limit (physics.md §1, the default).
    #[default]
    Flat,
    /// LAMMPS `fix wall/gran/region` with a cylinder: R_eff = R_i·2r_out/(2r_out − R_i),
    /// so that numbers equal LAMMPS's to round-off on the same configuration.
    Lammps,
}

/// Parameters of the contact engine.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactParams {
    /// Hertz stiffness k_n (default 2·10^5, the paper's).
    pub kn: f64,
    /// Effective radius convention at the outer wall (default [`WallReff::Flat`]).
    pub wall_reff: WallReff,
    /// Verlet skin (default 0.3, about a quarter of a mean diameter).
    pub skin: f64,
    /// Stiffness of the outer wall as a multiple of k_n (default 1: the wall is as stiff
    /// as the grains). The research line's LAMMPS inputs use 5 (`fix wall/gran/region`
    /// with its own k_n); the central disk is a grain and always has k_n.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub wall_kn_factor: f64,
}

fn one() -> f64 {
    1.0
}

// files written before the wall had its own stiffness keep their bytes
fn is_one(x: &f64) -> bool {
    *x == 1.0
}

impl Default for ContactParams {
    fn default() -> Self {
        ContactParams {
            kn: 2e5,
            wall_reff: WallReff::Flat,
            skin: 0.3,
            wall_kn_factor: 1.0,
        }
    }
}

impl ContactParams {
    /// Check that k_n and the skin are positive and finite.
    pub fn validate(&self) -> Result<(), ContactError> {
        if !(self.kn > 0.0 && self.kn.is_finite()) {
            return Err(ContactError::BadParameter(format!(
                "k_n = {} must be positive",
                self.kn
            )));
        }
        if !(self.skin > 0.0 && self.skin.is_finite()) {
            return Err(ContactError::BadParameter(format!(
                "skin = {} must be positive",
                self.skin
            )));
        }
        if !(self.wall_kn_factor > 0.0 && self.wall_kn_factor.is_finite()) {
            return Err(ContactError::BadParameter(format!(
                "wall_kn_factor = {} must be positive (the wall's k_n is this times the grains')",
                self.wall_kn_factor
            )));
        }
        Ok(())
    }

    /// Hertz stiffness of the outer wall: k_n × `wall_kn_factor`.
    #[inline]
    pub fn wall_kn(&self) -> f64 {
        self.kn * self.wall_kn_factor
    }

    /// Effective radius of a disk of radius `r` against the wall of radius `r_out`.
    #[inline]
    pub fn wall_reff(&self, r: f64, r_out: f64) -> f64 {
        match self.wall_reff {
            WallReff::Flat => r,
            WallReff::Lammps => r * 2.0 * r_out / (2.0 * r_out - r),
        }
    }

    /// ∂U/∂r_out at a fixed disk position of a wall contact of a disk of radius `r` with
    /// force `f` and overlap `delta` (δ = |x| + r − r_out): −f, plus, with
    /// [`WallReff::Lammps`], ∂U/∂R_eff · ∂R_eff/∂r_out = −U r/(2 r_out (2 r_out − r)),
    /// U = (2/5) f δ.
    #[inline]
    pub fn wall_de_dr_out(&self, r: f64, r_out: f64, f: f64, delta: f64) -> f64 {
        match self.wall_reff {
            WallReff::Flat => -f,
            WallReff::Lammps => -f - 0.4 * f * delta * r / (2.0 * r_out * (2.0 * r_out - r)),
        }
    }
}
