//! Random placement and the search for a target pressure.

use amorph_contact::{Annulus, Config, ContactParams, ForceField, Observables, observe};
use amorph_fire::{FireError, FireParams};
use glam::DVec2;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::PackingError;
use crate::dynamics::{Dynamics, relax_dynamics};
use crate::relax::{
    FireSnapshot, FireSnapshots, Progress, RelaxReport, relax_field, relax_field_resumable,
};

/// What the packing is relaxed to.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Target {
    /// A fixed wall radius.
    ROut(f64),
    /// A fixed packing fraction Φ (mobile disks over the annulus).
    Phi(f64),
    /// A virial pressure P, reached to |P − p| ≤ rel_tol·p by adjusting r_out.
    Pressure {
        /// Target virial pressure.
        p: f64,
        /// Relative tolerance (physics.md §3: 1 % by default).
        rel_tol: f64,
    },
}

/// How the disks get from a random placement to the target state (physics.md §3).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Route {
    /// Random placement at the target's radius (or at `phi_start` for a pressure target),
    /// one relaxation, then the pressure search ([`PressureSearch`]).
    #[default]
    Random,
    /// Athermal quasi-static compression, as the research line's LAMMPS inputs prepare:
    /// random placement at the dilute packing fraction `phi_dilute`, then the wall moves
    /// inward by `step` at a time (the disks are not remapped: the wall pushes them), with
    /// a full relaxation by the preparation's dynamics after each step (with FIRE, or
    /// with the FIRE tail of damped dynamics, an intermediate step that uses up FIRE's
    /// step budget, as at the onset of jamming, is kept unconverged: the next step moves
    /// every disk again, and the end state is relaxed to f_tol). The compression stops at the target's wall radius, or, for a
    /// pressure target, at the first step whose relaxed pressure exceeds the target; the
    /// pressure search then brings P to the target by affine rescaling from there.
    Compress {
        /// Inward move of the wall per step (the research line: 0.05).
        step: f64,
        /// Packing fraction of the random placement, below jamming (e.g. 0.80).
        phi_dilute: f64,
    },
}

/// How the pressure search changes the wall radius (physics.md §3, step 2).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PressureSearch {
    /// A bracket of full FIRE relaxations at fixed wall radii, with affine rescaling
    /// between them and a secant on P^{2/3} (the original method; what parameters written
    /// without this field used).
    Bracket,
    /// One FIRE minimisation of the enthalpy E + P π (r_out² − r_in²) with r_out as one
    /// more degree of freedom (the disks follow it affinely), then a relaxation at the
    /// fixed r_out it found, repeated with a corrected P only if the virial pressure is
    /// off by more than the tolerance (crate::enthalpy). The default: fewer force
    /// evaluations for the same tolerance (docs/performance.md).
    #[default]
    Enthalpy,
}

impl PressureSearch {
    // parameters written before the enthalpy route existed were made by the bracket
    fn legacy() -> Self {
        PressureSearch::Bracket
    }
    fn is_legacy(&self) -> bool {
        *self == PressureSearch::Bracket
    }
}

/// Annealing after the preparation: `cycles` inflation cycles of the central disk by
/// `inflation` (r_in → (1 + ε) r_in, relax, back, relax), then, for a pressure target,
/// the pressure search again from the annealed state. A prepared packing that a small
/// perturbation sends to a deeper minimum (E_1 < E_b in the cycle) has that done here.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Anneal {
    /// Number of inflation cycles (≥ 1).
    pub cycles: u32,
    /// Relative inflation ε of each cycle (0 < ε < 1).
    pub inflation: f64,
}

/// One annealing cycle's energies.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AnnealStep {
    /// Energy before the cycle.
    pub e_before: f64,
    /// Energy of the relaxed inflated state.
    pub e_inflated: f64,
    /// Energy after deflation and relaxation.
    pub e_after: f64,
    /// Virial pressure after the cycle.
    pub p_after: f64,
}

/// Parameters of a packing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PackParams {
    /// Number of mobile disks.
    pub n: usize,
    /// Seed of the random placement.
    pub seed: u64,
    /// Central disk radius (default R2 = 0.65).
    pub r_in: f64,
    /// Small and large radii (default 0.45, 0.65).
    pub radii: (f64, f64),
    /// Target state (default P = 0.41 within 1 %).
    pub target: Target,
    /// Packing fraction of the first placement when the target is a pressure
    /// (default 0.86, above jamming, so the first relaxation has P > 0).
    pub phi_start: f64,
    /// Most relaxations the pressure search may do (default 60).
    pub max_search_iters: usize,
    /// Contact-law parameters.
    pub contact: ContactParams,
    /// Minimiser parameters (f_tol = 1e-6 by default; also the tolerance of damped
    /// dynamics).
    pub fire: FireParams,
    /// How the random placement is relaxed (default FIRE). Damped dynamics is the
    /// paper's route at a fixed r_out; the pressure search always uses FIRE.
    pub dynamics: Dynamics,
    /// From random placement to the target (default [`Route::Random`]).
    #[serde(skip_serializing_if = "is_default_route")]
    pub route: Route,
    /// Annealing cycles after the preparation (default none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub anneal: Option<Anneal>,
    /// How a pressure target is met (default [`PressureSearch::Enthalpy`]; parameters
    /// written without this field read as [`PressureSearch::Bracket`], the method that
    /// made them, and the bracket writes no key, so their bytes are unchanged).
    #[serde(
        default = "PressureSearch::legacy",
        skip_serializing_if = "PressureSearch::is_legacy"
    )]
    pub pressure_search: PressureSearch,
}

// parameters written before routes and annealing existed keep their bytes (and the
// checkpoints keyed by them stay valid)
fn is_default_route(r: &Route) -> bool {
    *r == Route::Random
}

impl Default for PackParams {
    fn default() -> Self {
        PackParams {
            n: 2000,
            seed: 1,
            r_in: 0.65,
            radii: (0.45, 0.65),
            target: Target::Pressure {
                p: 0.41,
                rel_tol: 0.01,
            },
            phi_start: 0.86,
            max_search_iters: 60,
            contact: ContactParams::default(),
            fire: FireParams::default(),
            dynamics: Dynamics::Fire,
            route: Route::Random,
            anneal: None,
            pressure_search: PressureSearch::default(),
        }
    }
}

/// Bytes of memory one mobile disk takes while a packing is made and cycled (positions,
/// radii, forces, velocities, the minimiser's state, the neighbour list's rows, the cell
/// grid, and the copies the cycle keeps of its states and fields): a generous round
/// figure, for refusing sizes that cannot fit before anything is allocated.
pub const BYTES_PER_DISK: u64 = 1024;

/// Most mobile disks a packing may have (2^40 ≈ 10^12): beyond, counts no longer fit the
/// neighbour list's indices and the memory estimate is petabytes.
pub const MAX_DISKS: usize = 1 << 40;

/// The largest pressure, as a fraction of k_n, that the search accepts: at P ≈ 0.1 k_n
/// Hertz overlaps are already about a third of a radius (P ∝ k_n (δ/R)^{3/2}), where the
/// contact law no longer describes disks.
pub const MAX_PRESSURE_PER_KN: f64 = 0.1;

impl PackParams {
    /// Memory the packing (and a cycle of it) needs, in bytes: N × [`BYTES_PER_DISK`].
    pub fn memory_estimate(&self) -> u64 {
        (self.n as u64).saturating_mul(BYTES_PER_DISK)
    }

    /// The total area of the mobile disks ([`bidisperse_disk_area`]).
    pub fn disk_area(&self) -> f64 {
        bidisperse_disk_area(self.n, self.radii)
    }

    /// The wall radius the first placement uses (the target's, or from Φ, or from
    /// `phi_start` for a pressure target).
    pub fn start_r_out(&self) -> f64 {
        if let Route::Compress { phi_dilute, .. } = self.route {
            return r_out_for_phi(self.disk_area(), self.r_in, phi_dilute);
        }
        match self.target {
            Target::ROut(r) => r,
            Target::Phi(phi) => r_out_for_phi(self.disk_area(), self.r_in, phi),
            Target::Pressure { .. } => r_out_for_phi(self.disk_area(), self.r_in, self.phi_start),
        }
    }

    /// Check every parameter before any work (and before any allocation), naming what is
    /// wrong and why: N, the radii, the target (a pressure the contact law can describe; a
    /// wall radius that leaves room for the disks, Φ ≤ 1), the contact law, the minimiser
    /// and the preparation's dynamics.
    pub fn validate(&self) -> Result<(), PackingError> {
        let bad = |m: String| Err(PackingError::BadParameter(m));
        if self.n == 0 {
            return bad("n must be at least 1".into());
        }
        if self.n > MAX_DISKS {
            return bad(format!(
                "N = {} disks is more than the {MAX_DISKS} a packing may have (it would need about {:.1e} bytes of memory)",
                self.n,
                self.n as f64 * BYTES_PER_DISK as f64
            ));
        }
        let (r1, r2) = self.radii;
        if !(r1 > 0.0 && r2 > 0.0 && r1.is_finite() && r2.is_finite()) {
            return bad(format!("radii must be positive, got {r1}, {r2}"));
        }
        if !(self.r_in > 0.0 && self.r_in.is_finite()) {
            return bad(format!("r_in = {} must be positive", self.r_in));
        }
        if !(self.phi_start > 0.0 && self.phi_start < 1.0) {
            return bad(format!("phi_start = {} must lie in (0, 1)", self.phi_start));
        }
        self.contact.validate()?;
        self.fire
            .validate()
            .map_err(|e| PackingError::BadParameter(format!("minimiser: {e}")))?;
        if let Dynamics::Dem(d) = &self.dynamics {
            d.params
                .validate()
                .map_err(|e| PackingError::BadParameter(format!("preparation dynamics: {e}")))?;
        }
        let biggest = r1.max(r2);
        let width_needed = 2.0 * biggest;
        match self.target {
            Target::ROut(r_out) => {
                if !(r_out.is_finite() && r_out > self.r_in + width_needed) {
                    return bad(format!(
                        "the wall radius r_out = {r_out} leaves no room around the central disk (r_in = {}) for a disk of radius {biggest}: r_out must exceed {}",
                        self.r_in,
                        self.r_in + width_needed
                    ));
                }
                let area = Annulus::new(self.r_in, r_out)?.area();
                let phi = self.disk_area() / area;
                if phi > 1.0 {
                    return bad(format!(
                        "N = {} disks cover {:.4} but the annulus r_in = {}, r_out = {r_out} has area {:.4}: Φ = {phi:.3} > 1, the disks cannot fit: r_out must be at least {:.4} (Φ = 1), and Φ ≈ 0.85 needs r_out ≈ {:.4}",
                        self.n,
                        self.disk_area(),
                        self.r_in,
                        area,
                        r_out_for_phi(self.disk_area(), self.r_in, 1.0),
                        r_out_for_phi(self.disk_area(), self.r_in, 0.85)
                    ));
                }
            }
            Target::Phi(phi) => {
                if !(phi > 0.0 && phi < 1.0) {
                    return bad(format!("Φ = {phi} must lie in (0, 1)"));
                }
            }
            Target::Pressure { p, rel_tol } => {
                if !(p > 0.0 && p.is_finite()) {
                    return bad(format!("target pressure {p} must be positive"));
                }
                let p_max = MAX_PRESSURE_PER_KN * self.contact.kn;
                if p > p_max {
                    return bad(format!(
                        "target pressure {p} is beyond what Hertz contacts describe: with k_n = {}, P = {p_max} already means overlaps of about a third of a disk radius (P ∝ k_n (δ/R)^{{3/2}}); give a pressure below {p_max}",
                        self.contact.kn
                    ));
                }
                if !(rel_tol > 0.0 && rel_tol < 1.0) {
                    return bad(format!("pressure tolerance {rel_tol} must lie in (0, 1)"));
                }
                if self.dynamics != Dynamics::Fire && self.route == Route::Random {
                    return bad(
                        "the pressure search relaxes with FIRE; damped-dynamics preparation (the paper's route) needs a fixed wall radius or Φ, or the stepwise compression route".into(),
                    );
                }
            }
        }
        if let Route::Compress { step, phi_dilute } = self.route {
            if !(step > 0.0 && step.is_finite()) {
                return bad(format!(
                    "the compression step {step} must be a positive distance (the research line's is 0.05)"
                ));
            }
            if !(phi_dilute > 0.0 && phi_dilute < 1.0) {
                return bad(format!(
                    "the compression's starting packing fraction phi_dilute = {phi_dilute} must lie in (0, 1)"
                ));
            }
            let end = match self.target {
                Target::ROut(r) => Some(r),
                Target::Phi(phi) => Some(r_out_for_phi(self.disk_area(), self.r_in, phi)),
                Target::Pressure { .. } => None,
            };
            if let Some(end) = end
                && end >= self.start_r_out()
            {
                return bad(format!(
                    "the compression starts at Φ = {phi_dilute} (r_out = {:.4}), already denser than the target (r_out = {end:.4}): give a smaller phi_dilute",
                    self.start_r_out()
                ));
            }
        }
        if let Some(a) = self.anneal {
            if a.cycles == 0 {
                return bad("annealing needs at least one cycle".into());
            }
            if !(a.inflation > 0.0 && a.inflation < 1.0) {
                return bad(format!(
                    "the annealing inflation ε = {} must lie in (0, 1)",
                    a.inflation
                ));
            }
        }
        if !matches!(self.target, Target::ROut(_)) {
            // the wall radius is derived from N and Φ: too few disks for an annulus at least
            // one large disk wide is a matter of N, not of a wall radius the user gave
            let r_out = self.start_r_out();
            if r_out <= self.r_in + width_needed {
                let phi = match self.target {
                    Target::Phi(phi) => phi,
                    _ => self.phi_start,
                };
                let ring = std::f64::consts::PI
                    * ((self.r_in + width_needed).powi(2) - self.r_in * self.r_in)
                    * phi;
                let mean = self.disk_area() / self.n as f64;
                return bad(format!(
                    "N = {} disks are too few: at Φ = {phi} they fill an annulus around the central disk (r_in = {}) narrower than one disk of radius {biggest}; use at least N = {}",
                    self.n,
                    self.r_in,
                    (ring / mean).ceil() as u64 + 1
                ));
            }
        }
        Ok(())
    }
}

/// One relaxation of the pressure search.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PressureStep {
    /// Wall radius.
    pub r_out: f64,
    /// Packing fraction.
    pub phi: f64,
    /// Virial pressure after relaxation.
    pub pressure: f64,
    /// FIRE steps of this relaxation.
    pub fire_steps: u64,
}

/// A relaxed packing and how it was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Packing {
    /// The relaxed configuration.
    pub config: Config,
    /// Its observables.
    pub observables: Observables,
    /// Every relaxation performed, in order (initial, then search steps).
    pub relaxations: Vec<RelaxReport>,
    /// The pressure search's steps (empty unless the target is a pressure).
    pub search: Vec<PressureStep>,
    /// The stepwise compression's steps (empty unless the route is a compression).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub compression: Vec<PressureStep>,
    /// The annealing cycles (empty without annealing).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub anneal: Vec<AnnealStep>,
}

/// The bidisperse size mix of physics.md §3: of N disks, the first ⌈N/2⌉ are small
/// (radius `radii.0`) and the other ⌊N/2⌋ large (`radii.1`), so an odd N has one more
/// small disk. The radius of disk `i`.
pub fn bidisperse_radius(n: usize, radii: (f64, f64), i: usize) -> f64 {
    if i < n.div_ceil(2) { radii.0 } else { radii.1 }
}

/// The total area Σ π R_i² of the N disks of the bidisperse mix ([`bidisperse_radius`]).
pub fn bidisperse_disk_area(n: usize, radii: (f64, f64)) -> f64 {
    let (r1, r2) = radii;
    std::f64::consts::PI * (n.div_ceil(2) as f64 * r1 * r1 + (n / 2) as f64 * r2 * r2)
}

/// Wall radius at which N disks of total area `disk_area` have packing fraction `phi`.
pub fn r_out_for_phi(disk_area: f64, r_in: f64, phi: f64) -> f64 {
    (disk_area / (std::f64::consts::PI * phi) + r_in * r_in).sqrt()
}

/// Seeded uniform random placement (physics.md §3): centres uniform in area, within
/// r_out − R_i of the origin and outside r_in + R_i; the bidisperse mix
/// ([`bidisperse_radius`]); disks then ordered along a Morton curve.
pub fn random_placement(
    n: usize,
    radii: (f64, f64),
    r_in: f64,
    r_out: f64,
    seed: u64,
) -> Result<Config, PackingError> {
    let (r1, r2) = radii;
    if !(r1 > 0.0 && r2 > 0.0) {
        return Err(PackingError::BadParameter(format!(
            "radii must be positive, got {r1}, {r2}"
        )));
    }
    if !(r_in > 0.0 && r_out > r_in + 2.0 * r1.max(r2)) {
        return Err(PackingError::BadParameter(format!(
            "the annulus r_in = {r_in}, r_out = {r_out} has no room for a disk of radius {}",
            r1.max(r2)
        )));
    }
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut pos = Vec::with_capacity(n);
    let mut radius = Vec::with_capacity(n);
    for i in 0..n {
        let r = bidisperse_radius(n, radii, i);
        let (a, b) = ((r_in + r).powi(2), (r_out - r).powi(2));
        let rho = rng.random_range(a..b).sqrt();
        let th = rng.random_range(0.0..std::f64::consts::TAU);
        pos.push(DVec2::new(rho * th.cos(), rho * th.sin()));
        radius.push(r);
    }
    let mut cfg = Config::new(pos, radius, r_in, r_out)?;
    cfg.sort_spatially(2.0 * r2);
    Ok(cfg)
}

/// Make a relaxed packing as `params` asks (physics.md §3, steps 1–2): place, relax (or
/// compress stepwise), meet a pressure target, anneal if asked (then meet it again).
pub fn pack(
    params: &PackParams,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Packing, PackingError> {
    pack_resumable(params, None, progress)
}

/// Where a long preparation keeps its progress (hours at N = 10⁶), so that an
/// interrupted one continues inside the minimisation it was in.
pub trait PackStore {
    /// The last snapshot of an interrupted preparation of the same parameters, if any.
    fn take(&mut self) -> Option<PackSnapshot>;
    /// Keep `snapshot` (replacing the last one); an error stops the preparation.
    fn save(&mut self, snapshot: &PackSnapshot) -> Result<(), String>;
    /// Wall seconds between snapshots.
    fn every_secs(&self) -> f64;
    /// Wall seconds since this store last kept a snapshot (or, before its first, since it
    /// was made): the first snapshot of each minimisation is due when this reaches
    /// [`every_secs`](Self::every_secs), so that a preparation of many short relaxations
    /// (the stepwise compression: at N = 80,000 about 95 steps of 1–3 minutes each) is
    /// snapshotted too. The default, 0, starts the interval anew with each minimisation.
    fn since_save_secs(&self) -> f64 {
        0.0
    }
}

/// A preparation interrupted inside one of its minimisations: which one, what it
/// started from, what was done before it, and the relaxation's snapshot inside it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PackSnapshot {
    /// The minimisation under way: `initial`, `compress K` (step K of the stepwise
    /// compression), `enthalpy K`, `enthalpy K fixed r_out` or (the bracket search)
    /// `P search K`.
    pub stage: String,
    /// The configuration it started from (unused for `initial`: the placement is
    /// redrawn from the seed).
    pub config: Config,
    /// The relaxations finished before it.
    pub relaxations: Vec<RelaxReport>,
    /// The pressure search's steps before it.
    pub search: Vec<PressureStep>,
    /// The stepwise compression's steps before it (all of them, for a stage of the
    /// pressure search that follows the compression).
    #[serde(default)]
    pub compression: Vec<PressureStep>,
    /// The enthalpy's pressure P_H of the round (enthalpy stages).
    pub p_h: f64,
    /// FIRE inside it (none while a damped relaxation is in its damped part). For
    /// `enthalpy K`, `pos` holds the minimisation's coordinates (reduced positions, then
    /// the wall's coordinate and a zero) and `r_out` the wall radius the round started
    /// from.
    #[serde(default)]
    pub fire: Option<FireSnapshot>,
    /// The damped part of a relaxation by damped dynamics (`initial` and `compress K`
    /// of a damped preparation): its last snapshot, kept beside the FIRE tail's after
    /// the hand-off.
    #[serde(default)]
    pub dem: Option<amorph_dynamics::DemSnapshot>,
}

impl PackSnapshot {
    /// Keep this context with `fire` (and `dem`) in it in `store`; the snapshots are moved
    /// in for the write and handed back after it, so that the context, built once per
    /// relaxation, is never copied.
    pub(crate) fn save_with(
        &mut self,
        store: &mut (dyn PackStore + '_),
        fire: Option<FireSnapshot>,
        dem: Option<amorph_dynamics::DemSnapshot>,
    ) -> (Result<(), String>, Option<amorph_dynamics::DemSnapshot>) {
        self.fire = fire;
        self.dem = dem;
        let kept = store.save(self);
        self.fire = None;
        (kept, self.dem.take())
    }

    /// Steps into its relaxation: the FIRE tail's, else the damped part's.
    pub fn steps(&self) -> u64 {
        match (&self.fire, &self.dem) {
            (Some(f), _) => f.fire.steps,
            (None, Some(d)) => d.step,
            (None, None) => 0,
        }
    }

    /// Wall seconds into its relaxation.
    pub fn seconds(&self) -> f64 {
        self.fire.as_ref().map_or(0.0, |f| f.seconds) + self.dem.as_ref().map_or(0.0, |d| d.seconds)
    }

    /// FIRE's snapshot of a stage that only FIRE relaxes, or an error naming the stage.
    pub(crate) fn fire_only(&self) -> Result<&FireSnapshot, PackingError> {
        self.fire.as_ref().ok_or_else(|| {
            PackingError::BadParameter(format!(
                "the preparation's snapshot of {:?} holds no FIRE state; delete the partial checkpoint to prepare again",
                self.stage
            ))
        })
    }
}

impl PackParams {
    /// Whether [`pack_resumable`] snapshots this preparation: FIRE or damped dynamics,
    /// from random placement or by the stepwise compression, to a fixed radius or Φ or
    /// to a pressure (by either search), without annealing. (Annealed and L-BFGS
    /// preparations are redone from the start when interrupted.)
    pub fn snapshotted(&self) -> bool {
        matches!(self.dynamics, Dynamics::Fire | Dynamics::Dem(_)) && self.anneal.is_none()
    }
}

/// [`pack`], keeping snapshots in `store` as it goes and resuming from its snapshot, when
/// the preparation is [snapshotted](PackParams::snapshotted) (otherwise `store` is not
/// used). The packing is bitwise that of one uninterrupted [`pack`].
pub fn pack_resumable(
    params: &PackParams,
    store: Option<&mut dyn PackStore>,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Packing, PackingError> {
    params.validate()?;
    let mut store = store.filter(|_| params.snapshotted());
    let resume = store.as_mut().and_then(|s| s.take());
    let (r1, r2) = params.radii;
    let r_out0 = params.start_r_out();
    let mut cfg = random_placement(params.n, params.radii, params.r_in, r_out0, params.seed)?;
    let mut relaxations = Vec::new();
    let mut search = Vec::new();
    let mut compression = Vec::new();
    // where a resume starts: in the initial relaxation, in step K of the compression, or
    // in the pressure search (after the compression, if any)
    let (initial, at_step, at_round) = match resume {
        None => (None, None, None),
        Some(snap) if snap.stage == "initial" => (Some(snap), None, None),
        Some(snap) => {
            relaxations.clone_from(&snap.relaxations);
            search.clone_from(&snap.search);
            compression.clone_from(&snap.compression);
            cfg = snap.config.clone();
            match snap
                .stage
                .strip_prefix("compress ")
                .map(str::parse::<usize>)
            {
                Some(Ok(k)) if k >= 1 => (None, Some((k, snap)), None),
                Some(_) => {
                    return Err(PackingError::BadParameter(format!(
                        "the preparation's snapshot names the minimisation {:?}, which the compression does not have; delete the partial checkpoint to prepare again",
                        snap.stage
                    )));
                }
                None => (None, None, Some(snap)),
            }
        }
    };
    if at_step.is_none() && at_round.is_none() {
        let rep = match store.as_mut() {
            None => relax_dynamics(
                &mut cfg,
                params.contact,
                &params.fire,
                &params.dynamics,
                "initial",
                progress,
            )?,
            Some(st) => {
                let mut adapter = PrepStageStore::new(&mut **st, "initial", cfg.clone(), initial);
                crate::dynamics::relax_dynamics_resumable(
                    &mut cfg,
                    params.contact,
                    &params.fire,
                    &params.dynamics,
                    "initial",
                    Some(&mut adapter),
                    progress,
                )?
            }
        };
        relaxations.push(rep.0);
        // the random start moved every disk far: restore cache order once
        // (identities are fixed from here on)
        cfg.sort_spatially(2.0 * r1.max(r2));
    }
    if let Route::Compress { step, .. } = params.route
        && at_round.is_none()
    {
        let st: Option<&mut dyn PackStore> = match store.as_mut() {
            Some(s) => Some(&mut **s),
            None => None,
        };
        compress(
            &mut cfg,
            params,
            step,
            (&mut relaxations, &mut compression),
            (st, at_step),
            progress,
        )?;
    }
    {
        // the search's snapshots carry the compression before it
        let mut tagged = store.as_mut().map(|s| Tagged {
            inner: &mut **s,
            compression: &compression,
        });
        let st: Option<&mut dyn PackStore> = match tagged.as_mut() {
            Some(t) => Some(t),
            None => None,
        };
        meet_pressure(
            &mut cfg,
            params,
            &mut relaxations,
            &mut search,
            (st, at_round),
            progress,
        )?;
    }
    let mut anneal = Vec::new();
    if let Some(a) = params.anneal {
        let r_in = cfg.r_in;
        for c in 1..=a.cycles {
            let e_before = observe(&cfg, params.contact)?.0.energy;
            let inflated = relax_at(
                &mut cfg,
                params,
                r_in * (1.0 + a.inflation),
                &format!("anneal {c} inflated"),
                &mut relaxations,
                None,
                progress,
            )?;
            let after = relax_at(
                &mut cfg,
                params,
                r_in,
                &format!("anneal {c} deflated"),
                &mut relaxations,
                None,
                progress,
            )?;
            anneal.push(AnnealStep {
                e_before,
                e_inflated: inflated.energy,
                e_after: after.energy,
                p_after: after.pressure,
            });
        }
        // the annealed packing has moved off the target: meet it again (a search of its
        // own: its secant must not use the points of the first one)
        let mut again = Vec::new();
        meet_pressure(
            &mut cfg,
            params,
            &mut relaxations,
            &mut again,
            (None, None),
            progress,
        )?;
        search.extend(again);
    }
    let (observables, _) = observe(&cfg, params.contact)?;
    Ok(Packing {
        config: cfg,
        observables,
        relaxations,
        search,
        compression,
        anneal,
    })
}

/// A [`PackStore`] that puts the compression's steps into every snapshot it keeps.
struct Tagged<'a> {
    inner: &'a mut dyn PackStore,
    compression: &'a [PressureStep],
}

impl PackStore for Tagged<'_> {
    fn take(&mut self) -> Option<PackSnapshot> {
        self.inner.take()
    }
    fn save(&mut self, snapshot: &PackSnapshot) -> Result<(), String> {
        let mut s = snapshot.clone();
        s.compression = self.compression.to_vec();
        self.inner.save(&s)
    }
    fn every_secs(&self) -> f64 {
        self.inner.every_secs()
    }
    fn since_save_secs(&self) -> f64 {
        self.inner.since_save_secs()
    }
}

/// The snapshots of one relaxation of the preparation (the initial one, a compression
/// step) as the preparation's: FIRE's, the damped part's, and after a hand-off FIRE's
/// beside the damped part's last (the contract of
/// [`SnapshotStore`](crate::dynamics::SnapshotStore)).
struct PrepStageStore<'a> {
    store: &'a mut dyn PackStore,
    /// What every snapshot of the relaxation carries (its stage, its start, what was
    /// finished before it), made once; each snapshot is moved in for its write and
    /// dropped after it, so that no snapshot copies a million disks' state.
    snapshot: PackSnapshot,
    resume: Option<amorph_dynamics::DemSnapshot>,
    resume_fire: Option<FireSnapshot>,
    last_dem: Option<amorph_dynamics::DemSnapshot>,
}

impl<'a> PrepStageStore<'a> {
    /// For the relaxation `stage` from `start`, resuming inside `resume` (a snapshot of
    /// that stage), with nothing finished before it.
    fn new(
        store: &'a mut dyn PackStore,
        stage: &str,
        start: Config,
        resume: Option<PackSnapshot>,
    ) -> Self {
        let (resume, resume_fire) = resume.map_or((None, None), |s| (s.dem, s.fire));
        PrepStageStore {
            store,
            snapshot: PackSnapshot {
                stage: stage.into(),
                config: start,
                relaxations: Vec::new(),
                search: Vec::new(),
                compression: Vec::new(),
                p_h: 0.0,
                fire: None,
                dem: None,
            },
            resume,
            resume_fire,
            last_dem: None,
        }
    }

    /// Keep FIRE's snapshot `fire`, if any, beside the damped part's last one, if any.
    fn write(&mut self, fire: Option<FireSnapshot>) -> Result<(), String> {
        let (kept, dem) = self
            .snapshot
            .save_with(&mut *self.store, fire, self.last_dem.take());
        self.last_dem = dem;
        kept
    }
}

impl crate::dynamics::SnapshotStore for PrepStageStore<'_> {
    fn take(&mut self) -> Option<amorph_dynamics::DemSnapshot> {
        self.last_dem.clone_from(&self.resume);
        self.resume.take()
    }
    fn save(&mut self, s: &amorph_dynamics::DemSnapshot) -> Result<(), String> {
        self.last_dem = Some(s.clone());
        self.write(None)
    }
    fn take_fire(&mut self) -> Option<FireSnapshot> {
        self.resume_fire.take()
    }
    fn save_fire(&mut self, fire: FireSnapshot) -> Result<(), String> {
        self.write(Some(fire))
    }
    fn every_secs(&self) -> f64 {
        self.store.every_secs()
    }
    fn since_save_secs(&self) -> f64 {
        self.store.since_save_secs()
    }
}

/// For a pressure target, the pressure search from `cfg` by the method of
/// `params.pressure_search` (nothing otherwise); both keep snapshots in `store` and
/// resume inside the minimisation `resume` names.
fn meet_pressure(
    cfg: &mut Config,
    params: &PackParams,
    relaxations: &mut Vec<RelaxReport>,
    search: &mut Vec<PressureStep>,
    (store, resume): (Option<&mut dyn PackStore>, Option<PackSnapshot>),
    progress: &mut dyn FnMut(&Progress),
) -> Result<(), PackingError> {
    if let Target::Pressure { p, rel_tol } = params.target {
        let mut ff = ForceField::new(cfg, params.contact)?;
        match params.pressure_search {
            PressureSearch::Bracket => pressure_search(
                cfg,
                &mut ff,
                params,
                (p, rel_tol),
                relaxations,
                search,
                (store, resume),
                progress,
            )?,
            PressureSearch::Enthalpy => crate::enthalpy::enthalpy_search(
                cfg,
                &mut ff,
                params,
                (p, rel_tol),
                relaxations,
                search,
                (store, resume),
                progress,
            )?,
        }
    }
    Ok(())
}

/// Set the central disk's radius, relax with the preparation's dynamics (keeping its
/// snapshots in `store`, if any), record the relaxation; the relaxed state's observables.
fn relax_at(
    cfg: &mut Config,
    params: &PackParams,
    r_in: f64,
    stage: &str,
    relaxations: &mut Vec<RelaxReport>,
    store: Option<&mut dyn crate::dynamics::SnapshotStore>,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Observables, PackingError> {
    cfg.r_in = r_in;
    let (rep, _) = crate::dynamics::relax_dynamics_resumable(
        cfg,
        params.contact,
        &params.fire,
        &params.dynamics,
        stage,
        store,
        progress,
    )?;
    relaxations.push(rep);
    Ok(observe(cfg, params.contact)?.0)
}

/// The stepwise compression of [`Route::Compress`]: move the wall inward by `step`,
/// relax, until the target radius (the last step lands on it exactly) or, for a
/// pressure target, until the relaxed pressure exceeds the target. Each step's
/// relaxation keeps its snapshots in `store`; `resume` (step K and its snapshot; `cfg`,
/// `relaxations` and `steps` are then the snapshot's) continues inside step K.
fn compress(
    cfg: &mut Config,
    params: &PackParams,
    step: f64,
    (relaxations, steps): (&mut Vec<RelaxReport>, &mut Vec<PressureStep>),
    (mut store, mut resume): (Option<&mut dyn PackStore>, Option<(usize, PackSnapshot)>),
    progress: &mut dyn FnMut(&Progress),
) -> Result<(), PackingError> {
    let end = match params.target {
        Target::ROut(r) => r,
        Target::Phi(phi) => r_out_for_phi(cfg.disk_area(), cfg.r_in, phi),
        Target::Pressure { .. } => f64::NEG_INFINITY,
    };
    let target_p = match params.target {
        Target::Pressure { p, .. } => p,
        _ => f64::INFINITY,
    };
    let (r1, r2) = params.radii;
    let floor = r_out_for_phi(cfg.disk_area(), cfg.r_in, 1.0).max(cfg.r_in + 2.0 * r1.max(r2));
    let mut k = 0usize;
    if let Some((at, snap)) = &resume {
        // the snapshot's configuration is step K's start: check that this compression
        // makes that step
        let before = if *at == 1 {
            params.start_r_out()
        } else {
            steps.last().map_or(f64::NAN, |s| s.r_out)
        };
        let next = (before - step).max(end);
        if steps.len() + 1 != *at || next.to_bits() != cfg.r_out.to_bits() {
            return Err(PackingError::BadParameter(format!(
                "the preparation's snapshot ({:?}, {} steps before it, r_out = {}) does not belong to this compression (step {} goes to r_out = {next}); delete the partial checkpoint to prepare again",
                snap.stage,
                steps.len(),
                cfg.r_out,
                steps.len() + 1
            )));
        }
        k = at - 1;
    }
    loop {
        let resuming = resume.take();
        let next = if resuming.is_some() {
            cfg.r_out
        } else {
            (cfg.r_out - step).max(end)
        };
        if next <= floor {
            return Err(PackingError::BadParameter(format!(
                "the stepwise compression reached Φ = 1 (r_out = {:.4}) without reaching the target pressure {target_p}",
                cfg.r_out
            )));
        }
        k += 1;
        cfg.r_out = next;
        let r_in = cfg.r_in;
        let t0 = std::time::Instant::now();
        let before = relaxations.len();
        let stage = format!("compress {k}");
        let mut adapter = store.as_mut().map(|st| {
            let mut a = PrepStageStore::new(&mut **st, &stage, cfg.clone(), resuming.map(|r| r.1));
            a.snapshot.relaxations.clone_from(relaxations);
            a.snapshot.compression.clone_from(steps);
            a
        });
        let st: Option<&mut dyn crate::dynamics::SnapshotStore> = match adapter.as_mut() {
            Some(a) => Some(a),
            None => None,
        };
        let pressure = match relax_at(cfg, params, r_in, &stage, relaxations, st, progress) {
            Ok(o) => o.pressure,
            // At the step where the packing jams FIRE slows down without bound (docs/results.md:
            // 10⁶ steps left F_max at 4·10⁻⁵–1.6·10⁻³ on four seeds of six at N = 10,000).
            // An intermediate step need not be a minimum: the next one moves the wall and
            // every disk again, and the state the compression ends in is relaxed to f_tol
            // by the pressure search. So a step that used up FIRE's budget is kept as it
            // is (its report says `converged: false`; its list builds are not counted)
            // and the compression goes on. Not the last step towards a fixed radius:
            // that one is the prepared state. The same for damped dynamics whose FIRE
            // tail used up the budget after the damped part came to rest (N = 20,000: one
            // seed of three stopped there); the step's report then holds the FIRE tail
            // only (the damped part's report goes with the error).
            Err(PackingError::Relax {
                error: FireError::NotConverged { report, .. },
                ..
            }) if matches!(params.dynamics, Dynamics::Fire | Dynamics::Dem(_)) && next > end => {
                debug_assert_eq!(relaxations.len(), before);
                relaxations.push(RelaxReport {
                    fire: Some(*report),
                    dem: None,
                    lbfgs: None,
                    list_builds: 0,
                    seconds: t0.elapsed().as_secs_f64(),
                });
                virial_pressure(cfg, params.contact)?
            }
            Err(e) => return Err(e),
        };
        steps.push(PressureStep {
            r_out: cfg.r_out,
            phi: cfg.phi(),
            pressure,
            fire_steps: relaxations.last().map_or(0, RelaxReport::steps),
        });
        if next <= end || pressure > target_p {
            return Ok(());
        }
    }
}

fn virial_pressure(cfg: &Config, contact: ContactParams) -> Result<f64, PackingError> {
    Ok(observe(cfg, contact)?.0.pressure)
}

/// The bracketing secant search's state between its relaxations: the bracket, how its
/// width shrank, and the stalls that force a bisection. It is a function of the search's
/// points alone, so a resumed search rebuilds it by replaying them.
#[derive(Default)]
struct Bracket {
    /// Φ and P of the densest point below the target.
    lo: Option<(f64, f64)>,
    /// Φ and P of the loosest point above the target.
    hi: Option<(f64, f64)>,
    last_width: f64,
    stalls: u32,
}

impl Bracket {
    fn new() -> Self {
        Bracket {
            last_width: f64::INFINITY,
            ..Bracket::default()
        }
    }

    /// The Φ to relax at next, from the last point (Φ, P) and all the points so far
    /// (`search`, whose last entry is that point); an error if the bracket collapsed.
    fn next(
        &mut self,
        (phi, p): (f64, f64),
        search: &[PressureStep],
        (target, kn): (f64, f64),
        (iter, r_out): (usize, f64),
    ) -> Result<f64, PackingError> {
        let g = |p: f64| p.max(0.0).powf(2.0 / 3.0);
        let gt = g(target);
        if p < target {
            self.lo = Some(
                self.lo
                    .map_or((phi, p), |l| if phi > l.0 { (phi, p) } else { l }),
            );
        } else {
            self.hi = Some(
                self.hi
                    .map_or((phi, p), |h| if phi < h.0 { (phi, p) } else { h }),
            );
        }
        // secant on the two most recent jammed points
        let jammed: Vec<&PressureStep> = search
            .iter()
            .rev()
            .filter(|s| s.pressure > 0.0)
            .take(2)
            .collect();
        let mut next = if jammed.len() == 2 && (jammed[0].phi - jammed[1].phi).abs() > 1e-12 {
            let slope =
                (g(jammed[0].pressure) - g(jammed[1].pressure)) / (jammed[0].phi - jammed[1].phi);
            if slope > 0.0 {
                jammed[0].phi + (gt - g(jammed[0].pressure)) / slope
            } else {
                f64::NAN
            }
        } else if p > 0.0 {
            // one jammed point: a typical prefactor, P ≈ C (Φ − Φ_J)^{3/2}, C ≈ 8e4 k_n/2e5
            let c = 8e4 * kn / 2e5;
            phi - (p / c).powf(2.0 / 3.0) + (target / c).powf(2.0 / 3.0)
        } else {
            f64::NAN
        };
        match (self.lo, self.hi) {
            (Some(l), Some(h)) => {
                let width = h.0 - l.0;
                if width < 1e-13 {
                    return Err(PackingError::PressureSearch {
                        iterations: iter,
                        reason: "the bracket in Φ collapsed (P jumps across the target: hysteresis near jamming)".into(),
                        last_p: p,
                        last_r_out: r_out,
                        target,
                    });
                }
                if width > 0.6 * self.last_width {
                    self.stalls += 1;
                } else {
                    self.stalls = 0;
                }
                self.last_width = width;
                let inside =
                    next.is_finite() && next > l.0 + 0.02 * width && next < h.0 - 0.02 * width;
                if !inside || self.stalls >= 3 {
                    next = 0.5 * (l.0 + h.0);
                    self.stalls = 0;
                }
            }
            (Some(l), None) => {
                // below target only: step up, at least a little, at most 0.02 in Φ
                let step = if next.is_finite() {
                    (next - l.0).clamp(1e-4, 0.02)
                } else {
                    2e-3
                };
                next = l.0 + step;
            }
            (None, Some(h)) => {
                let step = if next.is_finite() {
                    (h.0 - next).clamp(1e-5, 0.02)
                } else {
                    2e-3
                };
                next = h.0 - step;
            }
            (None, None) => unreachable!("the current point is in one side of the bracket"),
        }
        Ok(next)
    }
}

/// A FIRE relaxation of the preparation at its current radii, as its minimisation
/// `stage`: snapshots go into `store` with what it starts from (`cfg`), what was done
/// before it (`relaxations`, `search`) and the enthalpy's pressure `p_h` of its round,
/// and it resumes inside `resume`. Without a store, [`relax_field`].
pub(crate) fn relax_stored(
    ff: &mut ForceField,
    cfg: &mut Config,
    fire: &FireParams,
    stage: &str,
    (store, resume): (Option<&mut (dyn PackStore + '_)>, Option<FireSnapshot>),
    (relaxations, search, p_h): (&[RelaxReport], &[PressureStep], f64),
    progress: &mut dyn FnMut(&Progress),
) -> Result<RelaxReport, PackingError> {
    let Some(st) = store else {
        return relax_field(ff, cfg, fire, stage, progress);
    };
    let every_secs = st.every_secs();
    let since_save_secs = st.since_save_secs();
    // what every snapshot of this relaxation carries, made once; each snapshot is moved
    // in for its write and dropped after it
    let mut snapshot = PackSnapshot {
        stage: stage.to_string(),
        config: cfg.clone(),
        relaxations: relaxations.to_vec(),
        search: search.to_vec(),
        compression: Vec::new(),
        p_h,
        fire: None,
        dem: None,
    };
    let mut save = |f: FireSnapshot| snapshot.save_with(&mut *st, Some(f), None).0;
    let snaps = FireSnapshots {
        resume,
        every_secs,
        since_save_secs,
        save: &mut save,
    };
    relax_field_resumable(ff, cfg, fire, stage, Some(snaps), progress)
}

/// The search iteration of a bracket snapshot's stage name (`P search K`).
fn parse_search_stage(stage: &str) -> Option<usize> {
    stage
        .strip_prefix("P search ")?
        .parse()
        .ok()
        .filter(|&k| k >= 1)
}

/// Bracketing secant search on g(Φ) = P^{2/3}, which is close to linear in Φ above
/// jamming (Hertz: P ∝ (Φ − Φ_J)^{3/2}), with bisection whenever the secant step leaves
/// the bracket or the bracket stops shrinking. Each relaxation keeps FIRE snapshots in
/// `store`; a `resume` snapshot (`cfg`, `relaxations` and `search` are then the
/// snapshot's) continues inside the relaxation it names, after replaying the search's
/// decisions up to it.
#[allow(clippy::too_many_arguments)]
fn pressure_search(
    cfg: &mut Config,
    ff: &mut ForceField,
    params: &PackParams,
    (target, rel_tol): (f64, f64),
    relaxations: &mut Vec<RelaxReport>,
    search: &mut Vec<PressureStep>,
    (mut store, resume): (Option<&mut dyn PackStore>, Option<PackSnapshot>),
    progress: &mut dyn FnMut(&Progress),
) -> Result<(), PackingError> {
    let disk_area = cfg.disk_area();
    let kn = params.contact.kn;
    let mut bracket = Bracket::new();
    let (first_iter, mut resume_fire) = match resume {
        None => {
            let phi = cfg.phi();
            let p = virial_pressure(cfg, params.contact)?;
            search.push(PressureStep {
                r_out: cfg.r_out,
                phi,
                pressure: p,
                fire_steps: relaxations[0].steps(),
            });
            (1, None)
        }
        Some(snap) => {
            let stale = |why: String| {
                PackingError::BadParameter(format!(
                    "the preparation's snapshot ({:?}) does not belong to this pressure search: {why}; delete the partial checkpoint to prepare again",
                    snap.stage
                ))
            };
            let k = parse_search_stage(&snap.stage)
                .ok_or_else(|| stale("the bracket search has no such minimisation".into()))?;
            if search.len() != k {
                return Err(stale(format!(
                    "it holds {} points of the search, where iteration {k} follows {k}",
                    search.len()
                )));
            }
            // the decisions that led to iteration k, from the points they were made on;
            // each must give the next point's Φ to the bit
            for i in 1..k {
                let s = &search[i - 1];
                let next = bracket.next(
                    (s.phi, s.pressure),
                    &search[..i],
                    (target, kn),
                    (i, s.r_out),
                )?;
                if next.to_bits() != search[i].phi.to_bits() {
                    return Err(stale(format!(
                        "its iteration {i} went to Φ = {}, this search goes to {next}",
                        search[i].phi
                    )));
                }
            }
            (k, Some(snap.fire_only()?.clone()))
        }
    };
    let last = |search: &[PressureStep]| {
        let s = search.last().expect("the search has its first point");
        (s.phi, s.pressure)
    };
    for iter in first_iter..=params.max_search_iters {
        let (phi, p) = last(search);
        let resuming = resume_fire.is_some();
        if !resuming && (p - target).abs() <= rel_tol * target {
            return Ok(());
        }
        let next = bracket.next((phi, p), search, (target, kn), (iter, cfg.r_out))?;
        let r_out = r_out_for_phi(disk_area, cfg.r_in, next);
        if !resuming {
            cfg.rescale_to(r_out);
        } else if r_out.to_bits() != cfg.r_out.to_bits() {
            // the snapshot's configuration is this iteration's start, already rescaled
            return Err(PackingError::BadParameter(format!(
                "the preparation's snapshot (\"P search {iter}\") starts at r_out = {}, this search goes to {r_out}; delete the partial checkpoint to prepare again",
                cfg.r_out
            )));
        }
        ff.set_r_out(cfg.r_out);
        let stage = format!("P search {iter}");
        let rep = relax_stored(
            ff,
            cfg,
            &params.fire,
            &stage,
            (store.as_deref_mut(), resume_fire.take()),
            (relaxations, search, 0.0),
            progress,
        )?;
        let p = virial_pressure(cfg, params.contact)?;
        search.push(PressureStep {
            r_out: cfg.r_out,
            phi: next,
            pressure: p,
            fire_steps: rep.steps(),
        });
        relaxations.push(rep);
    }
    let (_, p) = last(search);
    if (p - target).abs() <= rel_tol * target {
        return Ok(());
    }
    Err(PackingError::PressureSearch {
        iterations: params.max_search_iters,
        reason: "no convergence within the iteration budget".into(),
        last_p: p,
        last_r_out: cfg.r_out,
        target,
    })
}
