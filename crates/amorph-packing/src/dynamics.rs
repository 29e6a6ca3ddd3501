//! The choice of relaxation: FIRE, L-BFGS (finished by FIRE if its line search gives
//! up), the paper's damped dynamics, or damped dynamics that hands off to FIRE.

use amorph_contact::{Config, ContactParams};
use amorph_dynamics::{Dem, DemParams, DemSnapshot, ForceMeasure, Snapshots, Stop};
use amorph_fire::FireParams;
use serde::{Deserialize, Serialize};

use crate::PackingError;
use crate::relax::{FireSnapshot, FireSnapshots, Progress, RelaxReport, relax_with};

/// How a configuration is brought to mechanical equilibrium (F_max < f_tol).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Dynamics {
    /// The FIRE 2.0 minimiser (fast; not a physical trajectory).
    #[default]
    Fire,
    /// Damped Newtonian dynamics as LAMMPS's DEM runs it (amorph-dynamics), optionally
    /// handing off to FIRE once the motion has died down.
    Dem(DemRelax),
    /// argmin's L-BFGS with the More–Thuente line search, to the same F_max < f_tol; if
    /// the line search gives up first (energy differences at round-off), FIRE finishes
    /// from the best point reached. About a third of FIRE's force evaluations after an
    /// inflation at N = 10,000, but argmin's vector algebra eats the gain in wall time, and
    /// it ends in other minima than FIRE (docs/performance.md): another protocol, not a
    /// faster FIRE.
    Lbfgs(LbfgsRelax),
}

/// L-BFGS as a relaxation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LbfgsRelax {
    /// Correction pairs kept. Default 10.
    pub memory: usize,
}

impl Default for LbfgsRelax {
    fn default() -> Self {
        LbfgsRelax { memory: 10 }
    }
}

/// Damped dynamics as a relaxation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DemRelax {
    /// Time step and damping.
    pub params: DemParams,
    /// Which F_max stops the relaxation (default the elastic force; see amorph-dynamics).
    pub stop_on: ForceMeasure,
    /// If set, FIRE finishes the relaxation once this holds.
    pub handoff: Option<Handoff>,
    /// Step budget of the damped dynamics (0: the default, 2·10⁷).
    pub max_steps: u64,
}

/// When damped dynamics hands off to FIRE: both the elastic F_max and the kinetic energy
/// per disk are below these, or (if `after_steps` > 0) after that many steps, whichever
/// comes first. The physical trajectory decides which basin the packing
/// ends in; FIRE then only descends the last decades of force inside it. Whether the
/// result depends on the hand-off point is a measured question (docs/results.md).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Handoff {
    /// Elastic F_max bound. Default 10⁻³.
    pub f_max: f64,
    /// Kinetic-energy-per-disk bound. Default 10⁻⁸.
    pub kinetic_per_disk: f64,
    /// Hand off after this many steps even if the motion has not died down (0: never;
    /// the default). For dampings that do not bring a packing near jamming to rest
    /// (contact damping alone), this makes the physical trajectory decide the first
    /// stretch of the relaxation and FIRE the rest; the kinetic energy at the hand-off
    /// is reported.
    pub after_steps: u64,
}

impl Default for Handoff {
    fn default() -> Self {
        Handoff {
            f_max: 1e-3,
            kinetic_per_disk: 1e-8,
            after_steps: 0,
        }
    }
}

/// Per disk, the energy removed by [dashpots, viscous damping] during a relaxation.
pub type DissipationPerDisk = Vec<[f64; 2]>;

/// Relax `cfg` in place with `dynamics` to F_max < `fire.f_tol`, from rest. Returns the
/// report and, for damped dynamics, the per-disk dissipation tallies.
///
/// A configuration whose disks are not in spatial order (a file written by another tool,
/// in arbitrary order) is relaxed in Morton order and returned in its own order: the
/// disks, their identities and the tallies are those of the input (see
/// [`crate::spatially_ordered`]).
pub fn relax_dynamics(
    cfg: &mut Config,
    contact: ContactParams,
    fire: &FireParams,
    dynamics: &Dynamics,
    stage: &str,
    progress: &mut dyn FnMut(&Progress),
) -> Result<(RelaxReport, Option<DissipationPerDisk>), PackingError> {
    relax_dynamics_resumable(cfg, contact, fire, dynamics, stage, None, progress)
}

/// Where a long relaxation keeps its snapshots, so that an interrupted one continues
/// where it was: a damped relaxation at N = 80,000 runs for hours, and so does FIRE at
/// N = 10⁶. Damped dynamics keep [`DemSnapshot`]s, FIRE [`FireSnapshot`]s. A damped
/// relaxation that hands off to FIRE snapshots both parts: the store is asked for FIRE
/// snapshots of the tail after the damped part's own, and should keep the damped part's
/// last snapshot beside them, so that a resume inside the tail restores the damped end
/// state without redoing the dynamics (without it the dynamics rerun, to the same bits,
/// and FIRE then resumes from its snapshot).
pub trait SnapshotStore {
    /// The last snapshot of an interrupted damped relaxation of the same input, if any.
    fn take(&mut self) -> Option<DemSnapshot>;
    /// Keep `snapshot` (replacing the last one); an error stops the relaxation.
    fn save(&mut self, snapshot: &DemSnapshot) -> Result<(), String>;
    /// The last snapshot of an interrupted FIRE relaxation of the same input, if any.
    fn take_fire(&mut self) -> Option<FireSnapshot>;
    /// Keep a FIRE `snapshot` (replacing the last one); an error stops the relaxation.
    /// It is handed over, so that a store can write it without copying it.
    fn save_fire(&mut self, snapshot: FireSnapshot) -> Result<(), String>;
    /// Wall seconds between snapshots.
    fn every_secs(&self) -> f64;
    /// Wall seconds since this store last kept a snapshot (or, before its first, since it
    /// was made): a relaxation's first snapshot is due when this reaches
    /// [`every_secs`](Self::every_secs), so that a job of many relaxations each shorter
    /// than the interval (a stepwise compression at N = 80,000: hours of steps of
    /// minutes) is snapshotted too. The default, 0, starts the interval anew with each
    /// relaxation.
    fn since_save_secs(&self) -> f64 {
        0.0
    }
}

/// [`relax_dynamics`], with the state of a damped or a FIRE relaxation kept in `store` as
/// it goes and resumed from it: the result is bitwise that of one uninterrupted
/// relaxation of the same input (the damped dynamics or FIRE continue from the snapshot,
/// FIRE's tail after a damped hand-off too). L-BFGS is not snapshotted. Without a store,
/// [`relax_dynamics`].
pub fn relax_dynamics_resumable(
    cfg: &mut Config,
    contact: ContactParams,
    fire: &FireParams,
    dynamics: &Dynamics,
    stage: &str,
    store: Option<&mut dyn SnapshotStore>,
    progress: &mut dyn FnMut(&Progress),
) -> Result<(RelaxReport, Option<DissipationPerDisk>), PackingError> {
    let (out, perm) = crate::order::in_spatial_order(cfg, move |c| {
        relax_dynamics_ordered(c, contact, fire, dynamics, stage, store, progress)
    });
    match (out, perm) {
        (Ok((rep, Some(tally))), Some(perm)) => {
            let mut t = vec![[0.0; 2]; tally.len()];
            for (k, &i) in perm.iter().enumerate() {
                t[i] = tally[k];
            }
            Ok((rep, Some(t)))
        }
        (out, _) => out,
    }
}

fn relax_dynamics_ordered(
    cfg: &mut Config,
    contact: ContactParams,
    fire: &FireParams,
    dynamics: &Dynamics,
    stage: &str,
    mut store: Option<&mut dyn SnapshotStore>,
    progress: &mut dyn FnMut(&Progress),
) -> Result<(RelaxReport, Option<DissipationPerDisk>), PackingError> {
    let d = match dynamics {
        Dynamics::Fire => {
            return Ok((
                relax_fire_stored(cfg, contact, fire, stage, store, progress)?,
                None,
            ));
        }
        Dynamics::Lbfgs(l) => {
            return Ok((
                crate::relax::relax_lbfgs(cfg, contact, fire, l, stage, progress)?,
                None,
            ));
        }
        Dynamics::Dem(d) => d,
    };
    let dem_err = |e| PackingError::Dynamics {
        stage: stage.to_string(),
        error: e,
    };
    let mut dem = Dem::new(cfg, contact, d.params).map_err(dem_err)?;
    let max_steps = if d.max_steps == 0 {
        Stop::default().max_steps
    } else {
        d.max_steps
    };
    let stop = match d.handoff {
        Some(h) => Stop {
            f_tol: h.f_max.max(fire.f_tol),
            force: ForceMeasure::Elastic,
            kinetic_per_disk: h.kinetic_per_disk,
            max_steps: if h.after_steps > 0 {
                h.after_steps.min(max_steps)
            } else {
                max_steps
            },
        },
        None => Stop {
            f_tol: fire.f_tol,
            force: d.stop_on,
            kinetic_per_disk: f64::INFINITY,
            max_steps,
        },
    };
    let timed_handoff = d.handoff.is_some_and(|h| h.after_steps > 0);
    let mut prog = |p: &amorph_dynamics::Progress| {
        if p.step % 10_000 == 0 {
            progress(&Progress {
                stage,
                step: p.step,
                energy: p.energy,
                f_max: p.f_max,
            });
        }
    };
    let result = match store.as_deref_mut() {
        None => dem.relax(cfg, &stop, &mut prog),
        Some(store) => {
            let resume = store.take();
            let every_secs = store.every_secs();
            let since_save_secs = store.since_save_secs();
            let mut save = |s: &DemSnapshot| store.save(s);
            let mut snaps = Snapshots {
                every_secs,
                since_save_secs,
                save: &mut save,
            };
            dem.relax_with(cfg, &stop, resume.as_ref(), Some(&mut snaps), &mut prog)
        }
    };
    let rep = match result {
        Ok(r) => r,
        // a timed hand-off: the budget was the hand-off point
        Err(amorph_dynamics::DynamicsError::NotConverged { report }) if timed_handoff => *report,
        Err(e) => return Err(dem_err(e)),
    };
    let tally = dem.dissipation_per_disk().to_vec();
    let mut report = RelaxReport {
        fire: None,
        dem: Some(rep),
        lbfgs: None,
        list_builds: rep.list_builds,
        seconds: rep.seconds,
    };
    if d.handoff.is_some() {
        // FIRE from the damped end state, snapshotted in the same store (which keeps
        // the damped part's last snapshot beside FIRE's, so a resume redoes neither)
        let f = relax_fire_stored(cfg, contact, fire, stage, store, progress)?;
        report.fire = f.fire;
        report.list_builds += f.list_builds;
        report.seconds += f.seconds;
    }
    Ok((report, Some(tally)))
}

/// A FIRE relaxation of `cfg`, snapshotted in `store` and resumed from its FIRE snapshot
/// if it has one (without a store, [`relax_with`]: the same bits).
fn relax_fire_stored(
    cfg: &mut Config,
    contact: ContactParams,
    fire: &FireParams,
    stage: &str,
    store: Option<&mut dyn SnapshotStore>,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RelaxReport, PackingError> {
    let Some(st) = store else {
        return relax_with(cfg, contact, fire, stage, progress);
    };
    let mut ff = amorph_contact::ForceField::new(cfg, contact)?;
    let resume = st.take_fire();
    let every_secs = st.every_secs();
    let since_save_secs = st.since_save_secs();
    let mut save = |s: FireSnapshot| st.save_fire(s);
    let snaps = FireSnapshots {
        resume,
        every_secs,
        since_save_secs,
        save: &mut save,
    };
    crate::relax::relax_field_resumable(&mut ff, cfg, fire, stage, Some(snaps), progress)
}
