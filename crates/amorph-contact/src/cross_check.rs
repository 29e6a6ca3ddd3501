//! The cross-check API: slow, simple references that tests and benchmarks hold the engine
//! to. Nothing here is needed to compute forces; production code never calls it.
//!
//! - [`brute_force_contacts`]: every overlapping pair by an O(N²) search, against which
//!   the neighbour list is tested;
//! - [`Kernel`] with [`ForceField::set_kernel`](crate::ForceField::set_kernel): the
//!   reference pair kernel ([`Kernel::Radii`]) beside the default ([`Kernel::Half`]).

use glam::DVec2;
use serde::{Deserialize, Serialize};

/// Variants of the disk–disk force kernel, for cross-checks and benchmarks. They compute
/// the same forces up to rounding, each bitwise deterministic for any thread count;
/// [`Kernel::Half`], the default, is what every caller uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum Kernel {
    /// The reference: per neighbour entry, the neighbour's radius, R_eff = R_i R_j/(R_i + R_j)
    /// and √R_eff (2 √, 2 ÷ per entry), over the full neighbour list.
    Radii,
    /// Over a half list inside each chunk: a pair with both disks in the same chunk is
    /// computed once and its force added to both (the chunk owns those disks' force slots,
    /// so this stays race-free and in a fixed order); pairs across chunks are computed from
    /// both sides. R_i + R_j and √R_eff are precomputed at list build, and each chunk's
    /// pairs are one flat stream taken two entries at a time in the lanes of `f64x2`
    /// (packed SSE2 √ and ÷).
    #[default]
    Half,
}

/// All overlapping disk–disk pairs (i < j) by an O(N²) search: the reference the
/// neighbour list is tested against.
pub fn brute_force_contacts(pos: &[DVec2], radius: &[f64]) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for i in 0..pos.len() {
        for j in i + 1..pos.len() {
            let s = radius[i] + radius[j];
            if (pos[i] - pos[j]).length_squared() < s * s {
                out.push((i as u32, j as u32));
            }
        }
    }
    out
}
