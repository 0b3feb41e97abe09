//! One job at a time on one output: `belt eval` on a results file, a model check on its
//! `--work` folder.
//!
//! The hold is an advisory lock on a lock file ([`std::fs::File::try_lock`], `flock` on Unix),
//! which the kernel drops when the process ends however it ends, so a killed job's lock is
//! free to the next one without any guess about whether its process still runs. The file also
//! names the holder's process id, for the message a second job gets, and on Unix is removed
//! when the job ends (elsewhere it stays, unlocked).

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::{EvalError, Result};

/// A held lock file; dropping it releases the lock (and on Unix removes the file).
pub(crate) struct RunLock {
    #[cfg_attr(not(unix), allow(dead_code))]
    path: PathBuf,
    /// The locked file; closing it releases the lock.
    _file: std::fs::File,
}

/// Whether `file` (open) is the file now at `path`: a job that ends removes its lock file, so
/// a second job may have opened and locked the removed one.
#[cfg(unix)]
fn same_file(file: &std::fs::File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => (a.dev(), a.ino()) == (b.dev(), b.ino()),
        _ => false,
    }
}

/// Elsewhere the lock file is not removed between jobs (see [`RunLock`]'s drop), so the file
/// opened is the file at the path.
#[cfg(not(unix))]
fn same_file(_file: &std::fs::File, path: &Path) -> bool {
    path.is_file()
}

impl RunLock {
    /// Whether a running job holds the lock file at `path`.
    pub(crate) fn held(path: &Path) -> bool {
        let Ok(f) = std::fs::File::open(path) else {
            return false;
        };
        matches!(f.try_lock_shared(), Err(std::fs::TryLockError::WouldBlock))
    }

    /// Takes the lock file at `path` (made if missing). Where another job holds it, the error
    /// is `refused(holder)`, with `holder` " (process N)" from the file, or empty.
    pub(crate) fn acquire(path: &Path, refused: impl FnOnce(&str) -> EvalError) -> Result<Self> {
        let io = |source| EvalError::Io {
            path: path.to_path_buf(),
            source,
        };
        for _ in 0..8 {
            let mut file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(path)
                .map_err(io)?;
            match try_lock_briefly(&file) {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    let holder = std::fs::read_to_string(path).unwrap_or_default();
                    let holder = match holder.trim() {
                        "" => String::new(),
                        pid => format!(" (process {pid})"),
                    };
                    return Err(refused(&holder));
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
            }
            if !same_file(&file, path) {
                // Locked the file of a job that ended and removed it: open the new one.
                continue;
            }
            file.set_len(0).map_err(io)?;
            write!(file, "{}", std::process::id()).map_err(io)?;
            return Ok(Self {
                path: path.to_path_buf(),
                _file: file,
            });
        }
        Err(EvalError::OtherRun {
            path: path.to_path_buf(),
            reason: "this lock file was replaced by another job's each time it was taken (8 \
                     tries); run again, or write to another output"
                .into(),
        })
    }
}

/// [`std::fs::File::try_lock`], tried again for a moment when it would block: `belt report`
/// takes the lock shared for an instant to see whether a run holds it, which is no run.
fn try_lock_briefly(file: &std::fs::File) -> std::result::Result<(), std::fs::TryLockError> {
    for _ in 0..20 {
        match file.try_lock() {
            Err(std::fs::TryLockError::WouldBlock) => {
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
            other => return other,
        }
    }
    file.try_lock()
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Removed while still locked (the file closes after this), so a job that opens the
        // removed file and locks it sees that it is no longer the file at the path.
        #[cfg(unix)]
        let _ = std::fs::remove_file(&self.path);
    }
}
