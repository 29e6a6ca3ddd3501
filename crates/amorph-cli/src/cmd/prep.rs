//! The preparation flags `amorph pack` and `amorph cycle` share: the route from random
//! placement to the target (the research line's stepwise compression), annealing, and
//! the wall's stiffness (docs/physics.md §3).

use amorph_packing::{Anneal, PackParams, PressureSearch, Route};

use super::common;

/// How the packing is prepared, beyond its target.
#[derive(clap::Args, Debug, Default, Clone)]
pub struct PrepArgs {
    /// Prepare by stepwise compression (the research line's route): random placement at
    /// --phi-dilute, then the wall moves inward by STEP at a time (0.05 in their inputs),
    /// with a full relaxation after each step, until the target.
    #[arg(long, value_name = "STEP", allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub compress: Option<f64>,
    /// Packing fraction the compression starts from, below jamming [default: 0.80].
    #[arg(long, value_name = "PHI", requires = "compress", allow_negative_numbers = true, value_parser = common::unit_fraction)]
    pub phi_dilute: Option<f64>,
    /// Anneal the prepared packing with C cycles of a small inflation of the central disk,
    /// then meet the target pressure again.
    #[arg(long, value_name = "C", allow_negative_numbers = true, value_parser = clap::value_parser!(u32).range(1..))]
    pub anneal: Option<u32>,
    /// Relative inflation of each annealing cycle [default: 0.05].
    #[arg(long, value_name = "EPS", requires = "anneal", allow_negative_numbers = true, value_parser = common::unit_fraction)]
    pub anneal_inflation: Option<f64>,
    /// Stiffness of the outer wall as a multiple of the grains' k_n (the research line's
    /// inputs use 5) [default: 1].
    #[arg(long, value_name = "X", allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub wall_kn_factor: Option<f64>,
    /// How a target pressure is met: `enthalpy`, one minimisation of E + P·A with the
    /// wall radius as a degree of freedom, or `bracket`, a bracket of full relaxations
    /// at fixed wall radii [default: the run file's, else the library's default].
    #[arg(long, value_enum, value_name = "METHOD")]
    pub pressure_search: Option<PressureSearchArg>,
}

/// `--pressure-search`: how the wall radius of a pressure target is found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PressureSearchArg {
    /// Full FIRE relaxations at fixed wall radii, a secant on P^{2/3} in a bracket.
    Bracket,
    /// One FIRE minimisation of the enthalpy, r_out one more degree of freedom.
    Enthalpy,
}

impl From<PressureSearchArg> for PressureSearch {
    fn from(a: PressureSearchArg) -> Self {
        match a {
            PressureSearchArg::Bracket => PressureSearch::Bracket,
            PressureSearchArg::Enthalpy => PressureSearch::Enthalpy,
        }
    }
}

impl PrepArgs {
    /// Apply the flags that were given to `p` (the others keep the run file's values).
    pub fn apply(&self, p: &mut PackParams) {
        if let Some(step) = self.compress {
            p.route = Route::Compress {
                step,
                phi_dilute: self.phi_dilute.unwrap_or(0.80),
            };
        }
        if let Some(cycles) = self.anneal {
            p.anneal = Some(Anneal {
                cycles,
                inflation: self.anneal_inflation.unwrap_or(0.05),
            });
        }
        if let Some(x) = self.wall_kn_factor {
            p.contact.wall_kn_factor = x;
        }
        if let Some(m) = self.pressure_search {
            p.pressure_search = m.into();
        }
    }
}
