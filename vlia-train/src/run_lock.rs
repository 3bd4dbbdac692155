//! One training per run folder: an advisory lock on `<run>/.lock`, held for the whole
//! training. The operating system drops it when the process ends, however it ends, so a
//! killed run never leaves a stale lock behind; the file names the holder's pid for the
//! error message of anyone else who tries.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{Result, RunError};

/// The lock file inside a run folder.
pub const LOCK_FILE: &str = ".lock";

/// A held run-folder lock; released on drop.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
    // Holding the open file holds the lock.
    _file: File,
}

impl RunLock {
    /// Locks `run_dir` (created if missing), or explains who holds it.
    pub fn acquire(run_dir: &Path) -> Result<RunLock> {
        std::fs::create_dir_all(run_dir).map_err(|e| RunError::file(run_dir, e))?;
        let path = run_dir.join(LOCK_FILE);
        let io = |e: std::io::Error| RunError::file(&path, e);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut holder = String::new();
                // Best effort: the holder may be between truncating and writing its pid.
                let _ = file.read_to_string(&mut holder);
                return Err(RunError::RunInUse {
                    run_dir: run_dir.to_path_buf(),
                    holder: holder.trim().parse().ok(),
                });
            }
            Err(TryLockError::Error(e)) => return Err(io(e)),
        }
        file.set_len(0).map_err(io)?;
        file.seek(SeekFrom::Start(0)).map_err(io)?;
        write!(file, "{}", std::process::id()).map_err(io)?;
        file.sync_data().map_err(io)?;
        Ok(RunLock { path, _file: file })
    }

    pub fn path(&self) -> &Path {
        &self.path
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
