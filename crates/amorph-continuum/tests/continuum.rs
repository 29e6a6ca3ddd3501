//! Contract tests of amorph-continuum.
//!
//! Guarantees checked here: the Bessel solution satisfies its boundary conditions to
//! round-off and the ODE to finite-difference accuracy; it agrees with the independent
//! collocation solver to 1e-8 (relative to the field's maximum) over the stated parameter
//! range and all boundary-condition types; the limits κ → 0, κo → 0, s → −s and linearity
//! in d0 hold; singular cases give an error, never NaN; and the fit recovers known
//! parameters within its reported uncertainties, calibrated over many noise seeds.

use amorph_continuum::*;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

fn params(ke: f64, ko: f64, s: i32, lambda: f64) -> Params {
    Params {
        kappa_e: ke,
        kappa_o: ko,
        chirality: Chirality::from_sign(s).unwrap(),
        lambda,
    }
}

fn radii(g: &Geometry, n: usize) -> Vec<f64> {
    // quadratic spacing: dense near r_in, where boundary layers live
    (0..n)
        .map(|i| g.r_in + (g.r_out - g.r_in) * (i as f64 / (n - 1) as f64).powi(2))
        .chain((0..n).map(|i| g.r_out - (g.r_out - g.r_in) * (i as f64 / (n - 1) as f64).powi(2)))
        .collect()
}

/// max |a − b| over both components / max |a|, on a grid of radii.
fn field_diff(a: &dyn Fn(f64) -> Point, b: &dyn Fn(f64) -> Point, g: &Geometry) -> f64 {
    let (mut d, mut m) = (0.0f64, 0.0f64);
    for r in radii(g, 200) {
        let (pa, pb) = (a(r), b(r));
        d = d
            .max((pa.d_r - pb.d_r).abs())
            .max((pa.d_theta - pb.d_theta).abs());
        m = m.max(pa.d_r.abs()).max(pa.d_theta.abs());
    }
    d / m
}

fn bc_strategy() -> impl Strategy<Value = Bc> {
    (0usize..4).prop_map(|i| Bc::all()[i])
}

/// The stated range: κ ≤ 1, λ̃ ∈ (−0.9, 20), r_in ∈ [0.3, 5], r_out up to 500.
fn case_strategy(r_out_max: f64) -> impl Strategy<Value = (Params, Geometry, Bc)> {
    (
        0.0..1.0f64,
        0.0..1.0f64,
        prop::bool::ANY,
        -0.9..20.0f64,
        0.3..5.0f64,
        0.0..1.0f64,
        -1.0..1.0f64,
        bc_strategy(),
    )
        .prop_map(move |(ke, ko, neg, l, ri, t, d0, bc)| {
            let r_out = ri + 1.0 + t * (r_out_max - ri - 1.0);
            let d0 = if d0.abs() < 1e-3 { 0.1 } else { d0 };
            (
                params(ke, ko, if neg { -1 } else { 1 }, l),
                Geometry {
                    r_in: ri,
                    r_out,
                    d0,
                },
                bc,
            )
        })
}

fn theta_bc_value(p: &Point, bc: ThetaBc) -> f64 {
    match bc {
        ThetaBc::Dirichlet => p.d_theta,
        ThetaBc::Free => p.sigma_rt,
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// d_r(r_in) = d0, d_r(r_out) = 0 and the tangential condition hold to round-off
    /// (scaled by the condition number), and the field is real to round-off.
    #[test]
    fn boundary_conditions_hold((p, g, bc) in case_strategy(500.0)) {
        let sol = match Solution::new(&p, &g, bc) {
            Err(ContinuumError::Resonance { .. }) => return Err(TestCaseError::reject("resonance")),
            other => other.unwrap(),
        };
        let tol = 1e-13 * sol.condition().max(10.0);
        let (pi, po) = (sol.eval(g.r_in), sol.eval(g.r_out));
        let scale = g.d0.abs();
        prop_assert!((pi.d_r - g.d0).abs() <= tol * scale, "d_r(r_in) = {} vs {}", pi.d_r, g.d0);
        prop_assert!(po.d_r.abs() <= tol * scale, "d_r(r_out) = {}", po.d_r);
        // σ_rθ has units 1/length: compare r σ_rθ with the displacement scale.
        let ti = theta_bc_value(&pi, bc.inner) * if bc.inner == ThetaBc::Free { g.r_in } else { 1.0 };
        let to = theta_bc_value(&po, bc.outer) * if bc.outer == ThetaBc::Free { g.r_out } else { 1.0 };
        prop_assert!(ti.abs() <= tol * scale * 10.0, "inner θ condition residue {ti}");
        prop_assert!(to.abs() <= tol * scale * 10.0, "outer θ condition residue {to}");
        prop_assert!(sol.imag_residue() < 1e-10, "imaginary residue {}", sol.imag_residue());
    }

    /// The ODE residual, with d'' from central differences of the returned d', is small.
    #[test]
    fn ode_residual_small((p, g, bc) in case_strategy(100.0), t in 0.05..0.95f64) {
        let sol = match Solution::new(&p, &g, bc) {
            Err(ContinuumError::Resonance { .. }) => return Err(TestCaseError::reject("resonance")),
            other => other.unwrap(),
        };
        prop_assume!(sol.condition() < 1e6);
        let r = g.r_in + t * (g.r_out - g.r_in);
        let h = 1e-4 * r.min(1.0 / (p.kappa_e + p.kappa_o + 1e-3));
        let (a, c, b) = (sol.eval(r - h), sol.eval(r), sol.eval(r + h));
        let ddr = (b.dd_r - a.dd_r) / (2.0 * h);
        let ddt = (b.dd_theta - a.dd_theta) / (2.0 * h);
        let l2 = p.lambda + 2.0;
        let ke2 = p.kappa_e.powi(2);
        let odd = p.chirality.sign() * p.kappa_o.powi(2);
        let br = ddr + c.dd_r / r - c.d_r / (r * r);
        let bt = ddt + c.dd_theta / r - c.d_theta / (r * r);
        let res_r = l2 * br + ke2 * c.d_r - odd * c.d_theta;
        let res_t = bt + ke2 * c.d_theta + odd * c.d_r;
        // scale: the size of the individual terms, and the field's global size
        let mut scale = (l2 * ddr.abs()) + (l2 * c.dd_r / r).abs() + (l2 * c.d_r / (r * r)).abs()
            + ddt.abs() + (c.dd_theta / r).abs() + (c.d_theta / (r * r)).abs()
            + (ke2 + odd.abs()) * (c.d_r.abs() + c.d_theta.abs());
        scale = scale.max(1e-3 * g.d0.abs() / (r * r));
        prop_assert!(res_r.abs() <= 1e-5 * scale, "radial residual {res_r} (scale {scale})");
        prop_assert!(res_t.abs() <= 1e-5 * scale, "tangential residual {res_t} (scale {scale})");
    }

    /// Flipping the chirality flips d_θ and leaves d_r unchanged.
    #[test]
    fn chirality_flip((p, g, bc) in case_strategy(300.0)) {
        let flipped = Params { chirality: p.chirality.flipped(), ..p };
        let (Ok(a), Ok(b)) = (Solution::new(&p, &g, bc), Solution::new(&flipped, &g, bc)) else {
            return Err(TestCaseError::reject("resonance"));
        };
        let tol = 1e-13 * a.condition().max(10.0);
        for r in radii(&g, 20) {
            let (pa, pb) = (a.eval(r), b.eval(r));
            prop_assert!((pa.d_r - pb.d_r).abs() <= tol * g.d0.abs(), "d_r at {r}: {} vs {}", pa.d_r, pb.d_r);
            prop_assert!((pa.d_theta + pb.d_theta).abs() <= tol * g.d0.abs(), "d_θ at {r}: {} vs {}", pa.d_theta, pb.d_theta);
        }
    }

    /// The solution is linear in d0.
    #[test]
    fn linear_in_d0((p, g, bc) in case_strategy(300.0), factor in -5.0..5.0f64) {
        let g2 = Geometry { d0: g.d0 * factor, ..g };
        let (Ok(a), Ok(b)) = (Solution::new(&p, &g, bc), Solution::new(&p, &g2, bc)) else {
            return Err(TestCaseError::reject("resonance"));
        };
        let tol = 1e-13 * a.condition().max(10.0) * g.d0.abs() * factor.abs().max(1.0);
        for r in radii(&g, 20) {
            let (pa, pb) = (a.eval(r), b.eval(r));
            prop_assert!((factor * pa.d_r - pb.d_r).abs() <= tol);
            prop_assert!((factor * pa.d_theta - pb.d_theta).abs() <= tol);
            prop_assert!((factor * pa.sigma_rr - pb.sigma_rr).abs() <= tol * 10.0);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]

    /// Bessel solution = collocation solution to ~1e-8 relative over the stated range and
    /// every boundary-condition type (collocation is slow at r_out = 500, hence 40 cases).
    /// Tolerance 3e-8: the worst case found so far is 1.3e-8 (κe = 0.91, κo = 0.82,
    /// λ̃ = 14.8, r_in = 2.72, r_out = 250.6, Dirichlet/Dirichlet), where raising the
    /// collocation degree does not shrink the difference.
    #[test]
    fn bessel_matches_collocation((p, g, bc) in case_strategy(500.0)) {
        let sol = match Solution::new(&p, &g, bc) {
            Err(ContinuumError::Resonance { .. }) => return Err(TestCaseError::reject("resonance")),
            other => other.unwrap(),
        };
        // Near a resonance both solvers lose cond × eps; the claim is for healthy cases.
        prop_assume!(sol.condition() < 1e5);
        let col = CollocationSolution::new(&p, &g, bc).unwrap();
        let d = field_diff(&|r| sol.eval(r), &|r| col.eval(r), &g);
        prop_assert!(d < 3e-8, "relative difference {d:.3e} for {p:?} {g:?} {bc:?}");
    }
}

/// Fixed cases at the corners of the range (large |Im √μ| r, small r_in, both BC types).
#[test]
fn bessel_matches_collocation_at_corners() {
    let cases = [
        (1.0, 1.0, 1, 0.0, 0.3, 500.0),
        (1.0, 0.2, -1, 10.0, 0.3, 500.0),
        (0.0, 1.0, 1, -0.9, 5.0, 500.0),
        (0.05, 0.086, -1, 0.5, 0.65, 172.0),
        (1e-3, 1e-3, 1, 1.0, 0.65, 30.0),
        (0.2, 0.0, 1, 3.0, 0.3, 400.0),
    ];
    let mut worst: f64 = 0.0;
    for (ke, ko, s, l, ri, ro) in cases {
        let p = params(ke, ko, s, l);
        let g = Geometry {
            r_in: ri,
            r_out: ro,
            d0: 0.1625,
        };
        for bc in Bc::all() {
            let sol = Solution::new(&p, &g, bc).unwrap();
            let col = CollocationSolution::new(&p, &g, bc).unwrap();
            let d = field_diff(&|r| sol.eval(r), &|r| col.eval(r), &g);
            // derivatives too: σ_rr at the inner wall (what the μ estimate uses)
            let (a, b) = (sol.eval(ri).sigma_rr, col.eval(ri).sigma_rr);
            assert!(
                (a - b).abs() < 1e-8 * a.abs().max(1e-3),
                "σ_rr(r_in): {a} vs {b}"
            );
            assert!(d < 1e-8, "{p:?} {g:?} {bc:?}: {d:.3e}");
            worst = worst.max(d);
        }
    }
    eprintln!("worst Bessel–collocation relative difference at the corners: {worst:.2e}");
}

/// κ → 0 recovers Eq. 2 continuously (deviation ∝ κ²) whenever one wall grips (Dirichlet);
/// with two free walls d_r still tends to Eq. 2, but d_θ tends to a rigid rotation C r whose
/// C is fixed by torque balance (see `free_walls_torque_balance`), not to 0.
#[test]
fn elastic_limit_is_continuous() {
    let g = Geometry {
        r_in: 0.65,
        r_out: 100.0,
        d0: 0.1,
    };
    for bc in Bc::all() {
        let exact = Solution::new(&Params::default(), &g, bc).unwrap();
        assert_eq!(exact.method(), Method::Elastic);
        for r in radii(&g, 10) {
            assert!((exact.eval(r).d_r - elastic_d_r(&g, r)).abs() < 1e-15);
            assert_eq!(exact.eval(r).d_theta, 0.0);
        }
        let free_free = bc == Bc::both(ThetaBc::Free);
        let mut prev = f64::INFINITY;
        // With a gripping wall the odd torque is taken by the wall only once
        // κe² r_out⁴ ≪ 8 r_in² (κ ≪ 2e-4 here); from there on the deviation is ∝ κ².
        // With two free walls the rigid rotation is a near-null mode (condition ∝ 1/(κ r_out)²),
        // so the approach is followed down to κ r_out = 1e-3 only.
        let ks: &[f64] = if free_free {
            &[1e-2, 1e-3, 1e-4, 1e-5]
        } else {
            &[1e-5, 1e-6, 1e-7, 1e-8]
        };
        for &k in ks {
            let sol = Solution::new(&params(k, k, -1, 2.0), &g, bc).unwrap();
            let dev = if free_free {
                // radial component only
                radii(&g, 100)
                    .iter()
                    .map(|&r| (sol.eval(r).d_r - elastic_d_r(&g, r)).abs())
                    .fold(0.0, f64::max)
                    / g.d0
            } else {
                field_diff(&|r| sol.eval(r), &|r| exact.eval(r), &g)
            };
            // each decade must shrink the deviation by ≳ 50 (∝ κ²)
            assert!(
                dev < prev / 50.0 || dev < 1e-10,
                "{bc:?} κ = {k}: deviation {dev:.3e} (previous {prev:.3e})"
            );
            prev = dev;
        }
        assert!(
            prev < 1e-8,
            "{bc:?}: smallest κ still deviates by {prev:.3e}"
        );
    }
}

/// Two traction-free walls exert no torque, so the body force must have none:
/// ∫ r² (Γd)_θ dr = ∫ r² (s κo² d_r + κe² d_θ) dr = 0 (integral of r² × the θ equation,
/// ∫ r² B d_θ dr = [r² σ_rθ] = 0). Checked by Simpson quadrature of the solution.
#[test]
fn free_walls_torque_balance() {
    let g = Geometry {
        r_in: 0.65,
        r_out: 40.0,
        d0: 0.1,
    };
    for (ke, ko, s, l) in [
        (0.07, 0.12, 1, 1.0),
        (0.3, 0.1, -1, 5.0),
        (1e-3, 1e-3, 1, 0.0),
        (0.0, 0.2, 1, 2.0),
    ] {
        let sol = Solution::new(&params(ke, ko, s, l), &g, Bc::both(ThetaBc::Free)).unwrap();
        let n = 4000;
        let h = (g.r_out - g.r_in) / n as f64;
        let (mut torque, mut abs) = (0.0, 0.0);
        for i in 0..=n {
            let r = g.r_in + i as f64 * h;
            let w = if i == 0 || i == n {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            let p = sol.eval(r);
            torque += w * r * r * p.body_force_theta;
            abs += w * r * r * (p.body_force_theta.abs() + (ke * ke * p.d_r).abs());
        }
        assert!(
            torque.abs() < 1e-8 * abs,
            "({ke}, {ko}): torque {torque:.3e} vs scale {abs:.3e}"
        );
    }
}

/// κo → 0 gives d_θ → 0 (∝ κo²) and d_r → the even-screening solution; κo = 0 is exact.
#[test]
fn odd_limit() {
    let g = Geometry {
        r_in: 0.65,
        r_out: 60.0,
        d0: 0.1,
    };
    for bc in Bc::all() {
        let even = Solution::new(&params(0.1, 0.0, 1, 1.0), &g, bc).unwrap();
        assert_eq!(even.method(), Method::EvenOnly);
        for r in radii(&g, 10) {
            assert_eq!(even.eval(r).d_theta, 0.0);
        }
        let mut prev = f64::INFINITY;
        let mut prev_dr = f64::INFINITY;
        for ko in [3e-2, 3e-3, 3e-4, 3e-5] {
            let sol = Solution::new(&params(0.1, ko, 1, 1.0), &g, bc).unwrap();
            let dth = radii(&g, 50)
                .iter()
                .map(|&r| sol.eval(r).d_theta.abs())
                .fold(0.0, f64::max);
            let ddr = field_diff(&|r| sol.eval(r), &|r| even.eval(r), &g);
            assert!(
                dth < prev / 50.0,
                "{bc:?} κo = {ko}: max|d_θ| = {dth:.3e} vs {prev:.3e}"
            );
            // the d_r correction vanishes at least like κo²
            assert!(
                ddr < prev_dr / 50.0 || ddr < 1e-12,
                "{bc:?} κo = {ko}: d_r deviation {ddr:.3e} vs {prev_dr:.3e}"
            );
            prev = dth;
            prev_dr = ddr;
        }
    }
}

/// At μ₊ = μ₋ (discriminant zero) the degenerate construction is used; on both sides of
/// the switch to the eigenbasis (relative perturbations of κo from 1e-10 to 1e-2) the
/// solution agrees with the collocation solution, so the limit is correct and continuous.
#[test]
fn degenerate_eigenvalues() {
    let g = Geometry {
        r_in: 0.65,
        r_out: 25.0,
        d0: 0.1,
    };
    for (ke, lambda) in [(0.2f64, 1.0f64), (0.5, 8.0)] {
        let l = lambda + 2.0;
        // Δ = κe⁴ (1/L − 1)² − 4 κo⁴ / L = 0
        let ko = (l.sqrt() * ke * ke * (1.0 - 1.0 / l) / 2.0).sqrt();
        for bc in Bc::all() {
            let mut methods = Vec::new();
            for rel in [
                0.0, 1e-10, -1e-10, 1e-7, -1e-7, 1e-5, -1e-5, 1e-3, -1e-3, 1e-2, -1e-2,
            ] {
                let p = params(ke, ko * (1.0 + rel), 1, lambda);
                let sol = Solution::new(&p, &g, bc).unwrap();
                let col = CollocationSolution::new(&p, &g, bc).unwrap();
                let d = field_diff(&|r| sol.eval(r), &|r| col.eval(r), &g);
                assert!(
                    d < 1e-8,
                    "{bc:?} rel {rel}: {:?} vs collocation {d:.3e}",
                    sol.method()
                );
                methods.push(sol.method());
            }
            assert_eq!(methods[0], Method::Degenerate);
            assert!(methods.contains(&Method::Eigen));
        }
    }
}

/// Near a Dirichlet eigenvalue of the annulus (real μ) the result is a Resonance error or
/// a finite value, never NaN; at the pole itself it is an error.
#[test]
fn resonance_is_an_error_or_finite() {
    let g = Geometry {
        r_in: 1.0,
        r_out: 11.0,
        d0: 0.1,
    };
    for (ko, bc) in [
        (0.0, Bc::both(ThetaBc::Dirichlet)),
        (0.01, Bc::both(ThetaBc::Dirichlet)),
    ] {
        let f = |ke: f64| Solution::new(&params(ke, ko, 1, 0.0), &g, bc).map(|s| s.eval(6.0).d_r);
        // find a sign change of d_r(6) through a pole (|d_r| large on both sides)
        let (mut a, mut b) = (0.45, 0.55);
        let n = 200;
        let mut found = false;
        for i in 0..n {
            let (x0, x1) = (
                a + (b - a) * i as f64 / n as f64,
                a + (b - a) * (i + 1) as f64 / n as f64,
            );
            if let (Ok(y0), Ok(y1)) = (f(x0), f(x1)) {
                if y0.signum() != y1.signum() && y0.abs().max(y1.abs()) > 5.0 * g.d0 {
                    (a, b) = (x0, x1);
                    found = true;
                    break;
                }
            }
        }
        assert!(found, "κo = {ko}: no pole found in the scan");
        let mut hit_error = false;
        for _ in 0..80 {
            let m = 0.5 * (a + b);
            match f(m) {
                Err(ContinuumError::Resonance { .. }) => {
                    hit_error = true;
                    break;
                }
                Err(e) => panic!("unexpected error {e}"),
                Ok(y) => {
                    assert!(y.is_finite(), "NaN near the resonance at κe = {m}");
                    let ya = f(a).unwrap();
                    if ya.signum() == y.signum() {
                        a = m
                    } else {
                        b = m
                    }
                }
            }
        }
        assert!(
            hit_error,
            "κo = {ko}: bisection onto the pole never reported a resonance"
        );
    }
}

/// Bad input gets an error naming the problem.
#[test]
fn bad_input_is_rejected() {
    let g = Geometry {
        r_in: 0.65,
        r_out: 30.0,
        d0: 0.1,
    };
    let e = Solution::new(&params(0.1, 0.1, 1, -1.0), &g, Bc::default()).unwrap_err();
    assert!(e.to_string().contains("lambda"), "{e}");
    let e = Solution::new(&params(-0.1, 0.1, 1, 1.0), &g, Bc::default()).unwrap_err();
    assert!(e.to_string().contains("kappa_e"), "{e}");
    let bad = Geometry { r_out: 0.5, ..g };
    let e = Solution::new(&params(0.1, 0.1, 1, 1.0), &bad, Bc::default()).unwrap_err();
    assert!(e.to_string().contains("r_out"), "{e}");
    assert!(Chirality::from_sign(0).is_err());
    let sol = Solution::new(&params(0.1, 0.1, 1, 1.0), &g, Bc::default()).unwrap();
    assert!(matches!(
        sol.try_eval(40.0),
        Err(ContinuumError::OutOfDomain { .. })
    ));
}

// ---------------------------------------------------------------------------------------
// Fitting

fn gauss(rng: &mut Pcg64) -> f64 {
    let (a, b): (f64, f64) = (rng.random(), rng.random());
    (-2.0 * (1.0 - a).ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
}

/// A synthetic profile of `n` bins from `sol` with Gaussian noise of standard deviation
/// `noise` on both components (and that value as the reported standard error).
fn synth(sol: &Solution, g: &Geometry, n: usize, noise: f64, rng: &mut Pcg64) -> Profile {
    let mut p = Profile::default();
    for i in 0..n {
        let r = g.r_in + (g.r_out - g.r_in) * (i as f64 + 0.5) / n as f64;
        let (dr, dt) = sol.displacement(r);
        p.r.push(r);
        p.d_r.push(dr + noise * gauss(rng));
        p.d_theta.push(dt + noise * gauss(rng));
        p.err_r.push(noise);
        p.err_theta.push(noise);
        p.count.push(40);
    }
    p
}

/// Calibration: over 16 noise seeds (noise 1e-3 on d0 = 0.1, 60 bins, paper-like κ), the
/// fitted parameters lie within 2 reported σ of the truth in ≥ 80 % of the fits (95 %
/// expected) for each parameter, the pulls have RMS in [0.5, 1.6], χ²/dof is near 1, the
/// chirality is recovered, and screening is detected.
#[test]
fn fit_recovers_parameters_calibrated() {
    let truth = params(0.07, 0.12, -1, 1.5);
    let g = Geometry {
        r_in: 0.65,
        r_out: 40.0,
        d0: 0.1,
    };
    let bc = Bc::both(ThetaBc::Free);
    let sol = Solution::new(&truth, &g, bc).unwrap();
    let opts = FitOptions {
        bc: BcChoice::Fixed(bc),
        ..FitOptions::default()
    };
    let seeds = 16;
    let mut within = [0usize; 3];
    let mut pull2 = [0.0f64; 3];
    for seed in 0..seeds {
        let mut rng = Pcg64::seed_from_u64(1000 + seed);
        let prof = synth(&sol, &g, 60, 1e-3, &mut rng);
        let f = fit(&prof, &g, &opts).unwrap();
        assert_eq!(f.chirality, Chirality::Negative, "seed {seed}: chirality");
        assert!(f.screening_needed, "seed {seed}: screening not detected");
        assert!(
            f.chi2_dof < 1.6 && f.chi2_dof > 0.5,
            "seed {seed}: χ²/dof = {}",
            f.chi2_dof
        );
        assert!(f.elastic_chi2_dof > f.chi2_dof);
        let est = [f.kappa_e, f.kappa_o, f.lambda];
        let tru = [truth.kappa_e, truth.kappa_o, truth.lambda];
        let err = [f.kappa_e_err, f.kappa_o_err, f.lambda_err];
        for k in 0..3 {
            let e =
                err[k].unwrap_or_else(|| panic!("seed {seed}: parameter {k} has no uncertainty"));
            let pull = (est[k] - tru[k]) / e;
            pull2[k] += pull * pull;
            if pull.abs() <= 2.0 {
                within[k] += 1;
            }
        }
    }
    for k in 0..3 {
        let rms = (pull2[k] / seeds as f64).sqrt();
        assert!(
            within[k] * 10 >= seeds as usize * 8,
            "parameter {k}: only {}/{seeds} within 2σ",
            within[k]
        );
        assert!(
            (0.5..1.6).contains(&rms),
            "parameter {k}: pull RMS {rms:.2}"
        );
    }
}

/// A pure elastic profile (Eq. 2, d_θ = 0, plus noise) is reported as not needing
/// screening, over 10 seeds.
#[test]
fn elastic_profile_needs_no_screening() {
    let g = Geometry {
        r_in: 0.65,
        r_out: 50.0,
        d0: 0.1,
    };
    let sol = Solution::new(&Params::default(), &g, Bc::default()).unwrap();
    let opts = FitOptions {
        bc: BcChoice::Fixed(Bc::default()),
        ..FitOptions::default()
    };
    for seed in 0..10 {
        let mut rng = Pcg64::seed_from_u64(77 + seed);
        let prof = synth(&sol, &g, 50, 1e-3, &mut rng);
        let f = fit(&prof, &g, &opts).unwrap();
        assert!(
            !f.screening_needed,
            "seed {seed}: Δχ² = {} p = {}",
            f.delta_chi2, f.elastic_p_value
        );
        assert!(f.delta_chi2 < 20.0);
        assert!((f.elastic_chi2_dof - 1.0).abs() < 0.5);
    }
}

/// Choosing the boundary conditions by the data picks the ones the profile was made with
/// (Dirichlet walls give a clearly different d_θ than free walls for strong odd screening).
#[test]
fn fit_all_bc_picks_the_generating_bc() {
    let truth = params(0.05, 0.15, 1, 1.0);
    let g = Geometry {
        r_in: 0.65,
        r_out: 30.0,
        d0: 0.16,
    };
    for bc in [Bc::both(ThetaBc::Dirichlet), Bc::both(ThetaBc::Free)] {
        let sol = Solution::new(&truth, &g, bc).unwrap();
        let mut rng = Pcg64::seed_from_u64(5);
        let prof = synth(&sol, &g, 40, 3e-4, &mut rng);
        let f = fit_all_bc(&prof, &g, &FitOptions::default()).unwrap();
        assert_eq!(
            f.bc(),
            bc,
            "picked {:?}; χ² per BC: {:?}",
            f.bc(),
            f.bc_fits
        );
        assert_eq!(f.bc_fits.len(), 4);
        let best = f
            .bc_fits
            .iter()
            .map(|b| b.chi2)
            .fold(f64::INFINITY, f64::min);
        assert_eq!(best, f.chi2);
    }
}

/// Fit input errors name the problem; the result round-trips through JSON.
#[test]
fn fit_errors_and_serde() {
    let g = Geometry {
        r_in: 0.65,
        r_out: 30.0,
        d0: 0.1,
    };
    let sol = Solution::new(&params(0.1, 0.1, 1, 1.0), &g, Bc::default()).unwrap();
    let mut rng = Pcg64::seed_from_u64(1);
    let mut small = synth(&sol, &g, 1, 1e-3, &mut rng);
    small.err_theta[0] = 0.0;
    let e = fit(&small, &g, &FitOptions::default()).unwrap_err();
    assert!(e.to_string().contains("usable residuals"), "{e}");
    let mut bad = synth(&sol, &g, 10, 1e-3, &mut rng);
    bad.d_theta.pop();
    let e = fit(&bad, &g, &FitOptions::default()).unwrap_err();
    assert!(e.to_string().contains("d_theta"), "{e}");
    let prof = synth(&sol, &g, 30, 1e-3, &mut rng);
    let f = fit_fixed_bc(&prof, &g, Bc::default(), &FitOptions::default()).unwrap();
    let json = serde_json::to_string(&f).unwrap();
    assert!(
        json.contains("\"chirality\":1") || json.contains("\"chirality\":-1"),
        "{json}"
    );
    let back: FitResult = serde_json::from_str(&json).unwrap();
    // serde_json's default float parsing may differ in the last bit
    assert_eq!(
        (back.chirality, back.bc(), back.dof, back.bc_fits.len()),
        (f.chirality, f.bc(), f.dof, 1)
    );
    for (a, b) in [
        (back.kappa_e, f.kappa_e),
        (back.kappa_o, f.kappa_o),
        (back.lambda, f.lambda),
        (back.chi2, f.chi2),
    ] {
        assert!((a - b).abs() <= 1e-14 * b.abs());
    }
}

/// A λ̃ so large that a screening eigenvalue is lost to round-off is refused naming λ̃
/// (it used to fail inside the Bessel functions with `H1(0+0i) failed`).
#[test]
fn a_huge_lambda_is_named() {
    let geom = Geometry {
        r_in: 0.65,
        r_out: 30.0,
        d0: 0.1,
    };
    for (ko, lambda) in [(0.14, 1e300), (0.14, 1e20), (0.3, 1e30)] {
        let p = Params {
            kappa_e: 0.07,
            kappa_o: ko,
            chirality: Chirality::Positive,
            lambda,
        };
        let e = Solution::new(&p, &geom, Bc::default()).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("lambda") && msg.contains("λ̃"), "{msg}");
        assert!(!msg.contains("H1"), "{msg}");
    }
}

/// The fit cases of the tests above, each a profile and the options it is fitted with.
fn recorded_cases() -> Vec<(&'static str, Profile, Geometry, FitOptions)> {
    let mut out = Vec::new();
    let g = Geometry {
        r_in: 0.65,
        r_out: 40.0,
        d0: 0.1,
    };
    let bc = Bc::both(ThetaBc::Free);
    let sol = Solution::new(&params(0.07, 0.12, -1, 1.5), &g, bc).unwrap();
    let opts = FitOptions {
        bc: BcChoice::Fixed(bc),
        ..FitOptions::default()
    };
    for (name, seed) in [("calibrated-1000", 1000), ("calibrated-1001", 1001)] {
        let mut rng = Pcg64::seed_from_u64(seed);
        out.push((name, synth(&sol, &g, 60, 1e-3, &mut rng), g, opts.clone()));
    }
    let g = Geometry {
        r_in: 0.65,
        r_out: 50.0,
        d0: 0.1,
    };
    let sol = Solution::new(&Params::default(), &g, Bc::default()).unwrap();
    let mut rng = Pcg64::seed_from_u64(77);
    let opts = FitOptions {
        bc: BcChoice::Fixed(Bc::default()),
        ..FitOptions::default()
    };
    out.push(("elastic-77", synth(&sol, &g, 50, 1e-3, &mut rng), g, opts));
    let g = Geometry {
        r_in: 0.65,
        r_out: 30.0,
        d0: 0.16,
    };
    for (name, bc) in [
        ("all-bc-dirichlet", Bc::both(ThetaBc::Dirichlet)),
        ("all-bc-free", Bc::both(ThetaBc::Free)),
    ] {
        let sol = Solution::new(&params(0.05, 0.15, 1, 1.0), &g, bc).unwrap();
        let mut rng = Pcg64::seed_from_u64(5);
        let prof = synth(&sol, &g, 40, 3e-4, &mut rng);
        out.push((name, prof, g, FitOptions::default()));
    }
    out
}

/// The fit gives what it gave when these values were recorded (before the fit's 3×3
/// linear algebra moved to faer): κe, κo, λ̃, their uncertainties and χ² to 1e-9 relative,
/// the decision recorded in ARCHITECTURE.md. Run with `--nocapture` to print the values.
#[test]
fn fit_matches_recorded_values() {
    // name, [κe, κo, λ̃, σ(κe), σ(κo), σ(λ̃), χ²]; NAN stands for an unconstrained parameter
    let recorded: [(&str, [f64; 7]); 5] = [
        (
            "calibrated-1000",
            [
                0.06954284303985067,
                0.12123899416616891,
                1.692449995439897,
                0.0007187635670765486,
                0.0015437028499123622,
                0.16098432145582536,
                103.43558798399204,
            ],
        ),
        (
            "calibrated-1001",
            [
                0.07093478278699143,
                0.1205531799309571,
                1.4632828945452674,
                0.000714048241462824,
                0.001511342287516976,
                0.14477733081143973,
                118.44390815675754,
            ],
        ),
        (
            "elastic-77",
            [
                0.07902038774460109,
                0.022408916682601098,
                20.0,
                0.03468594963889018,
                0.014583130315702538,
                35.52245728592457,
                94.37567572648865,
            ],
        ),
        (
            "all-bc-dirichlet",
            [
                0.04612116923482857,
                0.15243431862366297,
                1.2517020473998717,
                0.006747148697633712,
                0.002381347937273795,
                0.1955507661532549,
                53.43779843652984,
            ],
        ),
        (
            "all-bc-free",
            [
                0.05005613807823461,
                0.15191490312908906,
                1.1170926592621573,
                0.0008640149450935458,
                0.0012754291232060188,
                0.05801947445882816,
                53.635119375603445,
            ],
        ),
    ];
    let mut results = Vec::new();
    for (name, prof, g, opts) in recorded_cases() {
        let f = fit(&prof, &g, &opts).unwrap();
        let got = [
            f.kappa_e,
            f.kappa_o,
            f.lambda,
            f.kappa_e_err.unwrap_or(f64::NAN),
            f.kappa_o_err.unwrap_or(f64::NAN),
            f.lambda_err.unwrap_or(f64::NAN),
            f.chi2,
        ];
        println!("(\"{name}\", {got:?}),");
        println!("{name} full: {f:?}");
        results.push((name, got));
    }
    assert_eq!(results.len(), recorded.len());
    for (name, got) in results {
        let Some((_, want)) = recorded.iter().find(|(n, _)| *n == name) else {
            panic!("{name}: no recorded values");
        };
        for (k, (a, b)) in got.iter().zip(want).enumerate() {
            let ok = if b.is_nan() {
                a.is_nan()
            } else {
                (a - b).abs() <= 1e-9 * b.abs()
            };
            assert!(ok, "{name}, value {k}: {a} vs recorded {b}");
        }
    }
}
