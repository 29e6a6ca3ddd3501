//! The run directory's lock: `DIR/.lock`, created exclusively, holding the writer's pid,
//! host and (on Linux) the process's start time, removed when the writer is done (also on
//! error). A lock whose process is gone is stale and is taken over. On the same host a
//! process is gone when `/proc/<pid>` is missing, when it is a zombie (killed, not yet
//! reaped by its parent: the moment right after `kill -9`), or when the pid now belongs to
//! a process started at another time (the pid was reused).

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::CycleError;

/// The lock file's name inside a run directory.
pub const LOCK_FILE: &str = ".lock";

/// Who holds a lock, as written in the lock file (`pid=…` and `host=…` lines).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LockOwner {
    /// Process id.
    pub pid: u32,
    /// Host name.
    pub host: String,
    /// The process's start time, in clock ticks after boot (`/proc/<pid>/stat` field 22);
    /// `None` where it cannot be read, and in locks written before it was recorded.
    pub start: Option<u64>,
}

/// A process's state letter and start time from `/proc/<pid>/stat` (`None` if it cannot
/// be read). The command name (field 2) is in parentheses and may hold spaces or
/// parentheses itself, so the fields are counted after its last `)`.
fn proc_stat(pid: u32) -> Option<(char, u64)> {
    let text = fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    parse_stat(&text)
}

fn parse_stat(text: &str) -> Option<(char, u64)> {
    let rest = &text[text.rfind(')')? + 1..];
    let mut fields = rest.split_whitespace();
    let state = fields.next()?.chars().next()?;
    // after the state (field 3), the start time is field 22: 19 fields further on
    let start = fields.nth(18)?.parse().ok()?;
    Some((state, start))
}

impl LockOwner {
    /// This process on this host.
    pub fn this_process() -> Self {
        let pid = std::process::id();
        LockOwner {
            pid,
            host: host_name(),
            start: proc_stat(pid).map(|(_, start)| start),
        }
    }

    /// The lock file's contents.
    pub fn to_text(&self) -> String {
        let mut text = format!("pid={}\nhost={}\n", self.pid, self.host);
        if let Some(start) = self.start {
            text.push_str(&format!("start={start}\n"));
        }
        text
    }

    /// Parse a lock file's contents (`None` if it is not one).
    pub fn parse(text: &str) -> Option<Self> {
        let mut pid = None;
        let mut host = None;
        let mut start = None;
        for line in text.lines() {
            match line.split_once('=') {
                Some(("pid", v)) => pid = v.trim().parse().ok(),
                Some(("host", v)) => host = Some(v.trim().to_string()),
                Some(("start", v)) => start = v.trim().parse().ok(),
                _ => {}
            }
        }
        Some(LockOwner {
            pid: pid?,
            host: host?,
            start,
        })
    }

    /// Whether the owner still runs. On this host: `/proc/<pid>` exists, the process is
    /// not a zombie, and (if the lock recorded it) it started when the writer did. On
    /// another host it cannot be known, so it is taken to run.
    pub fn is_alive(&self) -> bool {
        if self.host != host_name() {
            return true;
        }
        // without /proc (not Linux) liveness cannot be checked: take the owner to run
        if !Path::new("/proc/self").exists() {
            return true;
        }
        match proc_stat(self.pid) {
            // 'Z' zombie, 'X' dead: killed and not yet (or just) reaped
            Some((state, _)) if state == 'Z' || state == 'X' => false,
            Some((_, start)) => self.start.is_none_or(|s| s == start),
            // no such process, or its stat cannot be read (/proc restricted): judge by
            // whether /proc/<pid> is there
            None => Path::new("/proc").join(self.pid.to_string()).exists(),
        }
    }
}

/// This machine's host name (`/proc/sys/kernel/hostname`, else `/etc/hostname`, else
/// `$HOSTNAME`, else "unknown").
pub fn host_name() -> String {
    ["/proc/sys/kernel/hostname", "/etc/hostname"]
        .iter()
        .find_map(|p| fs::read_to_string(p).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}

/// A held lock; dropping it removes the lock file.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
}

/// The owner of `dir`'s lock, if a lock file is there (`Err` if it cannot be read or is not
/// a lock file).
pub fn lock_owner(dir: &Path) -> Result<Option<LockOwner>, CycleError> {
    let path = dir.join(LOCK_FILE);
    // a lock is created empty and then written: give a writer caught in between a moment
    for _ in 0..20 {
        match fs::read_to_string(&path) {
            Ok(text) if LockOwner::parse(&text).is_none() => {
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
            _ => break,
        }
    }
    match fs::read_to_string(&path) {
        Ok(text) => LockOwner::parse(&text).map(Some).ok_or_else(|| {
            CycleError::Locked(format!(
                "{} is not a lock file amorph wrote; if no amorph process writes {}, delete it",
                path.display(),
                dir.display()
            ))
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(CycleError::Locked(format!(
            "cannot read the lock {}: {e}",
            path.display()
        ))),
    }
}

fn live_lock_error(dir: &Path, owner: &LockOwner) -> CycleError {
    CycleError::Locked(format!(
        "{} is in use by process {} on {} (lock {}); wait for it to finish (or stop it), then rerun{}",
        dir.display(),
        owner.pid,
        owner.host,
        dir.join(LOCK_FILE).display(),
        if owner.host == host_name() {
            String::new()
        } else {
            format!(
                "; if no process on {} writes it any more, delete the lock",
                owner.host
            )
        }
    ))
}

/// Refuse if a live process holds `dir`'s lock (checked before anything is created).
pub fn refuse_if_live(dir: &Path) -> Result<(), CycleError> {
    match lock_owner(dir)? {
        Some(owner) if owner.is_alive() => Err(live_lock_error(dir, &owner)),
        _ => Ok(()),
    }
}

impl RunLock {
    /// Take `dir`'s lock (`dir` must exist). A stale lock is taken over and `note` is told
    /// so; a live one is an error naming its pid and host.
    pub fn acquire(dir: &Path, note: &mut dyn FnMut(&str)) -> Result<RunLock, CycleError> {
        let path = dir.join(LOCK_FILE);
        let me = LockOwner::this_process();
        // a few tries: another process may create or remove the lock between our steps
        for _ in 0..3 {
            match fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    f.write_all(me.to_text().as_bytes())
                        .and_then(|()| f.sync_all())
                        .map_err(|e| {
                            let _ = fs::remove_file(&path);
                            CycleError::Locked(format!(
                                "cannot write the lock {}: {e}",
                                path.display()
                            ))
                        })?;
                    return Ok(RunLock { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => match lock_owner(dir)? {
                    None => continue,
                    Some(owner) if owner.is_alive() => {
                        return Err(live_lock_error(dir, &owner));
                    }
                    Some(owner) => {
                        note(&format!(
                            "taking over the stale lock of process {} on {} (it no longer runs) in {}",
                            owner.pid,
                            owner.host,
                            dir.display()
                        ));
                        match fs::remove_file(&path) {
                            Ok(()) => {}
                            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                            Err(e) => {
                                return Err(CycleError::Locked(format!(
                                    "cannot remove the stale lock {}: {e}",
                                    path.display()
                                )));
                            }
                        }
                    }
                },
                Err(e) => {
                    return Err(CycleError::Locked(format!(
                        "cannot create the lock {}: {e}",
                        path.display()
                    )));
                }
            }
        }
        Err(CycleError::Locked(format!(
            "cannot take the lock {}: other processes keep creating it",
            path.display()
        )))
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // remove it only if it is still ours (a user may have deleted it and another run
        // taken it)
        let ours = fs::read_to_string(&self.path)
            .ok()
            .and_then(|t| LockOwner::parse(&t))
            .is_some_and(|o| o == LockOwner::this_process());
        if ours {
            let _ = fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scratch directory of one test, removed again when the test ends (pass or fail).
    struct Scratch(PathBuf);

    impl std::ops::Deref for Scratch {
        type Target = Path;
        fn deref(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = fs::remove_dir_all(&self.0);
        }
    }

    fn scratch(name: &str) -> Scratch {
        let d = std::env::temp_dir().join(format!("amorph-lock-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }

    /// A pid that ran and has exited (so no process has it, barring reuse).
    fn dead_pid() -> u32 {
        let mut c = std::process::Command::new("true").spawn().unwrap();
        let pid = c.id();
        c.wait().unwrap();
        pid
    }

    #[test]
    fn a_live_lock_is_refused_naming_the_pid_and_a_stale_one_taken_over() {
        let d = scratch("live");
        let me = LockOwner::this_process();
        fs::write(d.join(LOCK_FILE), me.to_text()).unwrap();
        let e = RunLock::acquire(&d, &mut |_| panic!("no note")).unwrap_err();
        assert!(
            e.to_string().contains(&format!("process {}", me.pid)),
            "{e}"
        );
        assert!(refuse_if_live(&d).is_err());

        let dead = LockOwner {
            pid: dead_pid(),
            host: host_name(),
            start: None,
        };
        assert!(!dead.is_alive());
        fs::write(d.join(LOCK_FILE), dead.to_text()).unwrap();
        assert!(refuse_if_live(&d).is_ok());
        let mut notes = Vec::new();
        let lock = RunLock::acquire(&d, &mut |m| notes.push(m.to_string())).unwrap();
        assert_eq!(notes.len(), 1);
        assert!(notes[0].contains("stale") && notes[0].contains(&dead.pid.to_string()));
        assert_eq!(
            LockOwner::parse(&fs::read_to_string(d.join(LOCK_FILE)).unwrap()),
            Some(me)
        );
        drop(lock);
        assert!(
            !d.join(LOCK_FILE).exists(),
            "the lock is removed when dropped"
        );
    }

    #[test]
    fn a_killed_process_not_yet_reaped_and_a_reused_pid_do_not_hold_a_lock() {
        if !Path::new("/proc/self/stat").exists() {
            eprintln!("skipped: no /proc on this system");
            return;
        }
        // a child that has exited but is not waited for stays a zombie, with /proc/<pid>
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let pid = child.id();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while proc_stat(pid).map(|(s, _)| s) != Some('Z') {
            assert!(
                std::time::Instant::now() < deadline,
                "the child never exited"
            );
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(Path::new("/proc").join(pid.to_string()).exists());
        let zombie = LockOwner {
            pid,
            host: host_name(),
            start: None,
        };
        assert!(!zombie.is_alive(), "a zombie holds no lock");
        let d = scratch("zombie");
        fs::write(d.join(LOCK_FILE), zombie.to_text()).unwrap();
        assert!(refuse_if_live(&d).is_ok());
        child.wait().unwrap();

        // this process is alive, but not as a process that started at another time
        let me = LockOwner::this_process();
        assert!(me.start.is_some() && me.is_alive());
        let reused = LockOwner {
            start: me.start.map(|s| s + 1),
            ..me.clone()
        };
        assert!(!reused.is_alive(), "a reused pid holds no lock");
        // a lock written without a start time is judged by the pid alone
        let old = LockOwner { start: None, ..me };
        assert!(old.is_alive());
        assert_eq!(LockOwner::parse(&old.to_text()), Some(old));
    }

    #[test]
    fn the_stat_line_is_read_after_the_command_names_last_parenthesis() {
        let line =
            "4120 (a b) c)) S 1 4120 4120 0 -1 4194560 100 0 0 0 5 6 0 0 20 0 3 0 987654 1 2";
        assert_eq!(parse_stat(line), Some(('S', 987654)));
        assert_eq!(parse_stat("4120 (x) Z 1"), None);
        if let Ok(own) = fs::read_to_string("/proc/self/stat") {
            let start = parse_stat(&own).map(|(_, start)| start);
            assert!(start.is_some() && start == LockOwner::this_process().start);
        }
    }

    #[test]
    fn a_foreign_file_is_not_taken_for_a_lock() {
        let d = scratch("foreign");
        fs::write(d.join(LOCK_FILE), "hello").unwrap();
        let e = RunLock::acquire(&d, &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("not a lock file"), "{e}");
        assert!(d.join(LOCK_FILE).exists());
    }
}
