//! Test problems shared by the FIRE and line-search minimiser tests.
#![allow(dead_code)]

use amorph_fire::Objective;

// ---------------------------------------------------------------- test problems

/// E = ½ Σ k_i (x_i − c_i)².
pub struct Bowl {
    pub k: Vec<f64>,
    pub c: Vec<f64>,
    pub block: usize,
}

impl Bowl {
    /// Stiffnesses log-spaced over [1, 1000].
    pub fn anisotropic(n: usize, block: usize) -> Self {
        let k = (0..n)
            .map(|i| 10f64.powf(3.0 * i as f64 / (n - 1) as f64))
            .collect();
        let c = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        Bowl { k, c, block }
    }
}

impl Objective for Bowl {
    fn block(&self) -> usize {
        self.block
    }
    fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
        let mut e = 0.0;
        for i in 0..x.len() {
            let d = x[i] - self.c[i];
            f[i] = -self.k[i] * d;
            e += 0.5 * self.k[i] * d * d;
        }
        e
    }
}

/// Σ over blocks (a, b) of (1 − a)² + 100 (b − a²)²; minimum (1, 1) in every block.
pub struct Rosenbrock;

impl Objective for Rosenbrock {
    fn block(&self) -> usize {
        2
    }
    fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
        let mut e = 0.0;
        for (xb, fb) in x.chunks_exact(2).zip(f.chunks_exact_mut(2)) {
            let (a, b) = (xb[0], xb[1]);
            let w = b - a * a;
            e += (1.0 - a).powi(2) + 100.0 * w * w;
            fb[0] = 2.0 * (1.0 - a) + 400.0 * a * w;
            fb[1] = -200.0 * w;
        }
        e
    }
}

/// N disks of radius R on the x axis between flat walls at x = 0 and x = L, Hertz
/// repulsion U = (2/5) k √R_eff δ^{5/2} (R_eff = R/2 for every contact, walls included),
/// plus a transverse trap ½ k_y y². With L < 2RN every contact has the same overlap
/// δ* = (2RN − L)/(N + 1) at the minimum: x_i = R − δ* + i (2R − δ*), y_i = 0.
pub struct HertzChain {
    pub n: usize,
    pub r: f64,
    pub len: f64,
    pub k: f64,
    pub k_y: f64,
}

impl HertzChain {
    pub fn new() -> Self {
        HertzChain {
            n: 10,
            r: 0.5,
            len: 10.0 - 11.0 * 0.01,
            k: 1000.0,
            k_y: 10.0,
        }
    }
    pub fn delta_star(&self) -> f64 {
        (2.0 * self.r * self.n as f64 - self.len) / (self.n as f64 + 1.0)
    }
    pub fn minimum(&self) -> Vec<f64> {
        let d = self.delta_star();
        (0..self.n)
            .flat_map(|i| [self.r - d + i as f64 * (2.0 * self.r - d), 0.0])
            .collect()
    }
    /// Energy of one contact with overlap δ and its force magnitude.
    fn contact(&self, delta: f64) -> (f64, f64) {
        if delta <= 0.0 {
            return (0.0, 0.0);
        }
        let c = self.k * (0.5 * self.r).sqrt();
        (0.4 * c * delta.powf(2.5), c * delta.powf(1.5))
    }
}

impl Objective for HertzChain {
    fn block(&self) -> usize {
        2
    }
    fn evaluate(&mut self, x: &[f64], f: &mut [f64]) -> f64 {
        f.fill(0.0);
        let mut e = 0.0;
        for i in 0..self.n {
            let (xi, yi) = (x[2 * i], x[2 * i + 1]);
            e += 0.5 * self.k_y * yi * yi;
            f[2 * i + 1] -= self.k_y * yi;
            let (ul, fl) = self.contact(self.r - xi);
            let (ur, fr) = self.contact(xi + self.r - self.len);
            e += ul + ur;
            f[2 * i] += fl - fr;
            for j in i + 1..self.n {
                let (dx, dy) = (x[2 * j] - xi, x[2 * j + 1] - yi);
                let l = (dx * dx + dy * dy).sqrt();
                let (u, fm) = self.contact(2.0 * self.r - l);
                e += u;
                let (ux, uy) = (dx / l, dy / l);
                f[2 * i] -= fm * ux;
                f[2 * i + 1] -= fm * uy;
                f[2 * j] += fm * ux;
                f[2 * j + 1] += fm * uy;
            }
        }
        e
    }
}

pub fn f_max_at(obj: &mut dyn Objective, x: &[f64]) -> (f64, f64) {
    let mut f = vec![0.0; x.len()];
    let e = obj.evaluate(x, &mut f);
    let fm = f
        .chunks(obj.block())
        .map(|b| b.iter().map(|a| a * a).sum::<f64>().sqrt())
        .fold(0.0, f64::max);
    (e, fm)
}
