//! One module per subcommand. Each `run` returns `Err(message)` for the CLI to print.

pub mod ablate;
pub mod check_config;
pub mod curves;
pub mod dataset;
pub mod dataset_view;
pub mod embodiments;
pub mod eval;
pub mod eval_scripted;
pub mod export;
pub mod gen_data;
pub mod hf_logits;
pub mod serve;
pub mod train;

use std::path::Path;

use vlia_core::{Registry, load_config};
use vlia_train::RunSetup;
use vlia_train::config::ExperimentConfig;

/// Reads a config file and derives its run as `vlia train` does; every problem names
/// the file (`check-config` and the commands that run a config share this).
pub fn load_run(registry: &Registry, path: &Path) -> Result<(ExperimentConfig, RunSetup), String> {
    let config = load_checked_config(registry, path)?;
    let setup = RunSetup::new(&config, registry).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok((config, setup))
}

/// Reads and checks a config file; every problem names the file.
pub fn load_checked_config(registry: &Registry, path: &Path) -> Result<ExperimentConfig, String> {
    load_config(path, registry).map_err(|e| {
        let n = e.problems.len();
        format!(
            "{e}\n{n} problem{} found in {}",
            if n == 1 { "" } else { "s" },
            path.display()
        )
    })
}

/// The CPU cores this process may use.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// `--threads`, or the cores shared by `jobs` concurrent runs (at least 1).
pub fn thread_count(threads: Option<usize>, jobs: usize) -> Result<usize, String> {
    match threads {
        Some(0) => Err("--threads must be at least 1".into()),
        Some(n) => Ok(n),
        None => Ok((cores() / jobs.max(1)).max(1)),
    }
}
