//! Writing files: atomically for regular files (temporary file, fsync, rename, fsync of
//! the directory), through for FIFOs and character devices, `-` for standard output.

use std::fs;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{IoError, io_err};

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Where the bytes for a path go.
enum Destination {
    /// A regular file (or none yet): replaced atomically. The path has symbolic links
    /// resolved, so a link to a file keeps being a link and the file it names is replaced.
    Replace(PathBuf),
    /// A FIFO or a character device (`/dev/stdout`, `/dev/null`, a named pipe): opened and
    /// written through; there is nothing to rename over and nothing to fsync.
    Through,
}

fn destination(path: &Path) -> Result<Destination, IoError> {
    let meta = match fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Ok(Destination::Replace(path.to_path_buf()));
        }
        Err(e) => return Err(io_err("inspect", path)(e)),
    };
    let ft = meta.file_type();
    if ft.is_file() {
        let is_link = fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink());
        let target = if is_link {
            fs::canonicalize(path).map_err(io_err("resolve the symbolic link", path))?
        } else {
            path.to_path_buf()
        };
        return Ok(Destination::Replace(target));
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if ft.is_fifo() || ft.is_char_device() {
            return Ok(Destination::Through);
        }
    }
    let kind = if ft.is_dir() {
        "directory"
    } else {
        "special file (neither a regular file, a FIFO nor a character device)"
    };
    Err(IoError::NotWritable {
        path: path.to_path_buf(),
        kind,
    })
}

/// Write `bytes` to `path` without ever leaving a half-written file or replacing
/// something that is not a regular file:
/// - a regular file, or a path that does not exist yet, is written atomically: a
///   temporary file in the same directory, fsync, rename over `path`, fsync of the
///   directory; on error the temporary file is removed and `path` is untouched (a
///   symbolic link to a file stays a link: the file it names is replaced);
/// - a FIFO or character device (`/dev/stdout`, a named pipe) is opened and written
///   through;
/// - a directory or any other special file is an error.
///
/// `-` is an ordinary file name here; [`write_output`] gives it its standard-output
/// meaning.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    match destination(path)? {
        Destination::Replace(target) => replace_atomically(&target, bytes),
        Destination::Through => {
            let mut f = fs::OpenOptions::new()
                .write(true)
                .open(path)
                .map_err(io_err("open", path))?;
            f.write_all(bytes)
                .and_then(|()| f.flush())
                .map_err(io_err("write", path))
        }
    }
}

/// Write the output of a command: `-` is standard output, anything else goes through
/// [`write_atomic`]. `binary` output (CBOR) is refused on a terminal, where it would only
/// garble the screen; redirected or piped standard output takes it.
pub fn write_output(path: &Path, bytes: &[u8], binary: bool) -> Result<(), IoError> {
    if !is_stdout(path) {
        return write_atomic(path, bytes);
    }
    let stdout = std::io::stdout();
    check_stdout(binary, stdout.is_terminal())?;
    let mut out = stdout.lock();
    out.write_all(bytes)
        .and_then(|()| out.flush())
        .map_err(io_err("write", path))
}

/// True for the path `-`, standard output.
pub fn is_stdout(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// The rule of [`write_output`] for standard output.
pub(crate) fn check_stdout(binary: bool, terminal: bool) -> Result<(), IoError> {
    if binary && terminal {
        return Err(IoError::BinaryToTerminal);
    }
    Ok(())
}

/// The name of the temporary file one atomic write of `name` by process `pid` uses
/// (`.NAME.PID.K.tmp`); [`is_temporary_name`] recognises it.
fn temporary_name(name: &str, pid: u32, k: u64) -> String {
    format!(".{name}.{pid}.{k}.tmp")
}

/// Whether a file name is that of an atomic write's temporary file (`.NAME.PID.K.tmp`), as
/// a killed writer leaves them behind: a run that resumes removes them.
pub fn is_temporary_name(file_name: &str) -> bool {
    let Some(inner) = file_name
        .strip_prefix('.')
        .and_then(|s| s.strip_suffix(".tmp"))
    else {
        return false;
    };
    let mut parts = inner.rsplitn(3, '.');
    let (Some(k), Some(pid), Some(name)) = (parts.next(), parts.next(), parts.next()) else {
        return false;
    };
    !name.is_empty()
        && !k.is_empty()
        && !pid.is_empty()
        && k.bytes().all(|b| b.is_ascii_digit())
        && pid.bytes().all(|b| b.is_ascii_digit())
}

fn replace_atomically(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    let name = path.file_name().ok_or_else(|| IoError::Io {
        action: "write",
        path: path.to_path_buf(),
        error: std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name"),
    })?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    // a fresh name per call (pid + counter), created exclusively: concurrent writers in
    // one directory never share a temporary file
    let (tmp, mut file) = loop {
        let k = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(temporary_name(
            &name.to_string_lossy(),
            std::process::id(),
            k,
        ));
        match fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(f) => break (tmp, f),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(io_err("create a temporary file for", path)(e)),
        }
    };
    let result = file
        .write_all(bytes)
        .and_then(|()| file.sync_all())
        .map_err(io_err("write", &tmp))
        .and_then(|()| {
            drop(file);
            fs::rename(&tmp, path).map_err(io_err("rename the temporary file onto", path))
        });
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    // make the rename itself durable (best effort: not every platform can open a dir)
    if let Ok(d) = fs::File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>, IoError> {
    fs::read(path).map_err(io_err("read", path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporary_names_are_recognised_and_nothing_else() {
        assert!(is_temporary_name(&temporary_name("prepared.cbor", 4242, 7)));
        assert!(is_temporary_name(".results.json.1.0.tmp"));
        for other in [
            "prepared.cbor",
            ".lock",
            "x.tmp",
            ".x.tmp",
            ".x.1.tmp",
            ".x.a.1.tmp",
            "..1.2.tmp",
            ".x.1.2.tmpx",
        ] {
            assert!(!is_temporary_name(other), "{other}");
        }
    }

    #[test]
    fn binary_output_is_refused_on_a_terminal_only() {
        assert!(matches!(
            check_stdout(true, true),
            Err(IoError::BinaryToTerminal)
        ));
        assert!(check_stdout(true, false).is_ok());
        assert!(check_stdout(false, true).is_ok());
        assert!(check_stdout(false, false).is_ok());
        assert!(is_stdout(Path::new("-")));
        assert!(!is_stdout(Path::new("./-")));
    }
}
