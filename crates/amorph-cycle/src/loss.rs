//! Where a cycle's energy was lost: the radial profile of the elastic energy each disk
//! held before and after the cycle, of the energy the dampers removed from it, and of the
//! disks that rearranged (docs/physics.md §9.1).
//!
//! ΔE = E_b − E_f is a sum of per-disk shares (half of each pair contact, all of a disk's
//! wall and central-disk contacts, [`amorph_contact::ForceField::disk_energies`]), each
//! binned at the disk's position in the prepared packing. Two limits tell the answers
//! apart: a loss set by the local perturbation at the central disk is all inside a
//! radius that does not grow with the system, while a system-spanning one (the whole
//! packing's pressure drops) follows the prepared energy's own profile, E_b inside r.
//!
//! [`bulk_modulus`] measures K = −A dP/dA, which turns a uniform decompression into the
//! area the cycle freed, δA = A (P_b − P_f)/K.

use amorph_contact::{Config, ContactError, ContactParams, DVec2, observe};
use amorph_packing::{Dynamics, FireParams, PackingError, relax_dynamics};

/// One annular bin r_lo ≤ |x_b| < r_hi.
#[derive(Clone, Debug, PartialEq)]
pub struct LossBin {
    /// Inner edge.
    pub r_lo: f64,
    /// Outer edge.
    pub r_hi: f64,
    /// Disks whose prepared position lies in the bin.
    pub disks: usize,
    /// Their elastic energy in the prepared packing.
    pub e_b: f64,
    /// Their share of ΔE = E_b − E_f.
    pub delta_e: f64,
    /// Σ |e_b,i − e_f,i| over them: where the energy changed, whatever the sign (a net
    /// ΔE much smaller than the whole bins' sum of this has no place of its own).
    pub abs_delta_e: f64,
    /// Energy the dampers removed from them in the inflation and the deflation leg
    /// (NaN when the cycle's dynamics has no dampers, e.g. FIRE).
    pub dissipated: [f64; 2],
    /// Of them, those that moved by more than `moved_limit` over the cycle.
    pub rearranged: usize,
}

/// The radial profile of one cycle's loss.
#[derive(Clone, Debug, PartialEq)]
pub struct LossProfile {
    /// Bins of equal width from r_in to r_out.
    pub bins: Vec<LossBin>,
}

/// Bin a cycle's per-disk energies: `x_b`, `x_f` the prepared and final positions,
/// `e_b`, `e_f` the disks' energy shares there, `dissipated` the per-disk damper tallies
/// of the two legs if any, `moved_limit` the displacement that counts as a rearrangement
/// (0.1 R1 in the cycle's `rearranged_fraction`). Disks outside [r_in, r_out) go to the
/// first or last bin.
///
/// # Panics
/// If the slices differ in length, `bins` is 0 or r_out ≤ r_in.
#[allow(clippy::too_many_arguments)]
pub fn loss_profile(
    x_b: &[DVec2],
    x_f: &[DVec2],
    e_b: &[f64],
    e_f: &[f64],
    dissipated: Option<[&[f64]; 2]>,
    moved_limit: f64,
    (r_in, r_out): (f64, f64),
    bins: usize,
) -> LossProfile {
    let n = x_b.len();
    assert!(
        x_f.len() == n && e_b.len() == n && e_f.len() == n,
        "per-disk slices differ in length"
    );
    if let Some(d) = dissipated {
        assert!(
            d[0].len() == n && d[1].len() == n,
            "dissipation tallies differ in length"
        );
    }
    assert!(bins > 0 && r_out > r_in, "need bins > 0 and r_out > r_in");
    let w = (r_out - r_in) / bins as f64;
    let nan = if dissipated.is_some() { 0.0 } else { f64::NAN };
    let mut out: Vec<LossBin> = (0..bins)
        .map(|k| LossBin {
            r_lo: r_in + k as f64 * w,
            r_hi: if k + 1 == bins {
                r_out
            } else {
                r_in + (k + 1) as f64 * w
            },
            disks: 0,
            e_b: 0.0,
            delta_e: 0.0,
            abs_delta_e: 0.0,
            dissipated: [nan; 2],
            rearranged: 0,
        })
        .collect();
    for i in 0..n {
        let k = (((x_b[i].length() - r_in) / w).floor().max(0.0) as usize).min(bins - 1);
        let b = &mut out[k];
        b.disks += 1;
        b.e_b += e_b[i];
        b.delta_e += e_b[i] - e_f[i];
        b.abs_delta_e += (e_b[i] - e_f[i]).abs();
        if let Some(d) = dissipated {
            b.dissipated[0] += d[0][i];
            b.dissipated[1] += d[1][i];
        }
        if (x_f[i] - x_b[i]).length() > moved_limit {
            b.rearranged += 1;
        }
    }
    LossProfile { bins: out }
}

impl LossProfile {
    /// Σ over the bins of `f`.
    pub fn total(&self, f: impl Fn(&LossBin) -> f64) -> f64 {
        self.bins.iter().map(f).sum()
    }

    /// The fraction of the total of `f` inside each bin's outer edge (the last is 1; NaN
    /// everywhere when the total is not positive).
    pub fn inside(&self, f: impl Fn(&LossBin) -> f64) -> Vec<f64> {
        let total = self.total(&f);
        let mut acc = 0.0;
        self.bins
            .iter()
            .map(|b| {
                acc += f(b);
                if total > 0.0 { acc / total } else { f64::NAN }
            })
            .collect()
    }

    /// The fraction of the total of `f` inside radius `r`, interpolated linearly within
    /// the bin that holds r (bins are equal-width rings; the error is at most one bin's
    /// share).
    pub fn inside_radius(&self, f: impl Fn(&LossBin) -> f64, r: f64) -> f64 {
        let total = self.total(&f);
        if total.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return f64::NAN;
        }
        let mut acc = 0.0;
        for b in &self.bins {
            if r >= b.r_hi {
                acc += f(b);
            } else {
                if r > b.r_lo {
                    acc += f(b) * (r - b.r_lo) / (b.r_hi - b.r_lo);
                }
                break;
            }
        }
        acc / total
    }

    /// The smallest outer bin edge inside which the total of `f` first reaches `frac` of
    /// its total; `None` when the total is not positive. With losses of both signs (a
    /// region that gained energy) the fraction inside can exceed 1 before the edge.
    pub fn radius_holding(&self, f: impl Fn(&LossBin) -> f64, frac: f64) -> Option<f64> {
        let inside = self.inside(&f);
        self.bins
            .iter()
            .zip(&inside)
            .find(|(_, q)| **q >= frac)
            .map(|(b, _)| b.r_hi)
    }
}

/// The bulk modulus K = −A dP/dA of a packing, from two relaxed affine strains.
#[derive(Clone, Debug, PartialEq)]
pub struct BulkModulus {
    /// K from the relaxed states (the packing's own, non-affine response).
    pub k: f64,
    /// K from the same strains without relaxing (every disk moved with the wall): an upper
    /// bound on `k`, since relaxing can only lower the pressure rise.
    pub k_affine: f64,
    /// The relative change of r_out of each strain.
    pub strain: f64,
    /// Pressures of the relaxed compressed and dilated states.
    pub p: [f64; 2],
    /// FIRE steps of the two relaxations.
    pub steps: [u64; 2],
}

/// Why [`bulk_modulus`] failed.
#[derive(Debug)]
pub enum BulkError {
    /// The strain is not in (0, 0.01).
    BadStrain(f64),
    /// Evaluating a state failed.
    Contact(ContactError),
    /// A relaxation failed (e.g. ran out of steps).
    Relax(PackingError),
}

impl std::fmt::Display for BulkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BulkError::BadStrain(s) => write!(
                f,
                "strain {s}: give a small positive relative change of r_out, below 0.01 (1e-5 measures the linear response)"
            ),
            BulkError::Contact(e) => write!(f, "{e}"),
            BulkError::Relax(e) => write!(f, "relaxing a strained copy: {e}"),
        }
    }
}

impl std::error::Error for BulkError {}

/// K = −A dP/dA of the relaxed packing `cfg`: the wall and every position scaled about the
/// centre by 1 ∓ `strain` (compressed and dilated copies), each relaxed by FIRE (`fire`,
/// whose `f_tol` should be well below the prepared packing's), and the centred difference
/// K = (P₋ − P₊)/(ln A₊ − ln A₋). The packing's own pressure does not enter, so a
/// tolerance residue of it cancels. A cycle whose final pressure is P_f at the prepared
/// area has the pressure the prepared packing would have at A + δA with
/// δA = A (P_b − P_f)/K: the area the cycle freed (docs/physics.md §9.1).
pub fn bulk_modulus(
    cfg: &Config,
    contact: ContactParams,
    strain: f64,
    fire: &FireParams,
) -> Result<BulkModulus, BulkError> {
    if !(strain > 0.0 && strain < 0.01) {
        return Err(BulkError::BadStrain(strain));
    }
    let mut p = [0.0; 2];
    let mut p_aff = [0.0; 2];
    let mut area = [0.0; 2];
    let mut steps = [0; 2];
    for (k, sign) in [-1.0, 1.0].into_iter().enumerate() {
        let mut c = cfg.clone();
        c.rescale_to(cfg.r_out * (1.0 + sign * strain));
        p_aff[k] = observe(&c, contact).map_err(BulkError::Contact)?.0.pressure;
        let (rep, _) = relax_dynamics(&mut c, contact, fire, &Dynamics::Fire, "bulk", &mut |_| {})
            .map_err(BulkError::Relax)?;
        steps[k] = rep.fire.as_ref().map_or(0, |f| f.steps);
        p[k] = observe(&c, contact).map_err(BulkError::Contact)?.0.pressure;
        area[k] = c.area();
    }
    let dln = area[1].ln() - area[0].ln();
    Ok(BulkModulus {
        k: (p[0] - p[1]) / dln,
        k_affine: (p_aff[0] - p_aff[1]) / dln,
        strain,
        p,
        steps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Disks on a ring grid with prepared energies; the final energies lose a chosen
    /// amount in a chosen region.
    fn ring_disks(r_in: f64, r_out: f64) -> (Vec<DVec2>, Vec<f64>) {
        let mut x = Vec::new();
        let mut e = Vec::new();
        let mut r = r_in + 0.5;
        while r < r_out {
            let m = (std::f64::consts::TAU * r).floor() as usize;
            for k in 0..m {
                let t = std::f64::consts::TAU * k as f64 / m as f64;
                x.push(DVec2::new(r * t.cos(), r * t.sin()));
                e.push(1.0);
            }
            r += 1.0;
        }
        (x, e)
    }

    #[test]
    fn a_uniform_relative_drop_follows_the_stored_energy_and_a_local_one_stays_inside() {
        let (r_in, r_out) = (0.65, 40.0);
        let (x, e_b) = ring_disks(r_in, r_out);
        // the whole packing loses 10 % of its energy: ΔE inside r is E_b inside r
        let e_f: Vec<f64> = e_b.iter().map(|e| 0.9 * e).collect();
        let p = loss_profile(&x, &x, &e_b, &e_f, None, 0.045, (r_in, r_out), 40);
        let (de, eb) = (p.inside(|b| b.delta_e), p.inside(|b| b.e_b));
        for (a, b) in de.iter().zip(&eb) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        assert!((p.total(|b| b.delta_e) - 0.1 * e_b.iter().sum::<f64>()).abs() < 1e-9);
        // E_b is uniform per area here, so half of it lies inside r_in² + (r_out² − r_in²)/2
        let r_half = (r_in * r_in + 0.5 * (r_out * r_out - r_in * r_in)).sqrt();
        let r50 = p.radius_holding(|b| b.delta_e, 0.5).unwrap();
        assert!((r50 - r_half).abs() <= 1.5, "r50 {r50} against {r_half}");
        assert!(p.bins.iter().all(|b| b.dissipated[0].is_nan()));
        assert_eq!(p.total(|b| b.rearranged as f64), 0.0);
        // a loss only within r < 5 of the centre, with moved disks there
        let e_f: Vec<f64> = x
            .iter()
            .zip(&e_b)
            .map(|(p, e)| if p.length() < 5.0 { 0.5 * e } else { *e })
            .collect();
        let x_f: Vec<DVec2> = x
            .iter()
            .map(|p| {
                if p.length() < 5.0 {
                    *p + DVec2::X * 0.1
                } else {
                    *p
                }
            })
            .collect();
        let d0 = vec![1.0; x.len()];
        let d1 = vec![0.5; x.len()];
        let p = loss_profile(
            &x,
            &x_f,
            &e_b,
            &e_f,
            Some([&d0, &d1]),
            0.045,
            (r_in, r_out),
            40,
        );
        let r_all = p.radius_holding(|b| b.delta_e, 0.999).unwrap();
        assert!(
            r_all > 4.15 && r_all < 5.0 + 1.0,
            "all of it inside {r_all}"
        );
        assert!((p.inside_radius(|b| b.delta_e, 5.0) - 1.0).abs() < 1e-12);
        assert_eq!(p.total(|b| b.abs_delta_e), p.total(|b| b.delta_e));
        assert!(p.inside_radius(|b| b.delta_e, 2.0) < 0.5);
        let moved = x.iter().filter(|p| p.length() < 5.0).count();
        assert_eq!(p.total(|b| b.rearranged as f64), moved as f64);
        assert!((p.total(|b| b.dissipated[0]) - x.len() as f64).abs() < 1e-9);
        assert!((p.total(|b| b.dissipated[1]) - 0.5 * x.len() as f64).abs() < 1e-9);
        // the stored energy's own fraction inside 5 is the area's (uniform per disk)
        let inside5 = x.iter().filter(|p| p.length() < 5.0).count() as f64 / x.len() as f64;
        assert!((p.inside_radius(|b| b.e_b, 5.0) - inside5).abs() < 0.01);
    }

    /// On a relaxed packing K is positive, below the affine bound, and the same from two
    /// strains (the linear response); a strain out of range is refused.
    #[test]
    fn the_bulk_modulus_is_linear_and_below_the_affine_bound() {
        let pk = amorph_packing::pack(
            &amorph_packing::PackParams {
                n: 300,
                seed: 4,
                target: amorph_packing::Target::Pressure {
                    p: 10.0,
                    rel_tol: 0.02,
                },
                ..Default::default()
            },
            &mut |_| {},
        )
        .unwrap();
        let fire = FireParams {
            f_tol: 1e-9,
            ..FireParams::default()
        };
        let contact = amorph_packing::PackParams::default().contact;
        let a = bulk_modulus(&pk.config, contact, 1e-5, &fire).unwrap();
        let b = bulk_modulus(&pk.config, contact, 3e-5, &fire).unwrap();
        assert!(a.k > 0.0 && a.k < a.k_affine, "{a:?}");
        assert!((a.k - b.k).abs() < 0.03 * a.k, "{a:?} against {b:?}");
        assert!(a.p[0] > a.p[1]);
        assert!(matches!(
            bulk_modulus(&pk.config, contact, 0.1, &fire),
            Err(BulkError::BadStrain(_))
        ));
    }

    #[test]
    fn no_loss_has_no_radius() {
        let (x, e) = ring_disks(0.65, 10.0);
        let p = loss_profile(&x, &x, &e, &e, None, 0.045, (0.65, 10.0), 8);
        assert_eq!(p.radius_holding(|b| b.delta_e, 0.5), None);
        assert!(p.inside_radius(|b| b.delta_e, 5.0).is_nan());
        assert_eq!(p.bins.iter().map(|b| b.disks).sum::<usize>(), x.len());
    }
}
