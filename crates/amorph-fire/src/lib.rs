//! FIRE 2.0 energy minimisation over a flat `f64` coordinate slice (and, for comparison,
//! argmin's L-BFGS and conjugate gradient over the same problem).
//!
//! This crate's one job: drive a configuration `x` to a local minimum of an energy
//! `E(x)` with the Fast Inertial Relaxation Engine, version 2.0, and say honestly whether
//! it got there. It knows nothing about disks, contacts or neighbour lists: the problem
//! is an [`Objective`] (energy and forces on a slice), the answer a [`FireReport`] or a
//! [`FireError`].
//!
//! ```
//! use amorph_fire::{minimize, FireParams, Objective};
//!
//! /// E = ½ Σ k_i x_i², an anisotropic bowl.
//! struct Bowl(Vec<f64>);
//! impl Objective for Bowl {
//!     fn evaluate(&mut self, x: &[f64], forces: &mut [f64]) -> f64 {
//!         let mut e = 0.0;
//!         for ((f, &xi), &k) in forces.iter_mut().zip(x).zip(&self.0) {
//!             *f = -k * xi;
//!             e += 0.5 * k * xi * xi;
//!         }
//!         e
//!     }
//! }
//!
//! let mut x = vec![1.0; 4];
//! let params = FireParams { dt_start: 0.01, dt_max: 0.1, max_displacement: None, ..FireParams::default() };
//! let report = minimize(&mut Bowl(vec![1.0, 10.0, 100.0, 1000.0]), &mut x, &params).unwrap();
//! assert!(report.converged && report.f_max < 1e-6);
//! ```
//!
//! # Algorithm
//!
//! FIRE 2.0 with the semi-implicit Euler integrator (Guénolé et al. 2020, Algorithm 2),
//! unit masses. At every step, with forces `F = −∇E(x)` and power `P = F·v`:
//!
//! * `P > 0`: after more than `n_delay` consecutive downhill steps, `dt ← min(dt f_inc,
//!   dt_max)` and `α ← α f_alpha`;
//! * `P ≤ 0` (uphill): `dt ← dt f_dec` (not below `dt_min`) and `α ← alpha_start`, unless
//!   within the first `n_delay` steps with `initial_delay`; the uphill correction
//!   `x ← x − ½ dt v` (with the new `dt`); `v ← 0`; more than `n_neg_max`
//!   consecutive uphill steps is a failure ([`FireError::Stalled`]);
//! * MD step: `v ← v + dt F`, mixing `v ← (1 − α) v + α |v| F/|F|`, `x ← x + dt v`,
//!   where each block's total move in this step (including the correction) is capped at
//!   `max_displacement` by scaling that block's move and velocity.
//!
//! With [`FireParams::restart_region`] the uphill step restarts by region: the
//! coordinates are cut into fixed regions of that many blocks, each region's own power
//! `P_r = F·v` is summed, and only the regions with `P_r ≤ 0` are corrected and zeroed.
//! The step is the global restart's (`dt`, `α` reset, `v ← dt F` after the mixing), and a
//! region with `P_r > 0` keeps `(1 − α) v` on top of it, uncorrected. In a large packing
//! an uphill step is most often one rearrangement somewhere, and the global restart
//! stops every other part of the packing with it (docs/performance.md, session 29).
//!
//! With [`FireParams::adaptive_dt_max`], `dt_max` itself follows the problem's curvature
//! bound ([`Objective::curvature_bound`]): every few steps it is set to a fraction of the
//! stable step 2/√λ (never below the fixed `dt_max`), so that a soft problem takes longer
//! steps than the stiffest one the fixed `dt_max` was chosen for.
//!
//! Convergence: `F_max < f_tol`, where `F_max` is the largest Euclidean norm of a block of
//! [`Objective::block`] force components (for disks: the largest force on any disk).
//!
//! # Requirements on the problem
//!
//! * `forces` must be exactly `−∇E` (FIRE uses the power `F·v` as its only uphill test;
//!   inconsistent forces make it stall or crawl). The energy is only reported and checked
//!   for finiteness.
//! * `x.len()` must be a multiple of `block()`; masses are 1 (rescale coordinates if not).
//! * `dt` is in the problem's time units with unit mass: stable steps need
//!   `dt ≲ 2/√k_max` for the stiffest curvature `k_max`. The defaults of [`FireParams`]
//!   are tuned for the project's Hertz packings (contact stiffness 10³…10⁵).
//! * `evaluate` must write every force component on every call; `moved` is called once
//!   after each position update, before the next `evaluate` (rebuild neighbour lists there).
//!
//! # Determinism and performance
//!
//! No allocation per step (velocity, force and partial-sum buffers are allocated once
//! per call). The vector work of a step is two fused passes over memory: one reduction
//! (P, |F|², |v|², F_max) and one update (mixing, correction, cap, position). Both run on
//! rayon over fixed chunks of about 4096 coordinates; reductions combine the per-chunk
//! partial sums sequentially in chunk order, so **results are bitwise identical for any
//! rayon thread count** (tested). Short vectors run serially with the same chunking.
//! An objective that computes its forces chunk by chunk can take the reduction into its
//! own pass ([`Objective::evaluate_fused`]): the same per-chunk sums, merged in the same
//! order, so the run is bitwise the same, one parallel pass over memory shorter. The
//! update pass is elementwise and cut into half chunks (any cut gives the same bits).
//!
//! # Pausing and resuming
//!
//! [`Fire`] is one run: [`Fire::run`] returns [`FireError::Stopped`] when the callback
//! breaks, [`Fire::state`] is then everything besides `x` and the objective that the run
//! carries between steps ([`FireState`]), and [`Fire::resume`] from it continues bitwise,
//! provided the objective evaluates `x` to the same forces again. Long relaxations keep
//! such states as snapshots (amorph-packing).
//!
//! # Line-search minimisers beside FIRE
//!
//! [`minimize_gradient`] runs argmin's L-BFGS or nonlinear conjugate gradient (More–Thuente
//! line search) on the same [`Objective`] with the same stopping rule (`F_max < f_tol`),
//! counting force evaluations the same way, so that the minimisers can be compared on the
//! same starts (docs/performance.md). FIRE stays the project's minimiser.
//!
//! # What it is not for
//!
//! Not a general-purpose optimiser (no constraints, no variable masses, no saddle
//! search); not a dynamics integrator (FIRE trajectories are not physical
//! time evolution). For smooth, low-dimensional fits use a quasi-Newton method (argmin).
//!
//! # Reference
//!
//! * J. Guénolé, W. G. Nöhring, A. Vaid, F. Houllé, Z. Xie, A. Prakash, E. Bitzek,
//!   *Assessment and optimization of the fast inertial relaxation engine (FIRE) for
//!   energy minimization in atomistic simulations and its implementation in LAMMPS*,
//!   Comput. Mater. Sci. 175, 109584 (2020).
//! * E. Bitzek, P. Koskinen, F. Gähler, M. Moseler, P. Gumbsch, *Structural relaxation
//!   made simple*, Phys. Rev. Lett. 97, 170201 (2006).

mod gradient;
mod kernels;

pub use gradient::{
    GradientError, GradientMethod, GradientParams, GradientReport, LineSearchKind,
    minimize_gradient,
};

use std::ops::ControlFlow;

use serde::{Deserialize, Serialize};

use kernels::{Layout, Sums, Update};

/// The problem FIRE minimises: an energy with its forces on a flat coordinate slice.
pub trait Objective {
    /// Coordinates per particle (2 for disks). F_max is the max over particles of the Euclidean norm of each block of `block()` force components.
    fn block(&self) -> usize {
        1
    }
    /// Energy at `x`; writes the forces (−∇E) into `forces` (same length as x).
    fn evaluate(&mut self, x: &[f64], forces: &mut [f64]) -> f64;
    /// Called after every position update and before the next `evaluate`, with the new x
    /// (the caller rebuilds neighbour lists here when needed). Default: nothing.
    fn moved(&mut self, _x: &[f64]) {}
    /// An upper bound λ on the largest eigenvalue of the Hessian of E at `x` (the
    /// stiffest curvature; unit masses), for [`FireParams::adaptive_dt_max`]: the stable
    /// step of FIRE's integrator is then at least 2/√λ. Called right after an
    /// [`evaluate`](Self::evaluate) at the same `x`. Default: `None` (no bound known; the
    /// adaptive step is not used).
    fn curvature_bound(&mut self, _x: &[f64]) -> Option<f64> {
        None
    }
    /// [`evaluate`](Self::evaluate) with FIRE's reduction fused in: besides the energy
    /// and the forces, set `out[c] = sums.sums(c, forces of chunk c)` for every chunk `c`
    /// of [`FusedSums::chunk_len`] coordinates, each as soon as that chunk's forces are
    /// final (while they are in cache, and without the separate parallel pass over F and
    /// v that FIRE makes otherwise). The run is then bitwise the one with `evaluate`.
    /// Return `None`, having done nothing, to have FIRE call `evaluate` and reduce by
    /// itself (the default).
    fn evaluate_fused(
        &mut self,
        _x: &[f64],
        _forces: &mut [f64],
        _sums: FusedSums<'_>,
        _out: &mut [ChunkSums],
    ) -> Option<f64> {
        None
    }
}

/// FIRE's reduction of one chunk of the forces F and velocities v (F·v, |F|², |v|², the
/// largest block |F|²), as [`Objective::evaluate_fused`] returns it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ChunkSums {
    sums: Sums,
    filled: bool,
}

/// What [`Objective::evaluate_fused`] is given: FIRE's cut of the coordinates into
/// chunks and the velocities its sums need.
#[derive(Clone, Copy, Debug)]
pub struct FusedSums<'a> {
    v: &'a [f64],
    chunk: usize,
    block: usize,
}

impl FusedSums<'_> {
    /// Coordinates per chunk, a multiple of the block size (the last chunk may be
    /// shorter); it does not depend on the thread count.
    pub fn chunk_len(&self) -> usize {
        self.chunk
    }

    /// The number of chunks (the length of `out`).
    pub fn n_chunks(&self) -> usize {
        self.v.len().div_ceil(self.chunk)
    }

    /// The sums of chunk `c`, whose final forces are `f` (its slice of the force vector).
    ///
    /// # Panics
    /// If `f` is not chunk `c`'s length.
    pub fn sums(&self, c: usize, f: &[f64]) -> ChunkSums {
        let lo = c * self.chunk;
        let hi = (lo + self.chunk).min(self.v.len());
        assert_eq!(
            f.len(),
            hi.saturating_sub(lo),
            "chunk {c} has {} coordinates",
            hi.saturating_sub(lo)
        );
        ChunkSums {
            sums: kernels::chunk_sums(f, &self.v[lo..hi], self.block),
            filled: true,
        }
    }
}

/// FIRE's upper time step from the problem's curvature (issue 8: near jamming the
/// contacts are soft and the fixed `dt_max`, set for the stiff contacts of a random
/// start, is several times below the stable step). Every `every` steps the objective's
/// [`Objective::curvature_bound`] λ sets `dt_max ← clamp(fraction · 2/√λ, dt_max,
/// ceiling)`, and `dt` is lowered to it when above. It only ever raises FIRE's
/// `dt_max`: a stiff start keeps the fixed one.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveDtMax {
    /// Fraction of the stable step 2/√λ, in (0, 1].
    pub fraction: f64,
    /// The largest `dt_max` it may set (≥ `FireParams::dt_max`).
    pub ceiling: f64,
    /// Steps between evaluations of the bound (≥ 1; one costs about a force evaluation).
    pub every: u64,
}

impl AdaptiveDtMax {
    /// The default ceiling and interval with this `fraction` of the stable step.
    pub fn with_fraction(fraction: f64) -> Self {
        AdaptiveDtMax {
            fraction,
            ..AdaptiveDtMax::default()
        }
    }
}

impl Default for AdaptiveDtMax {
    /// fraction 0.5, ceiling 3·10⁻², every 100 steps. 0.5 suits a tight bound (at 0.7–0.9
    /// of one FIRE oscillates at the stability edge); the disks' Gershgorin bound is about
    /// 3× the true curvature, so amorph uses 0.9 of it
    /// (`amorph_contact::CURVATURE_BOUND_DT_FRACTION`).
    fn default() -> Self {
        AdaptiveDtMax {
            fraction: 0.5,
            ceiling: 3e-2,
            every: 100,
        }
    }
}

/// Parameters of FIRE 2.0. Defaults follow Guénolé et al. (2020), Table 1, with the MD
/// time step `dt_MD = 10⁻³` chosen for the project's Hertz packings (k_n = 2·10⁵, unit
/// mass: contact stiffness 10³…10⁵, stable steps ~6·10⁻³…6·10⁻²).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FireParams {
    /// Initial time step. Default `1e-3` (= dt_MD).
    pub dt_start: f64,
    /// Upper bound of the adaptive time step. Default `3e-3` (3 dt_MD). FIRE 2.0's
    /// 10 dt_MD sits above the stable step of the stiffest contacts of a random start
    /// (several 10⁻³): measured on N = 2000 from a random start at Φ = 0.85, dt_max = 1e-2
    /// took 64k steps with 3.4k restarts, 3e-3 took 9.6k steps with 29 (the
    /// `fire_tune` example of amorph-packing).
    pub dt_max: f64,
    /// Lower bound: `dt` is not decreased below it. Default `2e-5` (0.02 dt_MD, FIRE 2.0).
    pub dt_min: f64,
    /// N_delay: consecutive downhill steps (P > 0) required before `dt` grows and `α`
    /// shrinks; also the length of the initial delay. Default `20`.
    pub n_delay: u32,
    /// α_start: mixing parameter after a restart (and at the start). Default `0.25`.
    pub alpha_start: f64,
    /// Time-step growth factor on sustained downhill motion. Default `1.1`.
    pub f_inc: f64,
    /// Time-step reduction factor on an uphill step. Default `0.5`.
    pub f_dec: f64,
    /// Reduction factor of `α` on sustained downhill motion. Default `0.99`.
    pub f_alpha: f64,
    /// Max consecutive uphill steps (P ≤ 0) before giving up with
    /// [`FireError::Stalled`]. Default `2000` (FIRE 2.0).
    pub n_neg_max: u32,
    /// FIRE 2.0 initial delay: during the first `n_delay` steps an uphill step does not
    /// reduce `dt` nor reset `α`. Default `true`.
    pub initial_delay: bool,
    /// FIRE 2.0 uphill correction: on P ≤ 0 move back half a step, `x ← x − ½ dt v`,
    /// before zeroing `v`. Default `true`.
    pub uphill_correction: bool,
    /// Cap on the Euclidean norm of any block's displacement in one step (including the
    /// uphill correction); a block that would move further has its move and velocity
    /// scaled down to the cap. `None`: no cap. Default `Some(0.045)`, i.e. 0.1 of the
    /// small disk radius 0.45: no disk jumps through a neighbour from a bad start.
    pub max_displacement: Option<f64>,
    /// Convergence threshold on F_max (absolute force units): converged when
    /// `F_max < f_tol`. Default `1e-6` (physics.md §2).
    pub f_tol: f64,
    /// Step budget (position updates). Reaching it unconverged is
    /// [`FireError::NotConverged`]. Default `1_000_000`.
    pub max_steps: u64,
    /// An upper time step that follows the problem's curvature ([`AdaptiveDtMax`]);
    /// `None` (the default): the fixed `dt_max`. Not written when `None`, so parameter
    /// files of runs without it are unchanged.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adaptive_dt_max: Option<AdaptiveDtMax>,
    /// Regional restarts: on an uphill step (P ≤ 0), cut the coordinates into regions of
    /// this many blocks (for disks: this many consecutive disks, a compact patch in
    /// amorph's spatial order) and restart only the regions whose own power F·v is
    /// ≤ 0; a region still going downhill keeps (1 − α) of its velocity on top of the
    /// restart's `dt F`. `dt` and `α` change as on any uphill step. `None` (the default): FIRE
    /// 2.0's global restart, every velocity zeroed. Not written when `None`, so
    /// parameter files of runs without it are unchanged. See the module docs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub restart_region: Option<u32>,
}

impl Default for FireParams {
    fn default() -> Self {
        FireParams {
            dt_start: 1e-3,
            dt_max: 3e-3,
            dt_min: 2e-5,
            n_delay: 20,
            alpha_start: 0.25,
            f_inc: 1.1,
            f_dec: 0.5,
            f_alpha: 0.99,
            n_neg_max: 2000,
            initial_delay: true,
            uphill_correction: true,
            max_displacement: Some(0.045),
            f_tol: 1e-6,
            max_steps: 1_000_000,
            adaptive_dt_max: None,
            restart_region: None,
        }
    }
}

impl FireParams {
    /// Checks the parameters for consistency: `0 < dt_min ≤ dt_start ≤ dt_max` (finite),
    /// `f_inc ≥ 1`, `0 < f_dec < 1`, `0 < f_alpha ≤ 1`, `0 ≤ alpha_start ≤ 1`,
    /// `f_tol ≥ 0`, `max_displacement > 0` when set.
    pub fn validate(&self) -> Result<(), FireError> {
        let bad = |name: &'static str, reason: &str| {
            Err(FireError::InvalidParams {
                name,
                reason: reason.to_string(),
            })
        };
        let finite_pos = |v: f64| v.is_finite() && v > 0.0;
        if !finite_pos(self.dt_min) {
            return bad("dt_min", "must be finite and > 0");
        }
        if !finite_pos(self.dt_start) || self.dt_start < self.dt_min {
            return bad("dt_start", "must be finite and ≥ dt_min");
        }
        if !finite_pos(self.dt_max) || self.dt_max < self.dt_start {
            return bad("dt_max", "must be finite and ≥ dt_start");
        }
        if !(self.f_inc.is_finite() && self.f_inc >= 1.0) {
            return bad("f_inc", "must be finite and ≥ 1");
        }
        if !(self.f_dec > 0.0 && self.f_dec < 1.0) {
            return bad("f_dec", "must be in (0, 1)");
        }
        if !(self.f_alpha > 0.0 && self.f_alpha <= 1.0) {
            return bad("f_alpha", "must be in (0, 1]");
        }
        if !(0.0..=1.0).contains(&self.alpha_start) {
            return bad("alpha_start", "must be in [0, 1]");
        }
        if !(self.f_tol >= 0.0 && self.f_tol.is_finite()) {
            return bad("f_tol", "must be finite and ≥ 0");
        }
        if let Some(c) = self.max_displacement {
            if c.is_nan() || c <= 0.0 {
                return bad("max_displacement", "must be > 0 (use None for no cap)");
            }
        }
        if let Some(a) = self.adaptive_dt_max {
            if !(a.fraction > 0.0 && a.fraction <= 1.0) {
                return bad("adaptive_dt_max.fraction", "must be in (0, 1]");
            }
            if !(a.ceiling.is_finite() && a.ceiling >= self.dt_max) {
                return bad("adaptive_dt_max.ceiling", "must be finite and ≥ dt_max");
            }
            if a.every == 0 {
                return bad("adaptive_dt_max.every", "must be ≥ 1");
            }
        }
        if self.restart_region == Some(0) {
            return bad(
                "restart_region",
                "must be ≥ 1 block (use None for FIRE's global restart)",
            );
        }
        Ok(())
    }
}

/// Outcome of a minimisation (also carried inside the errors that stop one).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FireReport {
    /// `F_max < f_tol` at the returned `x`.
    pub converged: bool,
    /// Position updates taken.
    pub steps: u64,
    /// Calls of [`Objective::evaluate`] (= `steps + 1`).
    pub evaluations: u64,
    /// Energy at the returned `x`.
    pub energy: f64,
    /// Largest block force norm at the returned `x`.
    pub f_max: f64,
    /// Time step when the run ended.
    pub dt_final: f64,
    /// Steps with P ≤ 0 (restarts), including the first step from rest.
    pub uphill_steps: u64,
    /// Block moves shortened by `max_displacement`, summed over all steps (0 when a
    /// cap never bit; a large count means the cap, not FIRE, set the pace).
    pub capped_moves: u64,
}

/// State of the run at one evaluation, handed to the callback of [`minimize_with`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct StepInfo {
    /// Position updates taken so far (0 for the starting configuration).
    pub step: u64,
    /// Energy at the current `x`.
    pub energy: f64,
    /// Largest block force norm at the current `x`.
    pub f_max: f64,
    /// Power P = F·v before this step's velocity update.
    pub power: f64,
    /// Current time step.
    pub dt: f64,
    /// Current mixing parameter.
    pub alpha: f64,
}

/// Why a minimisation stopped without a converged configuration. In every case `x` is
/// left at the last evaluated configuration, the one the carried report describes.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FireError {
    /// The step budget ran out with F_max still ≥ f_tol.
    #[error(
        "FIRE did not converge: F_max = {f_max:.3e} (f_tol = {f_tol:.1e}) after {steps} steps, \
         E = {energy:.6e}; raise max_steps, or check the configuration (overlaps, stiffness vs dt)"
    )]
    NotConverged {
        /// Steps taken (= max_steps).
        steps: u64,
        /// F_max reached.
        f_max: f64,
        /// Energy reached.
        energy: f64,
        /// The threshold that was not met.
        f_tol: f64,
        /// Full report of the run.
        report: Box<FireReport>,
    },
    /// More than `n_neg_max` consecutive uphill steps: the dynamics cannot find a
    /// downhill direction.
    #[error(
        "FIRE stalled: {uphill} consecutive uphill steps (P ≤ 0) at step {steps}, F_max = {f_max:.3e}; \
         check that the forces are exactly −∇E, or lower dt_start/dt_max"
    )]
    Stalled {
        /// Consecutive uphill steps.
        uphill: u32,
        /// Steps taken.
        steps: u64,
        /// F_max reached.
        f_max: f64,
        /// Full report of the run.
        report: Box<FireReport>,
    },
    /// The objective returned a NaN or infinite energy or force.
    #[error(
        "non-finite {what} at step {step} (E = {energy}); the objective produced NaN/inf: \
         check the configuration (coincident particles, huge overlaps) or lower dt/max_displacement"
    )]
    NonFinite {
        /// Step at which the bad evaluation happened (0: the starting configuration).
        step: u64,
        /// `"energy"` or `"forces"`.
        what: &'static str,
        /// The energy returned by that evaluation.
        energy: f64,
    },
    /// The callback of [`minimize_with`] asked to stop before convergence.
    #[error("FIRE stopped by the caller at step {steps} before convergence (F_max = {f_max:.3e})")]
    Stopped {
        /// Steps taken.
        steps: u64,
        /// F_max reached.
        f_max: f64,
        /// Full report of the run.
        report: Box<FireReport>,
    },
    /// A parameter of [`FireParams`] is out of range.
    #[error("invalid FIRE parameter `{name}`: {reason}")]
    InvalidParams {
        /// Field name.
        name: &'static str,
        /// What is required.
        reason: String,
    },
    /// The coordinate vector does not split into blocks.
    #[error(
        "coordinate vector of length {len} does not split into blocks of {block}; \
         block() must be ≥ 1 and divide x.len()"
    )]
    BadLength {
        /// `x.len()`.
        len: usize,
        /// `Objective::block()`.
        block: usize,
    },
}

impl FireError {
    /// The run's report, when the error comes from a run that took steps
    /// (`NotConverged`, `Stalled`, `Stopped`).
    pub fn report(&self) -> Option<&FireReport> {
        match self {
            FireError::NotConverged { report, .. }
            | FireError::Stalled { report, .. }
            | FireError::Stopped { report, .. } => Some(report),
            _ => None,
        }
    }
}

/// Minimises `obj` from `x` (updated in place) with FIRE 2.0.
///
/// `Ok` only when converged (`F_max < f_tol`); see [`FireError`] for the other outcomes.
/// Runs its vector passes on the current rayon pool (use `ThreadPool::install` to choose
/// it); the result does not depend on the number of threads.
pub fn minimize<O: Objective + ?Sized>(
    obj: &mut O,
    x: &mut [f64],
    params: &FireParams,
) -> Result<FireReport, FireError> {
    minimize_with(obj, x, params, |_| ControlFlow::Continue(()))
}

/// [`minimize`] with a callback run after every evaluation (including the starting and
/// the final configuration), e.g. to print progress every 1000 steps. Returning
/// `ControlFlow::Break(())` stops the run with [`FireError::Stopped`], unless that
/// configuration is already converged (then the result is `Ok`).
pub fn minimize_with<O, C>(
    obj: &mut O,
    x: &mut [f64],
    params: &FireParams,
    callback: C,
) -> Result<FireReport, FireError>
where
    O: Objective + ?Sized,
    C: FnMut(&StepInfo) -> ControlFlow<()>,
{
    params.validate()?;
    let mut fire = Fire::new(params, x.len());
    fire.run(obj, x, callback)
}

/// Everything a FIRE run carries from one step to the next besides `x` and the
/// objective: the velocities, the adaptive time step and mixing, the counters. Taken
/// between two steps ([`Fire::state`]) and given back ([`Fire::resume`]), it continues the
/// run bitwise where it was, provided the objective evaluates `x` to the same forces
/// (for disks: the neighbour list restored as it was).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FireState {
    /// Position updates taken.
    pub steps: u64,
    /// Velocities (same length as `x`).
    pub v: Vec<f64>,
    /// Current time step.
    pub dt: f64,
    /// Current upper time step (moves with [`FireParams::adaptive_dt_max`]).
    pub dt_max: f64,
    /// Current mixing parameter.
    pub alpha: f64,
    /// Consecutive downhill steps.
    pub n_pos: u32,
    /// Consecutive uphill steps.
    pub n_neg: u32,
    /// Uphill steps so far (the report's count).
    pub uphill_steps: u64,
    /// Capped block moves so far (the report's count).
    pub capped_moves: u64,
}

/// A FIRE run that can pause and continue: [`run`](Self::run) until the callback breaks,
/// keep [`state`](Self::state) (e.g. in a checkpoint file), and later
/// [`resume`](Self::resume) from it and `run` again, to the bits of one uninterrupted
/// [`minimize_with`]. Between the calls `x` must not change.
pub struct Fire<'p> {
    params: &'p FireParams,
    st: FireState,
    f: Vec<f64>,
}

impl<'p> Fire<'p> {
    /// A run from rest over `n` coordinates. The parameters are checked by
    /// [`run`](Self::run).
    pub fn new(params: &'p FireParams, n: usize) -> Self {
        Fire {
            params,
            st: FireState {
                steps: 0,
                v: vec![0.0; n],
                dt: params.dt_start,
                dt_max: params.dt_max,
                alpha: params.alpha_start,
                n_pos: 0,
                n_neg: 0,
                uphill_steps: 0,
                capped_moves: 0,
            },
            f: vec![0.0; n],
        }
    }

    /// The run a [`FireState`] was taken from, to continue it. The state must come from
    /// a run of these parameters; a state that cannot (wrong length, a non-finite or
    /// non-positive step, a mixing outside [0, 1]) is refused with
    /// [`FireError::InvalidParams`] naming the field.
    pub fn resume(params: &'p FireParams, state: FireState) -> Result<Self, FireError> {
        let bad = |name: &'static str, reason: String| FireError::InvalidParams { name, reason };
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(state.dt) || !pos(state.dt_max) {
            return Err(bad(
                "state.dt",
                format!(
                    "dt = {} and dt_max = {} must be finite and > 0 (a damaged checkpoint?)",
                    state.dt, state.dt_max
                ),
            ));
        }
        if !(0.0..=1.0).contains(&state.alpha) {
            return Err(bad(
                "state.alpha",
                format!("alpha = {} must be in [0, 1]", state.alpha),
            ));
        }
        if state.v.iter().any(|v| !v.is_finite()) {
            return Err(bad("state.v", "velocities must be finite".into()));
        }
        let n = state.v.len();
        Ok(Fire {
            params,
            st: state,
            f: vec![0.0; n],
        })
    }

    /// The state between two steps, to keep for a later [`resume`](Self::resume).
    pub fn state(&self) -> &FireState {
        &self.st
    }

    /// Minimise from `x` (updated in place) as [`minimize_with`] does, continuing from
    /// this run's state. When the callback breaks, the result is [`FireError::Stopped`]
    /// and the state is that of the evaluated `x`, before its step: calling `run` again
    /// (or resuming from [`state`](Self::state)) re-evaluates `x` and goes on as if
    /// nothing had happened.
    pub fn run<O, C>(
        &mut self,
        obj: &mut O,
        x: &mut [f64],
        mut callback: C,
    ) -> Result<FireReport, FireError>
    where
        O: Objective + ?Sized,
        C: FnMut(&StepInfo) -> ControlFlow<()>,
    {
        let params = self.params;
        params.validate()?;
        let block = obj.block();
        let n = x.len();
        if block == 0 || n % block != 0 {
            return Err(FireError::BadLength { len: n, block });
        }
        if self.st.v.len() != n {
            return Err(FireError::InvalidParams {
                name: "state.v",
                reason: format!(
                    "the run's state holds {} velocities, x has {n} coordinates (a state of another configuration?)",
                    self.st.v.len()
                ),
            });
        }
        let layout = Layout::new(n, block);
        let mut partials = vec![Sums::default(); layout.n_chunks];
        let mut fused = vec![ChunkSums::default(); layout.n_chunks];
        let cap = params.max_displacement.unwrap_or(f64::INFINITY);
        let f = &mut self.f;
        let FireState {
            steps,
            v,
            dt,
            dt_max,
            alpha,
            n_pos,
            n_neg,
            uphill_steps,
            capped_moves,
        } = &mut self.st;

        loop {
            fused.iter_mut().for_each(|c| c.filled = false);
            let sums = FusedSums {
                v,
                chunk: layout.chunk,
                block,
            };
            let (energy, s) = match obj.evaluate_fused(x, f, sums, &mut fused) {
                Some(e) => {
                    assert!(
                        fused.iter().all(|c| c.filled),
                        "Objective::evaluate_fused left chunks without their sums"
                    );
                    (e, kernels::merge(fused.iter().map(|c| c.sums)))
                }
                None => (
                    obj.evaluate(x, f),
                    kernels::pass_a(&layout, f, v, &mut partials),
                ),
            };
            if !energy.is_finite() {
                return Err(FireError::NonFinite {
                    step: *steps,
                    what: "energy",
                    energy,
                });
            }
            // A NaN or inf in any component makes the sum of squares non-finite.
            if !s.f2.is_finite() {
                return Err(FireError::NonFinite {
                    step: *steps,
                    what: "forces",
                    energy,
                });
            }
            let f_max = s.fmax2.sqrt();
            let converged = f_max < params.f_tol;
            // A copy of the run's state now (the counters change below).
            let (steps_now, dt_now, up_now, cap_now) = (*steps, *dt, *uphill_steps, *capped_moves);
            let report = move |converged| FireReport {
                converged,
                steps: steps_now,
                evaluations: steps_now + 1,
                energy,
                f_max,
                dt_final: dt_now,
                uphill_steps: up_now,
                capped_moves: cap_now,
            };
            let info = StepInfo {
                step: *steps,
                energy,
                f_max,
                power: s.p,
                dt: *dt,
                alpha: *alpha,
            };
            let flow = callback(&info);
            if converged {
                return Ok(report(true));
            }
            if flow.is_break() {
                return Err(FireError::Stopped {
                    steps: *steps,
                    f_max,
                    report: Box::new(report(false)),
                });
            }
            if *steps >= params.max_steps {
                return Err(FireError::NotConverged {
                    steps: *steps,
                    f_max,
                    energy,
                    f_tol: params.f_tol,
                    report: Box::new(report(false)),
                });
            }

            if let Some(a) = params.adaptive_dt_max {
                if *steps % a.every == 0 {
                    if let Some(lam) = obj.curvature_bound(x).filter(|l| !l.is_nan()) {
                        let stable = if lam > 0.0 {
                            2.0 / lam.sqrt()
                        } else {
                            f64::INFINITY
                        };
                        *dt_max = (a.fraction * stable).clamp(params.dt_max, a.ceiling);
                        *dt = dt.min(*dt_max);
                    }
                }
            }
            // FIRE 2.0 control (Guénolé et al. 2020, Algorithm 2). `i` is the 1-based step.
            let i = *steps + 1;
            let (keep_v, c_corr) = if s.p > 0.0 {
                *n_pos += 1;
                *n_neg = 0;
                if *n_pos > params.n_delay {
                    *dt = (*dt * params.f_inc).min(*dt_max);
                    *alpha *= params.f_alpha;
                }
                (1.0, 0.0)
            } else {
                *n_pos = 0;
                *n_neg += 1;
                *uphill_steps += 1;
                if *n_neg > params.n_neg_max {
                    return Err(FireError::Stalled {
                        uphill: *n_neg,
                        steps: *steps,
                        f_max,
                        report: Box::new(FireReport {
                            uphill_steps: *uphill_steps,
                            ..report(false)
                        }),
                    });
                }
                if !(params.initial_delay && i < u64::from(params.n_delay)) {
                    if *dt * params.f_dec >= params.dt_min {
                        *dt *= params.f_dec;
                    }
                    *alpha = params.alpha_start;
                }
                let c = if params.uphill_correction {
                    -0.5 * *dt
                } else {
                    0.0
                };
                (0.0, c)
            };
            // v' = keep_v·v + dt F, with |v'|² from the pass-A sums (no extra pass);
            // mixing v'' = (1−α) v' + α |v'| F/|F| = c_v v + c_f F. (With regional
            // restarts the mixing is the global restart's, v'' = dt F, and a kept region
            // adds (1−α) v to it.)
            let vp2 = keep_v * (s.v2 + 2.0 * *dt * s.p) + *dt * *dt * s.f2;
            let beta = if s.f2 > 0.0 {
                *alpha * (vp2.max(0.0) / s.f2).sqrt()
            } else {
                0.0
            };
            let u = Update {
                c_v: (1.0 - *alpha) * keep_v,
                c_f: (1.0 - *alpha) * *dt + beta,
                dt: *dt,
                c_corr,
                cap,
            };
            *capped_moves += match params.restart_region {
                // regional restarts: on an uphill step, a region whose own power is
                // positive keeps (1 − α) v and takes no correction
                Some(r) if keep_v == 0.0 => {
                    let len = (r as usize).saturating_mul(block).min(n);
                    let kept = Update {
                        c_v: 1.0 - *alpha,
                        c_corr: 0.0,
                        ..u
                    };
                    kernels::pass_b_regions(&layout, len, x, v, f, (&u, &kept))
                }
                _ => kernels::pass_b(&layout, x, v, f, &u),
            };
            *steps += 1;
            obj.moved(x);
        }
    }
}
