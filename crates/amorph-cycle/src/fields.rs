//! Displacement fields and their angle-averaged radial profiles (physics.md §4).

use amorph_contact::{DVec2, is_rattler};
use amorph_continuum::Profile;

/// Mask of the disks kept in displacement statistics: `true` unless the disk is a rattler
/// ([`amorph_contact::is_rattler`]) in any of the given states' contact counts.
pub fn rattler_mask(counts: &[&[u32]]) -> Vec<bool> {
    let n = counts.first().map_or(0, |c| c.len());
    (0..n)
        .map(|i| counts.iter().all(|c| !is_rattler(c[i])))
        .collect()
}

/// The displacement fields of one cycle, per disk.
#[derive(Clone, Debug)]
pub struct Fields {
    /// Inflation field d1 = X_1 − X_b.
    pub d1: Vec<DVec2>,
    /// Deflation field d2 = X_f − X_1.
    pub d2: Vec<DVec2>,
}

impl Fields {
    /// Fields from the three relaxed states.
    pub fn new(x_b: &[DVec2], x_1: &[DVec2], x_f: &[DVec2]) -> Self {
        Fields {
            d1: x_1.iter().zip(x_b).map(|(a, b)| *a - *b).collect(),
            d2: x_f.iter().zip(x_1).map(|(a, b)| *a - *b).collect(),
        }
    }

    /// Residual field d_res = d1 + d2 = X_f − X_b.
    pub fn residual(&self) -> Vec<DVec2> {
        self.d1.iter().zip(&self.d2).map(|(a, b)| *a + *b).collect()
    }
}

/// Angle-averaged profile of the displacement `disp` of disks at reference positions
/// `reference` (polar components at the reference position), over `n_bins` equal bins
/// from r_in to r_out. Disks with `mask[i] == false` are left out. A bin's radius is the
/// mean radius of its disks (the bin centre when empty); its errors are standard errors
/// of the mean (0 for fewer than 2 disks, which the fit then ignores).
pub fn polar_profile(
    reference: &[DVec2],
    disp: &[DVec2],
    mask: &[bool],
    r_in: f64,
    r_out: f64,
    n_bins: usize,
) -> Profile {
    let w = (r_out - r_in) / n_bins as f64;
    let bin = |r: f64| (((r - r_in) / w).floor().max(0.0) as usize).min(n_bins - 1);
    // the kept disks: (bin, r, d_r, d_θ)
    let mut kept = Vec::new();
    for i in 0..reference.len() {
        if !mask[i] {
            continue;
        }
        let p = reference[i];
        let r = p.length();
        if r <= 0.0 {
            continue;
        }
        let rhat = p / r;
        let that = DVec2::new(-rhat.y, rhat.x);
        kept.push((bin(r), r, disp[i].dot(rhat), disp[i].dot(that)));
    }
    // two passes (means, then squared deviations): the one-pass Σd² − (Σd)²/n loses
    // all digits of a small spread around a large mean
    // per bin: count, Σr, Σd_r, Σd_θ
    let mut acc = vec![[0.0f64; 4]; n_bins];
    for &(k, r, dr, dt) in &kept {
        let a = &mut acc[k];
        a[0] += 1.0;
        a[1] += r;
        a[2] += dr;
        a[3] += dt;
    }
    let mean = |a: &[f64; 4], j: usize| if a[0] > 0.0 { a[j] / a[0] } else { 0.0 };
    // per bin: Σ(d_r − mean)², Σ(d_θ − mean)²
    let mut dev = vec![[0.0f64; 2]; n_bins];
    for &(k, _, dr, dt) in &kept {
        let (mr, mt) = (mean(&acc[k], 2), mean(&acc[k], 3));
        dev[k][0] += (dr - mr) * (dr - mr);
        dev[k][1] += (dt - mt) * (dt - mt);
    }
    let mut prof = Profile::default();
    for (k, a) in acc.iter().enumerate() {
        let n = a[0];
        let centre = r_in + (k as f64 + 0.5) * w;
        let r = if n > 0.0 { a[1] / n } else { centre };
        let se = |ss: f64| {
            if n >= 2.0 {
                (ss / (n - 1.0) / n).sqrt()
            } else {
                0.0
            }
        };
        prof.r.push(r);
        prof.d_r.push(mean(a, 2));
        prof.d_theta.push(mean(a, 3));
        prof.err_r.push(se(dev[k][0]));
        prof.err_theta.push(se(dev[k][1]));
        prof.count.push(n as u64);
    }
    prof
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rigid_rotation_and_radial_field_are_recovered() {
        // disks on rings; d = a r̂ + b r θ̂ exactly
        let mut pos = Vec::new();
        for ring in 0..10 {
            let r = 1.0 + ring as f64;
            for k in 0..20 {
                let th = k as f64 * 0.314159 + ring as f64 * 0.1;
                pos.push(DVec2::new(r * th.cos(), r * th.sin()));
            }
        }
        let disp: Vec<DVec2> = pos
            .iter()
            .map(|p| {
                let r = p.length();
                let rh = *p / r;
                rh * (0.3 / r) + DVec2::new(-rh.y, rh.x) * (0.01 * r)
            })
            .collect();
        let mask = vec![true; pos.len()];
        let prof = polar_profile(&pos, &disp, &mask, 0.5, 10.5, 10);
        for k in 0..10 {
            assert_eq!(prof.count[k], 20);
            let r = prof.r[k];
            assert!((r - (1.0 + k as f64)).abs() < 1e-12);
            assert!((prof.d_r[k] - 0.3 / r).abs() < 1e-12);
            assert!((prof.d_theta[k] - 0.01 * r).abs() < 1e-12);
            assert!(prof.err_r[k] < 1e-12 && prof.err_theta[k] < 1e-12);
        }
    }

    #[test]
    fn masked_disks_are_left_out_and_errors_are_standard_errors() {
        let pos = vec![
            DVec2::new(2.0, 0.0),
            DVec2::new(0.0, 2.0),
            DVec2::new(-2.0, 0.0),
            DVec2::new(0.0, -2.0),
        ];
        let disp = vec![
            DVec2::new(1.0, 0.0),
            DVec2::new(0.0, 3.0),
            DVec2::new(-100.0, 0.0),
            DVec2::ZERO,
        ];
        let prof = polar_profile(&pos, &disp, &[true, true, false, true], 1.0, 3.0, 1);
        assert_eq!(prof.count[0], 3);
        // radial components 1, 3, 0: mean 4/3, sample variance 7/3, se sqrt(7/9)
        assert!((prof.d_r[0] - 4.0 / 3.0).abs() < 1e-12);
        assert!((prof.err_r[0] - (7.0f64 / 9.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn rattler_mask_excludes_a_rattler_in_any_state() {
        let a = [3u32, 4, 2, 5];
        let b = [3u32, 1, 3, 5];
        assert_eq!(rattler_mask(&[&a, &b]), vec![true, false, false, true]);
    }
}
