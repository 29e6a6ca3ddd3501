//! A fixed-time damped stage: inertia after an instantaneous change, before a minimiser
//! finishes the relaxation.

use amorph_contact::{Config, ContactParams};
use serde::{Deserialize, Serialize};

use crate::{Dem, DemParams, DynamicsError};

/// Parameters of a fixed-time, viscously damped stage (see [`damped_md`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InertialParams {
    /// Viscous damping rate γ (a = F − γ v, unit mass). Default 0.1.
    pub gamma: f64,
    /// Duration in time units. Default 100 (a sound wave, c ~ 1–2, crosses r_out ≈ 60–170).
    pub time: f64,
    /// Time step. Default 1e-3 (stable for contact stiffness up to ~10⁶).
    pub dt: f64,
}

impl Default for InertialParams {
    fn default() -> Self {
        InertialParams {
            gamma: 0.1,
            time: 100.0,
            dt: 1e-3,
        }
    }
}

impl InertialParams {
    /// Check that γ ≥ 0, the duration ≥ 0 and the time step > 0 are finite, with at
    /// most 10⁹ steps, naming the bad value.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let bad = |m: String| Err(DynamicsError::BadParameter(m));
        if !(self.gamma >= 0.0 && self.gamma.is_finite()) {
            return bad(format!(
                "inertial damping γ = {} must be finite and ≥ 0",
                self.gamma
            ));
        }
        if !(self.time >= 0.0 && self.time.is_finite()) {
            return bad(format!(
                "inertial time {} must be finite and ≥ 0",
                self.time
            ));
        }
        if !(self.dt > 0.0 && self.dt.is_finite()) {
            return bad(format!(
                "inertial time step {} must be positive and finite",
                self.dt
            ));
        }
        if self.time / self.dt > 1e9 {
            return bad(format!(
                "inertial time {} at dt = {} is {:.1e} steps, more than 10^9",
                self.time,
                self.dt,
                self.time / self.dt
            ));
        }
        Ok(())
    }
}

/// What a fixed-time stage did.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MdReport {
    /// Time steps taken.
    pub steps: u64,
    /// Kinetic energy at the end (discarded: the minimiser starts from rest).
    pub kinetic_energy: f64,
}

/// Damped molecular dynamics from rest for `p.time`: [`Dem`] with viscous damping γ only
/// (no contact dashpots). It is not a minimiser (it stops on time, not on force): it lets
/// an instantaneous change, such as the inflation of the central disk, propagate with
/// inertia before a minimiser finishes the relaxation.
pub fn damped_md(
    cfg: &mut Config,
    contact: ContactParams,
    p: &InertialParams,
) -> Result<MdReport, DynamicsError> {
    if !(p.time >= 0.0 && p.time.is_finite()) {
        return Err(DynamicsError::BadParameter(format!(
            "damped MD needs a finite time ≥ 0, got {}",
            p.time
        )));
    }
    let params = DemParams {
        dt: p.dt,
        gamma_n: 0.0,
        gamma_viscous: p.gamma,
        limit_damping: false,
    };
    let mut dem = Dem::new(cfg, contact, params)?;
    let steps = (p.time / p.dt).round() as u64;
    let rep = dem.run(cfg, steps, &mut |_| {})?;
    Ok(MdReport {
        steps,
        kinetic_energy: rep.kinetic_energy,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_inertial_parameters_are_refused_by_name() {
        assert!(InertialParams::default().validate().is_ok());
        for (p, what) in [
            (
                InertialParams {
                    gamma: -1.0,
                    ..Default::default()
                },
                "γ = -1",
            ),
            (
                InertialParams {
                    dt: 0.0,
                    ..Default::default()
                },
                "time step 0",
            ),
            (
                InertialParams {
                    time: f64::NAN,
                    ..Default::default()
                },
                "inertial time NaN",
            ),
            (
                InertialParams {
                    time: 1e9,
                    dt: 1e-3,
                    ..Default::default()
                },
                "10^9",
            ),
        ] {
            let e = p.validate().unwrap_err().to_string();
            assert!(e.contains(what), "{p:?}: {e}");
        }
    }
}
