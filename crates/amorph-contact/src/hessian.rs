//! The Hessian of the contact energy, as 2×2 blocks on the neighbour list's pattern, for
//! a Newton minimiser.
//!
//! For a contact at distance ℓ along the unit vector n, with force F(δ) and stiffness
//! k_c = dF/dδ = (3/2) F/δ, the block of the energy's Hessian in the contact's relative
//! coordinate is K = k_c n nᵀ − (F/ℓ)(1 − n nᵀ) for a disk–disk or disk–central-disk
//! contact (δ = s − ℓ) and K = k_c n nᵀ + (F/|x|)(1 − n nᵀ) for the wall (δ = |x| + r −
//! r_out). A pair adds K to both diagonal blocks and −K to the off-diagonal ones.

use glam::DVec2;

use crate::field::ForceField;
use crate::hertz::hertz_force;

/// The Hessian of the energy of [`ForceField::compute`] at some positions, as symmetric
/// 2×2 blocks: one diagonal block per disk and one off-diagonal block per pair of the
/// neighbour list (in contact or not: a pair apart has a zero block, so that the pattern
/// is that of the list and changes only when the list is rebuilt).
#[derive(Clone, Debug, Default)]
pub struct Hessian {
    /// Disk i's diagonal block `[xx, xy, yx, yy]`.
    pub diag: Vec<[f64; 4]>,
    /// Off-diagonal blocks (i, j, H_ij) with i > j, row-major `[xx, xy, yx, yy]`
    /// (H_ji is its transpose), in the order of the list: i increasing, then j as listed.
    pub off: Vec<(u32, u32, [f64; 4])>,
    /// How many list builds the force field had made when this pattern was taken: the
    /// pattern of two Hessians with the same value is the same.
    pub list_builds: usize,
}

#[inline]
fn block(n: DVec2, normal: f64, tangential: f64) -> [f64; 4] {
    // normal n nᵀ + tangential (1 − n nᵀ)
    let d = normal - tangential;
    [
        tangential + d * n.x * n.x,
        d * n.x * n.y,
        d * n.x * n.y,
        tangential + d * n.y * n.y,
    ]
}

#[inline]
fn add(a: &mut [f64; 4], b: &[f64; 4]) {
    for k in 0..4 {
        a[k] += b[k];
    }
}

impl ForceField {
    /// The Hessian of the energy at `pos` (see [`Hessian`]); rebuilds the neighbour list
    /// first if the rebuild rule requires it. Serial.
    pub fn hessian(&mut self, pos: &[DVec2]) -> Hessian {
        self.list.ensure(pos, &self.radius, self.r_in, self.r_out);
        let n = pos.len();
        let kn = self.params.kn;
        let mut diag = vec![[0.0; 4]; n];
        let mut off = Vec::with_capacity(self.list.len() / 2 + 1);
        for i in 0..n {
            let (xi, ri) = (pos[i], self.radius[i]);
            for &j in self.list.neighbours(i) {
                let j = j as usize;
                if j >= i {
                    continue;
                }
                let rj = self.radius[j];
                let s = ri + rj;
                let d = xi - pos[j];
                let l = d.length();
                let delta = s - l;
                let k = if delta > 0.0 && l > 0.0 {
                    let f = hertz_force(kn, ri * rj / s, delta);
                    block(d / l, 1.5 * f / delta, -f / l)
                } else {
                    [0.0; 4]
                };
                add(&mut diag[i], &k);
                add(&mut diag[j], &k);
                off.push((i as u32, j as u32, k.map(|v| -v)));
            }
        }
        for &i in &self.list.inner {
            let i = i as usize;
            let (xi, ri) = (pos[i], self.radius[i]);
            let s = ri + self.r_in;
            let l = xi.length();
            let delta = s - l;
            if delta > 0.0 && l > 0.0 {
                let f = hertz_force(kn, ri * self.r_in / s, delta);
                add(&mut diag[i], &block(xi / l, 1.5 * f / delta, -f / l));
            }
        }
        let kw = self.params.wall_kn();
        for &i in &self.list.wall {
            let i = i as usize;
            let (xi, ri) = (pos[i], self.radius[i]);
            let l = xi.length();
            let delta = l + ri - self.r_out;
            if delta > 0.0 {
                let f = hertz_force(kw, self.params.wall_reff(ri, self.r_out), delta);
                add(&mut diag[i], &block(xi / l, 1.5 * f / delta, f / l));
            }
        }
        Hessian {
            diag,
            off,
            list_builds: self.list.builds(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Config, ContactParams};

    /// A small jammed-ish annulus: disks on a ring squeezed between the central disk and
    /// the wall, and a second ring, jittered so that no contact is symmetric.
    fn config() -> Config {
        let mut pos = Vec::new();
        let mut radius = Vec::new();
        let mut s = 7u64;
        let mut u = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for ring in 0..3 {
            let rr = 1.45 + 0.98 * ring as f64;
            let m = (2.0 * std::f64::consts::PI * rr / 0.98).floor() as usize;
            for k in 0..m {
                let a = 2.0 * std::f64::consts::PI * (k as f64 + 0.1 * u()) / m as f64;
                let r = rr + 0.03 * u();
                pos.push(DVec2::new(r * a.cos(), r * a.sin()));
                radius.push(if k % 2 == 0 { 0.5 } else { 0.52 });
            }
        }
        Config {
            pos,
            radius,
            r_in: 0.97,
            r_out: 3.88,
        }
    }

    /// Every block agrees with a central finite difference of the forces, on a
    /// configuration with disk–disk, central-disk and wall contacts.
    #[test]
    fn hessian_is_the_derivative_of_the_forces() {
        let cfg = config();
        let mut ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
        let n = cfg.n();
        let h = ff.hessian(&cfg.pos);
        // dense Hessian from the blocks
        let mut dense = vec![0.0; 4 * n * n];
        let at = |r: usize, c: usize| r * 2 * n + c;
        for i in 0..n {
            for a in 0..2 {
                for b in 0..2 {
                    dense[at(2 * i + a, 2 * i + b)] = h.diag[i][2 * a + b];
                }
            }
        }
        for &(i, j, k) in &h.off {
            let (i, j) = (i as usize, j as usize);
            for a in 0..2 {
                for b in 0..2 {
                    dense[at(2 * i + a, 2 * j + b)] = k[2 * a + b];
                    dense[at(2 * j + b, 2 * i + a)] = k[2 * a + b];
                }
            }
        }
        let t = {
            let mut f = vec![DVec2::ZERO; n];
            ff.compute(&cfg.pos, &mut f)
        };
        assert!(
            t.wall_force > 0.0 && t.inner_force > 0.0,
            "the test needs both walls"
        );
        let mut scale: f64 = 0.0;
        let mut worst: f64 = 0.0;
        let step = 1e-7;
        for c in 0..2 * n {
            let mut fp = vec![DVec2::ZERO; n];
            let mut fm = vec![DVec2::ZERO; n];
            let mut p = cfg.pos.clone();
            p[c / 2][c % 2] += step;
            ff.compute(&p, &mut fp);
            p[c / 2][c % 2] -= 2.0 * step;
            ff.compute(&p, &mut fm);
            for r in 0..2 * n {
                // H = −dF/dx
                let fd = -(fp[r / 2][r % 2] - fm[r / 2][r % 2]) / (2.0 * step);
                scale = scale.max(fd.abs());
                worst = worst.max((fd - dense[at(r, c)]).abs());
            }
        }
        assert!(scale > 1.0, "no contacts");
        assert!(
            worst <= 1e-5 * scale,
            "worst |H − FD| = {worst:e} of {scale:e}"
        );
    }
}
