//! Velocity Verlet with the damped contact law: the state, one step, runs and relaxations.

use std::time::Instant;

use amorph_contact::{
    Config, ContactParams, ForceField, ListState, NormalDamping, Totals, on_pool,
};
use glam::DVec2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::DynamicsError;

/// Disks per parallel work unit of the integrator updates (fixed: the reductions, and so
/// the results, do not depend on the thread count).
const BLOCK: usize = 4096;

/// Steps between progress reports (and between hand-overs to the thread pool).
const REPORT_EVERY: u64 = 1000;

/// Parameters of the damped dynamics.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DemParams {
    /// Time step. Default 5·10⁻⁴ (stable up to contact frequencies ω ≈ 4·10³).
    pub dt: f64,
    /// Normal damping γ_n of the contacts (LAMMPS `gran/hertz/history`). Default 50, the
    /// value LAMMPS's documentation pairs with k_n = 2·10⁵.
    pub gamma_n: f64,
    /// Viscous damping γ_v: a force −γ_v v on every mobile disk (LAMMPS `fix viscous`).
    /// Default 0.
    pub gamma_viscous: f64,
    /// Clip the total contact force at zero (LAMMPS `limit_damping`). Default false.
    pub limit_damping: bool,
}

impl Default for DemParams {
    fn default() -> Self {
        DemParams {
            dt: 5e-4,
            gamma_n: 50.0,
            gamma_viscous: 0.0,
            limit_damping: false,
        }
    }
}

impl DemParams {
    /// Check dt > 0, γ_n ≥ 0, γ_v ≥ 0, all finite, and that the explicit viscous kick
    /// is stable (γ_v dt < 2).
    pub fn validate(&self) -> Result<(), DynamicsError> {
        if !(self.dt > 0.0 && self.dt.is_finite()) {
            return Err(DynamicsError::BadParameter(format!(
                "time step dt = {} must be positive and finite",
                self.dt
            )));
        }
        if !(self.gamma_n >= 0.0 && self.gamma_n.is_finite()) {
            return Err(DynamicsError::BadParameter(format!(
                "normal damping gamma_n = {} must be finite and ≥ 0",
                self.gamma_n
            )));
        }
        if !(self.gamma_viscous >= 0.0 && self.gamma_viscous.is_finite()) {
            return Err(DynamicsError::BadParameter(format!(
                "viscous damping gamma_viscous = {} must be finite and ≥ 0",
                self.gamma_viscous
            )));
        }
        if self.gamma_viscous * self.dt >= 2.0 {
            return Err(DynamicsError::BadParameter(format!(
                "gamma_viscous · dt = {} ≥ 2 makes the explicit viscous kick unstable: lower dt",
                self.gamma_viscous * self.dt
            )));
        }
        Ok(())
    }

    fn damping(&self) -> NormalDamping {
        NormalDamping {
            gamma_n: self.gamma_n,
            limit_damping: self.limit_damping,
        }
    }
}

/// Which force's maximum stops a relaxation (see the crate docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ForceMeasure {
    /// The elastic (Hertz) force alone: the state is an equilibrium of the energy.
    #[default]
    Elastic,
    /// The total force, dashpots and viscous damping included (LAMMPS's `fmax`).
    Total,
}

/// When [`Dem::relax`] stops.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Stop {
    /// Stop when F_max < f_tol. Default 10⁻⁶ (the paper's).
    pub f_tol: f64,
    /// Which F_max. Default [`ForceMeasure::Elastic`].
    pub force: ForceMeasure,
    /// And, in addition, the kinetic energy per mobile disk is below this. Default ∞
    /// (no kinetic criterion).
    pub kinetic_per_disk: f64,
    /// Step budget; running out is [`DynamicsError::NotConverged`]. Default 2·10⁷.
    pub max_steps: u64,
}

impl Default for Stop {
    fn default() -> Self {
        Stop {
            f_tol: 1e-6,
            force: ForceMeasure::Elastic,
            kinetic_per_disk: f64::INFINITY,
            max_steps: 20_000_000,
        }
    }
}

impl Stop {
    fn validate(&self) -> Result<(), DynamicsError> {
        if !(self.f_tol > 0.0 && self.f_tol.is_finite()) {
            return Err(DynamicsError::BadParameter(format!(
                "force tolerance f_tol = {} must be positive and finite",
                self.f_tol
            )));
        }
        if self.kinetic_per_disk.is_nan() || self.kinetic_per_disk <= 0.0 {
            return Err(DynamicsError::BadParameter(format!(
                "kinetic-energy bound per disk {} must be positive (∞ for none)",
                self.kinetic_per_disk
            )));
        }
        Ok(())
    }
}

/// A progress sample.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Steps taken in this run or relaxation.
    pub step: u64,
    /// Elastic energy.
    pub energy: f64,
    /// Kinetic energy.
    pub kinetic_energy: f64,
    /// Largest elastic force on a mobile disk.
    pub f_max: f64,
    /// Largest total force on a mobile disk.
    pub f_max_total: f64,
}

/// What a run or a relaxation did. Energies are totals over the mobile disks.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DemReport {
    /// Steps taken.
    pub steps: u64,
    /// Largest elastic force at the end.
    pub f_max: f64,
    /// Largest total force (dashpots and viscous damping included) at the end.
    pub f_max_total: f64,
    /// Kinetic energy at the end.
    pub kinetic_energy: f64,
    /// Elastic energy at the end.
    pub energy: f64,
    /// Energy removed by the contact dashpots during this run.
    pub dissipated_normal: f64,
    /// Energy removed by the viscous damping during this run.
    pub dissipated_viscous: f64,
    /// Neighbour-list builds during this run.
    pub list_builds: usize,
    /// Wall time in seconds (informational only; not part of any result's identity).
    pub seconds: f64,
}

impl DemReport {
    /// Total energy removed by the dampers.
    pub fn dissipated(&self) -> f64 {
        self.dissipated_normal + self.dissipated_viscous
    }
}

/// Everything a damped run needs to continue exactly where it was: positions,
/// velocities, the forces of the last evaluation, the tallies and the neighbour list's
/// state. A run resumed from a snapshot ([`Dem::resume`]) takes bitwise the same steps as
/// the run that made it would have taken (the snapshot does not perturb that run
/// either: taking one changes nothing in the state).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DemSnapshot {
    /// The dynamics' parameters (a resume with other parameters is refused).
    pub params: DemParams,
    /// Steps taken so far in this run or relaxation.
    pub step: u64,
    /// Central-disk and wall radii.
    pub r_in: f64,
    /// Wall radius.
    pub r_out: f64,
    /// Positions of the mobile disks.
    pub pos: Vec<DVec2>,
    /// Velocities.
    pub vel: Vec<DVec2>,
    /// Elastic, dashpot and viscous forces of the last evaluation.
    pub forces: [Vec<DVec2>; 3],
    /// Per-disk tallies [dashpot, viscous].
    pub tally: Vec<[f64; 2]>,
    /// Sums of the tallies when this run started (the report's losses are differences).
    pub tally_start: [f64; 2],
    /// Totals of the last evaluation.
    pub totals: Totals,
    /// The neighbour list.
    pub list: ListState,
    /// Neighbour-list builds so far in this run.
    pub list_builds: usize,
    /// Wall time so far in this run (informational).
    pub seconds: f64,
}

/// Snapshots during a long run: every `every_secs` seconds of wall time (checked every
/// thousand steps) `save` receives the state. Snapshots do not change the trajectory,
/// so the interval may depend on the clock without breaking determinism.
pub struct Snapshots<'a> {
    /// Wall time between snapshots.
    pub every_secs: f64,
    /// Wall time since the caller last kept a snapshot (of this run or of an earlier one
    /// it belongs to, e.g. the previous step of a stepwise compression): the first
    /// snapshot is due `every_secs − since_save_secs` into the run. With 0 the interval
    /// starts with the run, and a job made of many runs each shorter than the interval
    /// would never be snapshotted.
    pub since_save_secs: f64,
    /// Where a snapshot goes (e.g. an atomic, checksummed file); an error stops the run.
    pub save: &'a mut dyn FnMut(&DemSnapshot) -> Result<(), String>,
}

/// The instant `secs` seconds ago: where a run's snapshot interval starts when the
/// caller's last snapshot was `secs` ago (now itself where the clock cannot go back so
/// far, e.g. shortly after boot, or for a negative or non-finite `secs`: a snapshot is
/// then only later than due).
pub fn instant_ago(secs: f64) -> Instant {
    let now = Instant::now();
    std::time::Duration::try_from_secs_f64(secs)
        .ok()
        .and_then(|d| now.checked_sub(d))
        .unwrap_or(now)
}

/// The state of the damped dynamics of one container: velocities, the forces of the last
/// evaluation and the per-disk energy tallies. Positions stay in the caller's [`Config`].
#[derive(Clone, Debug)]
pub struct Dem {
    ff: ForceField,
    params: DemParams,
    vel: Vec<DVec2>,
    f_el: Vec<DVec2>,
    f_dash: Vec<DVec2>,
    f_vis: Vec<DVec2>,
    /// Per disk: [dashpot, viscous] energy removed since the tallies were reset.
    tally: Vec<[f64; 2]>,
    partials: Vec<Sums>,
    totals: Totals,
    /// The second buffers of the fused kick pass ([`Dem::block`]): positions (both
    /// buffers: the caller's positions are copied in and out once per block),
    /// velocities and tallies.
    xa: Vec<DVec2>,
    xb: Vec<DVec2>,
    vb: Vec<DVec2>,
    tb: Vec<[f64; 2]>,
}

#[derive(Clone, Copy, Debug, Default)]
struct Sums {
    kinetic: f64,
    f2_el: f64,
    f2_tot: f64,
}

impl Dem {
    /// Damped dynamics for the container and radii of `cfg`, from rest.
    pub fn new(
        cfg: &Config,
        contact: ContactParams,
        params: DemParams,
    ) -> Result<Dem, DynamicsError> {
        params.validate()?;
        let ff = ForceField::new(cfg, contact)?;
        let n = cfg.n();
        Ok(Dem {
            ff,
            params,
            vel: vec![DVec2::ZERO; n],
            f_el: vec![DVec2::ZERO; n],
            f_dash: vec![DVec2::ZERO; n],
            f_vis: vec![DVec2::ZERO; n],
            tally: vec![[0.0; 2]; n],
            partials: Vec::new(),
            totals: Totals::default(),
            xa: Vec::new(),
            xb: Vec::new(),
            vb: Vec::new(),
            tb: Vec::new(),
        })
    }

    /// Start from these velocities instead of rest.
    pub fn set_velocities(&mut self, vel: &[DVec2]) -> Result<(), DynamicsError> {
        if vel.len() != self.vel.len() {
            return Err(DynamicsError::BadParameter(format!(
                "{} velocities for {} disks",
                vel.len(),
                self.vel.len()
            )));
        }
        if let Some(i) = vel.iter().position(|v| !v.is_finite()) {
            return Err(DynamicsError::BadParameter(format!(
                "velocity of disk {i} is not finite: {:?}",
                vel[i]
            )));
        }
        self.vel.copy_from_slice(vel);
        Ok(())
    }

    /// Velocities of the mobile disks.
    pub fn velocities(&self) -> &[DVec2] {
        &self.vel
    }

    /// Bring the disks to rest (velocities zero; tallies kept).
    pub fn stop_motion(&mut self) {
        self.vel.fill(DVec2::ZERO);
    }

    /// The parameters.
    pub fn params(&self) -> &DemParams {
        &self.params
    }

    /// Per disk, the energy removed by its [dashpots, viscous damping] since the last
    /// [`reset_tally`](Self::reset_tally) (see the crate docs for what a share means).
    pub fn dissipation_per_disk(&self) -> &[[f64; 2]] {
        &self.tally
    }

    /// Zero the per-disk tallies.
    pub fn reset_tally(&mut self) {
        self.tally.fill([0.0; 2]);
    }

    /// Kinetic energy ½ Σ m v².
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * amorph_contact::DISK_MASS * self.vel.iter().map(|v| v.length_squared()).sum::<f64>()
    }

    /// Run exactly `steps` steps from the current positions and velocities.
    pub fn run(
        &mut self,
        cfg: &mut Config,
        steps: u64,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<DemReport, DynamicsError> {
        self.advance(cfg, steps, None, None, None, progress)
    }

    /// Restore the state of a [`DemSnapshot`] taken by a run of these parameters on a
    /// configuration of these disks: `cfg` takes the snapshot's positions and container,
    /// the dynamics its velocities, forces, tallies and neighbour list.
    fn restore(&mut self, cfg: &mut Config, s: &DemSnapshot) -> Result<(), DynamicsError> {
        let n = self.vel.len();
        if s.params != self.params {
            return Err(DynamicsError::BadParameter(
                "the snapshot was taken with other dynamics parameters".into(),
            ));
        }
        let lens = [s.pos.len(), s.vel.len(), s.tally.len()]
            .into_iter()
            .chain(s.forces.iter().map(Vec::len));
        if cfg.n() != n || lens.into_iter().any(|l| l != n) {
            return Err(DynamicsError::BadParameter(format!(
                "the snapshot holds {} disks, the configuration {}",
                s.pos.len(),
                cfg.n()
            )));
        }
        cfg.pos.copy_from_slice(&s.pos);
        cfg.r_in = s.r_in;
        cfg.r_out = s.r_out;
        cfg.validate()?;
        self.vel.copy_from_slice(&s.vel);
        self.f_el.copy_from_slice(&s.forces[0]);
        self.f_dash.copy_from_slice(&s.forces[1]);
        self.f_vis.copy_from_slice(&s.forces[2]);
        self.tally.copy_from_slice(&s.tally);
        self.totals = s.totals;
        self.ff.set_r_in(s.r_in);
        self.ff.set_r_out(s.r_out);
        self.ff.restore_list(&s.list)?;
        Ok(())
    }

    fn snapshot(
        &self,
        cfg: &Config,
        step: u64,
        tally_start: [f64; 2],
        builds: usize,
        secs: f64,
    ) -> DemSnapshot {
        DemSnapshot {
            params: self.params,
            step,
            r_in: cfg.r_in,
            r_out: cfg.r_out,
            pos: cfg.pos.clone(),
            vel: self.vel.clone(),
            forces: [self.f_el.clone(), self.f_dash.clone(), self.f_vis.clone()],
            tally: self.tally.clone(),
            tally_start,
            totals: self.totals,
            list: self
                .ff
                .neighbour_list()
                .state()
                .expect("a list exists after the first evaluation"),
            list_builds: builds,
            seconds: secs,
        }
    }

    /// Run until the [`Stop`] criterion holds (checked after every step, and before the
    /// first one); running out of `stop.max_steps` is an error carrying the report.
    pub fn relax(
        &mut self,
        cfg: &mut Config,
        stop: &Stop,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<DemReport, DynamicsError> {
        self.relax_with(cfg, stop, None, None, progress)
    }

    /// [`relax`](Self::relax), resumed from a snapshot of an earlier, interrupted
    /// relaxation of the same configuration with the same parameters (if `resume` is
    /// given), and taking [`Snapshots`] on the way (if `snapshots` is given). The
    /// result is bitwise that of one uninterrupted [`relax`](Self::relax).
    pub fn relax_with(
        &mut self,
        cfg: &mut Config,
        stop: &Stop,
        resume: Option<&DemSnapshot>,
        snapshots: Option<&mut Snapshots<'_>>,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<DemReport, DynamicsError> {
        stop.validate()?;
        let rep = self.advance(cfg, stop.max_steps, Some(stop), resume, snapshots, progress)?;
        if met(stop, &rep, cfg.n()) {
            Ok(rep)
        } else {
            Err(DynamicsError::NotConverged {
                report: Box::new(rep),
            })
        }
    }

    fn advance(
        &mut self,
        cfg: &mut Config,
        steps: u64,
        stop: Option<&Stop>,
        resume: Option<&DemSnapshot>,
        mut snapshots: Option<&mut Snapshots<'_>>,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<DemReport, DynamicsError> {
        cfg.validate()?;
        if cfg.n() != self.vel.len() || cfg.radius != self.ff.radius() {
            return Err(DynamicsError::BadParameter(
                "the configuration's disks differ from the ones the dynamics was made for".into(),
            ));
        }
        self.ff.set_r_in(cfg.r_in);
        self.ff.set_r_out(cfg.r_out);
        let t0 = Instant::now();
        let n = cfg.n();
        // list builds of this run: those since `builds0`, plus those before a resume
        let (mut sums, mut done, (builds0, carried), tally0, secs0) = match resume {
            Some(s) => {
                self.restore(cfg, s)?;
                // (the restore's own build is not one of the run's)
                let builds0 = self.ff.neighbour_list().builds();
                let sums = self.state_sums();
                (
                    sums,
                    s.step,
                    (builds0, s.list_builds),
                    s.tally_start,
                    s.seconds,
                )
            }
            None => {
                let builds0 = self.ff.neighbour_list().builds();
                let tally0 = self.tally_sums();
                // setup, as LAMMPS's `run`: forces at the current (x, v)
                (
                    on_pool(|| self.setup(&cfg.pos)),
                    0,
                    (builds0, 0),
                    tally0,
                    0.0,
                )
            }
        };
        let report = |me: &Dem, done: u64, s: &Sums| {
            let t = me.tally_sums();
            DemReport {
                steps: done,
                f_max: s.f2_el.sqrt(),
                f_max_total: s.f2_tot.sqrt(),
                kinetic_energy: s.kinetic,
                energy: me.totals.energy,
                dissipated_normal: t[0] - tally0[0],
                dissipated_viscous: t[1] - tally0[1],
                list_builds: me.ff.neighbour_list().builds() - builds0 + carried,
                seconds: secs0 + t0.elapsed().as_secs_f64(),
            }
        };
        let mut stopped = stop.is_some_and(|s| met(s, &report(self, done, &sums), n));
        // the interval runs from the caller's last snapshot, not from this run's start
        let mut last_snapshot = snapshots
            .as_deref()
            .map_or(t0, |sn| instant_ago(sn.since_save_secs));
        while done < steps && !stopped {
            if let Some(sn) = snapshots.as_deref_mut()
                && done > 0
                && last_snapshot.elapsed().as_secs_f64() >= sn.every_secs
            {
                let builds = self.ff.neighbour_list().builds() - builds0 + carried;
                let secs = secs0 + t0.elapsed().as_secs_f64();
                (sn.save)(&self.snapshot(cfg, done, tally0, builds, secs))
                    .map_err(DynamicsError::Snapshot)?;
                last_snapshot = Instant::now();
            }
            let block = (steps - done).min(REPORT_EVERY);
            let (k, s) = on_pool(|| self.block(&mut cfg.pos, block, stop));
            done += k;
            sums = s;
            if !(sums.kinetic.is_finite() && self.totals.energy.is_finite()) {
                return Err(DynamicsError::NonFinite {
                    step: done,
                    dt: self.params.dt,
                });
            }
            stopped = k < block;
            progress(&Progress {
                step: done,
                energy: self.totals.energy,
                kinetic_energy: sums.kinetic,
                f_max: sums.f2_el.sqrt(),
                f_max_total: sums.f2_tot.sqrt(),
            });
        }
        // a long run keeps its end state too, so that what follows it (FIRE's hand-off)
        // can be redone without redoing the run
        if let Some(sn) = snapshots
            && done > 0
            && t0.elapsed().as_secs_f64() + sn.since_save_secs >= sn.every_secs
        {
            let builds = self.ff.neighbour_list().builds() - builds0 + carried;
            let secs = secs0 + t0.elapsed().as_secs_f64();
            (sn.save)(&self.snapshot(cfg, done, tally0, builds, secs))
                .map_err(DynamicsError::Snapshot)?;
        }
        Ok(report(self, done, &sums))
    }

    /// The sums of the current state, as the last kick computed them (the same blocks
    /// and order, so the same bits).
    fn state_sums(&mut self) -> Sums {
        self.partials
            .resize(self.vel.len().div_ceil(BLOCK), Sums::default());
        self.vel
            .par_chunks(BLOCK)
            .zip(self.f_el.par_chunks(BLOCK))
            .zip(self.f_dash.par_chunks(BLOCK))
            .zip(self.f_vis.par_chunks(BLOCK))
            .zip(self.partials.par_iter_mut())
            .for_each(|((((v, fe), fd), fv), part)| {
                let mut s = Sums::default();
                for k in 0..v.len() {
                    let f = fe[k] + fd[k] + fv[k];
                    s.kinetic += 0.5 * v[k].length_squared();
                    s.f2_el = s.f2_el.max(fe[k].length_squared());
                    s.f2_tot = s.f2_tot.max(f.length_squared());
                }
                *part = s;
            });
        reduce(&self.partials)
    }

    fn tally_sums(&self) -> [f64; 2] {
        // fixed order: the same bits for any thread count
        self.tally
            .iter()
            .fold([0.0; 2], |a, t| [a[0] + t[0], a[1] + t[1]])
    }

    /// Forces at the current state (no kick); returns the sums of that state.
    fn setup(&mut self, pos: &[DVec2]) -> Sums {
        self.totals = self.ff.compute_damped(
            pos,
            &self.vel,
            self.params.damping(),
            &mut self.f_el,
            &mut self.f_dash,
        );
        // the viscous force and the sums, with a kick of length zero (v and the
        // tallies unchanged)
        self.viscous_kick(0.0)
    }

    /// Up to `steps` velocity-Verlet steps (`steps` ≥ 1), stopping after the first step
    /// whose state meets `stop` or is non-finite; returns the steps taken and the sums of
    /// the last state. Bitwise the same as that many [`step`](Self::step)s with the test
    /// after each (a unit test), in two passes over the disks per step instead of three:
    /// the second half kick of a step and the first half kick and drift of the next are
    /// one pass, which writes the next velocities, tallies and positions into second
    /// buffers. When the state after the half kick stops the block (the last step, a
    /// stop, a non-finite state) the second half kick is redone alone from the first
    /// buffers, which that pass left untouched: the same operations, so the same bits.
    fn block(&mut self, pos: &mut [DVec2], steps: u64, stop: Option<&Stop>) -> (u64, Sums) {
        if self.params.gamma_n == 0.0 {
            self.block_impl::<false>(pos, steps, stop)
        } else {
            self.block_impl::<true>(pos, steps, stop)
        }
    }

    fn block_impl<const DASH: bool>(
        &mut self,
        pos: &mut [DVec2],
        steps: u64,
        stop: Option<&Stop>,
    ) -> (u64, Sums) {
        let n = pos.len();
        let h = 0.5 * self.params.dt;
        let halts = |s: &Sums, energy: f64| {
            if !(s.kinetic.is_finite() && energy.is_finite()) {
                return true;
            }
            stop.is_some_and(|st| {
                let f2 = match st.force {
                    ForceMeasure::Elastic => s.f2_el,
                    ForceMeasure::Total => s.f2_tot,
                };
                below(f2, st.f_tol) && s.kinetic < st.kinetic_per_disk * n as f64
            })
        };
        let mut xa = std::mem::take(&mut self.xa);
        let mut xb = std::mem::take(&mut self.xb);
        xa.clear();
        xa.extend_from_slice(pos);
        xb.resize(n, DVec2::ZERO);
        self.vb.resize(n, DVec2::ZERO);
        self.tb.resize(n, [0.0; 2]);
        self.kick_drift::<DASH>(&mut xa);
        let mut k = 1;
        let sums = loop {
            self.forces(&xa);
            if k == steps {
                break self.viscous_kick_impl::<DASH>(h);
            }
            let s = self.kick_kick_drift::<DASH>(&xa, &mut xb);
            if halts(&s, self.totals.energy) {
                break self.viscous_kick_impl::<DASH>(h);
            }
            std::mem::swap(&mut xa, &mut xb);
            std::mem::swap(&mut self.vel, &mut self.vb);
            std::mem::swap(&mut self.tally, &mut self.tb);
            k += 1;
        };
        pos.copy_from_slice(&xa);
        self.xa = xa;
        self.xb = xb;
        (k, sums)
    }

    /// One velocity-Verlet step; returns the sums of the new state. The reference that
    /// [`block`](Self::block) is tested against.
    #[cfg(test)]
    fn step(&mut self, pos: &mut [DVec2]) -> Sums {
        // without contact damping the dashpot forces are zero: the passes skip them
        // (x + 0 = x, so the same bits as when they add them)
        if self.params.gamma_n == 0.0 {
            self.step_impl::<false>(pos)
        } else {
            self.step_impl::<true>(pos)
        }
    }

    #[cfg(test)]
    fn step_impl<const DASH: bool>(&mut self, pos: &mut [DVec2]) -> Sums {
        self.kick_drift::<DASH>(pos);
        self.forces(pos);
        self.viscous_kick_impl::<DASH>(0.5 * self.params.dt)
    }

    /// Step 1 of the scheme: half kick with the previous forces, drift; tally the
    /// dampers' work.
    fn kick_drift<const DASH: bool>(&mut self, pos: &mut [DVec2]) {
        let h = 0.5 * self.params.dt;
        let dt = self.params.dt;
        pos.par_chunks_mut(BLOCK)
            .zip(self.vel.par_chunks_mut(BLOCK))
            .zip(self.f_el.par_chunks(BLOCK))
            .zip(self.f_dash.par_chunks(BLOCK))
            .zip(self.f_vis.par_chunks(BLOCK))
            .zip(self.tally.par_chunks_mut(BLOCK))
            .for_each(|(((((x, v), fe), fd), fv), ta)| {
                for k in 0..x.len() {
                    let va = v[k];
                    let f = if DASH {
                        fe[k] + fd[k] + fv[k]
                    } else {
                        fe[k] + fv[k]
                    };
                    let vb = va + f * h;
                    let w = (va + vb) * (0.5 * h);
                    if DASH {
                        ta[k][0] -= fd[k].dot(w);
                    }
                    ta[k][1] -= fv[k].dot(w);
                    v[k] = vb;
                    x[k] += vb * dt;
                }
            });
    }

    /// Step 2: forces at the new positions and the half-step velocities.
    fn forces(&mut self, pos: &[DVec2]) {
        self.totals = self.ff.compute_damped(
            pos,
            &self.vel,
            self.params.damping(),
            &mut self.f_el,
            &mut self.f_dash,
        );
    }

    /// Step 3 of one step and step 1 of the next in one pass: the viscous force, the
    /// second half kick and its tallies (the sums of that state are returned), then the
    /// first half kick of the next step with the same total force, its tallies and the
    /// drift. Reads positions `x`, `vel` and `tally` and writes the next ones into `xn`,
    /// `vb` and `tb`; `f_vis` is not written (the next pass computes it afresh, and a
    /// block ends with [`viscous_kick_impl`](Self::viscous_kick_impl), which writes it).
    /// The same operations per disk, in the same order, as the two passes.
    fn kick_kick_drift<const DASH: bool>(&mut self, x: &[DVec2], xn: &mut [DVec2]) -> Sums {
        let g = self.params.gamma_viscous;
        let h = 0.5 * self.params.dt;
        let dt = self.params.dt;
        self.partials
            .resize(self.vel.len().div_ceil(BLOCK), Sums::default());
        x.par_chunks(BLOCK)
            .zip(xn.par_chunks_mut(BLOCK))
            .zip(self.vel.par_chunks(BLOCK))
            .zip(self.vb.par_chunks_mut(BLOCK))
            .zip(self.f_el.par_chunks(BLOCK))
            .zip(self.f_dash.par_chunks(BLOCK))
            .zip(self.tally.par_chunks(BLOCK))
            .zip(self.tb.par_chunks_mut(BLOCK))
            .zip(self.partials.par_iter_mut())
            .for_each(|((((((((x, xn), v), vn), fe), fd), ta), tn), part)| {
                let mut s = Sums::default();
                for k in 0..v.len() {
                    let va = v[k];
                    let fv = va * -g;
                    let f = if DASH { fe[k] + fd[k] + fv } else { fe[k] + fv };
                    // the second half kick of this step
                    let vb = va + f * h;
                    let w = (va + vb) * (0.5 * h);
                    let mut t = ta[k];
                    if DASH {
                        t[0] -= fd[k].dot(w);
                    }
                    t[1] -= fv.dot(w);
                    s.kinetic += 0.5 * vb.length_squared();
                    s.f2_el = s.f2_el.max(fe[k].length_squared());
                    s.f2_tot = s.f2_tot.max(f.length_squared());
                    // the first half kick of the next, and the drift
                    let vc = vb + f * h;
                    let w = (vb + vc) * (0.5 * h);
                    if DASH {
                        t[0] -= fd[k].dot(w);
                    }
                    t[1] -= fv.dot(w);
                    tn[k] = t;
                    vn[k] = vc;
                    xn[k] = x[k] + vc * dt;
                }
                *part = s;
            });
        reduce(&self.partials)
    }

    /// The viscous force at the current velocities, a kick of length `h` with the total
    /// force, the dampers' tallies, and the sums of the state after the kick.
    fn viscous_kick(&mut self, h: f64) -> Sums {
        if self.params.gamma_n == 0.0 {
            self.viscous_kick_impl::<false>(h)
        } else {
            self.viscous_kick_impl::<true>(h)
        }
    }

    fn viscous_kick_impl<const DASH: bool>(&mut self, h: f64) -> Sums {
        let g = self.params.gamma_viscous;
        self.partials
            .resize(self.vel.len().div_ceil(BLOCK), Sums::default());
        self.vel
            .par_chunks_mut(BLOCK)
            .zip(self.f_el.par_chunks(BLOCK))
            .zip(self.f_dash.par_chunks(BLOCK))
            .zip(self.f_vis.par_chunks_mut(BLOCK))
            .zip(self.tally.par_chunks_mut(BLOCK))
            .zip(self.partials.par_iter_mut())
            .for_each(|(((((v, fe), fd), fv), ta), part)| {
                let mut s = Sums::default();
                for k in 0..v.len() {
                    let va = v[k];
                    fv[k] = va * -g;
                    let f = if DASH {
                        fe[k] + fd[k] + fv[k]
                    } else {
                        fe[k] + fv[k]
                    };
                    let vb = va + f * h;
                    let w = (va + vb) * (0.5 * h);
                    if DASH {
                        ta[k][0] -= fd[k].dot(w);
                    }
                    ta[k][1] -= fv[k].dot(w);
                    v[k] = vb;
                    s.kinetic += 0.5 * vb.length_squared();
                    s.f2_el = s.f2_el.max(fe[k].length_squared());
                    s.f2_tot = s.f2_tot.max(f.length_squared());
                }
                *part = s;
            });
        reduce(&self.partials)
    }
}

fn met(stop: &Stop, rep: &DemReport, n: usize) -> bool {
    let f = match stop.force {
        ForceMeasure::Elastic => rep.f_max,
        ForceMeasure::Total => rep.f_max_total,
    };
    f < stop.f_tol && rep.kinetic_energy < stop.kinetic_per_disk * n as f64
}

/// F_max < f_tol from the squared F_max: the same comparison as [`met`] makes on the
/// report's `f_max = √f2`. (`f2 < f_tol²` is not: fl(f_tol²) can round up, so a
/// relaxation could stop on it and then be reported unconverged.)
fn below(f2: f64, f_tol: f64) -> bool {
    f2.sqrt() < f_tol
}

/// Per-block sums reduced in block order (max is order-free; the sum is not).
fn reduce(partials: &[Sums]) -> Sums {
    partials.iter().fold(Sums::default(), |a, p| Sums {
        kinetic: a.kinetic + p.kinetic,
        f2_el: a.f2_el.max(p.f2_el),
        f2_tot: a.f2_tot.max(p.f2_tot),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use amorph_packing::{bidisperse_disk_area, r_out_for_phi, random_placement};

    /// The state a test compares bit for bit.
    type State = (Vec<DVec2>, Vec<DVec2>, Vec<[f64; 2]>, [Vec<DVec2>; 3], u64);

    fn state(dem: &Dem, cfg: &Config, steps: u64) -> State {
        (
            cfg.pos.clone(),
            dem.vel.clone(),
            dem.tally.clone(),
            [dem.f_el.clone(), dem.f_dash.clone(), dem.f_vis.clone()],
            steps,
        )
    }

    /// `steps` reference steps, stopping as a block does.
    fn stepwise(dem: &mut Dem, cfg: &mut Config, steps: u64, stop: Option<&Stop>) -> u64 {
        let n = cfg.n();
        for k in 1..=steps {
            let s = dem.step(&mut cfg.pos);
            if let Some(st) = stop
                && below(s.f2_el, st.f_tol)
                && s.kinetic < st.kinetic_per_disk * n as f64
            {
                return k;
            }
        }
        steps
    }

    /// The fused passes of [`Dem::block`] take bitwise the steps of [`Dem::step`]: over
    /// several blocks and a short last one, with and without dashpots and viscous
    /// damping, and when a relaxation stops inside a block (the stop's step and state
    /// are the reference's).
    #[test]
    fn the_stop_test_and_the_reports_verdict_agree_at_the_tolerance() {
        // fl(f_tol²) rounds up here: the largest f2 below it has √f2 = f_tol, so the old
        // stop test f2 < f_tol² halted a relaxation that the report (F_max = √f2 <
        // f_tol) then called unconverged
        let f_tol: f64 = 1.430206016712772e-06;
        let f2 = (f_tol * f_tol).next_down();
        assert!(
            f2 < f_tol * f_tol && f2.sqrt() >= f_tol,
            "not the edge case"
        );
        assert!(!below(f2, f_tol));
        assert!(below((f2.sqrt().next_down()).powi(2), f_tol));
    }

    #[test]
    fn fused_blocks_are_the_reference_steps() {
        let n = 5000; // two integrator blocks
        let area = bidisperse_disk_area(n, (0.45, 0.65));
        let mut cfg0 =
            random_placement(n, (0.45, 0.65), 0.65, r_out_for_phi(area, 0.65, 0.88), 4).unwrap();
        // soften the random overlaps so that dt resolves the contacts
        amorph_packing::relax(
            &mut cfg0,
            ContactParams::default(),
            &amorph_fire::FireParams {
                f_tol: 20.0,
                ..Default::default()
            },
        )
        .unwrap();
        for (gamma_n, gamma_viscous) in [(300.0, 0.5), (0.0, 1.0), (300.0, 0.0)] {
            let p = DemParams {
                dt: 2e-4,
                gamma_n,
                gamma_viscous,
                limit_damping: false,
            };
            let steps = 2 * REPORT_EVERY + 37;
            let mut cfg = cfg0.clone();
            let mut dem = Dem::new(&cfg, ContactParams::default(), p).unwrap();
            let rep = dem.run(&mut cfg, steps, &mut |_| {}).unwrap();
            let fused = state(&dem, &cfg, rep.steps);
            let mut cfg = cfg0.clone();
            let mut dem = Dem::new(&cfg, ContactParams::default(), p).unwrap();
            dem.setup(&cfg.pos);
            let k = stepwise(&mut dem, &mut cfg, steps, None);
            assert!(
                fused == state(&dem, &cfg, k),
                "run, gamma_n {gamma_n}, gamma_v {gamma_viscous}"
            );
        }
        // a relaxation that stops inside a block: F_tol between the first new lowest
        // F_max after the first block and the lowest before it
        let p = DemParams {
            dt: 2e-4,
            gamma_n: 300.0,
            gamma_viscous: 2.0,
            limit_damping: false,
        };
        // (from a relaxed packing with the central disk inflated: F_max falls)
        amorph_packing::relax(
            &mut cfg0,
            ContactParams::default(),
            &amorph_fire::FireParams {
                f_tol: 1e-3,
                ..Default::default()
            },
        )
        .unwrap();
        cfg0.r_in *= 1.1;
        let mut cfg = cfg0.clone();
        let mut dem = Dem::new(&cfg, ContactParams::default(), p).unwrap();
        let mut f2 = vec![dem.setup(&cfg.pos).f2_el];
        for _ in 0..3 * REPORT_EVERY {
            f2.push(dem.step(&mut cfg.pos).f2_el);
        }
        let lowest = |k: usize| f2[..k].iter().copied().fold(f64::INFINITY, f64::min);
        let k = (REPORT_EVERY as usize + 1..f2.len())
            .find(|&k| k % REPORT_EVERY as usize != 0 && f2[k] < lowest(k))
            .unwrap_or_else(|| {
                panic!(
                    "F_max reaches a new low after the first block: {:?}",
                    f2.iter().step_by(100).collect::<Vec<_>>()
                )
            });
        let stop = Stop {
            f_tol: (0.5 * (f2[k] + lowest(k))).sqrt(),
            ..Stop::default()
        };
        let mut cfg = cfg0.clone();
        let mut dem = Dem::new(&cfg, ContactParams::default(), p).unwrap();
        let rep = dem.relax(&mut cfg, &stop, &mut |_| {}).unwrap();
        assert_eq!(rep.steps, k as u64, "the stop inside a block");
        let fused = state(&dem, &cfg, rep.steps);
        let mut cfg = cfg0.clone();
        let mut dem = Dem::new(&cfg, ContactParams::default(), p).unwrap();
        dem.setup(&cfg.pos);
        let k = stepwise(&mut dem, &mut cfg, 100_000, Some(&stop));
        assert!(
            fused == state(&dem, &cfg, k),
            "relax stopped at {}",
            rep.steps
        );
    }
}
