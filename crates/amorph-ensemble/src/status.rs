//! What state each member is in, from its files alone (so it works while members run,
//! locally or on other nodes).

use std::path::Path;

use crate::plan::{Ensemble, Member};

/// The state of one member.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MemberState {
    /// `results.json` is there.
    Done,
    /// A live process holds the run directory's lock (on another host: a process that was
    /// there when the lock was taken; amorph cannot see other hosts' processes).
    Running {
        /// Its pid.
        pid: u32,
        /// Its host.
        host: String,
    },
    /// The last attempt failed with this error (`failed/NAME.txt`).
    Failed(String),
    /// Started and stopped (killed, timed out) without a result: the next run resumes from
    /// its checkpoints.
    Interrupted {
        /// Finished stages in `checkpoints/`.
        checkpoints: usize,
    },
    /// Not started.
    Missing,
}

impl MemberState {
    /// One word: done, running, failed, interrupted, missing.
    pub fn word(&self) -> &'static str {
        match self {
            MemberState::Done => "done",
            MemberState::Running { .. } => "running",
            MemberState::Failed(_) => "failed",
            MemberState::Interrupted { .. } => "interrupted",
            MemberState::Missing => "missing",
        }
    }
}

/// Whether member `m` has its results (its `results.json` is written last, atomically).
pub fn is_done(e: &Ensemble, m: &Member) -> bool {
    e.run_dir(m).join("results.json").is_file()
}

/// The state of member `m`. Done wins over everything; a live lock over a failure record
/// (a failed member being rerun is running).
pub fn member_state(e: &Ensemble, m: &Member) -> MemberState {
    let dir = e.run_dir(m);
    if is_done(e, m) {
        return MemberState::Done;
    }
    match amorph_cycle::lock::lock_owner(&dir) {
        Ok(Some(owner)) if owner.is_alive() => {
            return MemberState::Running {
                pid: owner.pid,
                host: owner.host,
            };
        }
        Ok(_) => {}
        Err(err) => return MemberState::Failed(err.to_string()),
    }
    if let Ok(text) = std::fs::read_to_string(e.failure_file(m)) {
        return MemberState::Failed(text.trim().to_string());
    }
    let checkpoints = count_checkpoints(&dir.join("checkpoints"));
    if dir.exists() {
        MemberState::Interrupted { checkpoints }
    } else {
        MemberState::Missing
    }
}

fn count_checkpoints(dir: &Path) -> usize {
    std::fs::read_dir(dir).map_or(0, |r| {
        r.flatten()
            .filter(|e| e.file_name().to_string_lossy().ends_with(".cbor"))
            .count()
    })
}

/// Every member's state, in order.
pub fn status(e: &Ensemble) -> Vec<(&Member, MemberState)> {
    e.plan
        .members
        .iter()
        .map(|m| (m, member_state(e, m)))
        .collect()
}
