//! FIRE relaxation of a disk configuration.

use std::ops::ControlFlow;
use std::time::Instant;

use amorph_contact::{Config, ContactParams, DVec2, ForceField, ListState, Totals};
use amorph_dynamics::DemReport;
use amorph_fire::{
    Fire, FireError, FireParams, FireReport, FireState, GradientError, GradientMethod,
    GradientParams, GradientReport, LineSearchKind, Objective, StepInfo, minimize_gradient,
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

/// The disks' forces on flat coordinates with FIRE's per-chunk sums taken in the same
/// pass, for an [`Objective::evaluate_fused`] over disks: the force kernel's groups are
/// FIRE's chunks (a run is bitwise the unfused one). `None` when FIRE's chunk is no
/// whole number of the kernel's groups (FIRE then reduces by itself).
pub fn fused_disk_forces(
    ff: &mut ForceField,
    x: &[f64],
    forces: &mut [f64],
    sums: amorph_fire::FusedSums<'_>,
    out: &mut [amorph_fire::ChunkSums],
) -> Option<Totals> {
    ff.compute_grouped(
        bytemuck::cast_slice(x),
        bytemuck::cast_slice_mut(forces),
        sums.chunk_len() / 2,
        out,
        &|g, f| sums.sums(g, bytemuck::cast_slice(f)),
    )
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
    fn evaluate_fused(
        &mut self,
        x: &[f64],
        forces: &mut [f64],
        sums: amorph_fire::FusedSums<'_>,
        out: &mut [amorph_fire::ChunkSums],
    ) -> Option<f64> {
        self.last = fused_disk_forces(self.ff, x, forces, sums, out)?;
        Some(self.last.energy)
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
    relax_field_resumable(ff, cfg, fire, stage, None, progress)
}

/// A FIRE relaxation of disks between two steps: the positions, FIRE's state and the
/// neighbour list's build state, so that a relaxation killed after hours (N = 10⁶)
/// continues where it was, to the bits of the uninterrupted one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FireSnapshot {
    /// Central-disk radius of the relaxation.
    pub r_in: f64,
    /// Wall radius of the relaxation.
    pub r_out: f64,
    /// Positions of the mobile disks (in the order the relaxation runs them).
    pub pos: Vec<DVec2>,
    /// FIRE's velocities, step, mixing and counters.
    pub fire: FireState,
    /// The neighbour list, to be rebuilt with the same entries in the same order.
    pub list: ListState,
    /// Neighbour-list builds so far in this relaxation.
    pub list_builds: usize,
    /// Wall time so far (informational).
    pub seconds: f64,
}

impl FireSnapshot {
    /// The snapshot of a FIRE run paused at `coords` with `state`, on the list of `ff`;
    /// `list_builds` and `seconds` are the relaxation's so far.
    pub(crate) fn take(
        ff: &ForceField,
        (r_in, r_out): (f64, f64),
        coords: &[f64],
        state: &FireState,
        list_builds: usize,
        seconds: f64,
    ) -> Self {
        FireSnapshot {
            r_in,
            r_out,
            pos: bytemuck::cast_slice(coords).to_vec(),
            fire: state.clone(),
            list: ff
                .neighbour_list()
                .state()
                .expect("a list exists after the first evaluation"),
            list_builds,
            seconds,
        }
    }

    /// Put the snapshot's coordinates into `coords` and its list into `ff`, and continue
    /// its FIRE run: the run, and the list builds and seconds before the snapshot. The
    /// caller has checked that the snapshot belongs to this relaxation.
    pub(crate) fn restore<'p>(
        &self,
        ff: &mut ForceField,
        coords: &mut [f64],
        fire: &'p FireParams,
        stage: &str,
    ) -> Result<(Fire<'p>, usize, f64), PackingError> {
        coords.copy_from_slice(bytemuck::cast_slice(&self.pos));
        ff.restore_list(&self.list)?;
        let run = Fire::resume(fire, self.fire.clone()).map_err(|e| PackingError::Relax {
            stage: stage.to_string(),
            error: e,
        })?;
        Ok((run, self.list_builds, self.seconds))
    }
}

/// Where a FIRE relaxation's snapshots go, and the one it resumes from.
pub(crate) struct FireSnapshots<'a> {
    /// The snapshot of an interrupted relaxation of the same input, if any.
    pub(crate) resume: Option<FireSnapshot>,
    /// Wall seconds between snapshots (checked every 1000 steps).
    pub(crate) every_secs: f64,
    /// Wall seconds since the store last kept a snapshot (the first is due
    /// `every_secs − since_save_secs` into the relaxation).
    pub(crate) since_save_secs: f64,
    /// Keeps a snapshot (handed over, so that a store can move it into what it writes
    /// instead of copying a million disks' state); an error stops the relaxation.
    pub(crate) save: &'a mut dyn FnMut(FireSnapshot) -> Result<(), String>,
}

/// [`relax_field`], snapshotting FIRE's state into `snaps` as it goes and resuming from
/// its snapshot. Taking a snapshot pauses FIRE between two steps and continues it from
/// the same state (the one a resume starts from), so it changes no bit of the run.
pub(crate) fn relax_field_resumable(
    ff: &mut ForceField,
    cfg: &mut Config,
    fire: &FireParams,
    stage: &str,
    snaps: Option<FireSnapshots<'_>>,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RelaxReport, PackingError> {
    let t0 = Instant::now();
    let (r_in, r_out) = (cfg.r_in, cfg.r_out);
    let (mut run, builds_before, seconds_before) = match snaps
        .as_ref()
        .and_then(|s| s.resume.as_ref())
    {
        None => (Fire::new(fire, 2 * cfg.n()), 0, 0.0),
        Some(snap) => {
            if snap.pos.len() != cfg.n() || snap.r_in != r_in || snap.r_out != r_out {
                return Err(PackingError::BadParameter(format!(
                    "{stage}: the FIRE snapshot holds {} disks at r_in = {}, r_out = {}, the relaxation {} at r_in = {r_in}, r_out = {r_out} (a snapshot of another run?); delete the partial checkpoint to redo the stage",
                    snap.pos.len(),
                    snap.r_in,
                    snap.r_out,
                    cfg.n()
                )));
            }
            snap.restore(ff, bytemuck::cast_slice_mut(&mut cfg.pos), fire, stage)?
        }
    };
    let builds0 = ff.neighbour_list().builds();
    let mut obj = DiskObjective {
        ff,
        last: Totals::default(),
    };
    let x: &mut [f64] = bytemuck::cast_slice_mut(&mut cfg.pos);
    let result = match snaps {
        None => fire_on_pool(&mut obj, x, &mut run, stage, None, progress),
        Some(FireSnapshots {
            every_secs,
            since_save_secs,
            save,
            ..
        }) => {
            let make = |o: &DiskObjective<'_>, x: &[f64], st: &FireState| {
                FireSnapshot::take(
                    o.ff,
                    (r_in, r_out),
                    x,
                    st,
                    builds_before + o.ff.neighbour_list().builds() - builds0,
                    seconds_before + t0.elapsed().as_secs_f64(),
                )
            };
            fire_on_pool(
                &mut obj,
                x,
                &mut run,
                stage,
                Some(((every_secs, since_save_secs), &make, save)),
                progress,
            )
        }
    };
    let list_builds = builds_before + obj.ff.neighbour_list().builds() - builds0;
    Ok(RelaxReport {
        fire: Some(result?),
        dem: None,
        lbfgs: None,
        list_builds,
        seconds: seconds_before + t0.elapsed().as_secs_f64(),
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

/// How a paused FIRE run becomes a snapshot (on the pool, beside the run), and where the
/// snapshot goes (on the caller's thread), with the seconds between snapshots and those
/// since the caller's last one (the first is due `every − since` into the run).
pub(crate) type Snap<'a, O> = (
    (f64, f64),
    &'a (dyn Fn(&O, &[f64], &FireState) -> FireSnapshot + Sync),
    &'a mut dyn FnMut(FireSnapshot) -> Result<(), String>,
);

/// A message from the minimisation job to the caller's thread.
enum Msg {
    Progress(u64, f64, f64),
    Snapshot(Box<FireSnapshot>),
}

/// `run` on `obj` from `x` on the rayon pool, with progress every 1000 steps and at the
/// end, and, with `snap`, a snapshot every `snap.0` seconds (checked every 1000 steps):
/// the run pauses between two steps, the snapshot is made and kept, and the run goes on
/// from the same state.
pub(crate) fn fire_on_pool<O: Objective + Send>(
    obj: &mut O,
    x: &mut [f64],
    run: &mut Fire<'_>,
    stage: &str,
    snap: Option<Snap<'_, O>>,
    progress: &mut dyn FnMut(&Progress),
) -> Result<FireReport, PackingError> {
    let (every, since, make, mut save) = match snap {
        Some(((e, since), m, s)) => (Some(e), since, Some(m), Some(s)),
        None => (None, 0.0, None, None),
    };
    // The run, pausing for snapshots; `report` gets progress samples and snapshots (and
    // returns whether keeping the snapshot failed, which stops the run).
    let drive = |obj: &mut O,
                 x: &mut [f64],
                 run: &mut Fire<'_>,
                 report: &mut dyn FnMut(Msg) -> Result<(), String>| {
        // the interval runs from the caller's last snapshot, not from this run's start
        let mut last = amorph_dynamics::instant_ago(since);
        let mut printed = None;
        // the step the run starts or continues at is not snapshotted again (with a zero
        // interval, a pause would otherwise follow each continuation at the same step)
        let mut held = run.state().steps;
        loop {
            let mut pause = false;
            let r = run.run(obj, x, |s: &StepInfo| {
                if s.step % 1000 == 0 {
                    // a resumed run sees its pause step again: report it once
                    if printed != Some(s.step) {
                        printed = Some(s.step);
                        let _ = report(Msg::Progress(s.step, s.energy, s.f_max));
                    }
                    if s.step != held && every.is_some_and(|e| last.elapsed().as_secs_f64() >= e) {
                        pause = true;
                        return ControlFlow::Break(());
                    }
                }
                ControlFlow::Continue(())
            });
            match r {
                Err(FireError::Stopped { .. }) if pause => {
                    let m = make.expect("a pause only with snapshots");
                    report(Msg::Snapshot(Box::new(m(obj, x, run.state()))))?;
                    last = std::time::Instant::now();
                    held = run.state().steps;
                }
                other => return Ok(other),
            }
        }
    };
    let result: Result<Result<FireReport, FireError>, String> =
        if rayon::current_thread_index().is_some() {
            // already on a pool thread: its parallel loops run without a hand-over
            drive(obj, x, run, &mut |m| match m {
                Msg::Progress(step, energy, f_max) => {
                    progress(&Progress {
                        stage,
                        step,
                        energy,
                        f_max,
                    });
                    Ok(())
                }
                Msg::Snapshot(s) => save.as_mut().map_or(Ok(()), |f| f(*s)),
            })
        } else {
            // Called from outside the pool, every parallel loop of every step would be a
            // cross-thread hand-over (wake a worker, block this thread), several per step.
            // Run the whole minimisation as one job on the pool instead, and report
            // progress and keep snapshots here (the callbacks need not be Send), from
            // messages sent over a channel; the job waits for a snapshot to be kept.
            let (tx, rx) = std::sync::mpsc::channel::<Msg>();
            let (ack_tx, ack_rx) = std::sync::mpsc::channel::<Result<(), String>>();
            let mut out = None;
            rayon::in_place_scope(|sc| {
                let out = &mut out;
                sc.spawn(move |_| {
                    *out = Some(drive(obj, x, run, &mut |m| {
                        let is_snap = matches!(m, Msg::Snapshot(_));
                        // the receiver lives until the scope ends
                        let _ = tx.send(m);
                        if is_snap {
                            ack_rx
                                .recv()
                                .unwrap_or_else(|_| Err("the caller went away".into()))
                        } else {
                            Ok(())
                        }
                    }));
                });
                for m in rx {
                    match m {
                        Msg::Progress(step, energy, f_max) => progress(&Progress {
                            stage,
                            step,
                            energy,
                            f_max,
                        }),
                        Msg::Snapshot(s) => {
                            let _ = ack_tx.send(save.as_mut().map_or(Ok(()), |f| f(*s)));
                        }
                    }
                }
            });
            out.expect("the minimisation job ran")
        };
    let result = result.map_err(|reason| PackingError::Snapshot {
        stage: stage.to_string(),
        reason,
    })?;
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
