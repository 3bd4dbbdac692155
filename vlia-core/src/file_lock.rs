//! An advisory lock on a file, held while the returned value lives. The operating system
//! drops it when the process ends, however it ends, so a killed holder never leaves a
//! stale lock behind; the file names the holder's pid for anyone else who tries.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::CoreError;

/// A held lock; released on drop.
#[derive(Debug)]
pub struct FileLock {
    path: PathBuf,
    // Holding the open file holds the lock.
    _file: File,
}

/// Why a lock was not taken.
#[derive(Debug)]
pub enum LockError {
    /// Another process holds it (its pid when the file names one).
    Held { holder: Option<u32> },
    /// The lock file could not be opened or written.
    Io(CoreError),
}

impl FileLock {
    /// Locks `path` (created if missing, its folder too), or says who holds it.
    pub fn acquire(path: &Path) -> Result<FileLock, LockError> {
        let io = |source: std::io::Error| {
            LockError::Io(CoreError::Io {
                path: path.to_path_buf(),
                source,
            })
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut holder = String::new();
                // Best effort: the holder may be between truncating and writing its pid.
                let _ = file.read_to_string(&mut holder);
                return Err(LockError::Held {
                    holder: holder.trim().parse().ok(),
                });
            }
            Err(TryLockError::Error(e)) => return Err(io(e)),
        }
        file.set_len(0).map_err(io)?;
        file.seek(SeekFrom::Start(0)).map_err(io)?;
        write!(file, "{}", std::process::id()).map_err(io)?;
        file.sync_data().map_err(io)?;
        Ok(FileLock {
            path: path.to_path_buf(),
            _file: file,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}
