//! Contract tests of `amorph_fire::minimize_gradient` (argmin's L-BFGS and nonlinear CG
//! over an `Objective`).
//!
//! Guarantees checked here:
//! * both methods converge to the known minima of an anisotropic bowl, of Rosenbrock
//!   blocks and of a compressed Hertz chain, with `F_max < f_tol` at the returned `x`;
//! * the reported evaluations are the calls of `evaluate` (one per point: argmin's
//!   separate cost and gradient requests share one call);
//! * failures are errors carrying what was reached, with `x` left at the evaluated point
//!   of lowest energy: budget, non-finite objective; bad parameters are refused.

mod common;

use amorph_fire::{
    GradientError, GradientMethod, GradientParams, LineSearchKind, Objective, minimize_gradient,
};
use common::{Bowl, HertzChain, Rosenbrock, f_max_at};

const LBFGS: GradientMethod = GradientMethod::Lbfgs { memory: 8 };
const CG: GradientMethod = GradientMethod::Cg {
    restart_iters: 50,
    initial_step: 1e-3,
};

const HZ: LineSearchKind = LineSearchKind::HagerZhang { epsilon: 1e-6 };
const MT: LineSearchKind = LineSearchKind::MoreThuente;

fn params(method: GradientMethod) -> GradientParams {
    GradientParams {
        method,
        line_search: MT,
        f_tol: 1e-9,
        max_iters: 20_000,
    }
}

/// The classic start (−1.2, 1) in each of `blocks` Rosenbrock blocks.
fn rosenbrock_start(blocks: usize) -> Vec<f64> {
    [-1.2, 1.0].repeat(blocks)
}

/// Counts the calls of `evaluate`.
struct Counted<O> {
    inner: O,
    calls: u64,
}

impl<O: Objective> Objective for Counted<O> {
    fn block(&self) -> usize {
        self.inner.block()
    }
    fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
        self.calls += 1;
        self.inner.evaluate(x, f)
    }
}

#[test]
fn both_methods_reach_the_bowls_centre() {
    for (method, ls) in [(LBFGS, MT), (CG, MT), (LBFGS, HZ), (CG, HZ)] {
        let mut bowl = Bowl::anisotropic(40, 2);
        let mut x = vec![0.0; 40];
        let p = GradientParams {
            line_search: ls,
            ..params(method)
        };
        let rep = minimize_gradient(&mut bowl, &mut x, &p).unwrap();
        assert!(rep.converged && rep.f_max < 1e-9, "{method:?}: {rep:?}");
        let (_, fm) = f_max_at(&mut bowl, &x);
        assert!(fm < 1e-9, "{method:?}: F_max at the returned x is {fm}");
        // F_max < 1e-9 with stiffnesses ≥ 1 puts every coordinate within 1e-9 of c
        for (xi, ci) in x.iter().zip(&bowl.c) {
            assert!((xi - ci).abs() < 1e-9, "{method:?}: {xi} vs {ci}");
        }
    }
}

#[test]
fn both_methods_reach_the_rosenbrock_minimum() {
    for method in [LBFGS, CG] {
        let mut x = rosenbrock_start(6);
        let p = GradientParams {
            method: match method {
                GradientMethod::Cg { restart_iters, .. } => GradientMethod::Cg {
                    restart_iters,
                    initial_step: 1e-2,
                },
                m => m,
            },
            ..params(method)
        };
        let rep = minimize_gradient(&mut Rosenbrock, &mut x, &p).unwrap();
        assert!(rep.converged, "{method:?}: {rep:?}");
        for xi in &x {
            // the Hessian's smallest eigenvalue at (1, 1) is about 0.4
            assert!((xi - 1.0).abs() < 1e-8, "{method:?}: {xi}");
        }
    }
}

#[test]
fn both_methods_reach_the_hertz_chains_equilibrium() {
    for (method, ls) in [(LBFGS, MT), (CG, MT), (LBFGS, HZ), (CG, HZ)] {
        let mut chain = HertzChain::new();
        let exact = chain.minimum();
        // start from the exact minimum displaced by a smooth perturbation
        let mut x: Vec<f64> = exact
            .iter()
            .enumerate()
            .map(|(i, &v)| v + 0.003 * ((i as f64) * 1.3).sin())
            .collect();
        // f_tol 1e-7, not 1e-9: an energy-based line search needs the energy change of a
        // step (~F²/k ≈ 1e-18 at F = 1e-9) above the round-off of E (≈ 0.02 · 2e-16); at
        // 1e-9 it cannot see a decrease and stalls (measured: 20,000 iterations)
        let p = GradientParams {
            f_tol: 1e-7,
            line_search: ls,
            ..params(method)
        };
        let rep = minimize_gradient(&mut chain, &mut x, &p).unwrap();
        assert!(rep.converged, "{method:?}: {rep:?}");
        let err = x
            .iter()
            .zip(&exact)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // stiffnesses ≥ 10 (the trap): F_max < 1e-7 puts each coordinate within ~1e-8
        assert!(err < 1e-7, "{method:?}: max deviation {err:e}");
    }
}

#[test]
fn evaluations_are_the_calls_of_evaluate_one_per_point() {
    for (method, ls) in [(LBFGS, MT), (CG, MT), (LBFGS, HZ), (CG, HZ)] {
        let mut obj = Counted {
            inner: Bowl::anisotropic(30, 3),
            calls: 0,
        };
        let mut x = vec![0.5; 30];
        let p = GradientParams {
            line_search: ls,
            ..params(method)
        };
        let rep = minimize_gradient(&mut obj, &mut x, &p).unwrap();
        assert_eq!(rep.evaluations, obj.calls, "{method:?}");
        // at least the start and one point per iteration; a line search that asked for
        // cost and gradient separately, uncached, would need about twice as many
        assert!(rep.evaluations > rep.iterations, "{method:?}: {rep:?}");
        assert!(
            rep.evaluations <= 4 * rep.iterations + 2,
            "{method:?}: {} evaluations for {} iterations",
            rep.evaluations,
            rep.iterations
        );
    }
}

#[test]
fn an_exhausted_budget_is_an_error_leaving_the_lowest_point() {
    for method in [LBFGS, CG] {
        let mut x = rosenbrock_start(4);
        let p = GradientParams {
            max_iters: 3,
            ..params(method)
        };
        let err = minimize_gradient(&mut Rosenbrock, &mut x, &p).unwrap_err();
        let GradientError::NotConverged { report, .. } = err else {
            panic!("{method:?}: expected NotConverged, got {err:?}");
        };
        assert!(!report.converged && report.f_max >= 1e-9);
        assert!(
            report.termination.contains("iterations"),
            "{}",
            report.termination
        );
        // x is the point the report describes
        let (e, fm) = f_max_at(&mut Rosenbrock, &x);
        assert_eq!(e, report.energy, "{method:?}");
        assert_eq!(fm, report.f_max, "{method:?}");
        // and it went downhill from the start (E = 4 · 24.2)
        assert!(e < 4.0 * 24.2, "{method:?}: {e}");
    }
}

/// The bowl, with NaN forces once any coordinate passes 2.
struct Poisoned(Bowl);

impl Objective for Poisoned {
    fn block(&self) -> usize {
        2
    }
    fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
        let e = self.0.evaluate(x, f);
        if x.iter().any(|v| v.abs() > 2.0) {
            f[0] = f64::NAN;
        }
        e
    }
}

#[test]
fn a_non_finite_objective_is_an_error_not_a_result() {
    let mut bowl = Bowl::anisotropic(10, 2);
    bowl.c = vec![5.0; 10]; // the minimum lies in the poisoned region
    let mut obj = Poisoned(bowl);
    let mut x = vec![0.0; 10];
    let err = minimize_gradient(&mut obj, &mut x, &params(LBFGS)).unwrap_err();
    let GradientError::NotConverged { report, .. } = err else {
        panic!("expected NotConverged, got {err:?}");
    };
    assert!(
        report.termination.contains("non-finite"),
        "{}",
        report.termination
    );
    assert!(x.iter().all(|v| v.is_finite() && v.abs() <= 2.0), "{x:?}");
}

#[test]
fn bad_parameters_are_refused() {
    let mut x = vec![0.0; 4];
    let cases = [
        (GradientMethod::Lbfgs { memory: 0 }, 1e-6, "memory"),
        (
            GradientMethod::Cg {
                restart_iters: 0,
                initial_step: 1e-3,
            },
            1e-6,
            "restart_iters",
        ),
        (
            GradientMethod::Cg {
                restart_iters: 10,
                initial_step: -1.0,
            },
            1e-6,
            "initial_step",
        ),
        (LBFGS, f64::NAN, "f_tol"),
    ];
    let hz = GradientParams {
        line_search: LineSearchKind::HagerZhang { epsilon: -1.0 },
        ..params(LBFGS)
    };
    let err = minimize_gradient(&mut Bowl::anisotropic(4, 2), &mut x, &hz).unwrap_err();
    assert!(
        matches!(
            err,
            GradientError::InvalidParams {
                name: "epsilon",
                ..
            }
        ),
        "{err:?}"
    );
    for (method, f_tol, name) in cases {
        let p = GradientParams {
            method,
            line_search: MT,
            f_tol,
            max_iters: 10,
        };
        let err = minimize_gradient(&mut Bowl::anisotropic(4, 2), &mut x, &p).unwrap_err();
        assert!(
            matches!(err, GradientError::InvalidParams { name: n, .. } if n == name),
            "{err:?}"
        );
    }
}
