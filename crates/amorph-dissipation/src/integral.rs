//! The dissipation integral I from sampled profiles or from continuous fields.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::DissipationError;
use crate::quadrature::{self, Estimate, QuadratureOptions};

/// Sign s of the odd screening term, Γ = κe² 1 + s κo² J (physics.md §5): the same type
/// as the continuum solver's, so a fitted chirality passes straight into I.
pub use amorph_continuum::Chirality;

/// The annulus r_in ≤ r ≤ r_out: amorph-contact's type (the one owner of its geometry
/// and area), through amorph-continuum.
pub use amorph_continuum::Annulus;

/// Angle-averaged polar components of both legs' fields at increasing radii (e.g. bin
/// centres): d1 = inflation field (X_1 − X_b), d2 = deflation field (X_f − X_1).
/// All slices have the same length; `r` strictly increasing.
#[derive(Clone, Copy, Debug)]
pub struct SampledProfiles<'a> {
    /// Radii r_b.
    pub r: &'a [f64],
    /// d1·r̂ at `r`.
    pub d1_r: &'a [f64],
    /// d1·θ̂ at `r`.
    pub d1_theta: &'a [f64],
    /// d2·r̂ at `r`.
    pub d2_r: &'a [f64],
    /// d2·θ̂ at `r`.
    pub d2_theta: &'a [f64],
}

/// Field values of both legs at one wall, for [`DissipationIntegral::sampled_with_walls`]:
/// typically the boundary conditions (inner wall: d1_r = d0, d2_r = −d0; outer wall:
/// d_r = 0) with d_θ from the fitted solutions, or 0 for a no-slip wall.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WallValues {
    /// d1·r̂ at the wall.
    pub d1_r: f64,
    /// d1·θ̂ at the wall.
    pub d1_theta: f64,
    /// d2·r̂ at the wall.
    pub d2_r: f64,
    /// d2·θ̂ at the wall.
    pub d2_theta: f64,
}

/// (d1 × d2)·ẑ in polar components. Written so that d2 = −d1 gives exactly 0 and
/// swapping d1 ↔ d2 flips the sign exactly (IEEE products commute, a − b = −(b − a)).
#[inline]
fn cross(d1_r: f64, d1_t: f64, d2_r: f64, d2_t: f64) -> f64 {
    d1_r * d2_t - d1_t * d2_r
}

impl SampledProfiles<'_> {
    fn validate(&self, min_len: usize) -> Result<(), DissipationError> {
        let n = self.r.len();
        let bad = |reason: String| Err(DissipationError::InvalidProfiles { reason });
        for (name, s) in [
            ("d1_r", self.d1_r),
            ("d1_theta", self.d1_theta),
            ("d2_r", self.d2_r),
            ("d2_theta", self.d2_theta),
        ] {
            if s.len() != n {
                return bad(format!("{name} has {} values, r has {n}", s.len()));
            }
            if let Some(i) = s.iter().position(|v| !v.is_finite()) {
                return bad(format!("{name}[{i}] = {} is not finite", s[i]));
            }
        }
        if n < min_len {
            return bad(format!("{n} samples, need at least {min_len}"));
        }
        if let Some(i) = self.r.iter().position(|v| !v.is_finite()) {
            return bad(format!("r[{i}] = {} is not finite", self.r[i]));
        }
        if let Some(i) = self.r.windows(2).position(|w| w[1] <= w[0]) {
            return bad(format!(
                "r must be strictly increasing: r[{i}] = {}, r[{}] = {}",
                self.r[i],
                i + 1,
                self.r[i + 1]
            ));
        }
        Ok(())
    }

    fn points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        (0..self.r.len()).map(|i| {
            let r = self.r[i];
            (
                r,
                r * cross(
                    self.d1_r[i],
                    self.d1_theta[i],
                    self.d2_r[i],
                    self.d2_theta[i],
                ),
            )
        })
    }
}

/// Trapezoid rule over (r, g) points.
fn trapezoid(points: impl Iterator<Item = (f64, f64)>) -> f64 {
    let mut sum = 0.0;
    let mut prev: Option<(f64, f64)> = None;
    for (r, g) in points {
        if let Some((r0, g0)) = prev {
            sum += 0.5 * (g0 + g) * (r - r0);
        }
        prev = Some((r, g));
    }
    sum
}

/// The raw cross moment ∫_{r_0}^{r_last} (d1_r d2_θ − d1_θ d2_r) r dr over the sampled
/// range, trapezoid rule (units length⁴ for displacements in length). Needs ≥ 2 samples.
pub fn cross_moment_sampled(p: &SampledProfiles<'_>) -> Result<f64, DissipationError> {
    p.validate(2)?;
    Ok(trapezoid(p.points()))
}

/// The raw cross moment ∫_a^b (d1_r d2_θ − d1_θ d2_r) r dr of continuous fields, each
/// a closure `r ↦ (d_r, d_θ)`, by adaptive Gauss–Kronrod quadrature.
pub fn cross_moment_continuous<F1, F2>(
    a: f64,
    b: f64,
    d1: F1,
    d2: F2,
    opts: &QuadratureOptions,
) -> Result<Estimate, DissipationError>
where
    F1: Fn(f64) -> (f64, f64),
    F2: Fn(f64) -> (f64, f64),
{
    if !(a.is_finite() && b.is_finite() && a <= b) {
        return Err(DissipationError::InvalidGeometry { r_in: a, r_out: b });
    }
    if a == b {
        return Ok(Estimate {
            value: 0.0,
            abs_error: 0.0,
            evaluations: 0,
        });
    }
    let g = |r: f64| {
        let (d1_r, d1_t) = d1(r);
        let (d2_r, d2_t) = d2(r);
        let v = r * cross(d1_r, d1_t, d2_r, d2_t);
        if v.is_finite() {
            Ok(v)
        } else {
            Err(DissipationError::NonFiniteField { r })
        }
    };
    quadrature::integrate(g, a, b, opts)
}

/// The definition of I for one cycle: the annulus, the shear modulus μ and the
/// chirality s. Its methods evaluate
///
/// I = (2π s μ / A) ∫ (d1_r d2_θ − d1_θ d2_r) r dr,  A = π (r_out² − r_in²),
///
/// without the factor κo² (so that ΔE/A = κo² I). Units: μ in force/length (2D),
/// displacements and radii in length ⇒ I in energy (force × length).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DissipationIntegral {
    annulus: Annulus,
    mu: f64,
    chirality: Chirality,
}

impl DissipationIntegral {
    /// μ must be finite and > 0.
    pub fn new(annulus: Annulus, mu: f64, chirality: Chirality) -> Result<Self, DissipationError> {
        if !(mu.is_finite() && mu > 0.0) {
            return Err(DissipationError::InvalidParameter {
                name: "mu",
                value: mu,
                reason: "the shear modulus must be finite and > 0",
            });
        }
        Ok(DissipationIntegral {
            annulus,
            mu,
            chirality,
        })
    }

    /// The annulus.
    pub fn annulus(&self) -> Annulus {
        self.annulus
    }
    /// μ.
    pub fn mu(&self) -> f64 {
        self.mu
    }
    /// s.
    pub fn chirality(&self) -> Chirality {
        self.chirality
    }

    /// 2π s μ / A, the factor between the raw cross moment and I.
    pub fn prefactor(&self) -> f64 {
        2.0 * PI * self.chirality.sign() * self.mu / self.annulus.area()
    }

    fn check_inside(&self, p: &SampledProfiles<'_>) -> Result<(), DissipationError> {
        let (first, last) = (p.r[0], p.r[p.r.len() - 1]);
        if first < self.annulus.r_in() || last > self.annulus.r_out() {
            return Err(DissipationError::InvalidProfiles {
                reason: format!(
                    "samples span [{first}, {last}], outside the annulus [{}, {}]",
                    self.annulus.r_in(),
                    self.annulus.r_out()
                ),
            });
        }
        Ok(())
    }

    /// I from sampled profiles, trapezoid rule **over the sampled range only**,
    /// [r_0, r_last]; A is still the full annulus area.
    ///
    /// This is the default because it uses measured data only: with bin centres as
    /// samples the two half-bin strips next to the walls are left out (a relative
    /// deficit of order h/(r_out − r_in) when the integrand does not vanish there).
    /// When the wall values are known (boundary conditions, fitted d_θ), prefer
    /// [`Self::sampled_with_walls`], which is second order in the bin width overall.
    pub fn sampled(&self, p: &SampledProfiles<'_>) -> Result<f64, DissipationError> {
        p.validate(2)?;
        self.check_inside(p)?;
        Ok(self.prefactor() * trapezoid(p.points()))
    }

    /// I from sampled profiles extended to the walls: the points (r_in, `inner`) and
    /// (r_out, `outer`) are added before the first and after the last sample, and the
    /// trapezoid rule runs over [r_in, r_out]. Samples must lie within the annulus.
    /// Error O(h²) for smooth fields sampled at bin centres with spacing h.
    pub fn sampled_with_walls(
        &self,
        p: &SampledProfiles<'_>,
        inner: &WallValues,
        outer: &WallValues,
    ) -> Result<f64, DissipationError> {
        p.validate(0)?;
        if !p.r.is_empty() {
            self.check_inside(p)?;
        }
        for (name, w) in [("inner", inner), ("outer", outer)] {
            if ![w.d1_r, w.d1_theta, w.d2_r, w.d2_theta]
                .iter()
                .all(|v| v.is_finite())
            {
                return Err(DissipationError::InvalidProfiles {
                    reason: format!("{name} wall values {w:?} are not all finite"),
                });
            }
        }
        let wall = |r: f64, w: &WallValues| (r, r * cross(w.d1_r, w.d1_theta, w.d2_r, w.d2_theta));
        let pts = std::iter::once(wall(self.annulus.r_in(), inner))
            .chain(p.points())
            .chain(std::iter::once(wall(self.annulus.r_out(), outer)));
        Ok(self.prefactor() * trapezoid(pts))
    }

    /// I from continuous fields `r ↦ (d_r, d_θ)` over [r_in, r_out], adaptive
    /// Gauss–Kronrod to 10⁻¹² relative (see [`Self::continuous_with`]).
    pub fn continuous<F1, F2>(&self, d1: F1, d2: F2) -> Result<f64, DissipationError>
    where
        F1: Fn(f64) -> (f64, f64),
        F2: Fn(f64) -> (f64, f64),
    {
        Ok(self
            .continuous_with(d1, d2, &QuadratureOptions::default())?
            .value)
    }

    /// [`Self::continuous`] with explicit tolerances; the returned error estimate is
    /// for I (the quadrature's, times |prefactor|).
    pub fn continuous_with<F1, F2>(
        &self,
        d1: F1,
        d2: F2,
        opts: &QuadratureOptions,
    ) -> Result<Estimate, DissipationError>
    where
        F1: Fn(f64) -> (f64, f64),
        F2: Fn(f64) -> (f64, f64),
    {
        let e = cross_moment_continuous(self.annulus.r_in(), self.annulus.r_out(), d1, d2, opts)?;
        let c = self.prefactor();
        Ok(Estimate {
            value: c * e.value,
            abs_error: c.abs() * e.abs_error,
            evaluations: e.evaluations,
        })
    }
}

/// Predicted dissipation **per unit area**, ΔE/A = κo² I (energy/length²).
/// `kappa_o` is κo ≥ 0 itself (inverse length), not κo²; the chirality is inside I.
pub fn predicted_delta_e_per_area(kappa_o: f64, i: f64) -> f64 {
    kappa_o * kappa_o * i
}

/// Predicted **total** dissipation of the cycle, ΔE = κo² I A (energy), comparable with
/// [`crate::CycleEnergies::delta_e`] = E_b − E_f. `kappa_o` is κo, not κo².
pub fn predicted_delta_e_total(kappa_o: f64, i: f64, annulus: &Annulus) -> f64 {
    predicted_delta_e_per_area(kappa_o, i) * annulus.area()
}
