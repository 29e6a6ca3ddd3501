//! The force kernels: Hertz forces, energy, virial and wall forces over a neighbour list
//! (the parameters are in `params.rs`, the list and its chunks in `neighbour.rs`).

use glam::DVec2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use wide::f64x2;

use crate::annulus::{touches_central, touches_wall};
use crate::config::{Config, ContactError};
use crate::cross_check::Kernel;
use crate::hertz::{hertz_energy, hertz_force};
use crate::neighbour::{CHUNK, ListState, NeighbourList};
use crate::params::ContactParams;

/// What a per-disk kernel reads: disk i and its neighbour entries.
pub(crate) struct DiskInput<'a> {
    xi: DVec2,
    ri: f64,
    nbrs: &'a [u32],
    pos: &'a [DVec2],
    radius: &'a [f64],
}

// The per-disk reference kernel returns (F_i, Σ δ F, Σ ℓ F) over the entries of disk i,
// divided by k_n (its caller multiplies). Kernels are branch-free: a non-touching neighbour gets δ = 0 and adds exactly zero
// (contact/no-contact is unpredictable, a mispredicted branch costs more than the
// arithmetic). `max(f64::MIN_POSITIVE)` keeps coincident centres finite.

/// [`Kernel::Radii`].
#[inline(always)]
fn disk_radii(d: &DiskInput<'_>) -> (DVec2, f64, f64) {
    let (mut fi, mut e, mut v) = (DVec2::ZERO, 0.0, 0.0);
    for &j in d.nbrs {
        let j = j as usize;
        let dx = d.xi - d.pos[j];
        let rj = d.radius[j];
        let s = d.ri + rj;
        let l = dx.length_squared().sqrt();
        let delta = (s - l).max(0.0);
        let fm = hertz_force(1.0, d.ri * rj / s, delta);
        fi += dx * (fm / l.max(f64::MIN_POSITIVE));
        e += fm * delta;
        v += l * fm;
    }
    (fi, e, v)
}

/// One entry with precomputed (R_i + R_j, k_n √R_eff): (force vector, δF, ℓF).
#[inline(always)]
fn entry(xi: DVec2, xj: DVec2, c: [f64; 2]) -> (f64, f64, f64, f64) {
    let dx = xi.x - xj.x;
    let dy = xi.y - xj.y;
    let l = (dx * dx + dy * dy).sqrt();
    let t = c[0] - l;
    let delta = if t > 0.0 { t } else { 0.0 };
    let fm = c[1] * delta * delta.sqrt();
    let lg = if l > f64::MIN_POSITIVE {
        l
    } else {
        f64::MIN_POSITIVE
    };
    let g = fm / lg;
    (dx * g, dy * g, fm * delta, l * fm)
}

/// One flat stream of [`Kernel::Half`], two entries per step, in a fixed order: entry
/// (i, j) adds F_ij to `fch[i]` and, when `LOCAL` (j chunk-relative), −F_ij to `fch[j]`;
/// otherwise j indexes `pos`. When `SCALED`, a disk's position is its entry of `pch` or
/// `pos` times `scale`, multiplied as it is read (the product a pass placing the
/// disks would have stored, so the same bits). Returns (Σ δF, Σ ℓF) (the coefficients
/// carry k_n).
#[inline(always)]
fn half_stream<const LOCAL: bool, const SCALED: bool>(
    ij: &[[u32; 2]],
    coef: &[[f64; 2]],
    pch: &[DVec2],
    pos: &[DVec2],
    scale: f64,
    fch: &mut [DVec2],
) -> (f64, f64) {
    let zero = f64x2::ZERO;
    let tiny = f64x2::splat(f64::MIN_POSITIVE);
    let (mut e, mut v) = (zero, zero);
    let at = |q: DVec2| if SCALED { q * scale } else { q };
    let xj = |j: u32| {
        at(if LOCAL {
            pch[j as usize]
        } else {
            pos[j as usize]
        })
    };
    let ps = ij.chunks_exact(2);
    let cs = coef.chunks_exact(2);
    let (pr, cr) = (ps.remainder(), cs.remainder());
    for (p, c) in ps.zip(cs) {
        let (i0, i1) = (p[0][0] as usize, p[1][0] as usize);
        let (a, b) = (at(pch[i0]), at(pch[i1]));
        let (ja, jb) = (xj(p[0][1]), xj(p[1][1]));
        let dx = f64x2::new([a.x, b.x]) - f64x2::new([ja.x, jb.x]);
        let dy = f64x2::new([a.y, b.y]) - f64x2::new([ja.y, jb.y]);
        let s = f64x2::new([c[0][0], c[1][0]]);
        let k = f64x2::new([c[0][1], c[1][1]]);
        let l = (dx * dx + dy * dy).sqrt();
        let delta = (s - l).fast_max(zero);
        let fm = k * delta * delta.sqrt();
        let g = fm / l.fast_max(tiny);
        e += fm * delta;
        v += l * fm;
        let (cx, cy) = ((dx * g).to_array(), (dy * g).to_array());
        let (c0, c1) = (DVec2::new(cx[0], cy[0]), DVec2::new(cx[1], cy[1]));
        fch[i0] += c0;
        if LOCAL {
            fch[p[0][1] as usize] -= c0;
        }
        fch[i1] += c1;
        if LOCAL {
            fch[p[1][1] as usize] -= c1;
        }
    }
    let (mut e, mut v) = (e.to_array(), v.to_array());
    if let (Some(p), Some(&c)) = (pr.first(), cr.first()) {
        let (x, y, de, dv) = entry(at(pch[p[0] as usize]), xj(p[1]), c);
        e[0] += de;
        v[0] += dv;
        fch[p[0] as usize] += DVec2::new(x, y);
        if LOCAL {
            fch[p[1] as usize] -= DVec2::new(x, y);
        }
    }
    (e[0] + e[1], v[0] + v[1])
}

/// One chunk of [`Kernel::Half`] (its disks `pch`, at `scale ·` them when `SCALED`): the
/// pair forces into `fch`, and (energy, virial, max squared move since the list was
/// built).
#[inline(always)]
fn half_chunk<const SCALED: bool>(
    lch: &crate::neighbour::ChunkList,
    pch: &[DVec2],
    pos: &[DVec2],
    ref_pos: &[DVec2],
    scale: f64,
    fch: &mut [DVec2],
) -> (f64, f64, f64) {
    let at = |q: DVec2| if SCALED { q * scale } else { q };
    let moved = pch
        .iter()
        .zip(ref_pos)
        .fold(0.0f64, |m, (a, b)| m.max((at(*a) - *b).length_squared()));
    fch.fill(DVec2::ZERO);
    let (e1, v1) = half_stream::<true, SCALED>(&lch.loc_ij, &lch.loc_coef, pch, pos, scale, fch);
    let (e2, v2) = half_stream::<false, SCALED>(&lch.rem_ij, &lch.rem_coef, pch, pos, scale, fch);
    // the coefficients carry k_n; local pairs seen once, remote ones twice
    (0.4 * e1 + 0.2 * e2, v1 + 0.5 * v2, moved)
}

/// Disks per parallel task of [`place`] (elementwise: the same bits for any thread count).
const PLACE_MIN: usize = 4096;

/// `placed[i] = reduced[i] * scale`, resized to fit: the positions
/// [`ForceField::compute_grouped_scaled`] evaluates at, placed (in parallel; the same
/// bits for any thread count).
pub fn place(reduced: &[DVec2], scale: f64, placed: &mut Vec<DVec2>) {
    placed.resize(reduced.len(), DVec2::ZERO);
    placed
        .par_iter_mut()
        .with_min_len(PLACE_MIN)
        .zip(reduced.par_iter())
        .for_each(|(x, s)| *x = *s * scale);
}

/// Sums returned by one force evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Totals {
    /// Total elastic energy E (pairs, wall, central disk).
    pub energy: f64,
    /// Σ ℓ_c F_c over disk–disk and disk–central-disk contacts (virial sum).
    pub virial: f64,
    /// Σ |F| over outer-wall contacts.
    pub wall_force: f64,
    /// Σ |F| over central-disk contacts.
    pub inner_force: f64,
    /// Net force exerted by the disks on the outer wall.
    pub wall_force_vec: DVec2,
    /// Net force exerted by the disks on the central disk.
    pub inner_force_vec: DVec2,
    /// Σ |x_i| F over outer-wall contacts: the wall contacts' moment about the centre
    /// (the wall's share of Σ_i x_i·F_i, with the sign of a force pushing inward).
    #[serde(default)]
    pub wall_moment: f64,
    /// ∂E/∂r_out at fixed disk positions: −Σ_wall F, plus, with
    /// [`WallReff::Lammps`](crate::WallReff::Lammps), the change of the effective radius
    /// with r_out.
    #[serde(default)]
    pub wall_de_dr_out: f64,
}

impl Totals {
    /// dE/dr_out when every disk position is scaled with the wall about the centre
    /// (x_i = (r_out/r_out0) s_i at fixed s_i, r_in fixed):
    /// (Σ_i x_i·∇_i E)/r_out + ∂E/∂r_out = (wall_moment − virial)/r_out + wall_de_dr_out.
    /// The disk–disk and central-disk contacts enter through the virial Σ ℓ F (for a pair,
    /// x_i·F_ij + x_j·F_ji = ℓ F), the wall through its moment Σ |x_i| F.
    pub fn de_dr_out_affine(&self, r_out: f64) -> f64 {
        (self.wall_moment - self.virial) / r_out + self.wall_de_dr_out
    }
}

/// The fraction of the stable step 2/√λ of [`ForceField::curvature_bound`] that FIRE's
/// adaptive `dt_max` takes in amorph's CLI and xtasks: the bound is 2.7–3.6× the largest
/// eigenvalue of a packing's Hessian (tested), so 0.9 of its step is about half the true
/// stable step (at 0.7–0.9 of a tight bound FIRE oscillates at the stability edge).
pub const CURVATURE_BOUND_DT_FRACTION: f64 = 0.9;

/// The force engine for one container (radii, r_in, r_out fixed between calls unless set).
#[derive(Clone, Debug)]
pub struct ForceField {
    pub(crate) params: ContactParams,
    pub(crate) radius: Vec<f64>,
    pub(crate) r_in: f64,
    pub(crate) r_out: f64,
    pub(crate) list: NeighbourList,
    pub(crate) partials: Vec<(f64, f64, f64)>,
    /// The central-disk and wall terms of the last evaluation, one per candidate of the
    /// list's `inner` and `wall` (summed into the totals in that order).
    inner_terms: Vec<RimTerm>,
    wall_terms: Vec<RimTerm>,
    kernel: Kernel,
}

/// One disk's contact with the central disk or the wall, as its share of the totals.
#[derive(Clone, Copy, Debug, Default)]
struct RimTerm {
    hit: bool,
    /// (2/5) F δ.
    energy: f64,
    /// ℓ F: the virial term (central disk) or the moment |x_i| F (wall).
    moment: f64,
    fm: f64,
    /// F along the centre–disk direction.
    fvec: DVec2,
    /// ∂E/∂r_out at fixed positions (wall).
    de_dr_out: f64,
}

impl ForceField {
    /// A force field for the radii and container of `cfg` (positions are not stored).
    pub fn new(cfg: &Config, params: ContactParams) -> Result<Self, ContactError> {
        cfg.validate()?;
        params.validate()?;
        Ok(ForceField {
            params,
            radius: cfg.radius.clone(),
            r_in: cfg.r_in,
            r_out: cfg.r_out,
            list: NeighbourList::with_coef_scale(params.skin, params.kn),
            partials: Vec::new(),
            inner_terms: Vec::new(),
            wall_terms: Vec::new(),
            kernel: Kernel::default(),
        })
    }

    /// The contact parameters.
    pub fn params(&self) -> &ContactParams {
        &self.params
    }

    /// Radii of the mobile disks.
    pub fn radius(&self) -> &[f64] {
        &self.radius
    }

    /// Current central-disk radius.
    pub fn r_in(&self) -> f64 {
        self.r_in
    }

    /// Current wall radius.
    pub fn r_out(&self) -> f64 {
        self.r_out
    }

    /// Change the central disk's radius (inflation, deflation).
    pub fn set_r_in(&mut self, r_in: f64) {
        self.r_in = r_in;
    }

    /// Change the wall radius.
    pub fn set_r_out(&mut self, r_out: f64) {
        self.r_out = r_out;
    }

    /// Change the wall radius and keep the neighbour list when that is safe: when the
    /// wall has moved inward by less than half the skin since the list was built (its
    /// wall candidates then still hold every disk that can touch it while the disks move
    /// less than half the skin, which the rebuild rule checks). Otherwise the list is
    /// rebuilt at the next evaluation, as after [`set_r_out`](Self::set_r_out). For a
    /// wall that moves a little at every step (the enthalpy minimisation of
    /// amorph-packing), where [`set_r_out`](Self::set_r_out) would rebuild every time.
    pub fn move_wall(&mut self, r_out: f64) {
        self.list.shift_wall(self.r_in, r_out);
        self.r_out = r_out;
    }

    /// Choose the disk–disk kernel variant: part of the [cross-check API](crate::cross_check)
    /// (for benchmarks and cross-checks; all agree to rounding, and each is bitwise
    /// deterministic for any thread count).
    pub fn set_kernel(&mut self, kernel: Kernel) {
        self.kernel = kernel;
    }

    /// The disk–disk kernel variant in use.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// The neighbour list (for inspection and statistics).
    pub fn neighbour_list(&self) -> &NeighbourList {
        &self.list
    }

    /// Rebuild the neighbour list from a saved [`ListState`] (see there), so that a
    /// resumed computation evaluates its forces with the same bits as the one saved.
    /// The state must be one of a force field for these radii.
    pub fn restore_list(&mut self, state: &ListState) -> Result<(), ContactError> {
        if state.ref_pos.len() != self.radius.len() {
            return Err(ContactError::LengthMismatch {
                positions: state.ref_pos.len(),
                radii: self.radius.len(),
            });
        }
        self.list.restore(state, &self.radius);
        Ok(())
    }

    /// Forces on the mobile disks at `pos` into `forces`, with the energy, virial and wall
    /// sums. Rebuilds the neighbour list if the rebuild rule requires it.
    pub fn compute(&mut self, pos: &[DVec2], forces: &mut [DVec2]) -> Totals {
        // one () per group: a vector of zero-sized values allocates nothing
        let mut out = vec![(); pos.len().div_ceil(CHUNK)];
        self.compute_grouped(pos, forces, CHUNK, &mut out, &|_, _| ())
            .expect("CHUNK is a group size")
    }

    /// Disks per [`compute_grouped`](Self::compute_grouped) group must be a multiple of
    /// this (the kernel's chunk).
    pub const GROUP_QUANTUM: usize = CHUNK;

    /// [`compute`](Self::compute), and `hook(g, forces of group g)` run once per group of
    /// `group` consecutive disks (the last one shorter) as soon as that group's forces are
    /// final, on the thread that finished them, its value put in `out[g]`: work on the
    /// fresh forces (FIRE's reduction, through amorph-fire's `Objective::evaluate_fused`)
    /// without another parallel pass over memory. `out` must have one slot per group.
    /// The hook may rewrite its group's forces (the enthalpy minimisation of
    /// amorph-packing scales them): nothing after it reads them, and when the list has
    /// to be rebuilt within the call every force is computed afresh and every hook runs
    /// again.
    /// The forces and totals are bitwise those of [`compute`](Self::compute), for any
    /// `group` and thread count: every chunk of the kernel is computed by the same code,
    /// each disk gets its central-disk and wall terms after its pairs, and the totals sum
    /// the chunks and those terms in one fixed order. Returns `None`, having done
    /// nothing, when `group` is not a positive multiple of
    /// [`GROUP_QUANTUM`](Self::GROUP_QUANTUM) or `out` has the wrong length.
    pub fn compute_grouped<T: Send>(
        &mut self,
        pos: &[DVec2],
        forces: &mut [DVec2],
        group: usize,
        out: &mut [T],
        hook: &(dyn Fn(usize, &mut [DVec2]) -> T + Sync),
    ) -> Option<Totals> {
        self.grouped(pos, None, forces, group, out, hook)
    }

    /// [`compute_grouped`](Self::compute_grouped) at the positions `scale · reduced[i]`,
    /// bitwise the same as placing the disks there first (`x = s * scale`) and calling
    /// it: the kernel multiplies each position as it reads it, so the disks' positions
    /// are not stored and read back once more per evaluation (a stream of the whole
    /// state, the preparation's enthalpy minimisation at N = 10⁶). `placed` is scratch:
    /// the positions are put there only when the neighbour list is rebuilt (and for a
    /// kernel other than the default, which then runs on them); its contents are
    /// unspecified afterwards.
    #[allow(clippy::too_many_arguments)]
    pub fn compute_grouped_scaled<T: Send>(
        &mut self,
        reduced: &[DVec2],
        scale: f64,
        placed: &mut Vec<DVec2>,
        forces: &mut [DVec2],
        group: usize,
        out: &mut [T],
        hook: &(dyn Fn(usize, &mut [DVec2]) -> T + Sync),
    ) -> Option<Totals> {
        if self.kernel != Kernel::Half {
            place(reduced, scale, placed);
            return self.grouped(placed, None, forces, group, out, hook);
        }
        self.grouped(reduced, Some((scale, placed)), forces, group, out, hook)
    }

    /// [`compute_grouped`](Self::compute_grouped) at `pos`, or with `scaled` at the
    /// positions `scale · pos` (placed into the scratch for a rebuild).
    fn grouped<T: Send>(
        &mut self,
        pos: &[DVec2],
        mut scaled: Option<(f64, &mut Vec<DVec2>)>,
        forces: &mut [DVec2],
        group: usize,
        out: &mut [T],
        hook: &(dyn Fn(usize, &mut [DVec2]) -> T + Sync),
    ) -> Option<Totals> {
        assert_eq!(
            pos.len(),
            self.radius.len(),
            "positions and radii differ in length"
        );
        assert_eq!(
            pos.len(),
            forces.len(),
            "positions and forces differ in length"
        );
        let n_groups = pos.len().div_ceil(group.max(1));
        if group == 0 || group % CHUNK != 0 || out.len() != n_groups {
            return None;
        }
        let scale = scaled.as_ref().map(|s| s.0);
        let mut build = |list: &mut NeighbourList, radius: &[f64], r_in, r_out| match &mut scaled {
            None => list.build(pos, radius, r_in, r_out),
            Some((scale, placed)) => {
                place(pos, *scale, placed);
                list.build(placed, radius, r_in, r_out);
            }
        };
        if !self.list.fits(pos.len(), self.r_in, self.r_out) {
            build(&mut self.list, &self.radius, self.r_in, self.r_out);
        }
        // The kernel also measures how far disks moved since the list was built; if one
        // moved more than half the skin, the list may miss a contact: rebuild and redo.
        let lim = 0.25 * self.list.skin() * self.list.skin();
        self.region(pos, scale, forces, group, out, hook);
        let mut sums = reduce_partials(&self.partials);
        if sums.2 > lim {
            build(&mut self.list, &self.radius, self.r_in, self.r_out);
            self.region(pos, scale, forces, group, out, hook);
            sums = reduce_partials(&self.partials);
        }
        // the totals in one fixed order: the chunks', then the central disk's and the
        // wall's terms in list order
        let (energy, virial, _) = sums;
        let mut t = Totals {
            energy,
            virial,
            ..Totals::default()
        };
        for term in self.inner_terms.iter().filter(|r| r.hit) {
            t.energy += term.energy;
            t.virial += term.moment;
            t.inner_force += term.fm;
            t.inner_force_vec -= term.fvec;
        }
        for term in self.wall_terms.iter().filter(|r| r.hit) {
            t.energy += term.energy;
            t.wall_force += term.fm;
            t.wall_force_vec += term.fvec;
            t.wall_moment += term.moment;
            t.wall_de_dr_out += term.de_dr_out;
        }
        Some(t)
    }

    /// One parallel region over groups of `group` disks (a `rayon::join` recursion that
    /// cuts every buffer at group boundaries, so nothing is allocated): each group's
    /// kernel chunks (nested, so rayon balances chunks, not groups), then its disks'
    /// central-disk and wall terms (into `inner_terms`/`wall_terms`), then the hook.
    /// Fills `partials` with the chunks' (energy, virial, max squared move).
    fn region<T: Send>(
        &mut self,
        pos: &[DVec2],
        scale: Option<f64>,
        forces: &mut [DVec2],
        group: usize,
        out: &mut [T],
        hook: &(dyn Fn(usize, &mut [DVec2]) -> T + Sync),
    ) {
        let ForceField {
            params,
            radius,
            r_in,
            r_out,
            list,
            partials,
            inner_terms,
            wall_terms,
            kernel,
        } = self;
        partials.resize(list.chunks.len(), (0.0, 0.0, 0.0));
        inner_terms.resize(list.inner.len(), RimTerm::default());
        wall_terms.resize(list.wall.len(), RimTerm::default());
        let ctx = Region {
            pos,
            scale,
            radius,
            list,
            kernel: *kernel,
            params: *params,
            r_in: *r_in,
            r_out: *r_out,
            group,
            hook,
        };
        ctx.groups(
            0,
            Parts {
                forces,
                partials,
                inner: &list.inner,
                inner_terms,
                wall: &list.wall,
                wall_terms,
                out,
            },
        );
    }

    /// [`compute`](Self::compute) on flat coordinate slices `[x0, y0, x1, y1, ...]`.
    pub fn compute_flat(&mut self, x: &[f64], f: &mut [f64]) -> Totals {
        let pos: &[DVec2] = bytemuck::cast_slice(x);
        let forces: &mut [DVec2] = bytemuck::cast_slice_mut(f);
        self.compute(pos, forces)
    }

    /// An upper bound on the largest eigenvalue of the Hessian of E at `pos` (unit
    /// masses), by block Gershgorin: the Hessian block of a contact c is
    /// K_c = k_c n nᵀ − (F_c/ℓ_c)(1 − n nᵀ), with k_c = dF/dδ = (3/2) k_n √(R_eff δ), so
    /// ‖K_c‖ ≤ k_c + F_c/ℓ_c, and a disk's row (its diagonal block plus the blocks that
    /// couple it to its partners) is bounded by Σ_pairs 2(k_c + F_c/ℓ_c) + Σ_wall,
    /// central (k_c + F_c/|x_i|). The bound is the largest row: λ_max ≤ max_i of that.
    /// Every eigenvalue of the Hessian lies below it, so a symplectic step dt < 2/√bound
    /// is stable for the linearised dynamics. For FIRE's adaptive `dt_max` (with
    /// [`CURVATURE_BOUND_DT_FRACTION`]); costs 3–5 force evaluations (it walks the full
    /// neighbour list, docs/performance.md), and does not depend on the thread count (a
    /// max).
    pub fn curvature_bound(&mut self, pos: &[DVec2]) -> f64 {
        self.list.ensure(pos, &self.radius, self.r_in, self.r_out);
        // the disks' rows from their pair contacts (a max: any order, the same bits)
        let bulk = (0..pos.len())
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| self.pair_row(pos, i))
            .reduce(|| 0.0, f64::max);
        // the few disks that may touch the central disk or the wall: their whole row
        let rim = self.edge_disks().iter().fold(0.0f64, |m, &i| {
            m.max(self.rim_row(pos, i, self.pair_row(pos, i)))
        });
        bulk.max(rim)
    }

    /// Each disk's row of the block-Gershgorin bound of
    /// [`curvature_bound`](Self::curvature_bound) (whose value is their largest): an
    /// upper bound on the stiffness that disk feels, for a per-disk mass (a Jacobi
    /// preconditioner). A rattler's row is 0. Does not depend on the thread count.
    pub fn curvature_rows(&mut self, pos: &[DVec2]) -> Vec<f64> {
        self.list.ensure(pos, &self.radius, self.r_in, self.r_out);
        let mut rows: Vec<f64> = (0..pos.len())
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| self.pair_row(pos, i))
            .collect();
        for i in self.edge_disks() {
            rows[i] = self.rim_row(pos, i, rows[i]);
        }
        rows
    }

    /// ‖K_c‖ ≤ k_c + F_c/ℓ_c = k √(R_eff δ) (3/2 + δ/ℓ) for a contact of stiffness k.
    fn contact_norm(reff: f64, delta: f64, l: f64, k: f64) -> f64 {
        k * (reff * delta).sqrt() * (1.5 + delta / l.max(f64::MIN_POSITIVE))
    }

    /// Disk i's Gershgorin row from its pair contacts (the list must be current).
    fn pair_row(&self, pos: &[DVec2], i: usize) -> f64 {
        let (xi, ri) = (pos[i], self.radius[i]);
        let mut s = 0.0;
        for &j in self.list.neighbours(i) {
            let rj = self.radius[j as usize];
            let sum = ri + rj;
            let l = (xi - pos[j as usize]).length();
            let delta = sum - l;
            if delta > 0.0 {
                s += 2.0 * Self::contact_norm(ri * rj / sum, delta, l, self.params.kn);
            }
        }
        s
    }

    /// `s` (disk i's row from its pairs) plus its terms from the central disk and the
    /// wall.
    fn rim_row(&self, pos: &[DVec2], i: usize, mut s: f64) -> f64 {
        let (xi, ri) = (pos[i], self.radius[i]);
        let l = xi.length();
        let d_in = ri + self.r_in - l;
        if d_in > 0.0 {
            s += Self::contact_norm(ri * self.r_in / (ri + self.r_in), d_in, l, self.params.kn);
        }
        let d_out = l + ri - self.r_out;
        if d_out > 0.0 {
            s += Self::contact_norm(
                self.params.wall_reff(ri, self.r_out),
                d_out,
                l,
                self.params.wall_kn(),
            );
        }
        s
    }

    /// The disks that may touch the central disk or the wall, sorted, once each.
    fn edge_disks(&self) -> Vec<usize> {
        let mut edge: Vec<usize> = (self.list.inner.iter().chain(&self.list.wall))
            .map(|&i| i as usize)
            .collect();
        edge.sort_unstable();
        edge.dedup();
        edge
    }

    /// Each mobile disk's share of the elastic energy at `pos`: half of each disk–disk
    /// contact's Hertz energy and all of its contacts with the wall and the central disk
    /// (which own no share). The shares add up to [`compute`](Self::compute)'s `energy` up
    /// to the order of the sums. For maps of where energy is stored or lost (`cargo xtask
    /// loss-profile`); not a hot path. Does not depend on the thread count.
    pub fn disk_energies(&mut self, pos: &[DVec2]) -> Vec<f64> {
        assert_eq!(
            pos.len(),
            self.radius.len(),
            "positions and radii differ in length"
        );
        self.list.ensure(pos, &self.radius, self.r_in, self.r_out);
        let kn = self.params.kn;
        let mut e: Vec<f64> = (0..pos.len())
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| {
                let (xi, ri) = (pos[i], self.radius[i]);
                let mut s = 0.0;
                for &j in self.list.neighbours(i) {
                    let rj = self.radius[j as usize];
                    let sum = ri + rj;
                    let delta = sum - (xi - pos[j as usize]).length();
                    if delta > 0.0 {
                        s += 0.5 * hertz_energy(kn, ri * rj / sum, delta);
                    }
                }
                s
            })
            .collect();
        for i in self.edge_disks() {
            let (xi, ri) = (pos[i], self.radius[i]);
            let l = xi.length();
            let d_in = ri + self.r_in - l;
            if d_in > 0.0 {
                e[i] += hertz_energy(kn, ri * self.r_in / (ri + self.r_in), d_in);
            }
            let d_out = l + ri - self.r_out;
            if d_out > 0.0 {
                e[i] += hertz_energy(
                    self.params.wall_kn(),
                    self.params.wall_reff(ri, self.r_out),
                    d_out,
                );
            }
        }
        e
    }

    /// Number of contacts of each mobile disk (disks, wall and central disk count),
    /// at `pos`. Not a hot path.
    pub fn contact_counts(&mut self, pos: &[DVec2]) -> Vec<u32> {
        self.list.ensure(pos, &self.radius, self.r_in, self.r_out);
        let n = pos.len();
        let mut count: Vec<u32> = (0..n)
            .into_par_iter()
            .map(|i| {
                let (xi, ri) = (pos[i], self.radius[i]);
                self.list
                    .neighbours(i)
                    .iter()
                    .filter(|&&j| {
                        let s = ri + self.radius[j as usize];
                        (xi - pos[j as usize]).length_squared() < s * s
                    })
                    .count() as u32
            })
            .collect();
        for &i in &self.list.inner {
            let i = i as usize;
            if touches_central(pos[i], self.radius[i], self.r_in) {
                count[i] += 1;
            }
        }
        for &i in &self.list.wall {
            let i = i as usize;
            if touches_wall(pos[i], self.radius[i], self.r_out) {
                count[i] += 1;
            }
        }
        count
    }
}

/// What every group of [`ForceField::region`] reads.
struct Region<'a, T> {
    pos: &'a [DVec2],
    /// `Some(λ)`: the disks are at λ · `pos` ([`ForceField::compute_grouped_scaled`]).
    scale: Option<f64>,
    radius: &'a [f64],
    list: &'a NeighbourList,
    kernel: Kernel,
    params: ContactParams,
    r_in: f64,
    r_out: f64,
    group: usize,
    hook: &'a (dyn Fn(usize, &mut [DVec2]) -> T + Sync),
}

/// The buffers of a run of whole groups, from the group `first` on: its disks' forces,
/// its chunks' partial sums, its central-disk and wall candidates with their terms, and
/// one hook slot per group.
struct Parts<'a, T> {
    forces: &'a mut [DVec2],
    partials: &'a mut [(f64, f64, f64)],
    inner: &'a [u32],
    inner_terms: &'a mut [RimTerm],
    wall: &'a [u32],
    wall_terms: &'a mut [RimTerm],
    out: &'a mut [T],
}

impl<T: Send> Region<'_, T> {
    /// Groups `first..first + parts.out.len()`, halved until one is left.
    fn groups(&self, first: usize, parts: Parts<'_, T>) {
        let n_groups = parts.out.len();
        if n_groups <= 1 {
            if n_groups == 1 {
                self.one_group(first, parts);
            }
            return;
        }
        let mid = n_groups / 2;
        let cut = (first + mid) * self.group; // the first disk of the right half
        let local = mid * self.group;
        let (fa, fb) = parts.forces.split_at_mut(local);
        let (pa, pb) = parts.partials.split_at_mut(local / CHUNK);
        let ki = parts.inner.partition_point(|&i| (i as usize) < cut);
        let (ia, ib) = parts.inner.split_at(ki);
        let (ita, itb) = parts.inner_terms.split_at_mut(ki);
        let kw = parts.wall.partition_point(|&i| (i as usize) < cut);
        let (wa, wb) = parts.wall.split_at(kw);
        let (wta, wtb) = parts.wall_terms.split_at_mut(kw);
        let (oa, ob) = parts.out.split_at_mut(mid);
        rayon::join(
            || {
                self.groups(
                    first,
                    Parts {
                        forces: fa,
                        partials: pa,
                        inner: ia,
                        inner_terms: ita,
                        wall: wa,
                        wall_terms: wta,
                        out: oa,
                    },
                )
            },
            || {
                self.groups(
                    first + mid,
                    Parts {
                        forces: fb,
                        partials: pb,
                        inner: ib,
                        inner_terms: itb,
                        wall: wb,
                        wall_terms: wtb,
                        out: ob,
                    },
                )
            },
        );
    }

    /// Group `g`: its chunks' pair forces, then its disks' central-disk and wall terms
    /// (per disk in this order, as the totals add them), then the hook on its forces.
    fn one_group(&self, g: usize, parts: Parts<'_, T>) {
        let Parts {
            forces: fg,
            partials: pg,
            inner,
            inner_terms,
            wall,
            wall_terms,
            out,
        } = parts;
        let base = g * self.group;
        let c0 = base / CHUNK;
        if fg.len() <= CHUNK {
            pg[0] = self.chunk(c0, fg);
        } else {
            fg.par_chunks_mut(CHUNK)
                .zip(pg.par_iter_mut())
                .enumerate()
                .for_each(|(k, (fch, part))| *part = self.chunk(c0 + k, fch));
        }
        let (pos, radius, params) = (self.pos, self.radius, &self.params);
        let (kn, r_in, r_out) = (params.kn, self.r_in, self.r_out);
        let at = |i: usize| self.scale.map_or(pos[i], |s| pos[i] * s);
        // central disk: an ordinary pair partner of radius r_in at the origin
        for (&i, term) in inner.iter().zip(inner_terms.iter_mut()) {
            let i = i as usize;
            let (xi, ri) = (at(i), radius[i]);
            let s = ri + r_in;
            let d2 = xi.length_squared();
            *term = RimTerm::default();
            if d2 < s * s {
                let l = d2.sqrt();
                let delta = s - l;
                let fm = hertz_force(kn, ri * r_in / s, delta);
                let dir = if l > 0.0 { xi / l } else { DVec2::X };
                fg[i - base] += dir * fm;
                *term = RimTerm {
                    hit: true,
                    energy: 0.4 * fm * delta,
                    moment: l * fm,
                    fm,
                    fvec: dir * fm,
                    de_dr_out: 0.0,
                };
            }
        }
        // outer wall
        let wall_kn = params.wall_kn();
        for (&i, term) in wall.iter().zip(wall_terms.iter_mut()) {
            let i = i as usize;
            let (xi, ri) = (at(i), radius[i]);
            let l = xi.length();
            let delta = l + ri - r_out;
            *term = RimTerm::default();
            if delta > 0.0 {
                let fm = hertz_force(wall_kn, params.wall_reff(ri, r_out), delta);
                let dir = xi / l;
                fg[i - base] -= dir * fm;
                *term = RimTerm {
                    hit: true,
                    energy: 0.4 * fm * delta,
                    moment: l * fm,
                    fm,
                    fvec: dir * fm,
                    de_dr_out: params.wall_de_dr_out(ri, r_out, fm, delta),
                };
            }
        }
        out[0] = (self.hook)(g, fg);
    }

    /// Kernel chunk `ci`: its disks' pair forces into `fch`; returns its (energy, virial,
    /// max squared move since the list was built).
    fn chunk(&self, ci: usize, fch: &mut [DVec2]) -> (f64, f64, f64) {
        let (pos, list) = (self.pos, self.list);
        let base = ci * CHUNK;
        let lch = &list.chunks[ci];
        let ref_pos = &list.ref_pos[base..base + fch.len()];
        match self.kernel {
            Kernel::Half => {
                let pch = &pos[base..base + fch.len()];
                match self.scale {
                    None => half_chunk::<false>(lch, pch, pos, ref_pos, 1.0, fch),
                    Some(sc) => half_chunk::<true>(lch, pch, pos, ref_pos, sc, fch),
                }
            }
            Kernel::Radii => {
                debug_assert!(
                    self.scale.is_none(),
                    "compute_grouped_scaled places the disks for this kernel"
                );
                let kn = self.params.kn;
                let (mut energy, mut virial, mut moved) = (0.0, 0.0, 0.0f64);
                for (k, f) in fch.iter_mut().enumerate() {
                    let i = base + k;
                    let xi = pos[i];
                    moved = moved.max((xi - ref_pos[k]).length_squared());
                    let r = lch.offsets[k] as usize..lch.offsets[k + 1] as usize;
                    let (fi, e, v) = disk_radii(&DiskInput {
                        xi,
                        ri: self.radius[i],
                        nbrs: &lch.nbrs[r],
                        pos,
                        radius: self.radius,
                    });
                    *f = fi * kn;
                    // each pair is visited twice: half of U = (2/5) F δ and of ℓF
                    energy += 0.2 * kn * e;
                    virial += 0.5 * kn * v;
                }
                (energy, virial, moved)
            }
        }
    }
}

/// Per-chunk (energy, virial, max squared move) summed in chunk order — the fixed order
/// that makes the totals independent of the thread count.
pub(crate) fn reduce_partials(partials: &[(f64, f64, f64)]) -> (f64, f64, f64) {
    partials.iter().fold((0.0, 0.0, 0.0f64), |t, &(e, v, m)| {
        (t.0 + e, t.1 + v, t.2.max(m))
    })
}
