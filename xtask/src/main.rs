//! `cargo xtask`: reproduce the paper's table and figures, run the benchmarks.
//!
//! - `cargo xtask cycle`: the paper's table at P = 0.41 beside ours, and Figs 2–4.
//! - `cargo xtask elastic`: the P = 30, ε = 25 % check (Fig. 1).
//! - `cargo xtask dissipation`: ⟨ΔE/(A I)⟩ vs ⟨κo⟩ (Fig. 5) over geometries and seeds (an
//!   `amorph ensemble`; `--slurm` for a cluster).
//! - `cargo xtask lammps`: our engine against LAMMPS on one configuration (needs `lmp`).
//! - `cargo xtask protocol`: the protocol study (FIRE against damped dynamics, over seeds).
//! - `cargo xtask loss-profile RUN_DIR...`: where finished runs' cycles lost their energy.
//! - `cargo xtask aging`: many cycles at one ε over seeds (ΔE per cycle).
//! - `cargo xtask pc-sweep`: the transition at P_c over seeds (an `amorph ensemble`).
//! - `cargo xtask bench`: per-disk-step cost and relaxation-from-random timings.
//! - `cargo xtask minimisers`: force evaluations of FIRE, L-BFGS and CG on the same starts.
//!
//! The workspace root is found from `CARGO_MANIFEST_DIR`; outputs go under `target/`.

mod aging;
mod bench;
mod dissipation;
mod lammps;
mod loss_profile;
mod minimisers;
mod newton;
mod paper;
mod paper_cycle;
mod pc_sweep;
mod protocol;
mod protocol_size;
mod study;

use std::path::PathBuf;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "xtask", about = "amorph project tasks")]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

#[derive(Subcommand)]
enum Task {
    /// Benchmarks: µs per disk-step (N = 10,000 and 80,000; 1 and 2 threads) and the
    /// relaxation of N = 10,000 disks from a random start.
    Bench(bench::BenchArgs),
    /// Force evaluations to F_max < f_tol by FIRE, L-BFGS and CG on the same starts, over seeds.
    Minimisers(minimisers::MinimisersArgs),
    /// The paper's table (P = 0.41, ε = 5, 10, 15, 25 %) beside ours, with figures.
    Cycle(paper_cycle::PaperArgs),
    /// The P = 30, ε = 25 % elastic check (d_r vs Eq. 2, residual field, ΔE/E_b).
    Elastic(paper_cycle::PaperArgs),
    /// Our forces and pressure against LAMMPS on the same configuration (needs `lmp`).
    Lammps(lammps::LammpsArgs),
    /// ΔE/I vs κo over five geometries and several realisations at ε = 15 %.
    Dissipation(dissipation::DissipationArgs),
    /// What the relaxation protocol (FIRE, damped dynamics) does to the cycle, over seeds.
    Protocol(protocol::ProtocolArgs),
    /// Each protocol's ΔE % against N, pooled from the protocol study's runs CSVs.
    ProtocolSize(protocol_size::SizeArgs),
    /// Where in the annulus finished runs' cycles lost their energy (radial profiles of ΔE).
    LossProfile(loss_profile::LossArgs),
    /// Many cycles at one ε over seeds: ΔE per cycle against the cycle number.
    Aging(aging::AgingArgs),
    /// ΔE/E_b, ΔP/P_b, κe, κo against the preparation pressure over seeds; P_c.
    PcSweep(pc_sweep::PcSweepArgs),
}

/// The workspace root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives in the workspace")
        .to_path_buf()
}

/// Errors are printed as their chain of causes (`error: … : …`), like `amorph`'s, and
/// the exit code is 1; returning them from `main` would print a backtrace as well
/// wherever `RUST_BACKTRACE` is set.
fn main() -> std::process::ExitCode {
    match run(Cli::parse().task) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(task: Task) -> anyhow::Result<()> {
    match task {
        Task::Bench(a) => bench::run(&a),
        Task::Minimisers(a) => minimisers::run(&a),
        Task::Cycle(a) => paper_cycle::cycle(&a),
        Task::Lammps(a) => lammps::run(&a),
        Task::Elastic(a) => paper_cycle::elastic(&a),
        Task::Dissipation(a) => dissipation::run(&a),
        Task::Protocol(a) => protocol::run(&a),
        Task::ProtocolSize(a) => protocol_size::run(&a),
        Task::LossProfile(a) => loss_profile::run(&a),
        Task::Aging(a) => aging::run(&a),
        Task::PcSweep(a) => pc_sweep::run(&a),
    }
}
