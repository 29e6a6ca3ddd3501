//! What to fit with: the boundary-condition choice and the search's options.

use crate::ContinuumError;
use crate::model::Bc;
use serde::{Deserialize, Serialize};

/// Which tangential boundary conditions to fit with.
///
/// Written as `"best"` or `{ fixed = { inner, outer } }`; read also from the spellings of
/// the CLI's `--bc` (`"best"`, `"free"`, `"dirichlet"`, `"INNER,OUTER"` such as
/// `"dirichlet,free"`, any case), so a run file and the command line take the same values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BcChoice {
    /// One fixed choice.
    Fixed(Bc),
    /// Try all four combinations and keep the best χ² (ties go to free/free).
    Best,
}

impl std::str::FromStr for BcChoice {
    type Err = ContinuumError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.trim().eq_ignore_ascii_case("best") {
            return Ok(BcChoice::Best);
        }
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        match parts.as_slice() {
            [one] => Ok(BcChoice::Fixed(Bc::both(one.parse()?))),
            [a, b] => Ok(BcChoice::Fixed(Bc {
                inner: a.parse()?,
                outer: b.parse()?,
            })),
            _ => Err(ContinuumError::InvalidGeometry(format!(
                "boundary conditions {s:?}: use best, free, dirichlet or INNER,OUTER (e.g. dirichlet,free)"
            ))),
        }
    }
}

impl<'de> Deserialize<'de> for BcChoice {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        /// The derived form, `"best"` or `{ fixed = { inner, outer } }`.
        #[derive(Deserialize)]
        #[serde(rename_all = "snake_case", deny_unknown_fields)]
        enum Tagged {
            Fixed(Bc),
            Best,
        }
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = BcChoice;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(
                    "\"best\", \"free\", \"dirichlet\", \"INNER,OUTER\" or { fixed = { inner, outer } }",
                )
            }
            fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<BcChoice, E> {
                s.parse().map_err(E::custom)
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<BcChoice, A::Error> {
                let t = Tagged::deserialize(serde::de::value::MapAccessDeserializer::new(map))?;
                Ok(match t {
                    Tagged::Fixed(bc) => BcChoice::Fixed(bc),
                    Tagged::Best => BcChoice::Best,
                })
            }
        }
        d.deserialize_any(V)
    }
}

/// Options of the fit. `Default` gives the settings used by the cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitOptions {
    /// Boundary conditions (default: choose by the data).
    pub bc: BcChoice,
    /// Upper end of the κe and |σ| = κo grid (default 0.5; the local search may go beyond).
    pub kappa_max: f64,
    /// Grid points along κe ∈ [0, kappa_max]; σ gets 2·n_kappa − 1 points in
    /// [−kappa_max, kappa_max] (default 9).
    pub n_kappa: usize,
    /// Bounds of λ̃ (default (−0.9, 20)); the search stays inside them.
    pub lambda_range: (f64, f64),
    /// Grid points along ln(λ̃ + 1) (default 5).
    pub n_lambda: usize,
    /// Number of best grid points refined locally (default 4).
    pub n_starts: usize,
    /// Iteration budget of each Nelder–Mead run (default 300).
    pub max_iters: u64,
    /// Nelder–Mead stops when the spread of χ² over the simplex is below this (default 1e-8).
    pub tol: f64,
    /// p-value below which the elastic model is rejected, i.e. screening is needed
    /// (likelihood-ratio test with 3 degrees of freedom; default 1e-3).
    pub screening_p_value: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            bc: BcChoice::Best,
            kappa_max: 0.5,
            n_kappa: 9,
            lambda_range: (-0.9, 20.0),
            n_lambda: 5,
            n_starts: 4,
            max_iters: 300,
            tol: 1e-8,
            screening_p_value: 1e-3,
        }
    }
}

impl FitOptions {
    /// Check the options (grid sizes, bounds), naming the first bad one: callers validate
    /// before any work, and [`fit`] checks again.
    pub fn validate(&self) -> Result<(), ContinuumError> {
        let bad = |name: &'static str, value: f64, reason: &'static str| {
            Err(ContinuumError::InvalidParameter {
                name,
                value,
                reason,
            })
        };
        if !(self.kappa_max.is_finite() && self.kappa_max > 0.0) {
            return bad("kappa_max", self.kappa_max, "must be finite and > 0");
        }
        let (lo, hi) = self.lambda_range;
        if !(lo > -1.0 && hi > lo && hi.is_finite()) {
            return bad(
                "lambda_range",
                lo,
                "need -1 < lambda_min < lambda_max < inf",
            );
        }
        if self.n_kappa < 2 || self.n_lambda < 1 || self.n_starts < 1 {
            return bad(
                "n_kappa",
                self.n_kappa as f64,
                "need n_kappa >= 2, n_lambda >= 1, n_starts >= 1",
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn bc_choice_reads_the_cli_spellings_and_its_own_form() {
        use super::{Bc, BcChoice};
        use crate::model::ThetaBc;
        let fixed = |i, o| BcChoice::Fixed(Bc { inner: i, outer: o });
        let (d, f) = (ThetaBc::Dirichlet, ThetaBc::Free);
        for (text, want) in [
            ("\"best\"", BcChoice::Best),
            ("\"Best\"", BcChoice::Best),
            ("\"free\"", fixed(f, f)),
            ("\"Dirichlet\"", fixed(d, d)),
            ("\"dirichlet,free\"", fixed(d, f)),
            ("\"free , DIRICHLET\"", fixed(f, d)),
            (
                r#"{"fixed":{"inner":"dirichlet","outer":"free"}}"#,
                fixed(d, f),
            ),
            (
                r#"{"fixed":{"inner":"Free","outer":"traction-free"}}"#,
                fixed(f, f),
            ),
        ] {
            let got: BcChoice =
                serde_json::from_str(text).unwrap_or_else(|e| panic!("{text}: {e}"));
            assert_eq!(got, want, "{text}");
            // what is written reads back
            let back: BcChoice =
                serde_json::from_str(&serde_json::to_string(&got).unwrap()).unwrap();
            assert_eq!(back, got);
            if let Some(s) = text.strip_prefix('"').and_then(|t| t.strip_suffix('"')) {
                assert_eq!(s.parse::<BcChoice>().unwrap(), want);
            }
        }
        for bad in [
            "\"sticky\"",
            "\"free,free,free\"",
            r#"{"fixed":{"inner":"free","outer":"free","x":1}}"#,
            r#"{"loose":{}}"#,
        ] {
            assert!(serde_json::from_str::<BcChoice>(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn fit_options_refuse_unknown_keys_and_bad_sizes_by_name() {
        use super::FitOptions;
        let e = serde_json::from_str::<FitOptions>(r#"{"kapa_max":1}"#).unwrap_err();
        assert!(e.to_string().contains("kapa_max"), "{e}");
        let o = FitOptions {
            n_kappa: 0,
            ..FitOptions::default()
        };
        assert!(o.validate().unwrap_err().to_string().contains("n_kappa"));
        assert!(FitOptions::default().validate().is_ok());
    }
}
