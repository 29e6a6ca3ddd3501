//! Line-search minimisers over the same [`Objective`]: L-BFGS and nonlinear conjugate
//! gradient (Polak–Ribière+), both argmin's, with the More–Thuente line search.
//!
//! They exist to be compared with FIRE on the project's packings (issue: fewer force
//! evaluations; docs/performance.md has the comparison) and are available to callers
//! that want them. FIRE stays the default minimiser of the project.
//!
//! * **One force evaluation per point.** argmin asks for the cost and the gradient of a
//!   point separately; an adapter caches the last point, so the pair costs one call of
//!   [`Objective::evaluate`]. [`GradientReport::evaluations`] counts those calls.
//! * **The same stopping rule as FIRE:** `F_max < f_tol`, the largest Euclidean norm of a
//!   block of [`Objective::block`] force components, tested after every iteration (a
//!   wrapper around argmin's solver; argmin's own gradient and cost tolerances are off).
//! * **No displacement cap.** A line search may try long steps; the objective must accept
//!   any finite coordinates (the disk objective does: its neighbour list is rebuilt when
//!   disks move further than half the skin).
//! * **Serial vector algebra** (argmin's `Vec<f64>` backend allocates per operation), so
//!   the wall time per iteration is not tuned; the comparison is in evaluations.

use std::cell::{Cell, RefCell};

use argmin::core::{
    CostFunction, Error as ArgminError, Executor, Gradient, IterState, KV, Problem, Solver,
    TerminationReason, TerminationStatus,
};
use argmin::solver::conjugategradient::NonlinearConjugateGradient;
use argmin::solver::conjugategradient::beta::PolakRibierePlus;
use argmin::solver::linesearch::{HagerZhangLineSearch, LineSearch, MoreThuenteLineSearch};
use argmin::solver::quasinewton::LBFGS;
use serde::{Deserialize, Serialize};

use crate::Objective;

/// Which line-search method.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum GradientMethod {
    /// Limited-memory BFGS keeping `memory` correction pairs; first trial step 1 along
    /// the quasi-Newton direction (which is scaled by sᵀy/yᵀy).
    Lbfgs {
        /// Correction pairs kept (argmin's `m`).
        memory: usize,
    },
    /// Nonlinear conjugate gradient, Polak–Ribière+ (β ≥ 0), restarted along the
    /// force every `restart_iters` iterations and when successive gradients are far from
    /// orthogonal (|g_{k+1}·g_k| ≥ 0.1 |g_{k+1}|²). The direction is not scaled, so each
    /// line search starts with the trial step `initial_step` (in the problem's units of
    /// length per force: about 1/stiffness).
    Cg {
        /// Iterations between forced restarts.
        restart_iters: u64,
        /// First trial step of every line search.
        initial_step: f64,
    },
}

/// Which of argmin's line searches.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum LineSearchKind {
    /// More–Thuente (strong Wolfe conditions on the energy and the slope). Needs the
    /// energy change of a step above the round-off of E.
    MoreThuente,
    /// Hager–Zhang, whose approximate Wolfe conditions accept a step on the slope alone
    /// when the energy is within `epsilon`·|E| of the start: the line search for the end
    /// of a minimisation where energy differences reach round-off.
    HagerZhang {
        /// Relative energy slack of the approximate Wolfe conditions (argmin's default 1e-6).
        epsilon: f64,
    },
}

/// Parameters of [`minimize_gradient`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GradientParams {
    /// The method.
    pub method: GradientMethod,
    /// The line search.
    pub line_search: LineSearchKind,
    /// Converged when `F_max < f_tol` (as [`crate::FireParams::f_tol`]).
    pub f_tol: f64,
    /// Iteration budget (each iteration is one line search).
    pub max_iters: u64,
}

impl Default for GradientParams {
    fn default() -> Self {
        GradientParams {
            method: GradientMethod::Lbfgs { memory: 10 },
            line_search: LineSearchKind::MoreThuente,
            f_tol: 1e-6,
            max_iters: 1_000_000,
        }
    }
}

/// Outcome of [`minimize_gradient`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GradientReport {
    /// `F_max < f_tol` at the returned `x`.
    pub converged: bool,
    /// Iterations (line searches) begun, over all restarts.
    pub iterations: u64,
    /// Restarts along the force after a failed line search (see [`minimize_gradient`]).
    pub restarts: u64,
    /// Calls of [`Objective::evaluate`].
    pub evaluations: u64,
    /// Energy at the returned `x`.
    pub energy: f64,
    /// Largest block force norm at the returned `x`.
    pub f_max: f64,
    /// Why the run ended, in argmin's words (or the adapter's, for a non-finite state).
    pub termination: String,
}

/// Why [`minimize_gradient`] did not return a converged configuration. `x` is left at
/// the evaluated configuration of lowest energy, the one the report describes.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GradientError {
    /// The budget ran out, the line search failed, or the objective returned a
    /// non-finite value.
    #[error(
        "line-search minimiser did not converge: {} after {} iterations ({} evaluations), \
         F_max = {:.3e} (f_tol = {f_tol:.1e}); FIRE (the default minimiser) is more robust",
        report.termination, report.iterations, report.evaluations, report.f_max
    )]
    NotConverged {
        /// The threshold that was not met.
        f_tol: f64,
        /// What the run reached.
        report: Box<GradientReport>,
    },
    /// A parameter is out of range.
    #[error("invalid line-search minimiser parameter `{name}`: {reason}")]
    InvalidParams {
        /// Field name.
        name: &'static str,
        /// What is required.
        reason: &'static str,
    },
}

/// Largest Euclidean norm of a `block`-sized chunk of `v`.
fn block_max(v: &[f64], block: usize) -> f64 {
    v.chunks_exact(block)
        .map(|b| b.iter().map(|c| c * c).sum::<f64>())
        .fold(0.0, f64::max)
        .sqrt()
}

/// Relative difference below which two energies count as equal (64 ulp).
const ENERGY_ROUND_OFF: f64 = 64.0 * f64::EPSILON;

/// What the adapter remembers between argmin's calls.
struct Memo<'o, O> {
    obj: &'o mut O,
    /// Last evaluated point, its energy and forces (the gradient is −forces).
    x: Vec<f64>,
    energy: f64,
    forces: Vec<f64>,
    fresh: bool,
    /// The objective returned a NaN or an infinity (the run stops: no restart).
    non_finite: bool,
    evaluations: u64,
    /// Lowest-energy evaluated point (what a failed run returns).
    best_x: Vec<f64>,
    best_energy: f64,
    best_f_max: f64,
}

impl<O: Objective> Memo<'_, O> {
    fn at(&mut self, p: &[f64]) -> Result<(), ArgminError> {
        if self.fresh && self.x.as_slice() == p {
            return Ok(());
        }
        if p.iter().any(|v| !v.is_finite()) {
            // argmin's L-BFGS divides by sᵀy without a guard (a degenerate pair gives a
            // NaN direction) and a line search can overflow its step: a failure of the
            // method (restartable), not of the objective
            self.fresh = false;
            return Err(ArgminError::msg(
                "the method proposed a non-finite point (a degenerate update or step)",
            ));
        }
        self.x.clear();
        self.x.extend_from_slice(p);
        self.obj.moved(p);
        let e = self.obj.evaluate(p, &mut self.forces);
        self.evaluations += 1;
        if !e.is_finite() || self.forces.iter().any(|f| !f.is_finite()) {
            self.fresh = false;
            self.non_finite = true;
            return Err(ArgminError::msg(format!(
                "the objective returned a non-finite energy or force (E = {e})"
            )));
        }
        self.energy = e;
        self.fresh = true;
        // The best point is the lowest in energy; among points whose energies agree to
        // round-off (near a minimum a line search can no longer tell them apart), the
        // one with the smaller F_max.
        let f_max = block_max(&self.forces, self.obj.block());
        let tie = ENERGY_ROUND_OFF * self.best_energy.abs();
        if e < self.best_energy - tie || (e <= self.best_energy + tie && f_max < self.best_f_max) {
            self.best_energy = e.min(self.best_energy);
            self.best_x.clear();
            self.best_x.extend_from_slice(p);
            self.best_f_max = f_max;
        }
        Ok(())
    }
}

/// argmin's view of the objective: a reference to the memo, so that the memo outlives
/// the executor (which owns its problem and drops it on an error).
struct Adapter<'m, 'o, O>(&'m RefCell<Memo<'o, O>>);

impl<O: Objective> CostFunction for Adapter<'_, '_, O> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> Result<f64, ArgminError> {
        let mut m = self.0.borrow_mut();
        m.at(p)?;
        Ok(m.energy)
    }
}

impl<O: Objective> Gradient for Adapter<'_, '_, O> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, p: &Vec<f64>) -> Result<Vec<f64>, ArgminError> {
        let mut m = self.0.borrow_mut();
        m.at(p)?;
        Ok(m.forces.iter().map(|f| -f).collect())
    }
}

type St = IterState<Vec<f64>, Vec<f64>, (), (), (), f64>;

/// An argmin solver with the project's stopping rule added: terminate when the largest
/// block of the gradient is below `f_tol`.
struct Stopping<'c, S> {
    inner: S,
    f_tol: f64,
    block: usize,
    /// Iterations begun, over every restart.
    iterations: &'c Cell<u64>,
}

impl<P, S: Solver<P, St>> Solver<P, St> for Stopping<'_, S> {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn init(
        &mut self,
        problem: &mut Problem<P>,
        state: St,
    ) -> Result<(St, Option<KV>), ArgminError> {
        self.inner.init(problem, state)
    }
    fn next_iter(
        &mut self,
        problem: &mut Problem<P>,
        state: St,
    ) -> Result<(St, Option<KV>), ArgminError> {
        self.iterations.set(self.iterations.get() + 1);
        self.inner.next_iter(problem, state)
    }
    fn terminate(&mut self, state: &St) -> TerminationStatus {
        if let Some(g) = state.get_gradient() {
            if block_max(g, self.block) < self.f_tol {
                return TerminationStatus::Terminated(TerminationReason::SolverConverged);
            }
        }
        self.inner.terminate(state)
    }
}

/// Minimise `obj` from `x` by the line-search method of `params` until `F_max < f_tol`.
/// On success `x` holds the converged configuration. On failure it holds the evaluated
/// configuration of lowest energy, described by the error's report.
///
/// When argmin's line search fails (most often because the L-BFGS or CG direction is no
/// longer downhill after contacts opened or closed), the method restarts from the
/// lowest point with an empty memory, i.e. along the force, as long as the failed run
/// lowered the energy; a run without progress, the iteration budget or a non-finite
/// objective ends it.
pub fn minimize_gradient<O: Objective>(
    obj: &mut O,
    x: &mut [f64],
    params: &GradientParams,
) -> Result<GradientReport, GradientError> {
    let bad = |name, reason| Err(GradientError::InvalidParams { name, reason });
    if !(params.f_tol.is_finite() && params.f_tol >= 0.0) {
        return bad("f_tol", "must be finite and ≥ 0");
    }
    match params.method {
        GradientMethod::Lbfgs { memory: 0 } => return bad("memory", "must be ≥ 1"),
        GradientMethod::Cg {
            restart_iters: 0, ..
        } => {
            return bad("restart_iters", "must be ≥ 1");
        }
        GradientMethod::Cg { initial_step, .. }
            if !(initial_step.is_finite() && initial_step > 0.0) =>
        {
            return bad("initial_step", "must be finite and > 0");
        }
        _ => {}
    }
    if let LineSearchKind::HagerZhang { epsilon } = params.line_search {
        if !(epsilon.is_finite() && epsilon >= 0.0) {
            return bad("epsilon", "must be finite and ≥ 0");
        }
    }
    let block = obj.block();
    if block == 0 || x.len() % block != 0 {
        return bad(
            "x",
            "its length must be a multiple of the objective's block()",
        );
    }
    let n = x.len();
    let memo = RefCell::new(Memo {
        obj,
        x: Vec::with_capacity(n),
        energy: f64::INFINITY,
        forces: vec![0.0; n],
        fresh: false,
        non_finite: false,
        evaluations: 0,
        best_x: x.to_vec(),
        best_energy: f64::INFINITY,
        best_f_max: f64::INFINITY,
    });
    let iterations = Cell::new(0u64);
    let mut restarts = 0u64;
    let mut from = x.to_vec();
    let (termination, converged) = loop {
        let budget = params.max_iters.saturating_sub(iterations.get());
        let (e_before, f_before) = {
            let m = memo.borrow();
            (m.best_energy, m.best_f_max)
        };
        let outcome = run_solver(&memo, &iterations, params, block, from, budget);
        let text = match outcome {
            Ok((TerminationStatus::Terminated(r), param)) => {
                let mut m = memo.borrow_mut();
                // the returned point was evaluated (its gradient decided the
                // termination), so this is a cache hit
                if let Some(param) = param
                    && param.len() == n
                    && m.at(&param).is_ok()
                    && block_max(&m.forces, block) < params.f_tol
                {
                    x.copy_from_slice(&param);
                    break (r.text().to_string(), true);
                }
                if r == TerminationReason::MaxItersReached {
                    break (r.text().to_string(), false);
                }
                match r {
                    TerminationReason::SolverExit(why) => why,
                    other => other.text().to_string(),
                }
            }
            Ok((TerminationStatus::NotTerminated, _)) => "not terminated".to_string(),
            Err(e) => e.to_string(),
        };
        let m = memo.borrow();
        if m.non_finite {
            break (text, false);
        }
        // A failed line search (typically "search direction must be a descent
        // direction", when the quasi-Newton or CG direction has lost its meaning after
        // contacts opened or closed) restarts the method along the force from the
        // best point, as long as the last run went downhill (or, at round-off, lowered
        // F_max).
        let progress =
            m.best_energy < e_before - ENERGY_ROUND_OFF * e_before.abs() || m.best_f_max < f_before;
        if !progress || iterations.get() >= params.max_iters {
            break (
                format!("{text} (after {restarts} restarts, the last without progress)"),
                false,
            );
        }
        restarts += 1;
        from = m.best_x.clone();
    };
    let mut m = memo.into_inner();
    if converged {
        let f_max = block_max(&m.forces, block);
        return Ok(GradientReport {
            converged: true,
            iterations: iterations.get(),
            restarts,
            evaluations: m.evaluations,
            energy: m.energy,
            f_max,
            termination,
        });
    }
    x.copy_from_slice(&m.best_x);
    m.energy = m.best_energy;
    Err(GradientError::NotConverged {
        f_tol: params.f_tol,
        report: Box::new(GradientReport {
            converged: false,
            iterations: iterations.get(),
            restarts,
            evaluations: m.evaluations,
            energy: m.best_energy,
            f_max: m.best_f_max,
            termination,
        }),
    })
}

/// One run of argmin's solver from `from`, at most `budget` iterations; the iterations
/// are added to `iterations` as they happen (an error loses argmin's state, not them).
fn run_solver<O: Objective>(
    memo: &RefCell<Memo<'_, O>>,
    iterations: &Cell<u64>,
    params: &GradientParams,
    block: usize,
    from: Vec<f64>,
    budget: u64,
) -> Result<(TerminationStatus, Option<Vec<f64>>), ArgminError> {
    let f_tol = params.f_tol;
    // argmin's solvers are generic over the line search and L-BFGS's line-search problem
    // type is private, so each pair is spelled out
    macro_rules! exec {
        ($inner:expr) => {{
            let solver = Stopping {
                inner: $inner,
                f_tol,
                block,
                iterations,
            };
            Executor::new(Adapter(memo), solver)
                .configure(|s| s.param(from).max_iters(budget))
                .ctrlc(false)
                .run()
                .map(|mut r| (r.state.termination_status.clone(), r.state.take_param()))
        }};
    }
    macro_rules! lbfgs {
        ($memory:expr, $ls:expr) => {
            LBFGS::new($ls, $memory)
                .with_tolerance_grad(0.0)?
                .with_tolerance_cost(0.0)?
        };
    }
    macro_rules! cg {
        ($restart_iters:expr, $ls:expr) => {
            NonlinearConjugateGradient::new($ls, PolakRibierePlus::new())
                .restart_iters($restart_iters)
                .restart_orthogonality(0.1)
        };
    }
    match (params.method, params.line_search) {
        (GradientMethod::Lbfgs { memory }, LineSearchKind::MoreThuente) => {
            exec!(lbfgs!(memory, MoreThuenteLineSearch::new()))
        }
        (GradientMethod::Lbfgs { memory }, LineSearchKind::HagerZhang { epsilon }) => {
            exec!(lbfgs!(
                memory,
                HagerZhangLineSearch::new().with_epsilon(epsilon)?
            ))
        }
        (
            GradientMethod::Cg {
                restart_iters,
                initial_step,
            },
            LineSearchKind::MoreThuente,
        ) => {
            let mut ls = MoreThuenteLineSearch::new();
            LineSearch::initial_step_length(&mut ls, initial_step)?;
            exec!(cg!(restart_iters, ls))
        }
        (
            GradientMethod::Cg {
                restart_iters,
                initial_step,
            },
            LineSearchKind::HagerZhang { epsilon },
        ) => {
            let mut ls = HagerZhangLineSearch::new().with_epsilon(epsilon)?;
            LineSearch::initial_step_length(&mut ls, initial_step)?;
            exec!(cg!(restart_iters, ls))
        }
    }
}
