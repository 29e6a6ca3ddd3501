//! Statistics: parameter uncertainties from the normal matrix JᵀJ, and the χ²(3) survival
//! function of the elastic-vs-screened likelihood-ratio test.

use faer::{Mat, Side};

/// Symmetric 3×3 eigen-decomposition (faer): (eigenvalues, eigenvectors as columns);
/// `None` if it fails (a non-finite matrix).
fn sym_eigen3(a: [[f64; 3]; 3]) -> Option<([f64; 3], [[f64; 3]; 3])> {
    let m = Mat::from_fn(3, 3, |i, j| a[i][j]);
    let evd = m.self_adjoint_eigen(Side::Lower).ok()?;
    let (s, u) = (evd.S().column_vector(), evd.U());
    Some((
        std::array::from_fn(|k| s[k]),
        std::array::from_fn(|i| std::array::from_fn(|k| u[(i, k)])),
    ))
}

/// 1σ uncertainties from JᵀJ; `None` for directions the data do not constrain.
pub(super) fn uncertainties(jac: &[[f64; 3]]) -> [Option<f64>; 3] {
    let mut f = [[0.0; 3]; 3];
    for row in jac {
        for a in 0..3 {
            for b in 0..3 {
                f[a][b] += row[a] * row[b];
            }
        }
    }
    let Some((ev, v)) = sym_eigen3(f) else {
        return [None; 3];
    };
    let emax = ev.iter().cloned().fold(0.0, f64::max);
    let null = |k: usize| !(ev[k] > 1e-12 * emax && ev[k] > 0.0);
    std::array::from_fn(|j| {
        let null_weight: f64 = (0..3).filter(|&k| null(k)).map(|k| v[j][k] * v[j][k]).sum();
        if emax <= 0.0 || null_weight > 1e-6 {
            return None;
        }
        let var: f64 = (0..3)
            .filter(|&k| !null(k))
            .map(|k| v[j][k] * v[j][k] / ev[k])
            .sum();
        Some(var.sqrt())
    })
}

/// Survival function of χ² with 3 degrees of freedom: P(X > x).
pub(super) fn chi2_sf3(x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    (erfc((x / 2.0).sqrt()) + (2.0 * x / std::f64::consts::PI).sqrt() * (-x / 2.0).exp()).min(1.0)
}

/// Complementary error function (Numerical Recipes' Chebyshev fit, relative error < 1.2e-7).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The χ²(3) survival function matches known quantiles (scipy.stats.chi2.sf).
    #[test]
    fn chi2_sf3_quantiles() {
        // sf(7.814727903, 3) = 0.05; sf(16.26623620, 3) = 0.001; sf(0, 3) = 1
        assert!((chi2_sf3(7.814_727_903) - 0.05).abs() < 1e-6);
        assert!((chi2_sf3(16.266_236_2) - 0.001).abs() < 1e-7);
        assert_eq!(chi2_sf3(0.0), 1.0);
    }

    /// The eigen-decomposition reconstructs the matrix.
    #[test]
    fn sym_eigen3_reconstructs() {
        let a = [[4.0, 1.0, 0.5], [1.0, 3.0, -0.2], [0.5, -0.2, 1e-3]];
        let (e, v) = sym_eigen3(a).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                let s: f64 = (0..3).map(|k| v[i][k] * e[k] * v[j][k]).sum();
                assert!((s - a[i][j]).abs() < 1e-12, "{i}{j}: {s} vs {}", a[i][j]);
            }
        }
    }

    /// A direction the residuals do not depend on is reported as unconstrained.
    #[test]
    fn unconstrained_direction_is_none() {
        let jac: Vec<[f64; 3]> = (0..10).map(|i| [i as f64, 1.0, 0.0]).collect();
        let e = uncertainties(&jac);
        assert!(e[0].is_some() && e[1].is_some() && e[2].is_none());
    }
}
