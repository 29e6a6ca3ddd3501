//! # amorph-ensemble: studies of many cycle runs, locally and on Slurm
//!
//! One realisation is not a measurement (ΔE is set by system-spanning avalanches), so a
//! study is an *ensemble*: the Cartesian product of system sizes (or geometries),
//! pressures, inflations, relaxation dynamics and seeds, given as a TOML spec
//! ([`Spec`]). Each point of the product is a *member*, one `amorph cycle` run
//! ([`amorph_cycle::run_cycle`]) with its own run directory, lock and checkpoints.
//!
//! ```no_run
//! use amorph_ensemble::{plan, gather, write_summary};
//! let spec = std::fs::read_to_string("examples/ensemble-small.toml").unwrap();
//! let (ens, _) = plan(&spec, std::path::Path::new("runs/small")).unwrap();
//! // … run the members: `amorph ensemble run runs/small --jobs 2`, or on Slurm …
//! let summary = gather(&ens, false).unwrap();
//! write_summary(&ens, &summary).unwrap();
//! ```
//!
//! ## The ensemble directory
//! - `spec.toml`: the spec as given; `members.json`: the [`Plan`], every member with its
//!   whole run parameters (written last: its presence marks a planned directory). A
//!   directory keeps its study: planning a different spec into it is refused.
//! - `runs/NAME/`: member NAME's `amorph cycle` run directory (`results.json`, checkpoints, …).
//! - `failed/NAME.txt`: the error of the member's last failed attempt.
//! - `logs/`: the members' output (`NAME.log` locally, `slurm-JOB_TASK.out` on Slurm).
//! - `slurm.sbatch`: the job array ([`write_sbatch`]); `summary.{json,csv,md}` ([`gather`])
//!   and the figure `summary.{svg,png}` ([`write_figure`]).
//!
//! ## Invariants
//! - A member's state is read from its files alone ([`member_state`]): done
//!   (`results.json`), running (a live lock), failed, interrupted (resumable), missing.
//! - Running is idempotent: a done member is skipped, an interrupted one resumes from its
//!   checkpoints ([`run_member`], [`run_local`]).
//! - A member's `results.json` is the same bytes wherever it ran and with any thread
//!   count (the cycle is deterministic; the plan's parameters read back bit for bit), and
//!   the summary holds no paths or times, so a local and a Slurm run gather to the same
//!   `summary.json`.
//! - Members are read through the JSON form of their results only (see [`gather`]).

mod figure;
mod gather;
mod plan;
mod run;
mod slurm;
mod spec;
mod status;

use std::path::PathBuf;

pub use figure::{summary_panels, write_figure};
pub use gather::{
    Group, LeftOut, QUANTITIES, Stat, Summary, gather, member_values, summary_csv, summary_md,
    write_summary,
};
pub use plan::{
    Ensemble, FAILED_DIR, LOGS_DIR, MEMBERS_FILE, Member, Plan, Planned, RUNS_DIR, SPEC_FILE, plan,
};
pub use run::{LocalEvent, LocalOptions, LocalReport, MemberRun, run_local, run_member};
pub use slurm::{DEFAULT_MAX_ARRAY_SIZE, SBATCH_FILE, SlurmOptions, sbatch_script, write_sbatch};
pub use spec::{GeometrySpec, OneOrMany, Seeds, Spec};
pub use status::{MemberState, is_done, member_state, status};

/// Errors of ensembles.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EnsembleError {
    /// The spec is not valid.
    #[error("bad study spec: {0}")]
    Spec(String),
    /// The ensemble directory or its plan.
    #[error("{0}")]
    Plan(String),
    /// A member failed.
    #[error("member {member} ({name}) failed: {error}")]
    Member {
        /// Its index.
        member: usize,
        /// Its directory name.
        name: String,
        /// The error.
        error: String,
    },
    /// A member's results.json cannot be used.
    #[error("{}: {why}", path.display())]
    Results {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// Gathering without `--partial` while members are not done.
    #[error("{0}")]
    Incomplete(String),
    /// Options of the Slurm script.
    #[error("{0}")]
    Slurm(String),
    /// A file could not be read or written.
    #[error("{0}")]
    Io(String),
}

impl From<amorph_io::IoError> for EnsembleError {
    fn from(e: amorph_io::IoError) -> Self {
        EnsembleError::Io(e.to_string())
    }
}
