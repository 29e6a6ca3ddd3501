//! What the ensemble studies of xtask (`pc-sweep`, `dissipation`) share: plan the
//! `amorph ensemble` directory from a spec, then run its members locally, or write the
//! Slurm job array instead, or only read what has finished.

use std::path::{Path, PathBuf};

use amorph_ensemble::{
    Ensemble, LocalEvent, LocalOptions, SlurmOptions, plan, run_local, write_sbatch,
};
use anyhow::Context;

use amorph_plot::{Panel, plot_panels};

/// How a study's members are run.
#[derive(clap::Args, Clone, Debug)]
pub struct StudyRun {
    /// Members run at a time (each on one thread).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Write the Slurm job array (DIR/slurm.sbatch) instead of running; run the task
    /// again after the array has finished to tabulate.
    #[arg(long)]
    pub slurm: bool,
    /// Only tabulate the members that have finished (run nothing).
    #[arg(long)]
    pub report: bool,
    /// With --slurm: the partition (default: the cluster's default partition).
    #[arg(long, requires = "slurm")]
    pub partition: Option<String>,
    /// With --slurm: the time limit per member (default: the task's estimate).
    #[arg(long, requires = "slurm")]
    pub time: Option<String>,
    /// With --slurm: the memory per member, as sbatch's --mem (default: the task's
    /// estimate; `none` leaves it to the cluster's default).
    #[arg(long, requires = "slurm")]
    pub mem: Option<String>,
}

/// The `amorph` binary of this workspace, built in release mode.
pub fn amorph_exe() -> anyhow::Result<PathBuf> {
    let root = crate::root();
    let status = std::process::Command::new(std::env::var("CARGO").unwrap_or("cargo".into()))
        .args(["build", "--release", "-q", "-p", "amorph-cli"])
        .current_dir(&root)
        .status()
        .context("building amorph")?;
    anyhow::ensure!(status.success(), "cargo build -p amorph-cli failed");
    Ok(root.join("target/release/amorph"))
}

/// Plan the study in `dir` from `spec` (refused if `dir` holds another spec), then run
/// it as `how` says. Returns the ensemble to tabulate, or `None` when the job array was
/// written instead (`task` names the xtask command in the message; `time` and `mem` are
/// the array's per-task limits).
pub fn run_study(
    task: &str,
    spec: &str,
    dir: &Path,
    how: &StudyRun,
    time: &str,
    mem: &str,
) -> anyhow::Result<Option<Ensemble>> {
    std::fs::create_dir_all(dir)?;
    let (ens, _) = plan(spec, dir).map_err(|e| anyhow::anyhow!("{e}"))?;
    if how.slurm {
        let (path, warnings) = write_sbatch(
            &ens,
            &SlurmOptions {
                partition: how.partition.clone(),
                time: Some(how.time.clone().unwrap_or(time.into())),
                cpus_per_task: Some(1),
                mem: match how.mem.as_deref() {
                    Some("none") => None,
                    Some(m) => Some(m.into()),
                    None => Some(mem.into()),
                },
                exe: amorph_exe()?,
            },
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
        for w in warnings {
            eprintln!("warning: {w}");
        }
        println!(
            "wrote {}; submit it with\n  sbatch {}\nthen run `cargo xtask {task}` with the same flags to tabulate",
            path.display(),
            path.display()
        );
        return Ok(None);
    }
    if !how.report {
        let t0 = std::time::Instant::now();
        let report = run_local(
            &ens,
            &LocalOptions {
                jobs: how.jobs,
                exe: amorph_exe()?,
                only: None,
                threads: Some(1),
            },
            &mut |ev| match ev {
                LocalEvent::Plan {
                    to_run,
                    done,
                    total,
                } => {
                    eprintln!("  {done} of {total} members done, running {to_run}")
                }
                LocalEvent::Finished(m, secs) => eprintln!(
                    "  done: {} in {secs:.0} s ({:.0} s so far)",
                    m.label(),
                    t0.elapsed().as_secs_f64()
                ),
                LocalEvent::Failed(m, e) => eprintln!("  FAILED: {}: {e}", m.label()),
                _ => {}
            },
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
        if !report.failed.is_empty() {
            eprintln!(
                "{} members failed (see {}/failed/); tabulating the others",
                report.failed.len(),
                dir.display()
            );
        }
    }
    Ok(Some(ens))
}

/// A study's outputs under `target/paper/`: `NAME.md` (the table), `NAME-runs.csv` (every
/// run), `NAME.{svg,png}` (the panels, `cols` wide); prints the table and what was written.
pub fn write_report(
    name: &str,
    md: &str,
    csv: &str,
    panels: &[Panel],
    cols: usize,
    ens: &Ensemble,
) -> anyhow::Result<()> {
    let out = crate::root().join("target/paper");
    std::fs::create_dir_all(&out)?;
    let stem = out.join(name);
    // not with_extension: names hold numbers with a decimal point (eps0.15)
    std::fs::write(out.join(format!("{name}.md")), md)?;
    std::fs::write(out.join(format!("{name}-runs.csv")), csv)?;
    plot_panels(&stem, panels, cols)?;
    println!("{md}");
    println!(
        "wrote {0}.md, {0}-runs.csv, {0}.{{svg,png}}; summary in {1}",
        stem.display(),
        ens.dir.display()
    );
    Ok(())
}
