//! The two fused vector passes of one FIRE step, chunked for deterministic parallelism.
//!
//! Invariant: the coordinate vector is cut into chunks of a fixed length (a multiple of
//! the block size, independent of the thread count). Each chunk's partial sums are
//! computed by one fixed sequential loop and the partials are combined sequentially in
//! chunk order. The serial and the parallel path run the same per-chunk code, so every
//! result is bitwise identical for any rayon thread count, and whether or not the
//! vector is long enough to go parallel.

use rayon::prelude::*;

/// Target chunk length in coordinates (rounded down to a multiple of the block size).
pub(crate) const CHUNK_TARGET: usize = 4096;
/// Below this many chunks the passes run serially (rayon overhead would dominate).
pub(crate) const PAR_MIN_CHUNKS: usize = 4;
/// Independent accumulators per chunk (breaks the floating-point dependency chain).
const LANES: usize = 4;

/// How a coordinate vector is cut into chunks.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Layout {
    pub block: usize,
    pub chunk: usize,
    pub n_chunks: usize,
    pub parallel: bool,
}

impl Layout {
    pub fn new(len: usize, block: usize) -> Self {
        debug_assert!(block > 0 && len % block == 0);
        let chunk = (CHUNK_TARGET / block).max(1) * block;
        let n_chunks = len.div_ceil(chunk);
        Layout {
            block,
            chunk,
            n_chunks,
            parallel: n_chunks >= PAR_MIN_CHUNKS,
        }
    }
}

/// Reductions of pass A over the current forces `F` and velocities `v`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Sums {
    /// Power P = F·v.
    pub p: f64,
    /// |F|².
    pub f2: f64,
    /// |v|².
    pub v2: f64,
    /// max over blocks of the squared block norm of F.
    pub fmax2: f64,
}

impl Sums {
    #[inline]
    fn merge(self, o: Sums) -> Sums {
        Sums {
            p: self.p + o.p,
            f2: self.f2 + o.f2,
            v2: self.v2 + o.v2,
            fmax2: self.fmax2.max(o.fmax2),
        }
    }
}

#[inline(always)]
fn chunk_sums_impl(f: &[f64], v: &[f64], b: usize) -> Sums {
    let mut p = [0.0f64; LANES];
    let mut f2 = [0.0f64; LANES];
    let mut v2 = [0.0f64; LANES];
    let mut m = [0.0f64; LANES];
    let g = LANES * b;
    let fg = f.chunks_exact(g);
    let vg = v.chunks_exact(g);
    let (fr, vr) = (fg.remainder(), vg.remainder());
    for (fc, vc) in fg.zip(vg) {
        for l in 0..LANES {
            let mut nb = 0.0;
            for k in 0..b {
                let fi = fc[l * b + k];
                let vi = vc[l * b + k];
                p[l] += fi * vi;
                v2[l] += vi * vi;
                nb += fi * fi;
            }
            f2[l] += nb;
            // a plain select (maxsd), not f64::max's NaN handling, so the lanes
            // vectorise; a NaN force is caught by the finiteness check of f2
            m[l] = if nb > m[l] { nb } else { m[l] };
        }
    }
    for (fb, vb) in fr.chunks_exact(b).zip(vr.chunks_exact(b)) {
        let mut nb = 0.0;
        for k in 0..b {
            p[0] += fb[k] * vb[k];
            v2[0] += vb[k] * vb[k];
            nb += fb[k] * fb[k];
        }
        f2[0] += nb;
        m[0] = if nb > m[0] { nb } else { m[0] };
    }
    Sums {
        p: (p[0] + p[1]) + (p[2] + p[3]),
        f2: (f2[0] + f2[1]) + (f2[2] + f2[3]),
        v2: (v2[0] + v2[1]) + (v2[2] + v2[3]),
        fmax2: m[0].max(m[1]).max(m[2].max(m[3])),
    }
}

/// Partial sums of one chunk; the match lets the compiler specialise common block sizes.
pub(crate) fn chunk_sums(f: &[f64], v: &[f64], b: usize) -> Sums {
    match b {
        1 => chunk_sums_impl(f, v, 1),
        2 => chunk_sums_impl(f, v, 2),
        3 => chunk_sums_impl(f, v, 3),
        _ => chunk_sums_impl(f, v, b),
    }
}

/// Pass A: P, |F|², |v|², max block |F|², in one read of `f` and `v`.
/// `partials` has length `layout.n_chunks` (allocated once by the caller).
pub(crate) fn pass_a(layout: &Layout, f: &[f64], v: &[f64], partials: &mut [Sums]) -> Sums {
    let (c, b) = (layout.chunk, layout.block);
    debug_assert_eq!(partials.len(), layout.n_chunks);
    if layout.parallel {
        f.par_chunks(c)
            .zip(v.par_chunks(c))
            .zip(partials.par_iter_mut())
            .for_each(|((fc, vc), out)| *out = chunk_sums(fc, vc, b));
    } else {
        for ((fc, vc), out) in f.chunks(c).zip(v.chunks(c)).zip(partials.iter_mut()) {
            *out = chunk_sums(fc, vc, b);
        }
    }
    merge(partials.iter().copied())
}

/// The chunks' partial sums combined in chunk order (the one order, for any thread count).
pub(crate) fn merge(partials: impl Iterator<Item = Sums>) -> Sums {
    partials.fold(Sums::default(), |acc, s| acc.merge(s))
}

/// Coefficients of pass B. Per coordinate:
/// `v_new = c_v v + c_f F`, displacement `d = dt v_new + c_corr v` (`c_corr = −dt/2` on an
/// uphill step with correction, else 0). If a block's |d| exceeds `cap`, that block's `d`
/// and `v_new` are scaled by `cap/|d|`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Update {
    pub c_v: f64,
    pub c_f: f64,
    pub dt: f64,
    pub c_corr: f64,
    /// Max displacement per block per step; `f64::INFINITY` for none.
    pub cap: f64,
}

#[inline(always)]
fn chunk_update_impl(x: &mut [f64], v: &mut [f64], f: &[f64], u: &Update, b: usize) -> u64 {
    let Update {
        c_v,
        c_f,
        dt,
        c_corr,
        cap,
    } = *u;
    if !cap.is_finite() {
        for ((xi, vi), fi) in x.iter_mut().zip(v.iter_mut()).zip(f) {
            let vn = c_v * *vi + c_f * *fi;
            *xi += dt * vn + c_corr * *vi;
            *vi = vn;
        }
        return 0;
    }
    let cap2 = cap * cap;
    let mut capped = 0u64;
    for ((xb, vb), fb) in x
        .chunks_exact_mut(b)
        .zip(v.chunks_exact_mut(b))
        .zip(f.chunks_exact(b))
    {
        let mut n2 = 0.0;
        for k in 0..b {
            let vn = c_v * vb[k] + c_f * fb[k];
            let d = dt * vn + c_corr * vb[k];
            n2 += d * d;
        }
        if n2 > cap2 {
            let s = cap / n2.sqrt();
            for k in 0..b {
                let vn = c_v * vb[k] + c_f * fb[k];
                let d = dt * vn + c_corr * vb[k];
                xb[k] += s * d;
                vb[k] = s * vn;
            }
            capped += 1;
        } else {
            for k in 0..b {
                let vn = c_v * vb[k] + c_f * fb[k];
                xb[k] += dt * vn + c_corr * vb[k];
                vb[k] = vn;
            }
        }
    }
    capped
}

fn chunk_update(x: &mut [f64], v: &mut [f64], f: &[f64], u: &Update, b: usize) -> u64 {
    match b {
        1 => chunk_update_impl(x, v, f, u, 1),
        2 => chunk_update_impl(x, v, f, u, 2),
        3 => chunk_update_impl(x, v, f, u, 3),
        _ => chunk_update_impl(x, v, f, u, b),
    }
}

/// Pass B: velocity update, mixing, uphill correction, cap and position update, in one
/// sweep over `x`, `v`, `f`. Returns the number of blocks whose move was capped
/// (an integer sum, so order-independent).
pub(crate) fn pass_b(layout: &Layout, x: &mut [f64], v: &mut [f64], f: &[f64], u: &Update) -> u64 {
    let (c, b) = (layout.chunk, layout.block);
    if layout.parallel {
        // elementwise, so any cut gives the same bits: half chunks, so that a vector of
        // few chunks (5 at N = 10,000) still splits evenly over two threads
        let c = ((c / b) / 2).max(1) * b;
        x.par_chunks_mut(c)
            .zip(v.par_chunks_mut(c))
            .zip(f.par_chunks(c))
            .map(|((xc, vc), fc)| chunk_update(xc, vc, fc, u, b))
            .sum()
    } else {
        x.chunks_mut(c)
            .zip(v.chunks_mut(c))
            .zip(f.chunks(c))
            .map(|((xc, vc), fc)| chunk_update(xc, vc, fc, u, b))
            .sum()
    }
}

/// Pass B of an uphill step with regional restarts: the coordinates are cut into regions
/// of `len` (a multiple of the block; the last may be shorter), and each region takes
/// `keep` if its own power F·v (one fixed sequential sum, read in the same sweep) is
/// positive, else `restart`. Each region depends only on its own coordinates, so any
/// thread count gives the same bits.
pub(crate) fn pass_b_regions(
    layout: &Layout,
    len: usize,
    x: &mut [f64],
    v: &mut [f64],
    f: &[f64],
    (restart, keep): (&Update, &Update),
) -> u64 {
    let b = layout.block;
    debug_assert!(len > 0 && len % b == 0);
    let one = |((xc, vc), fc): ((&mut [f64], &mut [f64]), &[f64])| {
        let u = if chunk_sums(fc, vc, b).p > 0.0 {
            keep
        } else {
            restart
        };
        chunk_update(xc, vc, fc, u, b)
    };
    if layout.parallel {
        x.par_chunks_mut(len)
            .zip(v.par_chunks_mut(len))
            .zip(f.par_chunks(len))
            .map(one)
            .sum()
    } else {
        x.chunks_mut(len)
            .zip(v.chunks_mut(len))
            .zip(f.chunks(len))
            .map(one)
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(n: usize, seed: u64) -> Vec<f64> {
        // xorshift, values in [-1, 1) with a wide spread of magnitudes
        let mut s = seed | 1;
        (0..n)
            .map(|i| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                let u = (s >> 11) as f64 / (1u64 << 53) as f64;
                (2.0 * u - 1.0) * 10f64.powi((i % 7) as i32 - 3)
            })
            .collect()
    }

    /// The parallel path must give the same bits as the serial path (same chunking).
    #[test]
    fn pass_a_parallel_equals_serial_bitwise() {
        for &(len, block) in &[(40_000usize, 2usize), (30_003, 3), (50_000, 1), (20_005, 5)] {
            let f = data(len, 1);
            let v = data(len, 2);
            let par = Layout::new(len, block);
            assert!(par.parallel);
            let ser = Layout {
                parallel: false,
                ..par
            };
            let mut p1 = vec![Sums::default(); par.n_chunks];
            let mut p2 = p1.clone();
            let a = pass_a(&par, &f, &v, &mut p1);
            let s = pass_a(&ser, &f, &v, &mut p2);
            assert_eq!(a.p.to_bits(), s.p.to_bits());
            assert_eq!(a.f2.to_bits(), s.f2.to_bits());
            assert_eq!(a.v2.to_bits(), s.v2.to_bits());
            assert_eq!(a.fmax2.to_bits(), s.fmax2.to_bits());
        }
    }

    /// The fused, laned sums agree with naive sums to rounding, and F_max is the block max.
    #[test]
    fn pass_a_matches_naive() {
        for &(len, block) in &[(10usize, 2usize), (9, 3), (17, 1), (40_002, 2), (7, 7)] {
            let f = data(len, 3);
            let v = data(len, 4);
            let l = Layout::new(len, block);
            let mut part = vec![Sums::default(); l.n_chunks];
            let s = pass_a(&l, &f, &v, &mut part);
            let p: f64 = f.iter().zip(&v).map(|(a, b)| a * b).sum();
            let f2: f64 = f.iter().map(|a| a * a).sum();
            let v2: f64 = v.iter().map(|a| a * a).sum();
            let fmax2 = f
                .chunks(block)
                .map(|c| c.iter().map(|a| a * a).sum::<f64>())
                .fold(0.0, f64::max);
            let scale = f2.sqrt() * v2.sqrt();
            assert!((s.p - p).abs() <= 1e-12 * scale, "{len} {block}");
            assert!((s.f2 - f2).abs() <= 1e-12 * f2);
            assert!((s.v2 - v2).abs() <= 1e-12 * v2);
            assert!((s.fmax2 - fmax2).abs() <= 1e-14 * fmax2);
        }
    }

    /// Pass B: the capped and uncapped paths implement the documented formulas, and
    /// parallel equals serial bitwise.
    #[test]
    fn pass_b_formula_cap_and_determinism() {
        let len = 40_000;
        let block = 2;
        let f = data(len, 5);
        let v0 = data(len, 6);
        let x0 = data(len, 7);
        let u = Update {
            c_v: 0.7,
            c_f: 0.3,
            dt: 0.5,
            c_corr: -0.25,
            cap: 0.05,
        };
        let par = Layout::new(len, block);
        let ser = Layout {
            parallel: false,
            ..par
        };
        let (mut x1, mut v1) = (x0.clone(), v0.clone());
        let (mut x2, mut v2) = (x0.clone(), v0.clone());
        let n1 = pass_b(&par, &mut x1, &mut v1, &f, &u);
        let n2 = pass_b(&ser, &mut x2, &mut v2, &f, &u);
        assert_eq!(n1, n2);
        assert!(
            n1 > 0 && (n1 as usize) < len / block,
            "test must exercise both branches"
        );
        assert!(x1.iter().zip(&x2).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(v1.iter().zip(&v2).all(|(a, b)| a.to_bits() == b.to_bits()));
        let mut n_capped = 0;
        for i in 0..len / block {
            let r = i * block..(i + 1) * block;
            let vn: Vec<f64> = r.clone().map(|j| u.c_v * v0[j] + u.c_f * f[j]).collect();
            let d: Vec<f64> = r
                .clone()
                .zip(&vn)
                .map(|(j, vn)| u.dt * vn + u.c_corr * v0[j])
                .collect();
            let nd = d.iter().map(|a| a * a).sum::<f64>().sqrt();
            let s = if nd > u.cap {
                n_capped += 1;
                u.cap / nd
            } else {
                1.0
            };
            for (k, j) in r.enumerate() {
                assert!((x1[j] - (x0[j] + s * d[k])).abs() <= 1e-15 * (1.0 + x0[j].abs()));
                assert!((v1[j] - s * vn[k]).abs() <= 1e-15 * (1.0 + vn[k].abs()));
            }
            let moved: f64 = (i * block..(i + 1) * block)
                .map(|j| (x1[j] - x0[j]).powi(2))
                .sum::<f64>()
                .sqrt();
            // the move itself is ≤ cap; measuring it as x1 − x0 adds rounding of |x0|
            let xs = (i * block..(i + 1) * block)
                .map(|j| x0[j].abs())
                .fold(0.0, f64::max);
            assert!(moved <= u.cap * (1.0 + 1e-12) + 4.0 * f64::EPSILON * xs);
        }
        assert_eq!(n_capped, n1);
    }
}
