//! The plan: an ensemble directory's member list (`members.json`) and spec (`spec.toml`),
//! and where each member's files go.

use std::path::{Path, PathBuf};

use amorph_cycle::CycleParams;
use serde::{Deserialize, Serialize};

use crate::EnsembleError;
use crate::spec::Spec;

/// The spec, as given to `plan` (kept verbatim).
pub const SPEC_FILE: &str = "spec.toml";
/// The member list with every member's full run parameters.
pub const MEMBERS_FILE: &str = "members.json";
/// One `amorph cycle` run directory per member.
pub const RUNS_DIR: &str = "runs";
/// `NAME.txt`: the error of a member's last failed attempt.
pub const FAILED_DIR: &str = "failed";
/// `NAME.log` (local runs) and `slurm-JOB_TASK.out` (Slurm): the members' output.
pub const LOGS_DIR: &str = "logs";

const PLAN_KIND: &str = "amorph-ensemble-plan";
const PLAN_VERSION: u32 = 1;

/// One member: one point of the product, one `amorph cycle` run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Member {
    /// Position in the member list (the Slurm array task id).
    pub index: usize,
    /// Directory name under `runs/` (unique, and says the point of the product).
    pub name: String,
    /// Number of mobile disks.
    pub n: usize,
    /// Central disk radius.
    pub r_in: f64,
    /// Target pressure.
    pub pressure: f64,
    /// Inflation ε.
    pub inflation: f64,
    /// Name of the cycle's dynamics (as in the spec).
    pub dynamics: String,
    /// Seed of the random placement.
    pub seed: u64,
    /// Cycles (1).
    pub cycles: u64,
    /// The whole run (what `amorph cycle --config` would read).
    pub params: CycleParams,
}

impl Member {
    /// A one-line description: `n = 300, P = 0.41, ε = 0.15, fire, seed 2`.
    pub fn label(&self) -> String {
        format!(
            "n = {}, r_in = {}, P = {}, ε = {}, {}, seed {}",
            self.n, self.r_in, self.pressure, self.inflation, self.dynamics, self.seed
        )
    }

    /// The point of the product without the seed: members with the same key are pooled.
    pub fn group_key(&self) -> (usize, u64, u64, u64, &str, u64) {
        (
            self.n,
            self.r_in.to_bits(),
            self.pressure.to_bits(),
            self.inflation.to_bits(),
            &self.dynamics,
            self.cycles,
        )
    }
}

/// An ensemble directory's plan (`members.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// `amorph-ensemble-plan`.
    pub format: String,
    /// Format version (1).
    pub version: u32,
    /// The study's name.
    pub name: String,
    /// The members, in order.
    pub members: Vec<Member>,
}

/// An ensemble directory and its plan.
#[derive(Clone, Debug)]
pub struct Ensemble {
    /// The directory.
    pub dir: PathBuf,
    /// Its plan.
    pub plan: Plan,
}

/// What [`plan`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Planned {
    /// A new plan was written.
    New,
    /// The directory already held this plan; nothing was written.
    Unchanged,
}

fn io_err(what: &str, path: &Path, e: impl std::fmt::Display) -> EnsembleError {
    EnsembleError::Io(format!("cannot {what} {}: {e}", path.display()))
}

/// Write the plan of `spec_text` into `dir` (created if needed): `spec.toml` and
/// `members.json`. A directory that holds this plan already is left as it is; one that holds
/// a different plan, or other files, is refused.
pub fn plan(spec_text: &str, dir: &Path) -> Result<(Ensemble, Planned), EnsembleError> {
    let spec = Spec::parse(spec_text)?;
    let members = spec.members()?;
    let name = match &spec.name {
        Some(n) => n.clone(),
        None => default_name(dir),
    };
    let new = Plan {
        format: PLAN_KIND.into(),
        version: PLAN_VERSION,
        name,
        members,
    };
    if dir.join(MEMBERS_FILE).exists() {
        let old = Ensemble::open(dir)?;
        if let Some(diff) = difference(&old.plan, &new) {
            return Err(EnsembleError::Plan(format!(
                "{} holds a different study ({}): {diff}. A planned directory keeps its study, so that its members' runs stay what was planned: choose another --out, or delete {} to start over",
                dir.display(),
                dir.join(SPEC_FILE).display(),
                dir.display()
            )));
        }
        return Ok((old, Planned::Unchanged));
    }
    if dir.exists() && !dir.is_dir() {
        return Err(EnsembleError::Plan(format!(
            "{} exists and is not a directory: choose another --out",
            dir.display()
        )));
    }
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            // a plan interrupted between its two files left only the spec
            if name != SPEC_FILE && !amorph_io::is_temporary_name(&name) {
                return Err(EnsembleError::Plan(format!(
                    "{} is not empty (it holds {name:?}) and is not an ensemble directory (no {MEMBERS_FILE}): choose a new or empty --out",
                    dir.display()
                )));
            }
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| io_err("create", dir, e))?;
    amorph_io::write_atomic(&dir.join(SPEC_FILE), spec_text.as_bytes())?;
    let json = serde_json::to_vec_pretty(&new)
        .map_err(|e| EnsembleError::Io(format!("cannot encode the plan: {e}")))?;
    // written last: its presence marks a complete plan
    amorph_io::write_atomic(&dir.join(MEMBERS_FILE), &json)?;
    Ok((
        Ensemble {
            dir: dir.to_path_buf(),
            plan: new,
        },
        Planned::New,
    ))
}

/// The directory's name, made a plain name (the default study name).
fn default_name(dir: &Path) -> String {
    let raw = dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let s: String = raw
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(64)
        .collect();
    if s.is_empty() { "ensemble".into() } else { s }
}

/// The first difference between two plans, said for a person; `None` if they are the same.
fn difference(old: &Plan, new: &Plan) -> Option<String> {
    if old.name != new.name {
        return Some(format!(
            "its name is {:?}, the new spec's {:?}",
            old.name, new.name
        ));
    }
    if old.members.len() != new.members.len() {
        return Some(format!(
            "it has {} members, the new spec {}",
            old.members.len(),
            new.members.len()
        ));
    }
    for (a, b) in old.members.iter().zip(&new.members) {
        if a.label() != b.label() {
            return Some(format!(
                "its member {} is {}, the new spec's is {}",
                a.index,
                a.label(),
                b.label()
            ));
        }
        if a != b {
            return Some(format!(
                "member {} ({}) has other run parameters ([base], pressure_tol or the dynamics' parameters differ)",
                a.index,
                a.label()
            ));
        }
    }
    None
}

impl Ensemble {
    /// Open a planned ensemble directory (reads `members.json`).
    pub fn open(dir: &Path) -> Result<Ensemble, EnsembleError> {
        let path = dir.join(MEMBERS_FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(EnsembleError::Plan(format!(
                    "{} is not an ensemble directory (no {MEMBERS_FILE}): make one with `amorph ensemble plan SPEC.toml --out {}`",
                    dir.display(),
                    dir.display()
                )));
            }
            Err(e) => return Err(io_err("read", &path, e)),
        };
        let plan: Plan = serde_json::from_str(&text).map_err(|e| {
            EnsembleError::Plan(format!(
                "{} is not a plan amorph wrote ({e}); plan the study again into a new directory",
                path.display()
            ))
        })?;
        if plan.format != PLAN_KIND || plan.version != PLAN_VERSION {
            return Err(EnsembleError::Plan(format!(
                "{} is {:?} version {}, not {PLAN_KIND} version {PLAN_VERSION}",
                path.display(),
                plan.format,
                plan.version
            )));
        }
        for (k, m) in plan.members.iter().enumerate() {
            if m.index != k || !crate::spec::is_plain_name(&m.name) {
                return Err(EnsembleError::Plan(format!(
                    "{}: member {k} is damaged (index {}, name {:?}); plan the study again into a new directory",
                    path.display(),
                    m.index,
                    m.name
                )));
            }
        }
        Ok(Ensemble {
            dir: dir.to_path_buf(),
            plan,
        })
    }

    /// Member `k`, or an error that gives the valid range.
    pub fn member(&self, k: usize) -> Result<&Member, EnsembleError> {
        self.plan.members.get(k).ok_or_else(|| {
            EnsembleError::Plan(format!(
                "member {k} does not exist: {} has members 0 to {}",
                self.dir.display(),
                self.plan.members.len().saturating_sub(1)
            ))
        })
    }

    /// A member's run directory.
    pub fn run_dir(&self, m: &Member) -> PathBuf {
        self.dir.join(RUNS_DIR).join(&m.name)
    }

    /// A member's failure record.
    pub fn failure_file(&self, m: &Member) -> PathBuf {
        self.dir.join(FAILED_DIR).join(format!("{}.txt", m.name))
    }

    /// A member's log (local runs).
    pub fn log_file(&self, m: &Member) -> PathBuf {
        self.dir.join(LOGS_DIR).join(format!("{}.log", m.name))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("amorph-ensemble-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    const SPEC: &str =
        "n = 300\npressures = [1.0, 2.0]\ninflations = 0.1\nseeds = { start = 1, count = 2 }\n";

    #[test]
    fn a_plan_reads_back_the_same_and_replanning_is_a_no_op() {
        let d = scratch("plan");
        let (e, how) = plan(SPEC, &d).unwrap();
        assert_eq!(how, Planned::New);
        assert_eq!(e.plan.members.len(), 4);
        assert_eq!(std::fs::read_to_string(d.join(SPEC_FILE)).unwrap(), SPEC);
        let back = Ensemble::open(&d).unwrap();
        assert_eq!(
            back.plan, e.plan,
            "the plan's parameters read back bit for bit"
        );
        // the same study, written differently, is the same plan
        let same = format!("# a comment\n{SPEC}cycles = 1\n");
        assert_eq!(plan(&same, &d).unwrap().1, Planned::Unchanged);
        assert_eq!(std::fs::read_to_string(d.join(SPEC_FILE)).unwrap(), SPEC);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_directory_with_a_different_spec_or_other_files_is_refused() {
        let d = scratch("refuse");
        plan(SPEC, &d).unwrap();
        for (other, what) in [
            (SPEC.replace("2.0", "3.0"), "member 2 is n = 300"),
            (
                SPEC.replace("count = 2", "count = 3"),
                "4 members, the new spec 6",
            ),
            (
                format!("{SPEC}[base]\nbin_width = 2.0\n"),
                "other run parameters",
            ),
            (format!("name = \"x\"\n{SPEC}"), "its name is"),
        ] {
            let e = plan(&other, &d).unwrap_err().to_string();
            assert!(
                e.contains("holds a different study") && e.contains(what),
                "{e}"
            );
        }
        assert_eq!(std::fs::read_to_string(d.join(SPEC_FILE)).unwrap(), SPEC);
        let foreign = scratch("foreign");
        std::fs::create_dir_all(&foreign).unwrap();
        std::fs::write(foreign.join("notes.txt"), "mine").unwrap();
        let e = plan(SPEC, &foreign).unwrap_err().to_string();
        assert!(e.contains("not an ensemble directory"), "{e}");
        assert!(!foreign.join(MEMBERS_FILE).exists());
        let e = Ensemble::open(&foreign).unwrap_err().to_string();
        assert!(e.contains("amorph ensemble plan"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
        std::fs::remove_dir_all(&foreign).unwrap();
    }
}
