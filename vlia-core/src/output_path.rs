//! Where a command may write. Every writer replaces its output by renaming a finished
//! temporary over it, so an output must be a regular file or absent (a device node, a
//! pipe or a link would be replaced by a regular file), must not be one of the command's
//! inputs, and must not already exist unless the user asked to replace it (`--force`).

use std::fs;
use std::path::{Path, PathBuf};

use crate::error::{CoreError, Result};

/// Refuses `path` when something other than a regular file is there. Absent is fine.
pub fn check_regular_or_absent(path: &Path) -> Result<()> {
    let kind = match fs::symlink_metadata(path) {
        Ok(meta) => meta.file_type(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(source) => {
            return Err(CoreError::Io {
                path: path.to_path_buf(),
                source,
            });
        }
    };
    let what = if kind.is_file() {
        return Ok(());
    } else if kind.is_dir() {
        "a directory"
    } else if kind.is_symlink() {
        "a symbolic link"
    } else {
        "a special file (a device, pipe or socket)"
    };
    Err(CoreError::invalid(format!(
        "{}: is {what}; an output is written to a temporary file and renamed over its path, which would replace it with a regular file: give a regular file's path",
        path.display()
    )))
}

/// `path` with its directory resolved (links and `..`), whether or not the file exists.
fn resolved(path: &Path) -> Option<PathBuf> {
    if let Ok(p) = path.canonicalize() {
        return Some(p);
    }
    let parent = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    Some(parent.canonicalize().ok()?.join(path.file_name()?))
}

/// Checks an output file before anything is computed: a regular file or absent; not one
/// of `inputs` (files, or folders whose existing files are all inputs); and absent unless
/// `force`. `flag` names the option in messages (`--out`).
pub fn check_output_file(path: &Path, flag: &str, inputs: &[&Path], force: bool) -> Result<()> {
    check_regular_or_absent(path)?;
    let exists = path.exists();
    if let Some(out) = resolved(path) {
        for input in inputs {
            let Some(input) = resolved(input) else {
                continue;
            };
            let inside = input.is_dir() && exists && out.parent() == Some(input.as_path());
            if out == input || inside {
                return Err(CoreError::invalid(format!(
                    "{flag} {}: is {} the command reads; write the output elsewhere",
                    path.display(),
                    if inside {
                        format!("a file of {}, which", input.display())
                    } else {
                        "an input".to_string()
                    }
                )));
            }
        }
    }
    if exists && !force {
        return Err(CoreError::invalid(format!(
            "{flag} {}: already exists; pass --force to replace it, or choose another path",
            path.display()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("vlia-output-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn special_files_inputs_and_existing_files_are_refused() {
        let dir = scratch("rules");
        let input = dir.join("model.safetensors");
        fs::write(&input, b"weights").unwrap();
        let fresh = dir.join("logits.safetensors");
        check_output_file(&fresh, "--out", &[&input], false).unwrap();

        // A device node and a directory.
        let err = check_output_file(Path::new("/dev/null"), "--out", &[], true).unwrap_err();
        assert!(err.to_string().contains("special file"), "{err}");
        let err = check_output_file(&dir, "--out", &[], true).unwrap_err();
        assert!(err.to_string().contains("a directory"), "{err}");
        // The input itself, by another spelling, even with --force; and a file of an
        // input folder.
        let spelled = dir.join("./sub/../model.safetensors");
        fs::create_dir_all(dir.join("sub")).unwrap();
        let err = check_output_file(&spelled, "--out", &[&input], true).unwrap_err();
        assert!(err.to_string().contains("an input"), "{err}");
        let err = check_output_file(&input, "--out", &[&dir], true).unwrap_err();
        assert!(err.to_string().contains("a file of"), "{err}");
        // An existing output: refused without --force, accepted with it.
        fs::write(&fresh, b"old").unwrap();
        let err = check_output_file(&fresh, "--out", &[&input], false).unwrap_err();
        assert!(err.to_string().contains("--force"), "{err}");
        check_output_file(&fresh, "--out", &[&input], true).unwrap();
        fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_symbolic_link_is_refused() {
        let dir = scratch("link");
        let target = dir.join("target.png");
        fs::write(&target, b"x").unwrap();
        let link = dir.join("link.png");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        let err = check_regular_or_absent(&link).unwrap_err();
        assert!(err.to_string().contains("symbolic link"), "{err}");
        fs::remove_dir_all(&dir).unwrap();
    }
}
