//! FIRE relaxation of a disk configuration.

use std::ops::ControlFlow;
use std::time::Instant;

use amorph_contact::{Config, ContactParams, ForceField, Totals};
use amorph_dynamics::DemReport;
use amorph_fire::{
    FireParams, FireReport, GradientError, GradientMethod, GradientParams, GradientReport,
    LineSearchKind, Objective, StepInfo, minimize_gradient, minimize_with,
};
use serde::{Deserialize, Serialize};

use crate::PackingError;

/// A progress sample passed to the caller's callback during a relaxation.
#[derive(Clone, Debug)]
pub struct Progress<'a> {
    /// What is being relaxed ("initial", "P search 3", "inflated", ...).
    pub stage: &'a str,
    /// FIRE step.
    pub step: u64,
    /// Energy at this step.
    pub energy: f64,
    /// Largest force on a disk.
    pub f_max: f64,
}

/// What a relaxation did: FIRE's report, the damped dynamics' report, or both (damped
/// dynamics handing off to FIRE).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RelaxReport {
    /// The minimiser's report (steps, evaluations, final energy, F_max), if FIRE ran.
    pub fire: Option<FireReport>,
    /// The damped dynamics' report (steps, F_max, kinetic energy, dissipated energy by
    /// channel), if it ran.
    #[serde(default)]
    pub dem: Option<DemReport>,
    /// L-BFGS's report (iterations, force evaluations, why it stopped), if it ran; when
    /// it did not converge, `fire` is the FIRE run that finished the relaxation.
    #[serde(default)]
    pub lbfgs: Option<GradientReport>,
    /// Neighbour-list builds during the relaxation.
    pub list_builds: usize,
    /// Wall time in seconds (informational only; not part of any result's identity).
    pub seconds: f64,
}

impl RelaxReport {
    /// Steps taken, by both relaxations.
    pub fn steps(&self) -> u64 {
        self.fire.as_ref().map_or(0, |f| f.steps)
            + self.dem.as_ref().map_or(0, |d| d.steps)
            + self.lbfgs.as_ref().map_or(0, |l| l.iterations)
    }
}

/// The disk system as a minimisation objective over flat coordinates.
pub(crate) struct DiskObjective<'a> {
    pub(crate) ff: &'a mut ForceField,
    pub(crate) last: Totals,
}

impl Objective for DiskObjective<'_> {
    fn block(&self) -> usize {
        2
    }
    fn evaluate(&mut self, x: &[f64], forces: &mut [f64]) -> f64 {
        self.last = self.ff.compute_flat(x, forces);
        self.last.energy
    }
    fn curvature_bound(&mut self, x: &[f64]) -> Option<f64> {
        Some(self.ff.curvature_bound(bytemuck::cast_slice(x)))
    }
}

/// Relax `cfg` in place with FIRE until F_max < `fire.f_tol`.
pub fn relax(
    cfg: &mut Config,
    contact: ContactParams,
    fire: &FireParams,
) -> Result<RelaxReport, PackingError> {
    relax_with(cfg, contact, fire, "relax", &mut |_| {})
}

/// [`relax`] with a progress callback, called about every 1000 steps and at the end.
/// Disks out of spatial order are relaxed in Morton order and returned in their own
/// (see [`crate::spatially_ordered`]).
pub fn relax_with(
    cfg: &mut Config,
    contact: ContactParams,
    fire: &FireParams,
    stage: &str,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RelaxReport, PackingError> {
    crate::order::in_spatial_order(cfg, |c| {
        let mut ff = ForceField::new(c, contact)?;
        relax_field(&mut ff, c, fire, stage, progress)
    })
    .0
}

/// Relax with an existing force field (whose radii/r_in/r_out must match `cfg`).
pub(crate) fn relax_field(
    ff: &mut ForceField,
    cfg: &mut Config,
    fire: &FireParams,
    stage: &str,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RelaxReport, PackingError> {
    let t0 = Instant::now();
    let builds0 = ff.neighbour_list().builds();
    let mut obj = DiskObjective {
        ff,
        last: Totals::default(),
    };
    let x: &mut [f64] = bytemuck::cast_slice_mut(&mut cfg.pos);
    let result = minimize_on_pool(&mut obj, x, fire, stage, progress);
    let list_builds = obj.ff.neighbour_list().builds() - builds0;
    Ok(RelaxReport {
        fire: Some(result?),
        dem: None,
        lbfgs: None,
        list_builds,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Relax `cfg` (in spatial order) by L-BFGS to F_max < `fire.f_tol`, with FIRE (`fire`)
/// finishing from the lowest point if L-BFGS's line search gives up first.
pub(crate) fn relax_lbfgs(
    cfg: &mut Config,
    contact: ContactParams,
    fire: &FireParams,
    lbfgs: &crate::LbfgsRelax,
    stage: &str,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RelaxReport, PackingError> {
    let t0 = Instant::now();
    let mut ff = ForceField::new(cfg, contact)?;
    let builds0 = ff.neighbour_list().builds();
    let params = GradientParams {
        method: GradientMethod::Lbfgs {
            memory: lbfgs.memory,
        },
        line_search: LineSearchKind::MoreThuente,
        f_tol: fire.f_tol,
        max_iters: fire.max_steps,
    };
    let result = {
        let mut obj = DiskObjective {
            ff: &mut ff,
            last: Totals::default(),
        };
        let x: &mut [f64] = bytemuck::cast_slice_mut(&mut cfg.pos);
        amorph_contact::on_pool(|| minimize_gradient(&mut obj, x, &params))
    };
    let (report, finish) = match result {
        Ok(r) => (r, false),
        Err(GradientError::NotConverged { report, .. }) => (*report, true),
        // an L-BFGS parameter out of range (the memory)
        Err(e) => return Err(PackingError::BadParameter(e.to_string())),
    };
    progress(&Progress {
        stage,
        step: report.iterations,
        energy: report.energy,
        f_max: report.f_max,
    });
    let mut out = RelaxReport {
        fire: None,
        dem: None,
        lbfgs: Some(report),
        list_builds: ff.neighbour_list().builds() - builds0,
        seconds: 0.0,
    };
    if finish {
        let f = relax_field(&mut ff, cfg, fire, stage, progress)?;
        out.fire = f.fire;
        out.list_builds += f.list_builds;
    }
    out.seconds = t0.elapsed().as_secs_f64();
    Ok(out)
}

/// FIRE on `obj` from `x`, on the rayon pool, with progress about every 1000 steps and
/// at the end; a failure is a [`PackingError::Relax`] naming `stage`.
pub(crate) fn minimize_on_pool<O: Objective + Send>(
    obj: &mut O,
    x: &mut [f64],
    fire: &FireParams,
    stage: &str,
    progress: &mut dyn FnMut(&Progress),
) -> Result<FireReport, PackingError> {
    let result = if rayon::current_thread_index().is_some() {
        // already on a pool thread: its parallel loops run without a hand-over
        minimize_with(obj, x, fire, |s: &StepInfo| {
            if s.step % 1000 == 0 {
                progress(&Progress {
                    stage,
                    step: s.step,
                    energy: s.energy,
                    f_max: s.f_max,
                });
            }
            ControlFlow::Continue(())
        })
    } else {
        // Called from outside the pool, every parallel loop of every step would be a
        // cross-thread hand-over (wake a worker, block this thread), several per step.
        // Run the whole minimisation as one job on the pool instead, and report progress
        // here (the callback need not be Send) from samples sent over a channel.
        let (tx, rx) = std::sync::mpsc::channel::<(u64, f64, f64)>();
        let mut out = None;
        rayon::in_place_scope(|sc| {
            let out = &mut out;
            sc.spawn(move |_| {
                *out = Some(minimize_with(obj, x, fire, |s: &StepInfo| {
                    if s.step % 1000 == 0 {
                        // the receiver lives until the scope ends
                        let _ = tx.send((s.step, s.energy, s.f_max));
                    }
                    ControlFlow::Continue(())
                }));
            });
            for (step, energy, f_max) in rx {
                progress(&Progress {
                    stage,
                    step,
                    energy,
                    f_max,
                });
            }
        });
        out.expect("the minimisation job ran")
    };
    match result {
        Ok(rep) => {
            progress(&Progress {
                stage,
                step: rep.steps,
                energy: rep.energy,
                f_max: rep.f_max,
            });
            Ok(rep)
        }
        Err(e) => Err(PackingError::Relax {
            stage: stage.to_string(),
            error: e,
        }),
    }
}
