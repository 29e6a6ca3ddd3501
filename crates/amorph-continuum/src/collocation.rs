//! An independent solver of the same boundary-value problem, for cross-checks.
//!
//! Multi-domain Chebyshev collocation. It shares no code with the Bessel path: it discretises
//! the equations exactly as written in physics.md §5,
//!
//! ```text
//! (λ̃ + 2) B d_r + κe² d_r − s κo² d_θ = 0,     B d_θ + κe² d_θ + s κo² d_r = 0,
//! ```
//!
//! with B f = f'' + f'/r − f/r². The annulus is cut into elements, graded near r_in
//! (length ≤ the element's inner radius) and no longer than 1.5/√(κe² + κo²) (so that
//! exponentially growing or oscillating modes are resolved). On each element a Chebyshev–
//! Gauss–Lobatto collocation with Dirichlet data at both ends gives the local
//! Dirichlet-to-Neumann map; continuity of w' at the interfaces plus the four wall
//! conditions form a global system for the interface values, solved densely with faer.
//! It is slower than the Bessel path and meant for tests, not for fits.

use crate::ContinuumError;
use crate::model::{Bc, Geometry, Params, Point, ThetaBc};
use faer::Mat;
use faer::linalg::solvers::Solve;

/// One element with its local solution operator.
#[derive(Debug, Clone)]
struct Element {
    a: f64,
    b: f64,
    /// Nodes in r (x_j = cos(πj/N) mapped, so r_0 = b, r_N = a).
    r: Vec<f64>,
    /// Differentiation matrix in r, n×n row-major.
    d: Vec<f64>,
    /// Local solutions: 2n × 4 (rows: d_r at nodes then d_θ at nodes; columns: unit data
    /// d_r(a), d_θ(a), d_r(b), d_θ(b)).
    u: Mat<f64>,
    /// Dirichlet-to-Neumann map: [d_r'(a), d_θ'(a), d_r'(b), d_θ'(b)] = g · data.
    g: [[f64; 4]; 4],
}

/// A collocation solution of the boundary-value problem (for cross-checks).
#[derive(Debug, Clone)]
pub struct CollocationSolution {
    params: Params,
    elements: Vec<Element>,
    /// Interface values (d_r, d_θ) at each element boundary.
    w: Vec<[f64; 2]>,
}

fn cheb(n: usize) -> (Vec<f64>, Vec<f64>) {
    // Trefethen, Spectral Methods in MATLAB, cheb.m; n = polynomial degree.
    let x: Vec<f64> = (0..=n)
        .map(|j| (std::f64::consts::PI * j as f64 / n as f64).cos())
        .collect();
    let m = n + 1;
    let c =
        |j: usize| (if j == 0 || j == n { 2.0 } else { 1.0 }) * if j % 2 == 0 { 1.0 } else { -1.0 };
    let mut d = vec![0.0; m * m];
    for i in 0..m {
        let mut s = 0.0;
        for j in 0..m {
            if i != j {
                let v = c(i) / c(j) / (x[i] - x[j]);
                d[i * m + j] = v;
                s += v;
            }
        }
        d[i * m + i] = -s;
    }
    (x, d)
}

impl Element {
    fn new(p: &Params, a: f64, b: f64, deg: usize) -> Result<Element, ContinuumError> {
        let (x, dx) = cheb(deg);
        let n = deg + 1;
        let half = (b - a) / 2.0;
        let r: Vec<f64> = x.iter().map(|&xi| (a + b) / 2.0 + half * xi).collect();
        let d: Vec<f64> = dx.iter().map(|v| v / half).collect();
        let mut d2 = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                d2[i * n + j] = (0..n).map(|k| d[i * n + k] * d[k * n + j]).sum();
            }
        }
        let lam2 = p.lambda + 2.0;
        let ke2 = p.kappa_e * p.kappa_e;
        let odd = p.chirality.sign() * p.kappa_o * p.kappa_o;
        let mut a_mat = Mat::<f64>::zeros(2 * n, 2 * n);
        let mut rhs = Mat::<f64>::zeros(2 * n, 4);
        for i in 0..n {
            if i == 0 || i == deg {
                // r_0 = b, r_N = a: Dirichlet data.
                let (cr, ct) = if i == deg { (0, 1) } else { (2, 3) };
                a_mat[(i, i)] = 1.0;
                rhs[(i, cr)] = 1.0;
                a_mat[(n + i, n + i)] = 1.0;
                rhs[(n + i, ct)] = 1.0;
                continue;
            }
            let ri = r[i];
            for j in 0..n {
                let mut bij = d2[i * n + j] + d[i * n + j] / ri;
                if i == j {
                    bij -= 1.0 / (ri * ri);
                }
                a_mat[(i, j)] = lam2 * bij;
                a_mat[(n + i, n + j)] = bij;
            }
            a_mat[(i, i)] += ke2;
            a_mat[(i, n + i)] -= odd;
            a_mat[(n + i, n + i)] += ke2;
            a_mat[(n + i, i)] += odd;
        }
        let u = a_mat.partial_piv_lu().solve(&rhs);
        let mut g = [[0.0; 4]; 4];
        for col in 0..4 {
            let der = |row_node: usize, comp: usize| -> f64 {
                (0..n)
                    .map(|j| d[row_node * n + j] * u[(comp * n + j, col)])
                    .sum()
            };
            g[0][col] = der(deg, 0);
            g[1][col] = der(deg, 1);
            g[2][col] = der(0, 0);
            g[3][col] = der(0, 1);
        }
        if g.iter().flatten().any(|v| !v.is_finite()) {
            return Err(ContinuumError::Numerical(format!(
                "collocation element [{a}, {b}] is singular"
            )));
        }
        Ok(Element { a, b, r, d, u, g })
    }

    /// Values and r-derivatives of (d_r, d_θ) at r for end data ξ.
    fn eval(&self, xi: [f64; 4], rr: f64) -> [f64; 4] {
        let n = self.r.len();
        let mut vals = vec![0.0; 2 * n];
        for (row, v) in vals.iter_mut().enumerate() {
            *v = (0..4).map(|c| self.u[(row, c)] * xi[c]).sum();
        }
        let mut ders = vec![0.0; 2 * n];
        for comp in 0..2 {
            for i in 0..n {
                ders[comp * n + i] = (0..n).map(|j| self.d[i * n + j] * vals[comp * n + j]).sum();
            }
        }
        // Barycentric interpolation on Chebyshev–Lobatto points.
        let mut num = [0.0; 4];
        let mut den = 0.0;
        for j in 0..n {
            let diff = rr - self.r[j];
            if diff == 0.0 {
                return [vals[j], vals[n + j], ders[j], ders[n + j]];
            }
            let mut wj = if j % 2 == 0 { 1.0 } else { -1.0 };
            if j == 0 || j == n - 1 {
                wj *= 0.5;
            }
            let t = wj / diff;
            den += t;
            num[0] += t * vals[j];
            num[1] += t * vals[n + j];
            num[2] += t * ders[j];
            num[3] += t * ders[n + j];
        }
        num.map(|v| v / den)
    }
}

impl CollocationSolution {
    /// Solve with the default polynomial degree (20 per element).
    pub fn new(params: &Params, geom: &Geometry, bc: Bc) -> Result<Self, ContinuumError> {
        Self::with_degree(params, geom, bc, 20)
    }

    /// Solve with polynomial degree `deg` (≥ 4) on every element.
    pub fn with_degree(
        params: &Params,
        geom: &Geometry,
        bc: Bc,
        deg: usize,
    ) -> Result<Self, ContinuumError> {
        params.validate()?;
        geom.validate()?;
        let deg = deg.max(4);
        let kmax = (params.kappa_e.powi(2) + params.kappa_o.powi(2)).sqrt();
        let hk = if kmax > 0.0 {
            1.5 / kmax
        } else {
            f64::INFINITY
        };
        let mut nodes = vec![geom.r_in];
        loop {
            let last = *nodes.last().expect("non-empty");
            let h = last.min(hk);
            if last + 1.3 * h >= geom.r_out {
                nodes.push(geom.r_out);
                break;
            }
            nodes.push(last + h);
        }
        let elements = nodes
            .windows(2)
            .map(|w| Element::new(params, w[0], w[1], deg))
            .collect::<Result<Vec<_>, _>>()?;
        let ne = elements.len();
        let m = 2 * (ne + 1);
        let mut a = Mat::<f64>::zeros(m, m);
        let mut rhs = Mat::<f64>::zeros(m, 1);
        // Inner wall.
        a[(0, 0)] = 1.0;
        rhs[(0, 0)] = geom.d0;
        match bc.inner {
            ThetaBc::Dirichlet => a[(1, 1)] = 1.0,
            ThetaBc::Free => {
                let g = &elements[0].g;
                for c in 0..4 {
                    a[(1, c)] += geom.r_in * g[1][c];
                }
                a[(1, 1)] -= 1.0;
            }
        }
        // Interfaces: w'(ρ_i⁻) − w'(ρ_i⁺) = 0.
        for i in 1..ne {
            let gl = &elements[i - 1].g;
            let gr = &elements[i].g;
            for comp in 0..2 {
                let row = 2 * i + comp;
                for c in 0..4 {
                    a[(row, 2 * (i - 1) + c)] += gl[2 + comp][c];
                    a[(row, 2 * i + c)] -= gr[comp][c];
                }
            }
        }
        // Outer wall.
        let last = 2 * ne;
        a[(last, last)] = 1.0;
        match bc.outer {
            ThetaBc::Dirichlet => a[(last + 1, last + 1)] = 1.0,
            ThetaBc::Free => {
                let g = &elements[ne - 1].g;
                for c in 0..4 {
                    a[(last + 1, 2 * (ne - 1) + c)] += geom.r_out * g[3][c];
                }
                a[(last + 1, last + 1)] -= 1.0;
            }
        }
        let x = a.partial_piv_lu().solve(&rhs);
        let w: Vec<[f64; 2]> = (0..=ne)
            .map(|i| [x[(2 * i, 0)], x[(2 * i + 1, 0)]])
            .collect();
        if w.iter().flatten().any(|v| !v.is_finite()) {
            return Err(ContinuumError::Numerical(
                "collocation system is singular (resonance)".into(),
            ));
        }
        Ok(CollocationSolution {
            params: *params,
            elements,
            w,
        })
    }

    /// Number of elements used.
    pub fn n_elements(&self) -> usize {
        self.elements.len()
    }

    /// All fields at r in [r_in, r_out] (clamped to the annulus).
    pub fn eval(&self, r: f64) -> Point {
        let first = &self.elements[0];
        let lastel = self.elements.last().expect("at least one element");
        let rr = r.clamp(first.a, lastel.b);
        let idx = self
            .elements
            .partition_point(|e| e.b < rr)
            .min(self.elements.len() - 1);
        let e = &self.elements[idx];
        let xi = [
            self.w[idx][0],
            self.w[idx][1],
            self.w[idx + 1][0],
            self.w[idx + 1][1],
        ];
        let v = e.eval(xi, rr);
        Point::from_fields(&self.params, rr, v[0], v[1], v[2], v[3])
    }
}
