//! File helpers shared by everything that writes results: atomic writes, so that a crash
//! or a full disk never leaves a half-written file where a good one was.

use std::fs;
use std::io::Write;
use std::path::Path;

use crate::error::{CoreError, Result};

/// What marks the temporary files of [`atomic_write`] (`.<name>.tmp-<pid>`).
const TEMPORARY_MARK: &str = ".tmp-";

/// Removes the temporaries that writers killed mid-write left in `dir` (not recursive);
/// returns how many. Only for a directory whose writers are known to be gone (e.g. a run
/// folder whose lock is held).
pub fn remove_stale_temporaries(dir: &Path) -> Result<usize> {
    let entries = match fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(source) => {
            return Err(CoreError::Io {
                path: dir.to_path_buf(),
                source,
            });
        }
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.contains(TEMPORARY_MARK) && entry.path().is_file() {
            fs::remove_file(entry.path()).map_err(|source| CoreError::Io {
                path: entry.path(),
                source,
            })?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// Writes `bytes` to `path` atomically: into a temporary file in the same directory,
/// flushed to disk, then renamed over `path`. Parent directories are created. Something
/// other than a regular file at `path` is refused (the rename would replace it).
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<()> {
    atomic_write_with(path, |tmp| -> Result<()> {
        let io_err = |source| CoreError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut file = fs::File::create(tmp).map_err(io_err)?;
        file.write_all(bytes).map_err(io_err)?;
        file.sync_all().map_err(io_err)
    })
}

/// The temporary a writer of `path` fills before renaming it over `path`
/// (`.<name>.tmp-<pid>` beside it), which [`remove_stale_temporaries`] knows.
pub fn temporary_path(path: &Path) -> Result<std::path::PathBuf> {
    let file_name = path
        .file_name()
        .ok_or_else(|| CoreError::invalid(format!("{} is not a file path", path.display())))?;
    Ok(path.with_file_name(format!(
        ".{}{TEMPORARY_MARK}{}",
        file_name.to_string_lossy(),
        std::process::id()
    )))
}

/// [`atomic_write`] for a writer that produces the file itself (e.g. an external
/// program): `write` is given the temporary path to create, which is renamed over `path`
/// when it succeeds and removed when it fails.
pub fn atomic_write_with<E: From<CoreError>>(
    path: &Path,
    write: impl FnOnce(&Path) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    let io_err = |source| CoreError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    fs::create_dir_all(dir).map_err(io_err)?;
    crate::output_path::check_regular_or_absent(path)?;
    let tmp = temporary_path(path)?;
    let result = write(&tmp).and_then(|()| fs::rename(&tmp, path).map_err(|e| io_err(e).into()));
    if result.is_err() {
        // Best effort: do not leave the temporary behind.
        let _ = fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("vlia-io-test-{}", std::process::id()));
        let path = dir.join("nested/out.txt");
        atomic_write(&path, b"first").unwrap();
        atomic_write(&path, b"second").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"second");
        let leftovers: Vec<_> = fs::read_dir(path.parent().unwrap())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
            .collect();
        assert!(leftovers.is_empty());
        // Writing over a directory fails with the path in the message.
        let err = atomic_write(&dir, b"x").unwrap_err().to_string();
        assert!(err.contains("vlia-io-test"), "{err}");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn stale_temporaries_are_removed_and_nothing_else() {
        let dir = std::env::temp_dir().join(format!("vlia-io-stale-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        fs::write(dir.join(".step_0000020.safetensors.tmp-4242"), b"half").unwrap();
        fs::write(dir.join("step_0000010.safetensors"), b"whole").unwrap();
        fs::write(dir.join("notes.tmp-1"), b"not ours").unwrap();
        assert_eq!(remove_stale_temporaries(&dir).unwrap(), 1);
        let mut left: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(left, ["notes.tmp-1", "step_0000010.safetensors"]);
        assert_eq!(remove_stale_temporaries(&dir.join("missing")).unwrap(), 0);
        fs::remove_dir_all(&dir).unwrap();
    }
}
