//! Parameters, geometry, boundary conditions and the evaluated point.

use crate::ContinuumError;
use amorph_contact::Annulus;
use serde::{Deserialize, Serialize};

/// Sign s of the odd screening term, Γ = κe² 1 + s κo² J with J = [[0, −1], [1, 0]].
///
/// Serialised as the integer `1` or `-1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(into = "i8", try_from = "i8")]
pub enum Chirality {
    /// s = +1.
    #[default]
    Positive,
    /// s = −1.
    Negative,
}

impl Chirality {
    /// The sign s as a float (±1).
    pub fn sign(self) -> f64 {
        match self {
            Chirality::Positive => 1.0,
            Chirality::Negative => -1.0,
        }
    }

    /// The other chirality.
    pub fn flipped(self) -> Self {
        match self {
            Chirality::Positive => Chirality::Negative,
            Chirality::Negative => Chirality::Positive,
        }
    }

    /// From an integer ±1; anything else is an error.
    pub fn from_sign(s: i32) -> Result<Self, ContinuumError> {
        match s {
            1 => Ok(Chirality::Positive),
            -1 => Ok(Chirality::Negative),
            _ => Err(ContinuumError::InvalidParameter {
                name: "chirality",
                value: f64::from(s),
                reason: "must be +1 or -1",
            }),
        }
    }
}

impl From<Chirality> for i8 {
    fn from(c: Chirality) -> i8 {
        match c {
            Chirality::Positive => 1,
            Chirality::Negative => -1,
        }
    }
}

impl std::fmt::Display for Chirality {
    /// `1` or `-1`, as serialised (width and alignment apply).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Display::fmt(&i8::from(*self), f)
    }
}

impl TryFrom<i8> for Chirality {
    type Error = ContinuumError;
    fn try_from(s: i8) -> Result<Self, Self::Error> {
        Chirality::from_sign(i32::from(s))
    }
}

/// Screening parameters of paper Eq. 3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Params {
    /// Even screening κe ≥ 0 (inverse length).
    pub kappa_e: f64,
    /// Odd screening κo ≥ 0 (inverse length).
    pub kappa_o: f64,
    /// Sign of the odd term.
    pub chirality: Chirality,
    /// λ̃ = λ/μ > −1 (2D stability).
    pub lambda: f64,
}

impl Default for Params {
    /// The elastic medium with λ̃ = 1.
    fn default() -> Self {
        Params {
            kappa_e: 0.0,
            kappa_o: 0.0,
            chirality: Chirality::Positive,
            lambda: 1.0,
        }
    }
}

impl Params {
    /// Check the ranges: κe, κo finite and ≥ 0, λ̃ finite and > −1.
    pub fn validate(&self) -> Result<(), ContinuumError> {
        for (name, v) in [("kappa_e", self.kappa_e), ("kappa_o", self.kappa_o)] {
            if !v.is_finite() || v < 0.0 {
                return Err(ContinuumError::InvalidParameter {
                    name,
                    value: v,
                    reason: "must be finite and >= 0 (the sign of the odd term is the chirality)",
                });
            }
        }
        if !self.lambda.is_finite() || self.lambda <= -1.0 {
            return Err(ContinuumError::InvalidParameter {
                name: "lambda",
                value: self.lambda,
                reason: "λ̃ must be finite and > -1 (2D stability: λ̃ + 1 > 0)",
            });
        }
        Ok(())
    }

    /// s κo², the signed odd coefficient.
    pub fn odd(&self) -> f64 {
        self.chirality.sign() * self.kappa_o * self.kappa_o
    }
}

/// The annulus and the imposed inflation: the boundary-value problem's geometry. The
/// annulus itself (and its area) is [`Annulus`]'s: [`Geometry::new`], [`Geometry::annulus`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Geometry {
    /// Inner radius (the central disk), > 0.
    pub r_in: f64,
    /// Outer radius (the wall), > r_in.
    pub r_out: f64,
    /// Imposed radial displacement at r_in: d_r(r_in) = d0 (d_r(r_out) = 0).
    pub d0: f64,
}

impl Geometry {
    /// The annulus `annulus` with the inner wall pushed out by `d0`.
    pub fn new(annulus: Annulus, d0: f64) -> Self {
        Geometry {
            r_in: annulus.r_in(),
            r_out: annulus.r_out(),
            d0,
        }
    }

    /// The annulus r_in ≤ r ≤ r_out (an error if the radii are not one).
    pub fn annulus(&self) -> Result<Annulus, ContinuumError> {
        Annulus::new(self.r_in, self.r_out)
            .map_err(|e| ContinuumError::InvalidGeometry(e.to_string()))
    }

    /// Check 0 < r_in < r_out, all finite.
    pub fn validate(&self) -> Result<(), ContinuumError> {
        if !(self.r_in.is_finite() && self.r_in > 0.0) {
            return Err(ContinuumError::InvalidGeometry(format!(
                "r_in = {} must be finite and > 0",
                self.r_in
            )));
        }
        if !(self.r_out.is_finite() && self.r_out > self.r_in) {
            return Err(ContinuumError::InvalidGeometry(format!(
                "r_out = {} must be finite and > r_in = {}",
                self.r_out, self.r_in
            )));
        }
        if !self.d0.is_finite() {
            return Err(ContinuumError::InvalidGeometry(format!(
                "d0 = {} must be finite",
                self.d0
            )));
        }
        Ok(())
    }
}

/// Tangential boundary condition at one wall.
///
/// Written in lowercase; read with the CLI's spellings (any case, `traction-free`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ThetaBc {
    /// d_θ = 0 (the wall grips).
    Dirichlet,
    /// σ_rθ = μ (d_θ' − d_θ/r) = 0 (frictionless wall).
    #[default]
    Free,
}

impl ThetaBc {
    /// `"dirichlet"` or `"free"`.
    pub fn name(self) -> &'static str {
        match self {
            ThetaBc::Dirichlet => "dirichlet",
            ThetaBc::Free => "free",
        }
    }
}

impl std::fmt::Display for ThetaBc {
    /// [`ThetaBc::name`] (width and alignment apply).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

impl<'de> Deserialize<'de> for ThetaBc {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = std::borrow::Cow::<str>::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

impl std::str::FromStr for ThetaBc {
    type Err = ContinuumError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "dirichlet" => Ok(ThetaBc::Dirichlet),
            "free" | "traction-free" => Ok(ThetaBc::Free),
            other => Err(ContinuumError::InvalidGeometry(format!(
                "unknown tangential boundary condition {other:?}: use `dirichlet` or `free`"
            ))),
        }
    }
}

/// Tangential boundary conditions at the inner and outer wall.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Bc {
    /// At r_in.
    pub inner: ThetaBc,
    /// At r_out.
    pub outer: ThetaBc,
}

impl Bc {
    /// Both walls the same.
    pub fn both(t: ThetaBc) -> Self {
        Bc { inner: t, outer: t }
    }

    /// The four combinations, in a fixed order (DD, DF, FD, FF).
    pub fn all() -> [Bc; 4] {
        use ThetaBc::{Dirichlet as D, Free as F};
        [
            Bc { inner: D, outer: D },
            Bc { inner: D, outer: F },
            Bc { inner: F, outer: D },
            Bc { inner: F, outer: F },
        ]
    }
}

/// The solution and its derived fields at one radius. Stresses in units of μ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Point {
    /// Radius.
    pub r: f64,
    /// Radial displacement.
    pub d_r: f64,
    /// Tangential displacement.
    pub d_theta: f64,
    /// d(d_r)/dr.
    pub dd_r: f64,
    /// d(d_θ)/dr.
    pub dd_theta: f64,
    /// σ_rr/μ = (λ̃+2) d_r' + λ̃ d_r/r.
    pub sigma_rr: f64,
    /// σ_θθ/μ = λ̃ d_r' + (λ̃+2) d_r/r.
    pub sigma_tt: f64,
    /// σ_rθ/μ = d_θ' − d_θ/r.
    pub sigma_rt: f64,
    /// Radial component of Γd = κe² d_r − s κo² d_θ (body force per μ).
    pub body_force_r: f64,
    /// Tangential component of Γd = s κo² d_r + κe² d_θ (body force per μ).
    pub body_force_theta: f64,
}

impl Point {
    /// Assemble the derived fields from (d_r, d_θ, d_r', d_θ').
    pub fn from_fields(
        p: &Params,
        r: f64,
        d_r: f64,
        d_theta: f64,
        dd_r: f64,
        dd_theta: f64,
    ) -> Self {
        let l = p.lambda;
        let ke2 = p.kappa_e * p.kappa_e;
        let odd = p.odd();
        Point {
            r,
            d_r,
            d_theta,
            dd_r,
            dd_theta,
            sigma_rr: (l + 2.0) * dd_r + l * d_r / r,
            sigma_tt: l * dd_r + (l + 2.0) * d_r / r,
            sigma_rt: dd_theta - d_theta / r,
            body_force_r: ke2 * d_r - odd * d_theta,
            body_force_theta: odd * d_r + ke2 * d_theta,
        }
    }
}

/// Paper Eq. 2: the elastic radial profile d_r = d0 r_in (r² − r_out²) / (r (r_in² − r_out²)).
pub fn elastic_d_r(geom: &Geometry, r: f64) -> f64 {
    geom.d0 * geom.r_in * (r * r - geom.r_out * geom.r_out)
        / (r * (geom.r_in * geom.r_in - geom.r_out * geom.r_out))
}

/// Derivative of [`elastic_d_r`].
pub fn elastic_dd_r(geom: &Geometry, r: f64) -> f64 {
    // d_r = A r + B / r with A = d0 r_in / (r_in² − r_out²), B = −A r_out².
    let a = geom.d0 * geom.r_in / (geom.r_in * geom.r_in - geom.r_out * geom.r_out);
    let b = -a * geom.r_out * geom.r_out;
    a - b / (r * r)
}
