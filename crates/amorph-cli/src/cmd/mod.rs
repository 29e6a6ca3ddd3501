//! One module per subcommand; each has an `Args` struct (clap) and a `run` function.

pub mod analyze;
pub mod common;
pub mod convert;
pub mod cycle;
pub mod dynamics;
pub mod ensemble;
pub mod eval;
pub mod fit;
pub mod lammps_deck;
pub mod md;
pub mod pack;
pub mod prep;
pub mod profile;
pub mod relax;
