//! Shared by the binary's integration tests: scratch folders, training, Python venvs.

#[allow(dead_code)] // Used by the data-parallel tests only.
pub mod data_parallel;

use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// An empty folder of this test process under the system's temporary folder, removed
/// when the test ends well (kept after a failure, to look at).
pub fn fresh_dir(tag: &str) -> ScratchDir {
    let dir = std::env::temp_dir().join(format!("vlia-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    ScratchDir(dir)
}

/// A test's scratch folder (see [`fresh_dir`]).
pub struct ScratchDir(PathBuf);

impl std::ops::Deref for ScratchDir {
    type Target = Path;

    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for ScratchDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Writes `config` to `dir/<name>.toml` and trains it with the `vlia` binary.
#[allow(dead_code)] // Not every test binary that includes this module trains through it.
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

/// The python of a venv outside the repo that can `import_check`, made on first use with
/// `pip install <packages>`: at `$<env_var>`, else `~/.cache/vlia-venvs/<name>` (where
/// `.ci/run` makes the same venvs).
#[allow(dead_code)] // Not every test binary that includes this module makes a venv.
pub fn venv_python(env_var: &str, name: &str, import_check: &str, packages: &[&str]) -> PathBuf {
    let venv = std::env::var_os(env_var)
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var_os("HOME").expect("HOME"))
                .join(".cache/vlia-venvs")
                .join(name)
        });
    let python = venv.join("bin/python");
    let ready = |python: &Path| {
        Command::new(python)
            .args(["-c", import_check])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    if !ready(&python) {
        eprintln!("installing {packages:?} into {}", venv.display());
        let made = Command::new("python3")
            .args(["-m", "venv", venv.to_str().unwrap()])
            .status()
            .expect("python3 (with venv) is needed for this test");
        assert!(made.success(), "python3 -m venv {} failed", venv.display());
        let installed = Command::new(&python)
            .args(["-m", "pip", "install", "--quiet"])
            .args(packages)
            .status()
            .unwrap();
        assert!(
            installed.success(),
            "pip install {packages:?} into {} failed (PyPI must be reachable)",
            venv.display()
        );
    }
    assert!(
        ready(&python),
        "{} cannot `{import_check}`",
        python.display()
    );
    python
}

/// The venv with PyPI's openpi-client, made on first use (outside the repo).
#[allow(dead_code)]
pub fn openpi_client_python() -> PathBuf {
    // openpi-client 0.1.2 imports typing_extensions without declaring it.
    venv_python(
        "VLIA_OPENPI_CLIENT_VENV",
        "openpi-client",
        "import openpi_client.websocket_client_policy",
        &["openpi-client==0.1.2", "typing_extensions"],
    )
}

/// The venv with PyPI's lerobot, its own (lerobot pins its own huggingface-hub and
/// torch): `.ci/run` makes it; made here when missing (~8 GB, minutes).
#[allow(dead_code)]
pub fn lerobot_python() -> PathBuf {
    venv_python(
        "VLIA_LEROBOT_VENV",
        "lerobot",
        "import lerobot.datasets.lerobot_dataset",
        &["lerobot==0.4.4"],
    )
}

/// The lerobot venv with gym-aloha added (LeRobot's own simulation extra), for writing
/// gym-aloha demonstrations with lerobot's writer.
#[allow(dead_code)]
pub fn lerobot_gym_aloha_python() -> PathBuf {
    venv_python(
        "VLIA_LEROBOT_VENV",
        "lerobot",
        "import lerobot.datasets.lerobot_dataset, gym_aloha",
        &["lerobot==0.4.4", "gym-aloha==0.1.5"],
    )
}

/// The venv that runs gym-aloha episodes against `vlia serve`: gym-aloha (MuJoCo,
/// dm_control) and openpi-client, whose numpy < 2 the simulation accepts.
#[allow(dead_code)]
pub fn gym_aloha_python() -> PathBuf {
    venv_python(
        "VLIA_GYM_ALOHA_VENV",
        "gym-aloha",
        "import gym_aloha, openpi_client.websocket_client_policy",
        &[
            "gym-aloha==0.1.5",
            "openpi-client==0.1.2",
            "typing_extensions",
        ],
    )
}

/// A `vlia serve` process, killed when dropped.
#[allow(dead_code)]
pub struct Served {
    child: Child,
    pub port: u16,
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `vlia serve --checkpoint <checkpoint>` on a free port, once it listens.
#[allow(dead_code)]
pub fn serve(checkpoint: &Path) -> Served {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let child = Command::new(env!("CARGO_BIN_EXE_vlia"))
        .args(["serve", "--checkpoint", checkpoint.to_str().unwrap()])
        .args(["--port", &port.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let served = Served { child, port };
    let deadline = Instant::now() + Duration::from_secs(60);
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            Instant::now() < deadline,
            "vlia serve did not listen within 60 s"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    served
}

/// Runs the openpi-client script `tests/<script>` against `served` and checks that it
/// printed `passed` (its last line).
#[allow(dead_code)]
pub fn openpi_client_check(served: &Served, script: &str, passed: &str) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join(script);
    let out = Command::new(openpi_client_python())
        .arg(script)
        .arg(served.port.to_string())
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "openpi-client check failed:\n{text}");
    assert!(text.contains(passed), "{text}");
}
