//! `vlia ablate`: the TOML-driven ablation (trainings shared where possible, every
//! variant on the same trials, results.md + results.json + figures).

use std::path::{Path, PathBuf};

use experiments::ablation::{AblationOptions, run as run_ablation};
use vlia_core::{DeviceChoice, Registry};
use vlia_train::ProgressOutput;

pub fn run(
    registry: &Registry,
    config_path: &Path,
    preset: Option<String>,
    output_dir: Option<PathBuf>,
    device: DeviceChoice,
    jobs: Option<usize>,
    threads: Option<usize>,
) -> Result<(), String> {
    let jobs = jobs.unwrap_or_else(super::cores);
    if jobs == 0 {
        return Err("--jobs must be at least 1".into());
    }
    let threads = super::thread_count(threads, jobs)?;
    let outcome = run_ablation(
        &AblationOptions {
            config_path: config_path.to_path_buf(),
            preset,
            output_dir,
            device: device.device().map_err(|e| e.to_string())?,
            jobs,
            threads,
            progress: if jobs > 1 {
                ProgressOutput::Shared(indicatif::MultiProgress::new())
            } else {
                ProgressOutput::Terminal
            },
        },
        registry,
    )
    .map_err(|e| e.to_string())?;
    let table = std::fs::read_to_string(&outcome.results_md)
        .map_err(|e| format!("{}: {e}", outcome.results_md.display()))?;
    println!("{table}");
    println!(
        "written: {} and {} ({:.1} min)",
        outcome.results_md.display(),
        outcome.results_json.display(),
        outcome.wall_seconds / 60.0
    );
    Ok(())
}
