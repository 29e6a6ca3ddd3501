//! The Slurm job array: `slurm.sbatch`, one member per array task.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::EnsembleError;
use crate::plan::{Ensemble, LOGS_DIR};

/// The job script's name in the ensemble directory.
pub const SBATCH_FILE: &str = "slurm.sbatch";

/// Slurm's default `MaxArraySize` (slurm.conf): array indices go up to one less.
pub const DEFAULT_MAX_ARRAY_SIZE: usize = 1001;

/// Resources of each array task.
#[derive(Clone, Debug, Default)]
pub struct SlurmOptions {
    /// `--partition` (default: the cluster's default partition).
    pub partition: Option<String>,
    /// `--time`, as Slurm writes it: `MM`, `HH:MM:SS`, `D-HH`, `D-HH:MM:SS`, …
    pub time: Option<String>,
    /// `--cpus-per-task` (also each task's thread count); default 1.
    pub cpus_per_task: Option<usize>,
    /// `--mem` per node: a number with an optional K, M, G or T suffix.
    pub mem: Option<String>,
    /// The `amorph` executable the tasks run (must be visible on the compute nodes).
    pub exe: PathBuf,
}

fn bad(m: String) -> EnsembleError {
    EnsembleError::Slurm(m)
}

fn check_time(t: &str) -> Result<(), EnsembleError> {
    let (days, clock) = match t.split_once('-') {
        Some((d, c)) => (Some(d), c),
        None => (None, t),
    };
    let digits = |s: &str| !s.is_empty() && s.len() <= 4 && s.chars().all(|c| c.is_ascii_digit());
    let parts: Vec<&str> = clock.split(':').collect();
    let ok =
        days.is_none_or(digits) && parts.len() <= 3 && parts.iter().all(|p| digits(p)) && t != "0";
    if ok {
        Ok(())
    } else {
        Err(bad(format!(
            "--time {t:?} is not a Slurm time limit: write MM, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS (e.g. 2:00:00 for two hours)"
        )))
    }
}

fn check_mem(m: &str) -> Result<(), EnsembleError> {
    let num = m.trim_end_matches(['K', 'M', 'G', 'T', 'k', 'm', 'g', 't']);
    let ok = !num.is_empty()
        && num.chars().all(|c| c.is_ascii_digit())
        && m.len() - num.len() <= 1
        && num != "0";
    if ok {
        Ok(())
    } else {
        Err(bad(format!(
            "--mem {m:?} is not a Slurm memory size: a positive number of megabytes with an optional K, M, G or T suffix (e.g. 4G)"
        )))
    }
}

/// A path as a single-quoted shell word.
fn shell_quote(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', r"'\''"))
}

/// The job script for the ensemble `e` whose directory is `abs_dir` (absolute).
pub fn sbatch_script(
    e: &Ensemble,
    abs_dir: &Path,
    o: &SlurmOptions,
) -> Result<String, EnsembleError> {
    let n = e.plan.members.len();
    if n == 0 {
        return Err(bad("the plan has no members".into()));
    }
    if let Some(p) = &o.partition {
        if p.is_empty()
            || !p
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        {
            return Err(bad(format!(
                "--partition {p:?} is not a partition name (letters, digits, '-', '_', '.'); `sinfo -s` lists the cluster's"
            )));
        }
    }
    if let Some(t) = &o.time {
        check_time(t)?;
    }
    if let Some(m) = &o.mem {
        check_mem(m)?;
    }
    let cpus = o.cpus_per_task.unwrap_or(1);
    if cpus == 0 {
        return Err(bad("--cpus-per-task must be at least 1".into()));
    }
    let logs = abs_dir.join(LOGS_DIR);
    let out = logs.join("slurm-%A_%a.out");
    // #SBATCH lines are not parsed by a shell: a path with blanks cannot be quoted there
    if out.display().to_string().chars().any(char::is_whitespace) {
        return Err(bad(format!(
            "the ensemble directory {} has blanks in its path, which #SBATCH --output cannot take: plan the study into a directory without blanks",
            abs_dir.display()
        )));
    }
    let mut s = String::from("#!/bin/bash\n");
    writeln!(
        s,
        "# amorph ensemble {:?}: {n} members, one per array task (written by `amorph ensemble slurm`).",
        e.plan.name
    )
    .unwrap();
    s.push_str("# A task whose member is done exits at once; a requeued or resubmitted task resumes\n# its member from the checkpoints. Submit with: sbatch THIS_FILE\n");
    writeln!(s, "#SBATCH --job-name={}", e.plan.name).unwrap();
    writeln!(s, "#SBATCH --array=0-{}", n - 1).unwrap();
    s.push_str("#SBATCH --ntasks=1\n");
    writeln!(s, "#SBATCH --cpus-per-task={cpus}").unwrap();
    writeln!(s, "#SBATCH --output={}", out.display()).unwrap();
    s.push_str("#SBATCH --requeue\n");
    if let Some(p) = &o.partition {
        writeln!(s, "#SBATCH --partition={p}").unwrap();
    }
    if let Some(t) = &o.time {
        writeln!(s, "#SBATCH --time={t}").unwrap();
    }
    if let Some(m) = &o.mem {
        writeln!(s, "#SBATCH --mem={m}").unwrap();
    }
    s.push_str("set -eu\n");
    s.push_str("# threads of the member's force kernel (its results do not depend on them)\n");
    s.push_str("export RAYON_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-1}\"\n");
    writeln!(
        s,
        "exec {} ensemble run {} --member \"$SLURM_ARRAY_TASK_ID\"",
        shell_quote(&o.exe),
        shell_quote(abs_dir)
    )
    .unwrap();
    Ok(s)
}

/// Write `DIR/slurm.sbatch` (and create `DIR/logs`, where the tasks' output goes: Slurm
/// does not create it). Returns the script's path and warnings for the user.
pub fn write_sbatch(
    e: &Ensemble,
    o: &SlurmOptions,
) -> Result<(PathBuf, Vec<String>), EnsembleError> {
    let abs_dir = std::fs::canonicalize(&e.dir)
        .map_err(|io| EnsembleError::Io(format!("cannot resolve {}: {io}", e.dir.display())))?;
    let script = sbatch_script(e, &abs_dir, o)?;
    std::fs::create_dir_all(abs_dir.join(LOGS_DIR))
        .map_err(|io| EnsembleError::Io(format!("cannot create the logs directory: {io}")))?;
    let path = abs_dir.join(SBATCH_FILE);
    amorph_io::write_atomic(&path, script.as_bytes())?;
    let mut warnings = Vec::new();
    if e.plan.members.len() > DEFAULT_MAX_ARRAY_SIZE - 1 {
        warnings.push(format!(
            "{} members: Slurm's default MaxArraySize ({DEFAULT_MAX_ARRAY_SIZE}) allows array indices up to {}; check `scontrol show config | grep MaxArraySize`",
            e.plan.members.len(),
            DEFAULT_MAX_ARRAY_SIZE - 1
        ));
    }
    Ok((path, warnings))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_and_memory_sizes_are_checked() {
        for t in ["30", "30:00", "2:00:00", "1-0", "1-12:00", "2-00:00:00"] {
            check_time(t).unwrap();
        }
        for t in ["", "2h", "1:2:3:4", "-5", "a-1", "0"] {
            assert!(check_time(t).is_err(), "{t}");
        }
        for m in ["4000", "4G", "512M", "1t"] {
            check_mem(m).unwrap();
        }
        for m in ["", "G", "4GB", "-1", "0", "1.5G"] {
            assert!(check_mem(m).is_err(), "{m}");
        }
        assert_eq!(shell_quote(Path::new("/a b/it's")), r"'/a b/it'\''s'");
    }
}
