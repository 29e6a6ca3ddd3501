//! Running members: one in this process ([`run_member`], what a Slurm task does), or all of
//! them as child processes, J at a time ([`run_local`]).

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use amorph_cycle::{CycleError, CycleEvent, run_cycle};

use crate::EnsembleError;
use crate::plan::{Ensemble, FAILED_DIR, LOGS_DIR, Member};
use crate::status::{MemberState, is_done, member_state};

/// What [`run_member`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MemberRun {
    /// The member was done already; nothing ran.
    AlreadyDone,
    /// The member ran (or resumed) to its results.
    Ran,
}

/// Run member `k` in this process: skipped if done, resumed from its checkpoints if
/// started, else run from the start. A failure is recorded in `failed/NAME.txt` (read by
/// `status`) and returned; success removes the record. A member that another live process
/// runs is refused without a record.
pub fn run_member(
    e: &Ensemble,
    k: usize,
    events: &mut dyn FnMut(&CycleEvent) -> ControlFlow<()>,
) -> Result<MemberRun, EnsembleError> {
    let m = e.member(k)?;
    if is_done(e, m) {
        return Ok(MemberRun::AlreadyDone);
    }
    if let MemberState::Running { pid, host } = member_state(e, m) {
        return Err(EnsembleError::Member {
            member: m.index,
            name: m.name.clone(),
            error: format!("already running (process {pid} on {host})"),
        });
    }
    let failure = e.failure_file(m);
    let _ = std::fs::remove_file(&failure);
    // resume = true: a new directory starts, a started one continues from its checkpoints
    match run_cycle(&m.params, &e.run_dir(m), true, events) {
        Ok(_) => Ok(MemberRun::Ran),
        Err(err) => {
            let text = err.to_string();
            // a lock lost to a concurrent run, or a stop asked for, is not the member failing
            if !matches!(err, CycleError::Locked(_) | CycleError::Interrupted(_)) {
                std::fs::create_dir_all(e.dir.join(FAILED_DIR))
                    .map_err(|io| EnsembleError::Io(format!("cannot record the failure: {io}")))?;
                amorph_io::write_atomic(&failure, format!("{text}\n").as_bytes())?;
            }
            Err(EnsembleError::Member {
                member: m.index,
                name: m.name.clone(),
                error: text,
            })
        }
    }
}

/// How [`run_local`] runs members.
#[derive(Clone, Debug)]
pub struct LocalOptions {
    /// Members at a time (at least 1).
    pub jobs: usize,
    /// The `amorph` executable to run `amorph ensemble run DIR --member K` with.
    pub exe: PathBuf,
    /// Only this member (`None`: all).
    pub only: Option<usize>,
    /// `RAYON_NUM_THREADS` of each child (`None`: inherited from this process's
    /// environment). Results do not depend on it.
    pub threads: Option<usize>,
}

/// What [`run_local`] reports while it works.
#[derive(Clone, Debug)]
pub enum LocalEvent<'a> {
    /// Members to run, and members done already (skipped).
    Plan {
        /// To run now.
        to_run: usize,
        /// Done before this run.
        done: usize,
        /// All members.
        total: usize,
    },
    /// A member that another live process runs is left to it.
    RunningElsewhere(&'a Member, u32, &'a str),
    /// A member was started (resuming if `resumed`).
    Started(&'a Member, bool),
    /// A member finished (wall seconds).
    Finished(&'a Member, f64),
    /// A member failed.
    Failed(&'a Member, &'a str),
}

/// The outcome of [`run_local`].
#[derive(Clone, Debug, Default)]
pub struct LocalReport {
    /// Members that ran to their results now.
    pub ran: usize,
    /// Members done before.
    pub already_done: usize,
    /// Members left to another live process.
    pub running_elsewhere: usize,
    /// Members that failed: index and error.
    pub failed: Vec<(usize, String)>,
}

/// Run the members that are not done as child processes of `opts.exe`, `opts.jobs` at a
/// time; each child's output goes to `logs/NAME.log`. Idempotent: done members are
/// skipped, interrupted ones resume. Failures do not stop the others.
pub fn run_local(
    e: &Ensemble,
    opts: &LocalOptions,
    on: &mut dyn FnMut(&LocalEvent),
) -> Result<LocalReport, EnsembleError> {
    if opts.jobs == 0 {
        return Err(EnsembleError::Plan("--jobs must be at least 1".into()));
    }
    let chosen: Vec<&Member> = match opts.only {
        Some(k) => vec![e.member(k)?],
        None => e.plan.members.iter().collect(),
    };
    let mut report = LocalReport::default();
    let mut todo = Vec::new();
    for m in &chosen {
        match member_state(e, m) {
            MemberState::Done => report.already_done += 1,
            MemberState::Running { pid, host } => {
                report.running_elsewhere += 1;
                on(&LocalEvent::RunningElsewhere(m, pid, &host));
            }
            MemberState::Interrupted { .. } => todo.push((*m, true)),
            _ => todo.push((*m, e.run_dir(m).exists())),
        }
    }
    on(&LocalEvent::Plan {
        to_run: todo.len(),
        done: report.already_done,
        total: chosen.len(),
    });
    if todo.is_empty() {
        return Ok(report);
    }
    std::fs::create_dir_all(e.dir.join(LOGS_DIR))
        .map_err(|io| EnsembleError::Io(format!("cannot create the logs directory: {io}")))?;
    let mut queue = todo.into_iter();
    let mut running: Vec<(Child, &Member, Instant)> = Vec::new();
    loop {
        while running.len() < opts.jobs {
            let Some((m, resumed)) = queue.next() else {
                break;
            };
            let child = spawn(e, m, opts)?;
            on(&LocalEvent::Started(m, resumed));
            running.push((child, m, Instant::now()));
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
        let mut k = 0;
        while k < running.len() {
            let status = running[k]
                .0
                .try_wait()
                .map_err(|io| EnsembleError::Io(format!("cannot wait for a member: {io}")))?;
            let Some(status) = status else {
                k += 1;
                continue;
            };
            let (_, m, t0) = running.swap_remove(k);
            if status.success() && is_done(e, m) {
                report.ran += 1;
                on(&LocalEvent::Finished(m, t0.elapsed().as_secs_f64()));
            } else {
                let why = std::fs::read_to_string(e.failure_file(m))
                    .map(|s| s.trim().to_string())
                    .unwrap_or_else(|_| {
                        format!(
                            "the member's process ended ({status}) without results: see {}",
                            e.log_file(m).display()
                        )
                    });
                on(&LocalEvent::Failed(m, &why));
                report.failed.push((m.index, why));
            }
        }
    }
    report.failed.sort();
    Ok(report)
}

fn spawn(e: &Ensemble, m: &Member, opts: &LocalOptions) -> Result<Child, EnsembleError> {
    let log_path = e.log_file(m);
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .map_err(|io| EnsembleError::Io(format!("cannot open {}: {io}", log_path.display())))?;
    let log2 = log
        .try_clone()
        .map_err(|io| EnsembleError::Io(format!("cannot open {}: {io}", log_path.display())))?;
    let mut cmd = Command::new(&opts.exe);
    cmd.arg("ensemble")
        .arg("run")
        .arg(&e.dir)
        .arg("--member")
        .arg(m.index.to_string())
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(log2);
    if let Some(t) = opts.threads {
        cmd.env("RAYON_NUM_THREADS", t.to_string());
    }
    cmd.spawn().map_err(|io| {
        EnsembleError::Io(format!(
            "cannot start {} for member {}: {io}",
            display(&opts.exe),
            m.index
        ))
    })
}

fn display(p: &Path) -> String {
    p.display().to_string()
}
