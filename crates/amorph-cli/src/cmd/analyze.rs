//! `amorph analyze`: the results of a cycle that LAMMPS ran from an `amorph lammps-deck`
//! directory, written as `amorph cycle` writes them (amorph_cycle::handoff).

use std::path::PathBuf;

use amorph_cycle::handoff;

/// Arguments of `amorph analyze`.
#[derive(clap::Args, Debug)]
pub struct AnalyzeArgs {
    /// The deck directory, after LAMMPS ran its input script there.
    #[arg(value_name = "DIR")]
    pub deck: PathBuf,
    /// Output directory (results.json, profiles/, configs/, lammps-deck.json).
    #[arg(long, short, value_name = "RUN")]
    pub out: PathBuf,
    /// No summary.
    #[arg(short, long)]
    pub quiet: bool,
}

/// Run `amorph analyze`.
pub fn run(args: &AnalyzeArgs) -> anyhow::Result<()> {
    let res = handoff::analyse_deck(&args.deck, &args.out)?;
    if !args.quiet {
        for r in &res.rows {
            eprintln!(
                "ε = {}: E_b {:.10e}, E_1 {:.10e}, E_f {:.10e}, ΔE = {:.4} %, ΔP = {:.4} %, κe = {:.4}, κo = {:.4}; LAMMPS steps {} + {}; wrote {}/results.json",
                r.inflation,
                r.e_b,
                r.e_1,
                r.e_f,
                r.delta_e_percent,
                r.delta_p_percent,
                r.kappa_e,
                r.kappa_o,
                r.dem_steps[0],
                r.dem_steps[1],
                args.out.display()
            );
        }
    }
    Ok(())
}
