//! The measured profile a fit takes, and its usable residual slots.

use crate::ContinuumError;
use crate::model::Geometry;
use serde::{Deserialize, Serialize};

/// A measured angle-averaged profile: one entry per radial bin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Profile {
    /// Bin centre radius.
    pub r: Vec<f64>,
    /// Mean radial displacement.
    pub d_r: Vec<f64>,
    /// Mean tangential displacement.
    pub d_theta: Vec<f64>,
    /// Standard error of d_r.
    pub err_r: Vec<f64>,
    /// Standard error of d_θ.
    pub err_theta: Vec<f64>,
    /// Number of disks in the bin (bins with 0 are ignored).
    pub count: Vec<u64>,
}

impl Profile {
    /// Number of bins.
    pub fn len(&self) -> usize {
        self.r.len()
    }

    /// True when there are no bins.
    pub fn is_empty(&self) -> bool {
        self.r.is_empty()
    }

    /// Check lengths, finiteness and that every counted bin lies in the annulus.
    pub fn validate(&self, geom: &Geometry) -> Result<(), ContinuumError> {
        let n = self.r.len();
        for (name, len) in [
            ("d_r", self.d_r.len()),
            ("d_theta", self.d_theta.len()),
            ("err_r", self.err_r.len()),
            ("err_theta", self.err_theta.len()),
            ("count", self.count.len()),
        ] {
            if len != n {
                return Err(ContinuumError::InvalidProfile(format!(
                    "column {name} has {len} entries but r has {n}"
                )));
            }
        }
        let slack = 1e-9 * geom.r_out;
        for i in 0..n {
            if self.count[i] == 0 {
                continue;
            }
            let r = self.r[i];
            if !(r.is_finite() && r >= geom.r_in - slack && r <= geom.r_out + slack) {
                return Err(ContinuumError::InvalidProfile(format!(
                    "bin {i}: r = {r} is outside the annulus [{}, {}]",
                    geom.r_in, geom.r_out
                )));
            }
            if !(self.d_r[i].is_finite() && self.d_theta[i].is_finite()) {
                return Err(ContinuumError::InvalidProfile(format!(
                    "bin {i} (r = {r}): non-finite displacement in a bin with count {}",
                    self.count[i]
                )));
            }
        }
        Ok(())
    }

    /// The usable residual slots: (bin, component 0 = r / 1 = θ, 1/err).
    pub(super) fn slots(&self) -> Vec<(usize, usize, f64)> {
        let mut out = Vec::new();
        for i in 0..self.len() {
            if self.count[i] == 0 {
                continue;
            }
            for (c, e) in [(0, self.err_r[i]), (1, self.err_theta[i])] {
                if e.is_finite() && e > 0.0 {
                    out.push((i, c, 1.0 / e));
                }
            }
        }
        out
    }
}
