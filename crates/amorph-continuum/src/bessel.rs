//! The exact solution through the eigen-decomposition of M and Bessel functions.
//!
//! See `docs/physics.md` §5 for the derivation. Summary of the numerics:
//!
//! * Each eigenvalue μ of M gives a wavenumber k = √μ. The two radial functions per
//!   eigenvalue are J1(kr) (the solution regular at the origin) and the Hankel function
//!   H1⁽¹⁾(kr) = J1 + iY1 when Im k ≥ 0, H1⁽²⁾(kr) = J1 − iY1 when Im k < 0: the latter decays
//!   away from r_in like e^{−|Im k|(r − r_in)}, while J1 grows towards r_out. Both are taken
//!   from `complex-bessel`'s exponentially scaled routines and multiplied by constants
//!   (e^{−|Im k| r_out} for J1, e^{∓ik r_in} for H), so every basis column is O(1) at the wall
//!   where it lives and never overflows, whatever |Im k| r.
//! * A complex-conjugate pair (μ, μ̄) uses the conjugate basis for μ̄, so the real solution
//!   comes out of the complex 4×4 solve; its imaginary part is checked to be round-off.
//! * Near-degenerate eigenvalues (μ₊ ≈ μ₋, where the eigenvectors become parallel) switch to
//!   the matrix-function basis Z1(√M r) = Z1(μ₁) 1 + Z1[μ₁, μ₂] (M − μ₁ 1) with Z ∈ {J, Y}
//!   and the divided difference computed by Gauss–Legendre quadrature of ∂Z1/∂μ. At exact
//!   degeneracy this is the Jordan-chain solution, so the limit is correct and continuous.
//! * The elastic limit (|μ| r_out² < 1e-13) and even screening (κo = 0) are closed forms.

use crate::ContinuumError;
use crate::linalg::solve_small;
use crate::model::{Bc, Geometry, Params, Point, ThetaBc, elastic_d_r, elastic_dd_r};
use complex_bessel as cb;
use num_complex::Complex64 as C;

/// Below this |μ| r_out², the screened solution equals Eq. 2 to within round-off.
const ELASTIC_THRESHOLD: f64 = 1e-13;
/// Relative eigenvalue gap below which the matrix-function (Jordan-safe) basis is used.
const DEGENERATE_REL_GAP: f64 = 1e-4;
/// Condition number of the equilibrated boundary system above which we report a resonance.
pub const MAX_CONDITION: f64 = 1e11;
/// Largest accepted relative imaginary residue of the reconstructed (real) field.
const MAX_IMAG_RESIDUE: f64 = 1e-6;

/// 5-point Gauss–Legendre nodes and weights on [0, 1].
const GL5: [(f64, f64); 5] = [
    (0.046_910_077_030_668_004, 0.118_463_442_528_094_54),
    (0.230_765_344_947_158_45, 0.239_314_335_249_683_23),
    (0.5, 0.284_444_444_444_444_45),
    (0.769_234_655_052_841_5, 0.239_314_335_249_683_23),
    (0.953_089_922_969_332, 0.118_463_442_528_094_54),
];

/// The error of a λ̃ so large that a screening eigenvalue (∝ 1/(λ̃ + 2)) is lost to
/// round-off (there is no Bessel function of argument 0 to build the mode from).
fn lambda_too_large(lambda: f64) -> ContinuumError {
    ContinuumError::InvalidParameter {
        name: "lambda",
        value: lambda,
        reason: "λ̃ is so large that an eigenvalue of the screening matrix (∝ 1/(λ̃ + 2)) vanishes to round-off; the solver needs λ̃ below about 1e12 (physical values are O(1); the fit searches (-0.9, 20))",
    }
}

fn bessel_err(what: &str, z: C, e: cb::Error) -> ContinuumError {
    ContinuumError::Numerical(format!("{what}({z}) failed: {e}"))
}

/// One eigen-mode: wavenumber k, eigenvector p, and whether Im k ≥ 0 (H⁽¹⁾) or not (H⁽²⁾).
#[derive(Debug, Clone, Copy)]
struct Mode {
    k: C,
    p: [C; 2],
    upper: bool,
}

/// Values (and optionally derivatives) of the two scaled radial functions of a mode.
#[derive(Debug, Clone, Copy)]
struct ModeVals {
    j: C,
    h: C,
    dj: C,
    dh: C,
}

impl Mode {
    fn eval(&self, r: f64, geom: &Geometry, deriv: bool) -> Result<ModeVals, ContinuumError> {
        let k = self.k;
        let z = k * r;
        let im = k.im.abs();
        let sj = (im * (r - geom.r_out)).exp();
        let j1 = cb::besselj_scaled(1.0, z).map_err(|e| bessel_err("J1", z, e))?;
        // e^{±ik(r − r_in)} keeps the Hankel column O(1) at r_in.
        let (h1, ph) = if self.upper {
            let h = cb::hankel1_scaled(1.0, z).map_err(|e| bessel_err("H1", z, e))?;
            (h, (C::i() * k * (r - geom.r_in)).exp())
        } else {
            let h = cb::hankel2_scaled(1.0, z).map_err(|e| bessel_err("H2", z, e))?;
            (h, (-C::i() * k * (r - geom.r_in)).exp())
        };
        let mut v = ModeVals {
            j: j1 * sj,
            h: h1 * ph,
            dj: C::new(0.0, 0.0),
            dh: C::new(0.0, 0.0),
        };
        if deriv {
            let j0 = cb::besselj_scaled(0.0, z).map_err(|e| bessel_err("J0", z, e))?;
            let h0 = if self.upper {
                cb::hankel1_scaled(0.0, z).map_err(|e| bessel_err("H0", z, e))?
            } else {
                cb::hankel2_scaled(0.0, z).map_err(|e| bessel_err("H0", z, e))?
            };
            // Z1'(z) = Z0(z) − Z1(z)/z, same scaling factor for both orders.
            v.dj = k * (j0 - j1 / z) * sj;
            v.dh = k * (h0 - h1 / z) * ph;
        }
        Ok(v)
    }
}

/// Unscaled J or Y of order 0 and 1 (used only where |Im k| r is small).
fn zy01(kind_j: bool, z: C) -> Result<(C, C), ContinuumError> {
    if kind_j {
        Ok((
            cb::besselj(0.0, z).map_err(|e| bessel_err("J0", z, e))?,
            cb::besselj(1.0, z).map_err(|e| bessel_err("J1", z, e))?,
        ))
    } else {
        Ok((
            cb::bessely(0.0, z).map_err(|e| bessel_err("Y0", z, e))?,
            cb::bessely(1.0, z).map_err(|e| bessel_err("Y1", z, e))?,
        ))
    }
}

#[derive(Debug, Clone)]
enum Kind {
    /// κ = 0 (or negligibly small): paper Eq. 2, d_θ = 0.
    Elastic,
    /// κo = 0: d_θ = 0 and d_r = a J1(kr) + b Y1(kr), k = κe/√(λ̃+2).
    Even { k: f64, a: f64, b: f64 },
    /// Distinct eigenvalues: w = Σ_modes p [c_J φ_J + c_H φ_H]. `conj` marks a conjugate pair
    /// (mode 1 is evaluated as the conjugate of mode 0).
    Eigen {
        modes: [Mode; 2],
        conj: bool,
        coef: [C; 4],
    },
    /// Near-degenerate eigenvalues: w = J1(√M r) a + Y1(√M r) b.
    Jordan {
        m: [[f64; 2]; 2],
        mu: [C; 2],
        coef: [C; 4],
    },
}

/// The screened-elasticity solution in the annulus for one parameter set.
///
/// Build it once with [`Solution::new`], evaluate it anywhere in the annulus with
/// [`Solution::eval`] (all fields) or [`Solution::displacement`] (the two displacement
/// components only, the cheap path the fit uses).
#[derive(Debug, Clone)]
pub struct Solution {
    params: Params,
    geom: Geometry,
    bc: Bc,
    kind: Kind,
    condition: f64,
    imag_residue: f64,
}

/// Which construction a [`Solution`] uses (for diagnostics and tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Method {
    /// Paper Eq. 2 (κe = κo = 0 or negligible).
    Elastic,
    /// κo = 0, d_θ ≡ 0.
    EvenOnly,
    /// Eigenbasis with scaled J1 and Hankel functions.
    Eigen,
    /// Matrix-function basis for (near-)degenerate eigenvalues.
    Degenerate,
}

impl Solution {
    /// Solve the boundary-value problem: d_r(r_in) = d0, d_r(r_out) = 0, and the tangential
    /// condition `bc` at each wall.
    ///
    /// Errors: invalid parameters or geometry; [`ContinuumError::Resonance`] when the
    /// boundary system is singular to working precision (a pole of the solution in
    /// parameter space); [`ContinuumError::Numerical`] if a special function fails or the
    /// reconstructed field is not real to round-off.
    pub fn new(params: &Params, geom: &Geometry, bc: Bc) -> Result<Solution, ContinuumError> {
        params.validate()?;
        geom.validate()?;
        let l = params.lambda + 2.0;
        let ke2 = params.kappa_e * params.kappa_e;
        let ko2 = params.kappa_o * params.kappa_o;
        let odd = params.odd();
        let base = |kind, condition| Solution {
            params: *params,
            geom: *geom,
            bc,
            kind,
            condition,
            imag_residue: 0.0,
        };
        let r2 = geom.r_out * geom.r_out;
        // M = [[a, -b], [c, d]]
        let (a, b, c, d) = (ke2 / l, odd / l, odd, ke2);
        let mu_max = (a + b.abs()).max(c.abs() + d);
        if mu_max * r2 < ELASTIC_THRESHOLD {
            return Ok(base(Kind::Elastic, 1.0));
        }
        if ko2 == 0.0 {
            return Self::even(params, geom, bc, (ke2 / l).sqrt());
        }
        // Eigenvalues μ = (T ± √Δ)/2, Δ = (a − d)² − 4 b c.
        let tr = a + d;
        let disc = (a - d) * (a - d) - 4.0 * b * c;
        let sq = C::new(disc, 0.0).sqrt();
        let mu1 = C::new(tr / 2.0, 0.0) + sq / 2.0;
        let mu2 = C::new(tr / 2.0, 0.0) - sq / 2.0;
        if !(mu1.norm() > 0.0 && mu2.norm() > 0.0 && mu1.is_finite() && mu2.is_finite()) {
            // det M = (κe⁴ + (s κo²)²)/(λ̃ + 2): for a huge λ̃ the small eigenvalue is lost
            // to round-off, and no Bessel function of argument 0 exists
            return Err(lambda_too_large(params.lambda));
        }
        let gap = sq.norm();
        let scale = mu1.norm().max(mu2.norm());
        let m = [[a, -b], [c, d]];
        let mut sol = if gap < DEGENERATE_REL_GAP * scale {
            let mut s = base(
                Kind::Jordan {
                    m,
                    mu: [mu1, mu2],
                    coef: [C::new(0.0, 0.0); 4],
                },
                0.0,
            );
            s.solve_bc()?;
            s
        } else {
            let mode = |mu: C| -> Mode {
                let k = mu.sqrt(); // principal: Re k ≥ 0
                // Eigenvector from whichever row of (M − μ) is better conditioned.
                let v1 = [C::new(b, 0.0), C::new(a, 0.0) - mu];
                let v2 = [mu - d, C::new(c, 0.0)];
                let n1 = (v1[0].norm_sqr() + v1[1].norm_sqr()).sqrt();
                let n2 = (v2[0].norm_sqr() + v2[1].norm_sqr()).sqrt();
                let (v, n) = if n1 >= n2 { (v1, n1) } else { (v2, n2) };
                Mode {
                    k,
                    p: [v[0] / n, v[1] / n],
                    upper: k.im >= 0.0,
                }
            };
            let conj = disc < 0.0;
            let modes = if conj {
                // mode 0: Im μ > 0; mode 1 is its exact conjugate.
                let m0 = mode(mu1);
                let m1 = Mode {
                    k: m0.k.conj(),
                    p: [m0.p[0].conj(), m0.p[1].conj()],
                    upper: false,
                };
                [m0, m1]
            } else {
                [mode(mu1), mode(mu2)]
            };
            let mut s = base(
                Kind::Eigen {
                    modes,
                    conj,
                    coef: [C::new(0.0, 0.0); 4],
                },
                0.0,
            );
            s.solve_bc()?;
            s
        };
        sol.check_real()?;
        Ok(sol)
    }

    fn even(params: &Params, geom: &Geometry, bc: Bc, k: f64) -> Result<Solution, ContinuumError> {
        if !(k > 0.0 && k.is_finite()) {
            return Err(lambda_too_large(params.lambda));
        }
        let f = |r: f64| -> Result<(f64, f64), ContinuumError> {
            let z = C::new(k * r, 0.0);
            let j = cb::besselj(1.0, z).map_err(|e| bessel_err("J1", z, e))?;
            let y = cb::bessely(1.0, z).map_err(|e| bessel_err("Y1", z, e))?;
            Ok((j.re, y.re))
        };
        let (ji, yi) = f(geom.r_in)?;
        let (jo, yo) = f(geom.r_out)?;
        let re = |x: f64| C::new(x, 0.0);
        let (x, cond) = solve_small([[re(ji), re(yi)], [re(jo), re(yo)]], [re(geom.d0), re(0.0)])
            .ok_or(ContinuumError::Resonance {
            condition: f64::INFINITY,
        })?;
        if cond > MAX_CONDITION {
            return Err(ContinuumError::Resonance { condition: cond });
        }
        Ok(Solution {
            params: *params,
            geom: *geom,
            bc,
            kind: Kind::Even {
                k,
                a: x[0].re,
                b: x[1].re,
            },
            condition: cond,
            imag_residue: 0.0,
        })
    }

    /// Complex basis columns at r: (value, derivative) 2-vectors for each of the 4 columns.
    fn columns(&self, r: f64, deriv: bool) -> Result<[[C; 4]; 4], ContinuumError> {
        // out[col] = [w_r, w_θ, w_r', w_θ']
        let z0 = C::new(0.0, 0.0);
        let mut out = [[z0; 4]; 4];
        match &self.kind {
            Kind::Eigen { modes, conj, .. } => {
                let v0 = modes[0].eval(r, &self.geom, deriv)?;
                let v1 = if *conj {
                    ModeVals {
                        j: v0.j.conj(),
                        h: v0.h.conj(),
                        dj: v0.dj.conj(),
                        dh: v0.dh.conj(),
                    }
                } else {
                    modes[1].eval(r, &self.geom, deriv)?
                };
                for (mi, (mode, v)) in [(modes[0], v0), (modes[1], v1)].into_iter().enumerate() {
                    let p = mode.p;
                    out[2 * mi] = [p[0] * v.j, p[1] * v.j, p[0] * v.dj, p[1] * v.dj];
                    out[2 * mi + 1] = [p[0] * v.h, p[1] * v.h, p[0] * v.dh, p[1] * v.dh];
                }
            }
            Kind::Jordan { m, mu, .. } => {
                for (zi, kind_j) in [true, false].into_iter().enumerate() {
                    // f(μ) = Z1(√μ r), g(μ) = d/dr f = √μ Z1'(√μ r)
                    let fg = |mu: C| -> Result<(C, C), ContinuumError> {
                        let k = mu.sqrt();
                        let z = k * r;
                        let (z0v, z1v) = zy01(kind_j, z)?;
                        Ok((z1v, k * (z0v - z1v / z)))
                    };
                    // ∂f/∂μ = r/(2k) Z1'(kr); ∂g/∂μ = Z1'(kr)/(2k) + (r/2) Z1''(kr)
                    let dfg = |mu: C| -> Result<(C, C), ContinuumError> {
                        let k = mu.sqrt();
                        let z = k * r;
                        let (z0v, z1v) = zy01(kind_j, z)?;
                        let d1 = z0v - z1v / z;
                        let d2 = -d1 / z + (C::new(1.0, 0.0) / (z * z) - 1.0) * z1v;
                        Ok((r / (2.0 * k) * d1, d1 / (2.0 * k) + r / 2.0 * d2))
                    };
                    let (f1, g1) = fg(mu[0])?;
                    let (mut df, mut dg) = (z0, z0);
                    for (t, w) in GL5 {
                        let (a, b) = dfg(mu[0] + (mu[1] - mu[0]) * t)?;
                        df += a * w;
                        dg += b * w;
                    }
                    // F = f1 1 + df (M − μ1 1); columns e_0, e_1.
                    for col in 0..2 {
                        let mut fv = [z0; 2];
                        let mut gv = [z0; 2];
                        for row in 0..2 {
                            let mm = C::new(m[row][col], 0.0) - if row == col { mu[0] } else { z0 };
                            let id = if row == col { 1.0 } else { 0.0 };
                            fv[row] = f1 * id + df * mm;
                            gv[row] = g1 * id + dg * mm;
                        }
                        out[2 * zi + col] = [fv[0], fv[1], gv[0], gv[1]];
                    }
                }
            }
            _ => unreachable!("columns only exist for the coupled cases"),
        }
        Ok(out)
    }

    fn solve_bc(&mut self) -> Result<(), ContinuumError> {
        let z0 = C::new(0.0, 0.0);
        let ci = self.columns(self.geom.r_in, true)?;
        let co = self.columns(self.geom.r_out, true)?;
        let theta_row = |cols: &[[C; 4]; 4], bc: ThetaBc, r: f64| -> [C; 4] {
            std::array::from_fn(|j| match bc {
                ThetaBc::Dirichlet => cols[j][1],
                // r σ_rθ/μ = r d_θ' − d_θ
                ThetaBc::Free => cols[j][3] * r - cols[j][1],
            })
        };
        let a = [
            std::array::from_fn(|j| ci[j][0]),
            theta_row(&ci, self.bc.inner, self.geom.r_in),
            std::array::from_fn(|j| co[j][0]),
            theta_row(&co, self.bc.outer, self.geom.r_out),
        ];
        let rhs = [C::new(self.geom.d0, 0.0), z0, z0, z0];
        let (x, cond) = solve_small(a, rhs).ok_or(ContinuumError::Resonance {
            condition: f64::INFINITY,
        })?;
        if cond > MAX_CONDITION {
            return Err(ContinuumError::Resonance { condition: cond });
        }
        self.condition = cond;
        match &mut self.kind {
            Kind::Eigen { coef, .. } | Kind::Jordan { coef, .. } => *coef = x,
            _ => unreachable!(),
        }
        Ok(())
    }

    /// Complex field [w_r, w_θ, w_r', w_θ'] at r (coupled cases only).
    fn eval_complex(&self, r: f64, deriv: bool) -> Result<[C; 4], ContinuumError> {
        let coef = match &self.kind {
            Kind::Eigen { coef, .. } | Kind::Jordan { coef, .. } => coef,
            _ => unreachable!(),
        };
        let cols = self.columns(r, deriv)?;
        let mut w = [C::new(0.0, 0.0); 4];
        for (c, col) in coef.iter().zip(cols.iter()) {
            for q in 0..4 {
                w[q] += c * col[q];
            }
        }
        Ok(w)
    }

    fn check_real(&mut self) -> Result<(), ContinuumError> {
        if matches!(self.kind, Kind::Elastic | Kind::Even { .. }) {
            return Ok(());
        }
        let n = 8;
        let (mut max_re, mut max_im) = (0.0f64, 0.0f64);
        for i in 0..n {
            // geometric spacing, dense near r_in where the field is largest
            let t = i as f64 / (n - 1) as f64;
            let r = (self.geom.r_in.ln() * (1.0 - t) + self.geom.r_out.ln() * t).exp();
            let r = r.clamp(self.geom.r_in, self.geom.r_out);
            let w = self.eval_complex(r, false)?;
            for q in 0..2 {
                if !(w[q].re.is_finite() && w[q].im.is_finite()) {
                    return Err(ContinuumError::Numerical(format!(
                        "non-finite field at r = {r}"
                    )));
                }
                max_re = max_re.max(w[q].re.abs());
                max_im = max_im.max(w[q].im.abs());
            }
        }
        let scale = max_re.max(self.geom.d0.abs()).max(f64::MIN_POSITIVE);
        self.imag_residue = max_im / scale;
        if self.imag_residue > MAX_IMAG_RESIDUE {
            if self.condition > 1e6 {
                // lost reality because the boundary system is nearly singular
                return Err(ContinuumError::Resonance {
                    condition: self.condition,
                });
            }
            return Err(ContinuumError::Numerical(format!(
                "reconstructed field has relative imaginary part {:.2e} (condition {:.2e}); \
                 the parameters are too close to a singular case",
                self.imag_residue, self.condition
            )));
        }
        Ok(())
    }

    /// (d_r, d_θ) at radius r > 0: the cheap path (no derivatives).
    ///
    /// Returns NaN only if a special function fails, which does not happen for r in the
    /// annulus (it was checked at construction).
    pub fn displacement(&self, r: f64) -> (f64, f64) {
        match &self.kind {
            Kind::Elastic => (elastic_d_r(&self.geom, r), 0.0),
            Kind::Even { k, a, b } => {
                let z = C::new(k * r, 0.0);
                let j = cb::besselj(1.0, z).map(|v| v.re).unwrap_or(f64::NAN);
                let y = cb::bessely(1.0, z).map(|v| v.re).unwrap_or(f64::NAN);
                (a * j + b * y, 0.0)
            }
            _ => match self.eval_complex(r, false) {
                Ok(w) => (w[0].re, w[1].re),
                Err(_) => (f64::NAN, f64::NAN),
            },
        }
    }

    /// All fields at radius r > 0 (see [`Point`]); stresses in units of μ.
    ///
    /// Outside [r_in, r_out] this is the analytic continuation of the solution; use
    /// [`Solution::try_eval`] for a checked evaluation.
    pub fn eval(&self, r: f64) -> Point {
        let (d_r, d_t, dd_r, dd_t) = match &self.kind {
            Kind::Elastic => (
                elastic_d_r(&self.geom, r),
                0.0,
                elastic_dd_r(&self.geom, r),
                0.0,
            ),
            Kind::Even { k, a, b } => {
                let z = C::new(k * r, 0.0);
                let v = (|| -> Result<(f64, f64), cb::Error> {
                    let j0 = cb::besselj(0.0, z)?.re;
                    let j1 = cb::besselj(1.0, z)?.re;
                    let y0 = cb::bessely(0.0, z)?.re;
                    let y1 = cb::bessely(1.0, z)?.re;
                    let zr = k * r;
                    Ok((
                        a * j1 + b * y1,
                        k * (a * (j0 - j1 / zr) + b * (y0 - y1 / zr)),
                    ))
                })()
                .unwrap_or((f64::NAN, f64::NAN));
                (v.0, 0.0, v.1, 0.0)
            }
            _ => match self.eval_complex(r, true) {
                Ok(w) => (w[0].re, w[1].re, w[2].re, w[3].re),
                Err(_) => (f64::NAN, f64::NAN, f64::NAN, f64::NAN),
            },
        };
        Point::from_fields(&self.params, r, d_r, d_t, dd_r, dd_t)
    }

    /// [`Solution::eval`] with a domain check (a relative slack of 1e-12 at the walls).
    pub fn try_eval(&self, r: f64) -> Result<Point, ContinuumError> {
        let g = &self.geom;
        if !(r >= g.r_in * (1.0 - 1e-12) && r <= g.r_out * (1.0 + 1e-12)) {
            return Err(ContinuumError::OutOfDomain {
                r,
                r_in: g.r_in,
                r_out: g.r_out,
            });
        }
        let p = self.eval(r);
        if [p.d_r, p.d_theta, p.dd_r, p.dd_theta]
            .iter()
            .any(|v| !v.is_finite())
        {
            return Err(ContinuumError::Numerical(format!(
                "non-finite field at r = {r}"
            )));
        }
        Ok(p)
    }

    /// The parameters this solution was built for.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The geometry.
    pub fn geometry(&self) -> &Geometry {
        &self.geom
    }

    /// The tangential boundary conditions.
    pub fn bc(&self) -> Bc {
        self.bc
    }

    /// 1-norm condition number of the equilibrated boundary system (1 for the elastic case).
    /// The solution's relative accuracy is roughly this times 1e-16.
    pub fn condition(&self) -> f64 {
        self.condition
    }

    /// max |Im w| / max |Re w| over 8 radii, measured at construction (0 for the real
    /// closed-form cases). Round-off size for a healthy solution.
    pub fn imag_residue(&self) -> f64 {
        self.imag_residue
    }

    /// Which construction was used.
    pub fn method(&self) -> Method {
        match self.kind {
            Kind::Elastic => Method::Elastic,
            Kind::Even { .. } => Method::EvenOnly,
            Kind::Eigen { .. } => Method::Eigen,
            Kind::Jordan { .. } => Method::Degenerate,
        }
    }
}
