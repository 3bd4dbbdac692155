//! One training per run folder: an advisory lock on `<run>/.lock`, held for the whole
//! training. The operating system drops it when the process ends, however it ends, so a
//! killed run never leaves a stale lock behind; the file names the holder's pid for the
//! error message of anyone else who tries.

use std::path::Path;

use vlia_core::file_lock::{FileLock, LockError};

use crate::error::{Result, RunError};

/// The lock file inside a run folder.
pub const LOCK_FILE: &str = ".lock";

/// A held run-folder lock; released on drop.
#[derive(Debug)]
pub struct RunLock {
    lock: FileLock,
}

impl RunLock {
    /// Locks `run_dir` (created if missing), or explains who holds it.
    pub fn acquire(run_dir: &Path) -> Result<RunLock> {
        match FileLock::acquire(&run_dir.join(LOCK_FILE)) {
            Ok(lock) => Ok(RunLock { lock }),
            Err(LockError::Held { holder }) => Err(RunError::RunInUse {
                run_dir: run_dir.to_path_buf(),
                holder,
            }),
            Err(LockError::Io(e)) => Err(e.into()),
        }
    }

    pub fn path(&self) -> &Path {
        self.lock.path()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_with_the_holders_pid_and_freed_on_drop() {
        let dir = std::env::temp_dir().join(format!("vlia-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let first = RunLock::acquire(&dir).unwrap();
        let refused = RunLock::acquire(&dir).unwrap_err();
        assert!(
            matches!(&refused, RunError::RunInUse { holder: Some(pid), .. } if *pid == std::process::id()),
            "{refused:?}"
        );
        let second = refused.to_string();
        assert!(
            second.contains(&format!("process {}", std::process::id())),
            "{second}"
        );
        assert!(second.contains("in use"), "{second}");
        drop(first);
        RunLock::acquire(&dir).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
