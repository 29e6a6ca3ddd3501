//! Plausibility of a configuration read from a file: every reader applies these checks
//! after decoding, so a configuration that comes out of amorph-io makes physical sense.

use amorph_contact::Config;
use glam::DVec2;

/// How disks are named in messages.
#[derive(Clone, Copy, Debug)]
pub enum DiskNames<'a> {
    /// By index in the configuration, 0-based (CBOR files).
    Index,
    /// By LAMMPS atom id, `ids[i]` for disk `i` (LAMMPS data files).
    Ids(&'a [u64]),
}

impl DiskNames<'_> {
    fn name(&self, i: usize) -> String {
        match self {
            DiskNames::Index => format!("disk {i} (0-based)"),
            DiskNames::Ids(ids) => match ids.get(i) {
                Some(id) => format!("atom {id}"),
                None => format!("disk {i} (0-based)"),
            },
        }
    }
}

/// Check that `cfg` makes sense: every mobile disk has a positive, finite diameter no
/// larger than the annulus width r_out − r_in, and its centre lies inside the annulus
/// (r_in < |x| < r_out: overlapping the wall or the central disk is fine, being outside
/// the wall or inside the central disk is not). The message names the first offending
/// disk. Assumes `cfg.validate()` passed (0 < r_in < r_out, finite values).
pub fn check_config(cfg: &Config, names: &DiskNames) -> Result<(), String> {
    let width = cfg.r_out - cfg.r_in;
    for (i, (&r, p)) in cfg.radius.iter().zip(&cfg.pos).enumerate() {
        let d = 2.0 * r;
        if !(r > 0.0 && r.is_finite()) {
            return Err(format!(
                "{} has diameter {d}; every disk needs a positive, finite diameter",
                names.name(i)
            ));
        }
        if d > width {
            return Err(format!(
                "{} has diameter {d}, more than the annulus width r_out − r_in = {width}",
                names.name(i)
            ));
        }
        let rho = p.length();
        if !rho.is_finite() {
            return Err(format!(
                "{} has a non-finite position ({}, {})",
                names.name(i),
                p.x,
                p.y
            ));
        }
        if rho >= cfg.r_out {
            return Err(format!(
                "{} at ({}, {}) lies outside the wall: its centre is at distance {rho} ≥ r_out = {} from the centre",
                names.name(i),
                p.x,
                p.y,
                cfg.r_out
            ));
        }
        if rho <= cfg.r_in {
            return Err(format!(
                "{} at ({}, {}) lies inside the central disk: its centre is at distance {rho} ≤ r_in = {}",
                names.name(i),
                p.x,
                p.y,
                cfg.r_in
            ));
        }
    }
    // two disks at exactly the same place: the contact normal is 0/0, every force NaN
    let mut order: Vec<usize> = (0..cfg.n()).collect();
    order.sort_by(|&a, &b| {
        let (p, q) = (cfg.pos[a], cfg.pos[b]);
        p.x.total_cmp(&q.x).then(p.y.total_cmp(&q.y))
    });
    if let Some(w) = order.windows(2).find(|w| cfg.pos[w[0]] == cfg.pos[w[1]]) {
        let (i, j) = (w[0].min(w[1]), w[0].max(w[1]));
        return Err(format!(
            "{} and {} are at the same position ({}, {}); the force between them has no direction",
            names.name(i),
            names.name(j),
            cfg.pos[i].x,
            cfg.pos[i].y
        ));
    }
    Ok(())
}

/// Check velocities: one per mobile disk, all finite.
pub fn check_velocities(v: &[DVec2], n: usize, names: &DiskNames) -> Result<(), String> {
    if v.len() != n {
        return Err(format!(
            "{} velocities for {n} mobile disks; give one per disk",
            v.len()
        ));
    }
    for (i, vi) in v.iter().enumerate() {
        if !vi.is_finite() {
            return Err(format!(
                "{} has a non-finite velocity ({}, {})",
                names.name(i),
                vi.x,
                vi.y
            ));
        }
    }
    Ok(())
}
