//! The damped contact law of LAMMPS `pair_style gran/hertz/history` (and `fix
//! wall/gran/region hertz/history`): a Hertz spring plus a normal dashpot,
//!
//! F_i = √(R_eff δ) · (k_n δ − m_eff γ_n v_n) · n,   n = (x_i − x_j)/ℓ, v_n = (v_i − v_j)·n,
//!
//! with m_eff = m_i m_j/(m_i + m_j) between two disks and m_eff = m_i against the outer
//! wall and the (frozen, infinitely heavy) central disk. Every mobile disk has unit mass
//! (docs/physics.md §1), so m_eff = 1/2 between disks and 1 at the walls. The dashpot can
//! make the total force attractive at the end of a collision; LAMMPS keeps that unless
//! `limit_damping` is set, which clips the total force at zero. Both are offered.
//!
//! The elastic and the dashpot parts are returned in separate arrays, so that an
//! integrator can tally the energy each channel removes and stop on either force.

use glam::DVec2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use wide::f64x2;

use crate::config::ContactError;
use crate::field::{ForceField, Totals, reduce_partials};
use crate::neighbour::{CHUNK, ChunkList};

/// Normal damping of the contact law (LAMMPS `gran/hertz/history`'s γ_n).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NormalDamping {
    /// γ_n, in 1/(time·length^{1/2}) for Hertz (the dashpot force is √(R_eff δ) m_eff γ_n v_n).
    pub gamma_n: f64,
    /// Clip the total normal force at zero (LAMMPS `limit_damping`), so that a contact
    /// never attracts. Default false, as LAMMPS.
    pub limit_damping: bool,
}

impl NormalDamping {
    /// Check that γ_n is finite and ≥ 0.
    pub fn validate(&self) -> Result<(), ContactError> {
        if !(self.gamma_n >= 0.0 && self.gamma_n.is_finite()) {
            return Err(ContactError::BadParameter(format!(
                "gamma_n = {} must be finite and ≥ 0",
                self.gamma_n
            )));
        }
        Ok(())
    }
}

/// Mass of every mobile disk (docs/physics.md §1).
pub const DISK_MASS: f64 = 1.0;

/// One damped entry with precomputed (R_i + R_j, k_n √R_eff) and g = m_eff γ_n / k_n:
/// (elastic force vector, dashpot force vector, δ F_el, ℓ F_el). The scalar twin of the
/// lanes of [`damped_stream`]: the same IEEE operations in the same order.
#[inline(always)]
fn damped_entry(
    xi: DVec2,
    xj: DVec2,
    vi: DVec2,
    vj: DVec2,
    c: [f64; 2],
    g: f64,
    limit: bool,
) -> (DVec2, DVec2, f64, f64) {
    let dx = xi.x - xj.x;
    let dy = xi.y - xj.y;
    let l = (dx * dx + dy * dy).sqrt();
    let t = c[0] - l;
    let delta = if t > 0.0 { t } else { 0.0 };
    let kc = c[1] * delta.sqrt();
    let fel = kc * delta;
    let lg = if l > f64::MIN_POSITIVE {
        l
    } else {
        f64::MIN_POSITIVE
    };
    let inv = 1.0 / lg;
    let vn = ((vi.x - vj.x) * dx + (vi.y - vj.y) * dy) * inv;
    let mut fd = kc * g * vn;
    if limit && fd > fel {
        fd = fel;
    }
    let (ge, gd) = (fel * inv, fd * inv);
    (
        DVec2::new(dx * ge, dy * ge),
        DVec2::new(-(dx * gd), -(dy * gd)),
        fel * delta,
        l * fel,
    )
}

/// The damped counterpart of the conservative half stream: entry (i, j) adds the elastic
/// force to `fch[i]`, the dashpot force to `dch[i]` and, when `LOCAL`, their opposites
/// to disk j of the chunk. Returns (Σ δ F_el, Σ ℓ F_el).
///
/// Without `DASH` (γ_n = 0) the velocities are not read and `dch` is not written: the
/// elastic forces are the same operations in the same order, so the same bits, and the
/// stream costs what the conservative one does.
#[inline(always)]
fn damped_stream<const LOCAL: bool, const DASH: bool>(
    ij: &[[u32; 2]],
    coef: &[[f64; 2]],
    (pch, vch): (&[DVec2], &[DVec2]),
    (pos, vel): (&[DVec2], &[DVec2]),
    g: f64,
    limit: bool,
    (fch, dch): (&mut [DVec2], &mut [DVec2]),
) -> (f64, f64) {
    let zero = f64x2::ZERO;
    let one = f64x2::splat(1.0);
    let tiny = f64x2::splat(f64::MIN_POSITIVE);
    let gg = f64x2::splat(g);
    let (mut e, mut v) = (zero, zero);
    let other = |j: u32| {
        if LOCAL {
            (pch[j as usize], vch[j as usize])
        } else {
            (pos[j as usize], vel[j as usize])
        }
    };
    let ps = ij.chunks_exact(2);
    let cs = coef.chunks_exact(2);
    let (pr, cr) = (ps.remainder(), cs.remainder());
    let other_pos = |j: u32| {
        if LOCAL {
            pch[j as usize]
        } else {
            pos[j as usize]
        }
    };
    for (p, c) in ps.zip(cs) {
        let (i0, i1) = (p[0][0] as usize, p[1][0] as usize);
        let (a, b) = (pch[i0], pch[i1]);
        let (ja, jb) = (other_pos(p[0][1]), other_pos(p[1][1]));
        let dx = f64x2::new([a.x, b.x]) - f64x2::new([ja.x, jb.x]);
        let dy = f64x2::new([a.y, b.y]) - f64x2::new([ja.y, jb.y]);
        let s = f64x2::new([c[0][0], c[1][0]]);
        let k = f64x2::new([c[0][1], c[1][1]]);
        let l = (dx * dx + dy * dy).sqrt();
        let delta = (s - l).fast_max(zero);
        let kc = k * delta.sqrt();
        let fel = kc * delta;
        let inv = one / l.fast_max(tiny);
        let ge = fel * inv;
        e += fel * delta;
        v += l * fel;
        let (ex, ey) = ((dx * ge).to_array(), (dy * ge).to_array());
        let (e0, e1) = (DVec2::new(ex[0], ey[0]), DVec2::new(ex[1], ey[1]));
        fch[i0] += e0;
        if LOCAL {
            fch[p[0][1] as usize] -= e0;
        }
        fch[i1] += e1;
        if LOCAL {
            fch[p[1][1] as usize] -= e1;
        }
        if DASH {
            let (va, vb) = (vch[i0], vch[i1]);
            let ((_, wa), (_, wb)) = (other(p[0][1]), other(p[1][1]));
            let dvx = f64x2::new([va.x, vb.x]) - f64x2::new([wa.x, wb.x]);
            let dvy = f64x2::new([va.y, vb.y]) - f64x2::new([wa.y, wb.y]);
            let vn = (dvx * dx + dvy * dy) * inv;
            let mut fd = kc * gg * vn;
            if limit {
                fd = fd.fast_min(fel);
            }
            let gd = fd * inv;
            // the dashpot force on i is −(dx, dy) gd: subtracting (dx, dy) gd is the
            // same IEEE operation as adding its negation, without the negations
            let (qx, qy) = ((dx * gd).to_array(), (dy * gd).to_array());
            let (d0, d1) = (DVec2::new(qx[0], qy[0]), DVec2::new(qx[1], qy[1]));
            dch[i0] -= d0;
            if LOCAL {
                dch[p[0][1] as usize] += d0;
            }
            dch[i1] -= d1;
            if LOCAL {
                dch[p[1][1] as usize] += d1;
            }
        }
    }
    let (mut e, mut v) = (e.to_array(), v.to_array());
    if let (Some(p), Some(&c)) = (pr.first(), cr.first()) {
        let i = p[0] as usize;
        let xj = other_pos(p[1]);
        let (vi, vj) = if DASH {
            (vch[i], other(p[1]).1)
        } else {
            (DVec2::ZERO, DVec2::ZERO)
        };
        let (fe, fdv, de, dv) = damped_entry(pch[i], xj, vi, vj, c, g, limit);
        e[0] += de;
        v[0] += dv;
        fch[i] += fe;
        if LOCAL {
            fch[p[1] as usize] -= fe;
        }
        if DASH {
            dch[i] += fdv;
            if LOCAL {
                dch[p[1] as usize] -= fdv;
            }
        }
    }
    (e[0] + e[1], v[0] + v[1])
}

/// (Σ δ F_el, Σ ℓ F_el) of a chunk's local pairs and of its entries across chunks.
type StreamSums = ((f64, f64), (f64, f64));

/// A chunk's two damped streams: its local pairs, then its entries across chunks.
#[inline(always)]
fn chunk_streams<const DASH: bool>(
    lch: &ChunkList,
    mine: (&[DVec2], &[DVec2]),
    all: (&[DVec2], &[DVec2]),
    g: f64,
    limit: bool,
    (fch, dch): (&mut [DVec2], &mut [DVec2]),
) -> StreamSums {
    let local = damped_stream::<true, DASH>(
        &lch.loc_ij,
        &lch.loc_coef,
        mine,
        all,
        g,
        limit,
        (&mut *fch, &mut *dch),
    );
    let remote =
        damped_stream::<false, DASH>(&lch.rem_ij, &lch.rem_coef, mine, all, g, limit, (fch, dch));
    (local, remote)
}

impl ForceField {
    /// Forces of the damped contact law at positions `pos` and velocities `vel`: the
    /// elastic (Hertz) part into `elastic`, the dashpot part into `dashpot` (the total
    /// force on disk i is their sum). The totals (energy, virial, wall sums) are those of
    /// the elastic part: the state's conservative observables. With γ_n = 0 `elastic`
    /// equals [`compute`](Self::compute)'s forces to rounding and `dashpot` is zero.
    /// Rebuilds the neighbour list when the rebuild rule requires it. Bitwise the same
    /// for any rayon thread count.
    pub fn compute_damped(
        &mut self,
        pos: &[DVec2],
        vel: &[DVec2],
        damping: NormalDamping,
        elastic: &mut [DVec2],
        dashpot: &mut [DVec2],
    ) -> Totals {
        let n = self.radius.len();
        assert!(
            pos.len() == n && vel.len() == n && elastic.len() == n && dashpot.len() == n,
            "positions, velocities, forces and radii differ in length"
        );
        if !self.list.fits(n, self.r_in, self.r_out) {
            self.list.build(pos, &self.radius, self.r_in, self.r_out);
        }
        let lim = 0.25 * self.list.skin() * self.list.skin();
        let kn = self.params.kn;
        // pairs: m_eff = m/2, and the list's coefficients carry k_n
        let g = 0.5 * DISK_MASS * damping.gamma_n / kn;
        let limit = damping.limit_damping;
        let mut t = self.damped_pairs(pos, vel, g, limit, elastic, dashpot);
        if t.2 > lim {
            self.list.build(pos, &self.radius, self.r_in, self.r_out);
            t = self.damped_pairs(pos, vel, g, limit, elastic, dashpot);
        }
        let mut t = Totals {
            energy: t.0,
            virial: t.1,
            ..Totals::default()
        };
        // against the frozen central disk and the wall, m_eff = m
        let gw = DISK_MASS * damping.gamma_n;
        let wall_contact = |kn: f64, reff: f64, delta: f64, vn: f64| -> (f64, f64) {
            let ph = (reff * delta).sqrt();
            let fel = kn * delta * ph;
            let mut fd = gw * vn * ph;
            if limit && fd > fel {
                fd = fel;
            }
            (fel, fd)
        };
        let r_in = self.r_in;
        for &i in &self.list.inner {
            let i = i as usize;
            let (xi, ri) = (pos[i], self.radius[i]);
            let s = ri + r_in;
            let d2 = xi.length_squared();
            if d2 < s * s {
                let l = d2.sqrt();
                let delta = s - l;
                let dir = if l > 0.0 { xi / l } else { DVec2::X };
                let (fel, fd) = wall_contact(kn, ri * r_in / s, delta, vel[i].dot(dir));
                elastic[i] += dir * fel;
                dashpot[i] -= dir * fd;
                t.energy += 0.4 * fel * delta;
                t.virial += l * fel;
                t.inner_force += fel;
                t.inner_force_vec -= dir * fel;
            }
        }
        let r_out = self.r_out;
        let kn_wall = self.params.wall_kn();
        for &i in &self.list.wall {
            let i = i as usize;
            let (xi, ri) = (pos[i], self.radius[i]);
            let l = xi.length();
            let delta = l + ri - r_out;
            if delta > 0.0 {
                // the normal points from the wall into the annulus: n = −x̂
                let dir = xi / l;
                let (fel, fd) = wall_contact(
                    kn_wall,
                    self.params.wall_reff(ri, r_out),
                    delta,
                    -vel[i].dot(dir),
                );
                elastic[i] -= dir * fel;
                dashpot[i] += dir * fd;
                t.energy += 0.4 * fel * delta;
                t.wall_force += fel;
                t.wall_force_vec += dir * fel;
                t.wall_moment += l * fel;
                t.wall_de_dr_out += self.params.wall_de_dr_out(ri, r_out, fel, delta);
            }
        }
        t
    }

    /// Disk–disk part of [`compute_damped`](Self::compute_damped): (energy, virial, max
    /// squared displacement since the last list build).
    fn damped_pairs(
        &mut self,
        pos: &[DVec2],
        vel: &[DVec2],
        g: f64,
        limit: bool,
        elastic: &mut [DVec2],
        dashpot: &mut [DVec2],
    ) -> (f64, f64, f64) {
        let list = &self.list;
        let ref_pos = &list.ref_pos[..];
        self.partials.resize(list.chunks.len(), (0.0, 0.0, 0.0));
        elastic
            .par_chunks_mut(CHUNK)
            .zip(dashpot.par_chunks_mut(CHUNK))
            .zip(list.chunks.par_iter())
            .zip(self.partials.par_iter_mut())
            .enumerate()
            .for_each(|(ci, (((fch, dch), lch), part))| {
                let base = ci * CHUNK;
                let m = fch.len();
                let (pch, vch) = (&pos[base..base + m], &vel[base..base + m]);
                let moved = pch
                    .iter()
                    .zip(&ref_pos[base..base + m])
                    .fold(0.0f64, |mx, (a, b)| mx.max((*a - *b).length_squared()));
                fch.fill(DVec2::ZERO);
                dch.fill(DVec2::ZERO);
                let out = (&mut *fch, &mut *dch);
                // no dashpot (g = 0): its forces are zero, so neither read nor write them
                let ((e1, v1), (e2, v2)) = if g == 0.0 {
                    chunk_streams::<false>(lch, (pch, vch), (pos, vel), g, limit, out)
                } else {
                    chunk_streams::<true>(lch, (pch, vch), (pos, vel), g, limit, out)
                };
                *part = (0.4 * e1 + 0.2 * e2, v1 + 0.5 * v2, moved);
            });
        reduce_partials(&self.partials)
    }
}
