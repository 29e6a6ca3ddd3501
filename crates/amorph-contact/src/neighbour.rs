//! Cell-list–built Verlet neighbour list with a skin.
//!
//! The list is *full*: disk i stores every j ≠ i within R_i + R_j + skin. The default
//! kernel reads a second, derived layout per chunk: pairs with both disks in the chunk
//! once, pairs across chunks from both sides, so a chunk writes only its own disks'
//! forces (parallel and deterministic).
//! Disks near the outer wall and near the central disk are kept in two short candidate
//! lists, so the walls are handled without scanning all disks each step.

use glam::DVec2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use wide::f64x2;

/// Number of consecutive disks per parallel work unit. Fixed (independent of the thread
/// count), so partial sums, and hence all results, are identical for any thread count.
pub const CHUNK: usize = 1024;

/// Neighbours of one chunk of [`CHUNK`] consecutive disks, in CSR form.
#[derive(Clone, Debug, Default)]
pub(crate) struct ChunkList {
    /// `offsets[k]..offsets[k+1]` index `nbrs` for the chunk's k-th disk.
    pub(crate) offsets: Vec<u32>,
    /// Neighbour indices (global).
    pub(crate) nbrs: Vec<u32>,
    /// Per entry, parallel to `nbrs`: `[R_i + R_j, k √R_eff]` (k: the list's coefficient
    /// scale, k_n in a force field), so the force kernel needs
    /// neither the neighbour's radius nor the division in R_eff = R_i R_j/(R_i + R_j).
    pub(crate) coef: Vec<[f64; 2]>,
    /// The flat half-local layout of [`Kernel::Half`](crate::cross_check::Kernel::Half): pairs
    /// (i, j) with both disks in the chunk and j > i, once each, as chunk-relative
    /// indices, with their `[R_i + R_j, √R_eff]`...
    pub(crate) loc_ij: Vec<[u32; 2]>,
    pub(crate) loc_coef: Vec<[f64; 2]>,
    /// ... and entries (i chunk-relative, j global) with j outside the chunk.
    pub(crate) rem_ij: Vec<[u32; 2]>,
    pub(crate) rem_coef: Vec<[f64; 2]>,
}

/// `[s, p]` → `[s, k √(p/s)]` for each entry, two at a time (the same IEEE operations
/// as one at a time, so the same bits).
fn sqrt_reff(coef: &mut [[f64; 2]], k: f64) {
    let mut it = coef.chunks_exact_mut(2);
    let kk = f64x2::splat(k);
    for c in &mut it {
        let s = f64x2::new([c[0][0], c[1][0]]);
        let p = f64x2::new([c[0][1], c[1][1]]);
        let r = (kk * (p / s).sqrt()).to_array();
        c[0][1] = r[0];
        c[1][1] = r[1];
    }
    for c in it.into_remainder() {
        c[1] = k * (c[1] / c[0]).sqrt();
    }
}

/// What determines a [`NeighbourList`]: the positions and container of its last build
/// (and the wall radius it is valid for since). A build is a deterministic function of
/// these and the radii, so a list rebuilt from them holds the same entries in the same
/// order, and the forces it gives have the same bits: what a resumable trajectory needs
/// to continue exactly as if it had never stopped.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ListState {
    /// Positions at the last build.
    pub ref_pos: Vec<DVec2>,
    /// Central-disk radius at the last build.
    pub r_in: f64,
    /// Wall radius at the last build.
    pub r_out_built: f64,
    /// Wall radius the list is valid for now (differs from `r_out_built` after a wall
    /// move that kept the list).
    pub r_out: f64,
}

/// A Verlet neighbour list over the mobile disks, plus wall and central-disk candidates.
///
/// Rebuild rule: a rebuild happens when any disk has moved more than half the skin since
/// the last build, or when r_in, r_out or the number of disks changed (except a wall
/// moved by [`ForceField::move_wall`](crate::ForceField::move_wall) by less than half the
/// skin inward, which the wall candidates cover). Between rebuilds
/// every pair within R_i + R_j of each other is in the list (each disk moved < skin/2).
#[derive(Clone, Debug)]
pub struct NeighbourList {
    skin: f64,
    /// Factor k in the per-entry coefficient k √R_eff (1 by default; the force field
    /// sets k_n, so its kernels need no extra multiplication).
    coef_scale: f64,
    pub(crate) chunks: Vec<ChunkList>,
    /// Disks that may touch the outer wall before the next rebuild.
    pub(crate) wall: Vec<u32>,
    /// Disks that may touch the central disk before the next rebuild.
    pub(crate) inner: Vec<u32>,
    pub(crate) ref_pos: Vec<DVec2>,
    built_for: Option<(f64, f64)>,
    /// The wall radius of the last build (`built_for` follows [`shift_wall`](Self::shift_wall)).
    r_out_built: f64,
    builds: usize,
    // cell-list scratch
    cell_start: Vec<u32>,
    cell_items: Vec<u32>,
    cell_of: Vec<u32>,
    cell_fill: Vec<u32>,
    /// (x, y, R) of the disks in cell order, so candidate scans read contiguous memory.
    cell_xr: Vec<[f64; 3]>,
}

impl NeighbourList {
    /// An empty list with the given skin (> 0).
    pub fn new(skin: f64) -> Self {
        NeighbourList {
            skin,
            coef_scale: 1.0,
            chunks: Vec::new(),
            wall: Vec::new(),
            inner: Vec::new(),
            ref_pos: Vec::new(),
            built_for: None,
            r_out_built: f64::NAN,
            builds: 0,
            cell_start: Vec::new(),
            cell_items: Vec::new(),
            cell_of: Vec::new(),
            cell_fill: Vec::new(),
            cell_xr: Vec::new(),
        }
    }

    /// A list whose per-entry coefficients are k √R_eff (see [`ChunkList::coef`]).
    pub(crate) fn with_coef_scale(skin: f64, k: f64) -> Self {
        NeighbourList {
            coef_scale: k,
            ..NeighbourList::new(skin)
        }
    }

    /// The skin distance.
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// How many times the list was built.
    pub fn builds(&self) -> usize {
        self.builds
    }

    /// The state the list was last built from (`None` before the first build or after
    /// [`invalidate`](Self::invalidate)).
    pub fn state(&self) -> Option<ListState> {
        let (r_in, r_out) = self.built_for?;
        Some(ListState {
            ref_pos: self.ref_pos.clone(),
            r_in,
            r_out_built: self.r_out_built,
            r_out,
        })
    }

    /// Rebuild the list from a [`state`](Self::state): the same entries in the same
    /// order as the list that state was taken from (counted as one build).
    pub fn restore(&mut self, state: &ListState, radius: &[f64]) {
        self.build(&state.ref_pos, radius, state.r_in, state.r_out_built);
        self.built_for = Some((state.r_in, state.r_out));
    }

    /// Force a rebuild at the next [`ensure`](Self::ensure).
    pub fn invalidate(&mut self) {
        self.built_for = None;
    }

    /// The wall moves to `r_out` (the central disk stays at `r_in`): the list stays valid
    /// while the wall is less than half the skin inside where it was at the last build
    /// (a disk that touches the wall then was within r_out − skin of it at the build,
    /// having moved less than half the skin), and is marked for a rebuild otherwise.
    pub(crate) fn shift_wall(&mut self, r_in: f64, r_out: f64) {
        match self.built_for {
            Some((r, _)) if r == r_in && r_out > self.r_out_built - 0.5 * self.skin => {
                self.built_for = Some((r_in, r_out));
            }
            _ => self.built_for = None,
        }
    }

    /// Total number of (directed) neighbour entries.
    pub fn len(&self) -> usize {
        self.chunks.iter().map(|c| c.nbrs.len()).sum()
    }

    /// True when the list holds no pair.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Neighbours of disk `i` (within R_i + R_j + skin at the last build).
    pub fn neighbours(&self, i: usize) -> &[u32] {
        let c = &self.chunks[i / CHUNK];
        let k = i % CHUNK;
        &c.nbrs[c.offsets[k] as usize..c.offsets[k + 1] as usize]
    }

    /// Whether the list was built for this container and number of disks (positions
    /// aside).
    pub(crate) fn fits(&self, n: usize, r_in: f64, r_out: f64) -> bool {
        self.built_for == Some((r_in, r_out)) && n == self.ref_pos.len()
    }

    /// Whether the rebuild rule requires a rebuild for these positions.
    pub fn needs_rebuild(&self, pos: &[DVec2], r_in: f64, r_out: f64) -> bool {
        if self.built_for != Some((r_in, r_out)) || pos.len() != self.ref_pos.len() {
            return true;
        }
        let lim = 0.25 * self.skin * self.skin;
        pos.par_chunks(CHUNK)
            .zip(self.ref_pos.par_chunks(CHUNK))
            .any(|(p, q)| {
                p.iter()
                    .zip(q)
                    .any(|(a, b)| (*a - *b).length_squared() > lim)
            })
    }

    /// Rebuild if the rule says so; returns whether it rebuilt.
    pub fn ensure(&mut self, pos: &[DVec2], radius: &[f64], r_in: f64, r_out: f64) -> bool {
        if self.needs_rebuild(pos, r_in, r_out) {
            self.build(pos, radius, r_in, r_out);
            true
        } else {
            false
        }
    }

    /// Build the list from scratch.
    pub fn build(&mut self, pos: &[DVec2], radius: &[f64], r_in: f64, r_out: f64) {
        let n = pos.len();
        let skin = self.skin;
        let rmax = radius.iter().copied().fold(0.0, f64::max);
        let cell = (2.0 * rmax + skin).max(1e-9);
        let half = r_out + 2.0 * rmax + skin;
        let side = ((2.0 * half / cell).ceil() as usize).clamp(1, 1 << 15);
        let cell_index = |p: DVec2| -> (usize, usize) {
            // for t ≥ 0, `t as usize` is ⌊t⌋ (and saturates; NaN → 0): the same cell as
            // floor + clamp without a libm call (no SSE4.1 round in the x86-64 baseline)
            let cx = (((p.x + half) / cell).max(0.0) as usize).min(side - 1);
            let cy = (((p.y + half) / cell).max(0.0) as usize).min(side - 1);
            (cx, cy)
        };
        // counting sort of disks into cells
        self.cell_start.clear();
        self.cell_start.resize(side * side + 1, 0);
        self.cell_of.clear();
        self.cell_of.reserve(n);
        for p in pos {
            let (cx, cy) = cell_index(*p);
            let c = cy * side + cx;
            self.cell_of.push(c as u32);
            self.cell_start[c + 1] += 1;
        }
        for c in 0..side * side {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.cell_items.clear();
        self.cell_items.resize(n, 0);
        self.cell_xr.clear();
        self.cell_xr.resize(n, [0.0; 3]);
        self.cell_fill.clear();
        self.cell_fill
            .extend_from_slice(&self.cell_start[..side * side]);
        for (i, &c) in self.cell_of.iter().enumerate() {
            let t = self.cell_fill[c as usize] as usize;
            self.cell_items[t] = i as u32;
            self.cell_xr[t] = [pos[i].x, pos[i].y, radius[i]];
            self.cell_fill[c as usize] += 1;
        }
        let nchunks = n.div_ceil(CHUNK);
        self.chunks.resize_with(nchunks, ChunkList::default);
        let (cell_start, cell_items, cell_xr) = (&self.cell_start, &self.cell_items, &self.cell_xr);
        let coef_scale = self.coef_scale;
        self.chunks.par_iter_mut().enumerate().for_each(|(ci, ch)| {
            ch.offsets.clear();
            ch.nbrs.clear();
            ch.coef.clear();
            ch.offsets.push(0);
            ch.loc_ij.clear();
            ch.loc_coef.clear();
            ch.rem_ij.clear();
            ch.rem_coef.clear();
            let lo = ci * CHUNK;
            let hi = (lo + CHUNK).min(n);
            for i in lo..hi {
                let (xi, ri) = (pos[i], radius[i]);
                let (cx, cy) = cell_index(xi);
                // the three cells of a row are consecutive in cell order: one
                // contiguous range per row (same entry order as cell by cell)
                let (x0, x1) = (cx.saturating_sub(1), (cx + 1).min(side - 1));
                for ny in cy.saturating_sub(1)..=(cy + 1).min(side - 1) {
                    let a = cell_start[ny * side + x0] as usize;
                    let b = cell_start[ny * side + x1 + 1] as usize;
                    for (&j, &[x, y, rj]) in cell_items[a..b].iter().zip(&cell_xr[a..b]) {
                        if j as usize == i {
                            continue;
                        }
                        let cut = ri + rj + skin;
                        let (dx, dy) = (xi.x - x, xi.y - y);
                        if dx * dx + dy * dy < cut * cut {
                            ch.nbrs.push(j);
                            // symmetric in i, j (products and sums commute exactly),
                            // so the (i, j) and (j, i) entries give the same force
                            // [R_i + R_j, R_i R_j] now, √R_eff in a packed pass below
                            ch.coef.push([ri + rj, ri * rj]);
                        }
                    }
                }
                let r = *ch.offsets.last().unwrap() as usize..ch.nbrs.len();
                sqrt_reff(&mut ch.coef[r.clone()], coef_scale);
                ch.offsets.push(ch.nbrs.len() as u32);
                let (lo32, hi32, i32_) = (lo as u32, hi as u32, i as u32);
                for e in r {
                    let j = ch.nbrs[e];
                    if j >= lo32 && j < hi32 {
                        if j > i32_ {
                            ch.loc_ij.push([i32_ - lo32, j - lo32]);
                            ch.loc_coef.push(ch.coef[e]);
                        }
                    } else {
                        ch.rem_ij.push([i32_ - lo32, j]);
                        ch.rem_coef.push(ch.coef[e]);
                    }
                }
            }
        });
        // wall and central-disk candidates (a disk moves < skin/2 before the next build)
        self.wall.clear();
        self.inner.clear();
        for (i, (p, r)) in pos.iter().zip(radius).enumerate() {
            let d = p.length();
            if d + r > r_out - skin {
                self.wall.push(i as u32);
            }
            if d - r < r_in + skin {
                self.inner.push(i as u32);
            }
        }
        self.ref_pos.clear();
        self.ref_pos.extend_from_slice(pos);
        self.built_for = Some((r_in, r_out));
        self.r_out_built = r_out;
        self.builds += 1;
    }
}
