//! Contract tests of `amorph_fire::minimize`.
//!
//! Guarantees checked here:
//! * it converges to the known minimum of an anisotropic bowl, of Rosenbrock blocks and of
//!   a compressed 2D Hertz chain, with `F_max < f_tol` at the returned `x`;
//! * the fused, chunked implementation follows textbook FIRE 2.0 step by step;
//! * failures are reported, never silent: budget exhausted (with the F_max reached),
//!   NaN/inf energy or forces, bad parameters, stopped by the callback;
//! * `moved` is called once per position update, before the next evaluation;
//! * no block moves more than `max_displacement` in one step;
//! * x and the report are bitwise identical for 1, 2 and 3 rayon threads.

use std::ops::ControlFlow;

use amorph_fire::{
    AdaptiveDtMax, ChunkSums, Fire, FireError, FireParams, FireReport, FireState, FusedSums,
    Objective, StepInfo, minimize, minimize_with,
};
use proptest::prelude::*;

mod common;
use common::{Bowl, HertzChain, Rosenbrock, f_max_at};

fn bowl_params() -> FireParams {
    FireParams {
        dt_start: 0.005,
        dt_max: 0.05,
        dt_min: 1e-4,
        max_displacement: None,
        max_steps: 100_000,
        ..FireParams::default()
    }
}

// ---------------------------------------------------------------- convergence

#[test]
fn converges_on_anisotropic_bowl_to_known_minimum() {
    let mut bowl = Bowl::anisotropic(40, 2);
    let mut x = vec![0.0; 40];
    for (i, xi) in x.iter_mut().enumerate() {
        *xi = 2.0 * (i as f64 * 1.3).cos();
    }
    let r = minimize(&mut bowl, &mut x, &bowl_params()).expect("bowl must converge");
    assert!(r.converged && r.f_max < 1e-6);
    // |F_i| = k_i |x_i − c_i| ≤ F_max  ⇒  |x_i − c_i| < 1e-6 / k_i.
    for i in 0..x.len() {
        assert!(
            (x[i] - bowl.c[i]).abs() < 1e-6 / bowl.k[i],
            "coordinate {i}: {} vs {}",
            x[i],
            bowl.c[i]
        );
    }
    // The report describes the returned x.
    let (e, fm) = f_max_at(&mut bowl, &x);
    assert_eq!(r.energy.to_bits(), e.to_bits());
    assert_eq!(r.f_max.to_bits(), fm.to_bits());
    assert_eq!(r.evaluations, r.steps + 1);
}

#[test]
fn converges_on_rosenbrock_blocks() {
    let mut x = vec![-1.2, 1.0, 0.0, 0.0, 2.0, 3.0, 0.5, -0.5];
    let p = FireParams {
        dt_start: 0.005,
        dt_max: 0.03,
        dt_min: 1e-5,
        max_displacement: Some(0.1),
        max_steps: 200_000,
        ..FireParams::default()
    };
    let r = minimize(&mut Rosenbrock, &mut x, &p).expect("Rosenbrock must converge");
    assert!(r.f_max < 1e-6);
    // smallest Hessian eigenvalue at (1, 1) is ≈ 0.4: position error ≲ F_max / 0.4
    for (i, xi) in x.iter().enumerate() {
        assert!((xi - 1.0).abs() < 1e-5, "x[{i}] = {xi}");
    }
}

#[test]
fn converges_on_compressed_hertz_chain() {
    let mut chain = HertzChain::new();
    let xs = chain.minimum();
    let mut x: Vec<f64> = xs
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            if i % 2 == 0 {
                v + 0.02 * (1.3 * i as f64 + 0.4).sin()
            } else {
                0.03 * (2.1 * i as f64).cos()
            }
        })
        .collect();
    let p = FireParams {
        dt_start: 0.01,
        dt_max: 0.1,
        dt_min: 1e-4,
        ..FireParams::default()
    };
    let r = minimize(&mut chain, &mut x, &p).expect("chain must converge");
    assert!(r.f_max < 1e-6);
    // lowest chain mode ≈ 6 (contact stiffness 75): error ≲ √N · 1e-6 / 6
    for i in 0..x.len() {
        assert!(
            (x[i] - xs[i]).abs() < 2e-6,
            "coordinate {i}: {} vs {}",
            x[i],
            xs[i]
        );
    }
    let (_, fm) = f_max_at(&mut chain, &x);
    assert!(fm < 1e-6);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]
    /// Any diagonal bowl with stiffnesses in [1, 1000] converges to its centre.
    #[test]
    fn random_bowls_converge_to_centre(
        ks in proptest::collection::vec(1.0f64..1000.0, 2..24),
        x0 in -3.0f64..3.0,
    ) {
        let n = ks.len() / 2 * 2;
        let mut bowl = Bowl { k: ks[..n].to_vec(), c: (0..n).map(|i| 0.1 * i as f64).collect(), block: 2 };
        let mut x = vec![x0; n];
        let r = minimize(&mut bowl, &mut x, &bowl_params()).unwrap();
        prop_assert!(r.f_max < 1e-6);
        for i in 0..n {
            prop_assert!((x[i] - bowl.c[i]).abs() < 1e-6 / bowl.k[i]);
        }
    }
}

// ---------------------------------------------------------------- algorithm fidelity

/// Plain, unfused FIRE 2.0 (Guénolé et al. 2020, Alg. 2, semi-implicit Euler), written
/// independently of the crate's kernels, with the regional restart of
/// `FireParams::restart_region` (an uphill step zeroes and corrects only the regions of
/// that many blocks whose own F·v ≤ 0, and mixes as the global restart does). Returns x after `max_steps` steps (or at
/// convergence), dt, the uphill count and the number of regions that kept their velocity
/// on an uphill step.
fn reference_fire(obj: &mut dyn Objective, x: &mut [f64], p: &FireParams) -> (f64, u64, u64, u64) {
    let n = x.len();
    let b = obj.block();
    let mut v = vec![0.0; n];
    let mut f = vec![0.0; n];
    let (mut dt, mut alpha) = (p.dt_start, p.alpha_start);
    let (mut npos, mut uphill, mut kept) = (0u32, 0u64, 0u64);
    let region = p.restart_region.map_or(n, |r| (r as usize * b).min(n));
    for step in 0..p.max_steps {
        obj.evaluate(x, &mut f);
        let fmax = f
            .chunks(b)
            .map(|c| c.iter().map(|a| a * a).sum::<f64>().sqrt())
            .fold(0.0, f64::max);
        if fmax < p.f_tol {
            return (dt, step, uphill, kept);
        }
        let x_start = x.to_vec();
        let mut restart = false;
        let pw: f64 = f.iter().zip(&v).map(|(a, b)| a * b).sum();
        if pw > 0.0 {
            npos += 1;
            if npos > p.n_delay {
                dt = (dt * p.f_inc).min(p.dt_max);
                alpha *= p.f_alpha;
            }
        } else {
            npos = 0;
            uphill += 1;
            restart = true;
            if !(p.initial_delay && step + 1 < u64::from(p.n_delay)) {
                if dt * p.f_dec >= p.dt_min {
                    dt *= p.f_dec;
                }
                alpha = p.alpha_start;
            }
            for lo in (0..n).step_by(region) {
                let r = lo..(lo + region).min(n);
                let pr: f64 = r.clone().map(|i| f[i] * v[i]).sum();
                if p.restart_region.is_some() && pr > 0.0 {
                    kept += 1;
                    continue;
                }
                for i in r {
                    if p.uphill_correction {
                        x[i] -= 0.5 * dt * v[i];
                    }
                    v[i] = 0.0;
                }
            }
        }
        for i in 0..n {
            v[i] += dt * f[i];
        }
        let fnorm = f.iter().map(|a| a * a).sum::<f64>().sqrt();
        // the mixing's |v|: after a restart, that of v = dt F (the regions kept going
        // are not in it)
        let vn = if restart {
            dt * fnorm
        } else {
            v.iter().map(|a| a * a).sum::<f64>().sqrt()
        };
        for i in 0..n {
            v[i] = (1.0 - alpha) * v[i] + alpha * vn * f[i] / fnorm;
            x[i] += dt * v[i];
        }
        if let Some(cap) = p.max_displacement {
            for k in 0..n / b {
                let r = k * b..(k + 1) * b;
                let d = r
                    .clone()
                    .map(|i| (x[i] - x_start[i]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if d > cap {
                    for i in r {
                        x[i] = x_start[i] + (x[i] - x_start[i]) * cap / d;
                        v[i] *= cap / d;
                    }
                }
            }
        }
    }
    (dt, p.max_steps, uphill, kept)
}

/// The crate's FIRE is the textbook algorithm, step by step, with and without the
/// displacement cap, and with regional restarts of 1 and 2 blocks (the runs keep some
/// regions' velocities on uphill steps), or of more blocks than there are (FIRE 2.0's
/// global restart, to the bit).
#[test]
fn follows_textbook_fire2_step_by_step() {
    for (cap, region) in [
        (None, None),
        (Some(0.02), None),
        (None, Some(1)),
        (Some(0.02), Some(2)),
    ] {
        let start = vec![-1.2, 1.0, 0.0, 0.0, 2.0, 3.0, 0.5, -0.5, 1.5, 1.0];
        let p = FireParams {
            dt_start: 0.01,
            dt_max: 0.06,
            dt_min: 1e-5,
            n_delay: 5,
            max_displacement: cap,
            max_steps: 400,
            restart_region: region,
            ..FireParams::default()
        };
        let mut x_ref = start.clone();
        let (dt_ref, steps_ref, uphill_ref, kept) = reference_fire(&mut Rosenbrock, &mut x_ref, &p);
        assert_eq!(
            kept > 0,
            region.is_some(),
            "regional restarts must keep some regions going (cap {cap:?}, region {region:?})"
        );
        let mut x = start.clone();
        let r = match minimize(&mut Rosenbrock, &mut x, &p) {
            Err(FireError::NotConverged { report, .. }) => *report,
            other => panic!("expected NotConverged after 400 steps, got {other:?}"),
        };
        assert_eq!(r.steps, steps_ref);
        assert_eq!(r.uphill_steps, uphill_ref, "cap {cap:?}, region {region:?}");
        assert!(r.uphill_steps > 3, "the run must exercise restarts");
        if cap.is_some() {
            assert!(r.capped_moves > 0, "the run must exercise the cap");
        }
        assert!((r.dt_final - dt_ref).abs() <= 1e-12 * dt_ref);
        for i in 0..x.len() {
            assert!(
                (x[i] - x_ref[i]).abs() < 1e-9,
                "cap {cap:?}, region {region:?}, coordinate {i}: {} vs reference {}",
                x[i],
                x_ref[i]
            );
        }
    }
}

/// A region of at least every block is FIRE 2.0's global restart, to the bit; regions
/// of one block are a different run.
#[test]
fn one_region_is_the_global_restart_to_the_bit() {
    let start = vec![-1.2, 1.0, 0.0, 0.0, 2.0, 3.0, 0.5, -0.5, 1.5, 1.0];
    let run = |region| {
        let p = FireParams {
            dt_start: 0.01,
            dt_max: 0.06,
            n_delay: 5,
            max_steps: 300,
            max_displacement: Some(0.02),
            restart_region: region,
            ..FireParams::default()
        };
        let mut x = start.clone();
        let r = minimize(&mut Rosenbrock, &mut x, &p).unwrap_err();
        let r = r.report().unwrap().clone();
        assert!(r.uphill_steps > 3, "the run must exercise restarts");
        (x.iter().map(|a| a.to_bits()).collect::<Vec<_>>(), r)
    };
    let global = run(None);
    for region in [5, 6, u32::MAX] {
        assert_eq!(run(Some(region)), global, "region of {region} blocks");
    }
    assert_ne!(run(Some(1)).0, global.0);
}

// ---------------------------------------------------------------- failures are reported

#[test]
fn budget_exhausted_is_not_converged_with_f_max() {
    let mut bowl = Bowl::anisotropic(20, 2);
    let mut x = vec![1.0; 20];
    let p = FireParams {
        max_steps: 10,
        ..bowl_params()
    };
    let err = minimize(&mut bowl, &mut x, &p).unwrap_err();
    let FireError::NotConverged {
        steps,
        f_max,
        energy,
        ref report,
        ..
    } = err
    else {
        panic!("expected NotConverged, got {err:?}");
    };
    assert_eq!(steps, 10);
    assert!(!report.converged && report.steps == 10 && report.evaluations == 11);
    // F_max and energy are those of the configuration left in x.
    let (e, fm) = f_max_at(&mut bowl, &x);
    assert_eq!(f_max.to_bits(), fm.to_bits());
    assert_eq!(energy.to_bits(), e.to_bits());
    assert!(f_max > 1e-6);
    let msg = err.to_string();
    assert!(
        msg.contains("F_max") && msg.contains("10 steps") && msg.contains("max_steps"),
        "{msg}"
    );
}

#[test]
fn max_steps_zero_only_evaluates_the_start() {
    let mut x = vec![0.5; 4];
    let p = FireParams {
        max_steps: 0,
        ..bowl_params()
    };
    let err = minimize(&mut Bowl::anisotropic(4, 2), &mut x, &p).unwrap_err();
    assert!(matches!(err, FireError::NotConverged { steps: 0, .. }));
    assert_eq!(x, vec![0.5; 4]);
}

/// Bowl that turns a chosen quantity into `bad` at evaluation number `at`.
struct Poisoned {
    inner: Bowl,
    at: u64,
    calls: u64,
    bad: f64,
    in_force: Option<usize>,
}

impl Objective for Poisoned {
    fn block(&self) -> usize {
        2
    }
    fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
        let mut e = self.inner.evaluate(x, f);
        if self.calls == self.at {
            match self.in_force {
                Some(i) => f[i] = self.bad,
                None => e = self.bad,
            }
        }
        self.calls += 1;
        e
    }
}

#[test]
fn non_finite_energy_or_force_is_detected_at_its_step() {
    let cases = [
        (f64::NAN, None, "energy"),
        (f64::INFINITY, None, "energy"),
        // NaN in one component: max() would ignore it, the check must not.
        (f64::NAN, Some(13), "forces"),
        (f64::NEG_INFINITY, Some(0), "forces"),
    ];
    for (bad, in_force, what_expected) in cases {
        for at in [0u64, 7] {
            let mut obj = Poisoned {
                inner: Bowl::anisotropic(20, 2),
                at,
                calls: 0,
                bad,
                in_force,
            };
            let mut x = vec![1.0; 20];
            match minimize(&mut obj, &mut x, &bowl_params()) {
                Err(FireError::NonFinite { step, what, .. }) => {
                    assert_eq!(step, at);
                    assert_eq!(what, what_expected);
                }
                other => panic!("{bad} in {in_force:?} at {at}: got {other:?}"),
            }
            assert!(x.iter().all(|v| v.is_finite()));
        }
    }
}

#[test]
fn invalid_parameters_and_lengths_are_rejected() {
    let mut x = vec![0.0; 5];
    let err = minimize(&mut Bowl::anisotropic(5, 2), &mut x, &bowl_params()).unwrap_err();
    assert!(matches!(err, FireError::BadLength { len: 5, block: 2 }));
    let mut x = vec![0.0; 4];
    for (p, name) in [
        (
            FireParams {
                dt_start: -1.0,
                ..bowl_params()
            },
            "dt_start",
        ),
        (
            FireParams {
                dt_max: 1e-6,
                ..bowl_params()
            },
            "dt_max",
        ),
        (
            FireParams {
                f_dec: 1.0,
                ..bowl_params()
            },
            "f_dec",
        ),
        (
            FireParams {
                max_displacement: Some(0.0),
                ..bowl_params()
            },
            "max_displacement",
        ),
        (
            FireParams {
                f_tol: f64::NAN,
                ..bowl_params()
            },
            "f_tol",
        ),
        (
            FireParams {
                adaptive_dt_max: Some(AdaptiveDtMax {
                    fraction: 1.5,
                    ..AdaptiveDtMax::default()
                }),
                ..bowl_params()
            },
            "adaptive_dt_max.fraction",
        ),
        (
            FireParams {
                adaptive_dt_max: Some(AdaptiveDtMax {
                    ceiling: 1e-3,
                    ..AdaptiveDtMax::default()
                }),
                ..bowl_params()
            },
            "adaptive_dt_max.ceiling",
        ),
        (
            FireParams {
                restart_region: Some(0),
                ..bowl_params()
            },
            "restart_region",
        ),
        (
            FireParams {
                adaptive_dt_max: Some(AdaptiveDtMax {
                    every: 0,
                    ceiling: 1.0,
                    ..AdaptiveDtMax::default()
                }),
                ..bowl_params()
            },
            "adaptive_dt_max.every",
        ),
    ] {
        match minimize(&mut Bowl::anisotropic(4, 2), &mut x, &p) {
            Err(FireError::InvalidParams { name: n, .. }) => assert_eq!(n, name),
            other => panic!("{name}: {other:?}"),
        }
    }
    FireParams::default().validate().unwrap();
}

#[test]
fn callback_sees_every_evaluation_and_can_stop() {
    let mut seen: Vec<StepInfo> = Vec::new();
    let mut x = vec![1.0; 8];
    let r = minimize_with(&mut Bowl::anisotropic(8, 2), &mut x, &bowl_params(), |s| {
        seen.push(*s);
        ControlFlow::Continue(())
    })
    .unwrap();
    assert_eq!(seen.len() as u64, r.evaluations);
    assert!(seen.iter().enumerate().all(|(i, s)| s.step == i as u64));
    assert_eq!(seen.last().unwrap().f_max, r.f_max);

    let mut x = vec![1.0; 8];
    let err = minimize_with(&mut Bowl::anisotropic(8, 2), &mut x, &bowl_params(), |s| {
        if s.step == 5 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })
    .unwrap_err();
    assert!(
        matches!(err, FireError::Stopped { steps: 5, .. }),
        "{err:?}"
    );
}

/// Forces inconsistent with any energy (a pure rotation field): P ≤ 0 forever is
/// reported as Stalled instead of spinning until the budget ends.
#[test]
fn persistent_uphill_is_reported_as_stalled() {
    /// F = −v-like: the force always opposes the last move, so every step is uphill.
    struct Opposing {
        last: Vec<f64>,
    }
    impl Objective for Opposing {
        fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
            for i in 0..x.len() {
                let d = x[i] - self.last[i];
                f[i] = if d == 0.0 { 1.0 } else { -d.signum() };
            }
            self.last.copy_from_slice(x);
            0.0
        }
    }
    let mut x = vec![0.0; 3];
    let p = FireParams {
        n_neg_max: 50,
        max_steps: 10_000,
        ..bowl_params()
    };
    let err = minimize(&mut Opposing { last: vec![0.0; 3] }, &mut x, &p).unwrap_err();
    assert!(
        matches!(err, FireError::Stalled { uphill: 51, .. }),
        "{err:?}"
    );
}

// ---------------------------------------------------------------- hooks and caps

/// Records the call sequence: 'e' evaluate, 'm' moved, with the x each saw.
struct Recorder {
    inner: HertzChain,
    log: Vec<(char, Vec<f64>)>,
}

impl Objective for Recorder {
    fn block(&self) -> usize {
        2
    }
    fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
        self.log.push(('e', x.to_vec()));
        self.inner.evaluate(x, f)
    }
    fn moved(&mut self, x: &[f64]) {
        self.log.push(('m', x.to_vec()));
    }
}

#[test]
fn moved_is_called_once_per_update_before_the_next_evaluation() {
    let mut rec = Recorder {
        inner: HertzChain::new(),
        log: Vec::new(),
    };
    let mut x: Vec<f64> = rec
        .inner
        .minimum()
        .iter()
        .enumerate()
        .map(|(i, v)| v + 0.01 * (i as f64).sin())
        .collect();
    let p = FireParams {
        dt_start: 0.01,
        dt_max: 0.1,
        ..FireParams::default()
    };
    let r = minimize(&mut rec, &mut x, &p).unwrap();
    let kinds: String = rec.log.iter().map(|(c, _)| *c).collect();
    let expected: String = std::iter::once('e')
        .chain((0..r.steps).flat_map(|_| ['m', 'e']))
        .collect();
    assert_eq!(kinds, expected);
    for w in rec.log.windows(2) {
        if w[0].0 == 'm' {
            assert_eq!(
                w[0].1, w[1].1,
                "moved must see the x that is evaluated next"
            );
        } else {
            assert_ne!(w[0].1, w[1].1, "moved comes after a position update");
        }
    }
    assert_eq!(&rec.log.last().unwrap().1, &x);
}

fn largest_block_move(log: &[(char, Vec<f64>)]) -> f64 {
    let evals: Vec<&Vec<f64>> = log
        .iter()
        .filter(|(c, _)| *c == 'e')
        .map(|(_, x)| x)
        .collect();
    evals
        .windows(2)
        .flat_map(|w| {
            w[0].chunks(2)
                .zip(w[1].chunks(2))
                .map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt())
        })
        .fold(0.0, f64::max)
}

#[test]
fn displacement_cap_is_respected() {
    // A badly overlapped start: huge forces would throw disks far in one step.
    let start: Vec<f64> = HertzChain::new()
        .minimum()
        .iter()
        .enumerate()
        .map(|(i, v)| {
            if i % 2 == 0 {
                v * 0.75 + 1.2
            } else {
                0.05 * (i as f64).cos()
            }
        })
        .collect();
    let base = FireParams {
        dt_start: 0.05,
        dt_max: 0.2,
        max_steps: 3000,
        ..FireParams::default()
    };
    let run = |cap: Option<f64>| {
        let mut rec = Recorder {
            inner: HertzChain::new(),
            log: Vec::new(),
        };
        let mut x = start.clone();
        let p = FireParams {
            max_displacement: cap,
            ..base.clone()
        };
        let r: FireReport = match minimize(&mut rec, &mut x, &p) {
            Ok(r) => r,
            Err(e) => e.report().cloned().expect("a run report"),
        };
        (largest_block_move(&rec.log), r)
    };
    let cap = 0.01;
    let (free_move, _) = run(None);
    assert!(
        free_move > 5.0 * cap,
        "setup must make uncapped moves exceed the cap"
    );
    let (capped_move, r) = run(Some(cap));
    assert!(r.capped_moves > 0);
    assert!(
        capped_move <= cap * (1.0 + 1e-12),
        "moved {capped_move} > cap {cap}"
    );
    assert!(
        capped_move > 0.99 * cap,
        "the cap should bind, not over-restrict"
    );
}

// ---------------------------------------------------------------- determinism

/// Per-block anisotropic quartic well with block-dependent coefficients, so chunk sums
/// are sensitive to summation order.
struct QuarticField {
    a: Vec<f64>,
}

impl Objective for QuarticField {
    fn block(&self) -> usize {
        2
    }
    fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
        let mut e = 0.0;
        for (k, (xb, fb)) in x.chunks_exact(2).zip(f.chunks_exact_mut(2)).enumerate() {
            let a = self.a[k];
            let r2 = xb[0] * xb[0] + 3.0 * xb[1] * xb[1];
            e += 0.25 * a * r2 * r2 + 0.5 * xb[0] * xb[0];
            fb[0] = -a * r2 * xb[0] - xb[0];
            fb[1] = -3.0 * a * r2 * xb[1];
        }
        e
    }
}

/// A start and stiffnesses for [`QuarticField`] with `n` coordinates, and FIRE parameters
/// whose 300 steps go through uphill steps and capped moves.
fn quartic_run(n: usize) -> (Vec<f64>, Vec<f64>, FireParams) {
    let start: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin() * 1.5).collect();
    let a: Vec<f64> = (0..n / 2)
        .map(|k| 1.0 + (k as f64 * 0.11).cos().abs() * 50.0)
        .collect();
    let p = FireParams {
        dt_start: 0.002,
        dt_max: 0.02,
        max_steps: 300,
        max_displacement: Some(0.01),
        ..FireParams::default()
    };
    (start, a, p)
}

#[test]
fn bitwise_identical_for_any_thread_count() {
    let n = 40_000; // ≈ 10 chunks: the parallel path is taken
    let (start, a, p) = quartic_run(n);
    let global = same_bits_for_any_thread_count(&start, &a, &p);
    // regional restarts (regions of 3 and 7 blocks, the last one short): their own
    // runs, each the same for any thread count
    for region in [3, 7] {
        let p = FireParams {
            restart_region: Some(region),
            ..p.clone()
        };
        let x = same_bits_for_any_thread_count(&start, &a, &p);
        assert!(
            x != global,
            "regions of {region} blocks must change the run"
        );
    }
}

/// The bits of `x` after FIRE with `p` from `start`, checked equal for 1, 2 and 3 threads.
fn same_bits_for_any_thread_count(start: &[f64], a: &[f64], p: &FireParams) -> Vec<u64> {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut x = start.to_vec();
            let res = minimize(&mut QuarticField { a: a.to_vec() }, &mut x, p);
            (x, res)
        })
    };
    let (x1, r1) = run(1);
    let r1 = r1.unwrap_err();
    let rep = r1.report().unwrap();
    assert!(
        rep.uphill_steps > 1 && rep.capped_moves > 0,
        "exercise all paths: {rep:?}"
    );
    for threads in [2, 3] {
        let (x2, r2) = run(threads);
        assert!(
            x1.iter().zip(&x2).all(|(a, b)| a.to_bits() == b.to_bits()),
            "{threads} threads: x differs"
        );
        let r2 = r2.unwrap_err();
        let rep2 = r2.report().unwrap();
        assert_eq!(rep.energy.to_bits(), rep2.energy.to_bits());
        assert_eq!(rep.f_max.to_bits(), rep2.f_max.to_bits());
        assert_eq!(rep.dt_final.to_bits(), rep2.dt_final.to_bits());
        assert_eq!(rep, rep2);
    }
    x1.iter().map(|a| a.to_bits()).collect()
}

/// [`QuarticField`] with FIRE's sums fused into its evaluation: chunk by chunk, last
/// chunk first (the order an objective computes them in must not matter), or with one
/// chunk left out (`skip`).
struct FusedQuartic {
    inner: QuarticField,
    skip: Option<usize>,
    fused_calls: u64,
}

impl Objective for FusedQuartic {
    fn block(&self) -> usize {
        2
    }
    fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
        self.inner.evaluate(x, f)
    }
    fn evaluate_fused(
        &mut self,
        x: &[f64],
        f: &mut [f64],
        sums: FusedSums<'_>,
        out: &mut [ChunkSums],
    ) -> Option<f64> {
        self.fused_calls += 1;
        let e = self.inner.evaluate(x, f);
        let len = sums.chunk_len();
        assert_eq!(out.len(), sums.n_chunks());
        for c in (0..out.len()).rev().filter(|&c| Some(c) != self.skip) {
            out[c] = sums.sums(c, &f[c * len..((c + 1) * len).min(f.len())]);
        }
        Some(e)
    }
}

/// An objective that returns FIRE's sums with its forces runs bitwise the run of one
/// that does not, on every path of the loop (uphill steps, capped moves), for 1 and 2
/// threads; one that leaves a chunk out is stopped rather than run on stale sums.
#[test]
fn fused_sums_give_the_same_run_to_the_bit() {
    let n = 40_002; // not a whole number of chunks: a short last one
    let (start, a, p) = quartic_run(n);
    let mut x_plain = start.clone();
    let plain = minimize(&mut QuarticField { a: a.clone() }, &mut x_plain, &p).unwrap_err();
    let plain = plain.report().unwrap().clone();
    assert!(
        plain.uphill_steps > 1 && plain.capped_moves > 0,
        "{plain:?}"
    );
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut obj = FusedQuartic {
            inner: QuarticField { a: a.clone() },
            skip: None,
            fused_calls: 0,
        };
        let mut x = start.clone();
        let r = pool.install(|| minimize(&mut obj, &mut x, &p)).unwrap_err();
        assert_eq!(obj.fused_calls, plain.evaluations, "every evaluation fused");
        assert!(
            x.iter()
                .zip(&x_plain)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "{threads} threads: x differs"
        );
        assert_eq!(r.report().unwrap(), &plain, "{threads} threads");
    }
    let mut obj = FusedQuartic {
        inner: QuarticField { a },
        skip: Some(3),
        fused_calls: 0,
    };
    let mut x = start;
    let stopped = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        minimize(&mut obj, &mut x, &p)
    }));
    let msg = stopped.expect_err("a chunk without sums must stop the run");
    let msg = msg
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| msg.downcast_ref::<String>().cloned())
        .unwrap_or_default();
    assert!(msg.contains("without their sums"), "{msg}");
}

// ---------------------------------------------------------------- adaptive dt_max

/// A bowl that knows its curvature: the largest stiffness, or (`loose`) 3× it, as a
/// Gershgorin bound of a packing is.
struct KnownBowl {
    bowl: Bowl,
    loose: f64,
}

impl Objective for KnownBowl {
    fn block(&self) -> usize {
        self.bowl.block()
    }
    fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
        self.bowl.evaluate(x, f)
    }
    fn curvature_bound(&mut self, _x: &[f64]) -> Option<f64> {
        Some(self.loose * self.bowl.k.iter().fold(0.0, |m: f64, &k| m.max(k)))
    }
}

/// With the curvature bound, FIRE's step follows the stable step 2/√k_max instead of a
/// fixed dt_max set 20× below it: it reaches the same minimum in several times fewer
/// steps (about 450–520 against 1931), never takes a step above fraction · 2/√λ, and
/// without a bound (the default objective) it is the fixed-dt_max run bit for bit.
/// (Measured while writing it: at 0.7–0.9 of a tight bound FIRE restarts about 110
/// times and takes more steps than the fixed dt_max; hence the default fraction 0.5.)
#[test]
fn the_adaptive_dt_max_follows_the_curvature_and_keeps_the_minimum() {
    let k_max = 1000.0;
    let stable = 2.0 / f64::sqrt(k_max);
    let fixed = FireParams {
        dt_start: 1e-3,
        dt_max: stable / 20.0,
        ..bowl_params()
    };
    let adaptive = |fraction| FireParams {
        adaptive_dt_max: Some(AdaptiveDtMax {
            fraction,
            ceiling: 1.0,
            every: 10,
        }),
        ..fixed.clone()
    };
    let start = vec![0.0; 40];
    let run = |obj: &mut dyn Objective, p: &FireParams| {
        let mut x = start.clone();
        let mut dts = Vec::new();
        let r = minimize_with(obj, &mut x, p, |s: &StepInfo| {
            dts.push(s.dt);
            ControlFlow::Continue(())
        })
        .unwrap();
        (x, r, dts)
    };
    let bowl = || Bowl::anisotropic(40, 2);
    let (x0, r0, _) = run(&mut bowl(), &fixed);
    // no bound: the adaptive parameter changes nothing
    let (x1, r1, _) = run(&mut bowl(), &adaptive(0.9));
    assert_eq!((x0.clone(), r0.clone()), (x1, r1));
    for (loose, fraction) in [(1.0, 0.5), (1.0, 0.3), (3.0, 1.0), (3.0, 0.5)] {
        let mut obj = KnownBowl {
            bowl: bowl(),
            loose,
        };
        let (x, r, dts) = run(&mut obj, &adaptive(fraction));
        let cap = fraction * 2.0 / f64::sqrt(loose * k_max);
        assert!(
            dts.iter().all(|&dt| dt <= cap * (1.0 + 1e-12)),
            "a step above {cap}: {:?}",
            dts.iter().fold(0.0, |m: f64, &d| m.max(d))
        );
        assert!(
            r.steps * 3 < r0.steps,
            "bound ×{loose}, fraction {fraction}: {} steps against {} with the fixed dt_max",
            r.steps,
            r0.steps
        );
        for (a, b) in x.iter().zip(&obj.bowl.c) {
            assert!((a - b).abs() < 1e-6 / 1.0, "{a} against the minimum {b}");
        }
    }
}

/// A run without the adaptive step writes no trace of it into its parameters, so the
/// parameter files (and the identities) of earlier runs are unchanged.
#[test]
fn parameters_without_the_adaptive_step_serialise_as_before() {
    let json = serde_json::to_string(&FireParams::default()).unwrap();
    assert!(!json.contains("adaptive"), "{json}");
    assert!(!json.contains("restart_region"), "{json}");
    let back: FireParams = serde_json::from_str(&json).unwrap();
    assert_eq!(back, FireParams::default());
    for with in [
        FireParams {
            adaptive_dt_max: Some(AdaptiveDtMax::default()),
            ..FireParams::default()
        },
        FireParams {
            restart_region: Some(1024),
            ..FireParams::default()
        },
    ] {
        let back: FireParams =
            serde_json::from_str(&serde_json::to_string(&with).unwrap()).unwrap();
        assert_eq!(back, with);
    }
}

// ---------------------------------------------------------------- pause and resume

/// A run paused every 37 steps, its state serialised and a new run resumed from it each
/// time, ends bitwise where the uninterrupted run does, on every path of the loop
/// (restarts, capped moves, the adaptive step): the state carries everything.
#[test]
fn a_run_resumed_from_its_state_is_the_uninterrupted_run() {
    let n = 40_000;
    let start: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin() * 1.5).collect();
    let a: Vec<f64> = (0..n / 2)
        .map(|k| 1.0 + (k as f64 * 0.11).cos().abs() * 50.0)
        .collect();
    for adaptive in [
        None,
        Some(AdaptiveDtMax {
            fraction: 0.5,
            ceiling: 0.05,
            every: 10,
        }),
    ] {
        let p = FireParams {
            dt_start: 0.002,
            dt_max: 0.02,
            max_steps: 400,
            max_displacement: Some(0.01),
            adaptive_dt_max: adaptive,
            ..FireParams::default()
        };
        let obj = || KnownQuartic(QuarticField { a: a.clone() });
        let mut x0 = start.clone();
        let whole = minimize(&mut obj(), &mut x0, &p).unwrap_err();
        let whole = whole.report().unwrap().clone();
        assert!(
            whole.uphill_steps > 1 && whole.capped_moves > 0,
            "{whole:?}"
        );

        let mut x = start.clone();
        let mut state: Option<FireState> = None;
        let mut pauses = 0;
        let last = loop {
            let mut fire = match state.take() {
                None => Fire::new(&p, n),
                Some(s) => {
                    // through its binary form, as a checkpoint file holds it (CBOR keeps
                    // every bit of a float; serde_json's default parser does not)
                    let mut bytes = Vec::new();
                    ciborium::into_writer(&s, &mut bytes).unwrap();
                    Fire::resume(&p, ciborium::from_reader(&bytes[..]).unwrap()).unwrap()
                }
            };
            let mut seen = 0;
            let r = fire.run(&mut obj(), &mut x, |_| {
                seen += 1;
                if seen > 37 {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
                }
            });
            match r {
                Err(FireError::Stopped { .. }) => {
                    pauses += 1;
                    state = Some(fire.state().clone());
                }
                other => break other,
            }
        };
        assert!(pauses >= 10, "{pauses} pauses");
        let last = last.unwrap_err();
        assert_eq!(last.report().unwrap(), &whole, "adaptive {adaptive:?}");
        assert!(
            x.iter().zip(&x0).all(|(a, b)| a.to_bits() == b.to_bits()),
            "x differs"
        );
    }
}

/// [`QuarticField`] with a curvature bound, so that the adaptive step takes part.
struct KnownQuartic(QuarticField);

impl Objective for KnownQuartic {
    fn block(&self) -> usize {
        2
    }
    fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
        self.0.evaluate(x, f)
    }
    fn curvature_bound(&mut self, x: &[f64]) -> Option<f64> {
        // a crude bound that moves with x: 3 a r² + 1 at the largest block
        let m = x
            .chunks_exact(2)
            .zip(&self.0.a)
            .map(|(b, &a)| 3.0 * a * (b[0] * b[0] + 3.0 * b[1] * b[1]) * 3.0 + 1.0)
            .fold(0.0, f64::max);
        Some(m)
    }
}

/// A state that cannot belong to a run is refused with the field it got wrong.
#[test]
fn a_damaged_state_is_refused_naming_the_field() {
    let p = bowl_params();
    let good = Fire::new(&p, 4).state().clone();
    for (state, field) in [
        (
            FireState {
                dt: f64::NAN,
                ..good.clone()
            },
            "state.dt",
        ),
        (
            FireState {
                dt_max: 0.0,
                ..good.clone()
            },
            "state.dt",
        ),
        (
            FireState {
                alpha: 1.5,
                ..good.clone()
            },
            "state.alpha",
        ),
        (
            FireState {
                v: vec![0.0, f64::INFINITY, 0.0, 0.0],
                ..good.clone()
            },
            "state.v",
        ),
    ] {
        match Fire::resume(&p, state) {
            Err(FireError::InvalidParams { name, .. }) => assert_eq!(name, field),
            other => panic!("{field}: {:?}", other.err()),
        }
    }
    // a state of 4 coordinates does not run on 6
    let mut fire = Fire::resume(&p, good).unwrap();
    let e = fire.run(&mut Bowl::anisotropic(6, 2), &mut [0.0; 6], |_| {
        ControlFlow::Continue(())
    });
    assert!(
        matches!(
            e,
            Err(FireError::InvalidParams {
                name: "state.v",
                ..
            })
        ),
        "{e:?}"
    );
}
