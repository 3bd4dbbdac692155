//! Shared by the tests that need a trained checkpoint.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// An empty folder of this test process under the system's temporary folder.
pub fn fresh_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vlia-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes `config` to `dir/<name>.toml` and trains it with the `vlia` binary.
pub fn train(dir: &Path, name: &str, config: &str) {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, config).unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_vlia"))
        .args(["train", "--config", path.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "training {} failed", path.display());
}
