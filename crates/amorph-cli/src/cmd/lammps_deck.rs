//! `amorph lammps-deck`: a directory that runs one whole cycle in LAMMPS (for systems too
//! big for one node), with the paper's damped dynamics (amorph_cycle::handoff).

use std::path::PathBuf;

use amorph_contact::WallReff;
use amorph_cycle::handoff::{self, DATA_FILE, DECK_FILE, Deck, INPUT_FILE};
use amorph_dynamics::DemParams;

use super::common;
use super::dynamics::DemArgs;

/// Arguments of `amorph lammps-deck`.
#[derive(clap::Args, Debug)]
pub struct LammpsDeckArgs {
    /// The starting configuration (amorph CBOR or LAMMPS data file).
    #[arg(value_name = "CONFIG")]
    pub input: PathBuf,
    /// Inflation ε as a fraction (0.05 = 5 %).
    #[arg(long, value_name = "E", allow_negative_numbers = true, value_parser = common::unit_fraction)]
    pub inflation: f64,
    #[command(flatten)]
    pub dem: DemArgs,
    /// Stiffness of the outer wall as a multiple of the grains' k_n [default: the file's,
    /// else 1].
    #[arg(long, value_name = "X", allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub wall_kn_factor: Option<f64>,
    /// A stage is relaxed when the largest total force on a mobile disk (Hertz, dashpots
    /// and fix viscous) is below F.
    #[arg(long, value_name = "F", default_value_t = 1e-6, allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub f_tol: f64,
    /// Step cap of each stage's relaxation.
    #[arg(long, value_name = "S", default_value_t = 20_000_000, value_parser = clap::value_parser!(u64).range(1..), allow_negative_numbers = true)]
    pub max_steps: u64,
    /// Radial bin width of the profiles `amorph analyze` makes.
    #[arg(long, value_name = "W", default_value_t = 2.2, allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub bin_width: f64,
    /// Wall radius: required for LAMMPS data files (unless written by amorph).
    #[arg(long, value_name = "R", allow_negative_numbers = true, value_parser = common::positive_f64)]
    pub r_out: Option<f64>,
    /// The deck directory (created; must not hold a deck already).
    #[arg(long, short, value_name = "DIR")]
    pub out: PathBuf,
    /// No summary.
    #[arg(short, long)]
    pub quiet: bool,
}

/// Run `amorph lammps-deck`.
pub fn run(args: &LammpsDeckArgs) -> anyhow::Result<()> {
    let dem = args.dem.apply(DemParams::default())?;
    let loaded = common::load(&args.input, args.r_out)?;
    let mut contact = common::contact_params(loaded.meta.as_ref(), None);
    if let Some(x) = args.wall_kn_factor {
        contact.wall_kn_factor = x;
    }
    let was_flat = contact.wall_reff == WallReff::Flat;
    let mut deck = Deck::new(
        &loaded.config,
        &args.input.display().to_string(),
        args.inflation,
        contact,
        dem,
        args.f_tol,
        args.max_steps,
    );
    deck.bin_width = args.bin_width;
    handoff::write_deck(&args.out, &loaded.config, &deck)?;
    if !args.quiet {
        if was_flat {
            eprintln!(
                "note: {} was relaxed with the flat-wall R_eff; LAMMPS's wall (fix wall/gran/region) has R_eff = R·2r_out/(2r_out − R), so its first stage relaxes the disks at the wall a little (amorph's --wall-reff lammps is the same law)",
                args.input.display()
            );
        }
        if dem.limit_damping {
            eprintln!(
                "note: --limit-damping: some LAMMPS versions (Debian 12's, 29 Sep 2021) refuse limit_damping in fix wall/gran"
            );
        }
        eprintln!(
            "wrote {dir}/{{{DATA_FILE}, {INPUT_FILE}, {DECK_FILE}}}: N = {n}, ε = {eps}, dt {dt:e}, γ_n {gn}, γ_v {gv}, f_tol {ft:e}, ≤ {ms} steps per stage\nrun:  cd {dir} && mpirun -np K lmp -in {INPUT_FILE}\nthen: amorph analyze {dir} --out RUN",
            dir = args.out.display(),
            n = deck.n,
            eps = deck.inflation,
            dt = dem.dt,
            gn = dem.gamma_n,
            gv = dem.gamma_viscous,
            ft = deck.f_tol,
            ms = deck.max_steps,
        );
    }
    Ok(())
}
