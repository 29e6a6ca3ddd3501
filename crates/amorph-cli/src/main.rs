//! `amorph`: the command-line tool of the amorph toolkit.
//!
//! Subcommands over the library crates: make packings (`pack`), relax them (`relax`),
//! run damped dynamics (`md`),
//! evaluate their observables (`eval`), convert between file formats (`convert`),
//! evaluate continuum solutions (`profile`), fit screening parameters (`fit`), run
//! the inflation–deflation cycle (`cycle`) and studies of many cycles, locally or on Slurm
//! (`ensemble`), and hand a cycle too big for one node to LAMMPS (`lammps-deck`, then
//! `analyze`). Run `amorph help SUBCOMMAND` for details.

mod cmd;

use clap::{Parser, Subcommand};

/// amorph: mechanics of 2D amorphous solids in an annulus.
#[derive(Parser)]
#[command(name = "amorph", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Make a relaxed packing (random placement, FIRE, optional pressure search).
    Pack(cmd::pack::PackArgs),
    /// Relax a configuration to F_max < f_tol (FIRE, or damped dynamics with --dynamics dem).
    Relax(cmd::relax::RelaxArgs),
    /// Run exactly S steps of damped Newtonian dynamics (LAMMPS's DEM), keeping velocities.
    Md(cmd::md::MdArgs),
    /// Print the observables of a configuration as one JSON object.
    Eval(cmd::eval::EvalArgs),
    /// Convert a configuration between amorph CBOR and LAMMPS data files.
    Convert(cmd::convert::ConvertArgs),
    /// Run the inflation–deflation cycle and write results.json, profiles and fits.
    Cycle(cmd::cycle::CycleArgs),
    /// Studies of many cycle runs: plan, run (locally or as a Slurm job array), status, gather.
    Ensemble(cmd::ensemble::EnsembleArgs),
    /// Evaluate the screened-elasticity solution in the annulus and print it as CSV.
    Profile(cmd::profile::ProfileArgs),
    /// Fit κe, κo, chirality and λ̃ to a measured angle-averaged displacement profile.
    Fit(cmd::fit::FitArgs),
    /// Write a directory that runs one cycle in LAMMPS (data file, input script, record).
    LammpsDeck(cmd::lammps_deck::LammpsDeckArgs),
    /// Analyse a cycle LAMMPS ran from a `lammps-deck` directory into results.json.
    Analyze(cmd::analyze::AnalyzeArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Pack(a) => cmd::pack::run(a),
        Command::Relax(a) => cmd::relax::run(a),
        Command::Md(a) => cmd::md::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Convert(a) => cmd::convert::run(a),
        Command::Cycle(a) => cmd::cycle::run(a),
        Command::Ensemble(a) => cmd::ensemble::run(a),
        Command::Profile(a) => cmd::profile::run(a),
        Command::Fit(a) => cmd::fit::run(a),
        Command::LammpsDeck(a) => cmd::lammps_deck::run(a),
        Command::Analyze(a) => cmd::analyze::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
