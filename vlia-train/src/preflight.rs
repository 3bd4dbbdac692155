//! The checks a training run passes before anything is allocated, generated or started:
//! the datasets it names (opened and checked against the model), its starting weights
//! (headers read, sizes compared), the statistics it takes as given, and the memory one
//! step needs against the machine's. `vlia check-config` and `vlia train` run the same
//! function, so a config that checks is one that starts.

use std::path::Path;

use sysinfo::{MemoryRefreshKind, RefreshKind, System};
use vlia_heads::memory_estimate::training_step_bytes;

use crate::error::{Result, RunError};
use crate::phase::largest_batch_size;
use crate::progress::ProgressOutput;
use crate::run_setup::{GivenStats, OpenedDatasets, RunSetup};

/// What the checks found, for the run to go on with and for `check-config` to show.
pub struct Preflight {
    /// The `[data.sources]` datasets, opened.
    pub datasets: OpenedDatasets,
    /// The statistics taken as given (`data.norm_stats`).
    pub given_stats: GivenStats,
    /// The model's parameter values.
    pub parameters: usize,
    /// Estimated peak bytes of one training step at the largest batch.
    pub step_bytes: f64,
    /// The machine's memory in bytes (0 where it cannot be read).
    pub machine_bytes: f64,
}

impl Preflight {
    /// One line per finding, as `check-config` prints them.
    pub fn summary(&self) -> Vec<String> {
        let gib = |b: f64| b / (1u64 << 30) as f64;
        let mut lines: Vec<String> = self
            .datasets
            .iter()
            .map(|(role, source)| {
                format!(
                    "data.sources.{}: {}, {} frames",
                    role.as_str(),
                    source.describe(),
                    source.episode_lengths().iter().sum::<usize>()
                )
            })
            .collect();
        lines.push(format!(
            "model: {:.1} M parameters; one training step needs about {:.2} GiB{}",
            self.parameters as f64 / 1e6,
            gib(self.step_bytes),
            if self.machine_bytes > 0.0 {
                format!(" of this machine's {:.1} GiB", gib(self.machine_bytes))
            } else {
                String::new()
            }
        ));
        lines
    }
}

/// Runs every check of a training run of `setup`; see the module docs. A run that
/// `resumes` continues from its own checkpoint, so its starting weights and given
/// statistics are not read again.
pub fn preflight(setup: &RunSetup, resumes: bool, progress: &ProgressOutput) -> Result<Preflight> {
    let given_stats = if resumes {
        GivenStats::None
    } else {
        check_starting_point(setup)?;
        setup.given_stats()?
    };
    let parameters = setup.parameter_count()?;
    let (step_bytes, machine_bytes) = check_step_fits(setup, parameters)?;
    let datasets = setup.open_datasets(progress)?;
    Ok(Preflight {
        datasets,
        given_stats,
        parameters,
        step_bytes,
        machine_bytes,
    })
}

/// `train.init_from`, `init_vlm_from` or `init_pi0_from`: there, readable, and (for the
/// VLM) of the model's sizes; only headers are read.
fn check_starting_point(setup: &RunSetup) -> Result<()> {
    let train = &setup.config.train;
    let missing = |key: &str, path: &Path| {
        RunError::Invalid(format!(
            "train.{key} = \"{}\": no such file or folder",
            path.display()
        ))
    };
    if let Some(path) = &train.init_from {
        if !path.exists() {
            return Err(missing("init_from", path));
        }
        crate::checkpoint::read_meta(path)?;
    }
    if let Some(dir) = &train.init_vlm_from {
        if !dir.exists() {
            return Err(missing("init_vlm_from", dir));
        }
        vlia_backbones::hf_import::open_hf_paligemma_for(&setup.model_config.vlm, dir)
            .map_err(|e| RunError::Invalid(format!("train.init_vlm_from: {e}")))?;
    }
    if let Some(path) = &train.init_pi0_from {
        if !path.exists() {
            return Err(missing("init_pi0_from", path));
        }
        vlia_heads::pi0_import::open_pi0(path)
            .map_err(|e| RunError::Invalid(format!("train.init_pi0_from: {e}")))?;
    }
    Ok(())
}

/// Refuses a batch whose estimated step memory exceeds the machine's memory, before any
/// work: running out mid-step aborts the process without a checkpoint. Returns (the
/// estimate, the machine's memory), in bytes.
fn check_step_fits(setup: &RunSetup, parameters: usize) -> Result<(f64, f64)> {
    let system = System::new_with_specifics(
        RefreshKind::nothing().with_memory(MemoryRefreshKind::nothing().with_ram()),
    );
    let total = system.total_memory() as f64;
    let batch = largest_batch_size(&setup.config.train);
    let needed = training_step_bytes(&setup.model_config, batch, parameters);
    // Unknown machine memory (0): nothing to compare with.
    if total == 0.0 || needed <= total {
        return Ok((needed, total));
    }
    let fixed = training_step_bytes(&setup.model_config, 0, parameters);
    let per_sample = training_step_bytes(&setup.model_config, 1, parameters) - fixed;
    let fits = ((total - fixed) / per_sample).floor().max(0.0) as usize;
    let gib = |b: f64| b / (1u64 << 30) as f64;
    Err(RunError::Invalid(format!(
        "train.batch_size: a batch of {batch} (train.batch_size or train.grounding_batch_size) needs about {:.1} GiB per training step (estimated from the model's sizes), but this machine has {:.1} GiB: use a batch of at most {fits}",
        gib(needed),
        gib(total)
    )))
}
