//! `vlia export`: a checkpoint rewritten for use instead of for resuming its training.

use std::path::{Path, PathBuf};

use burn::module::Module;

use crate::RunSetup;
use crate::checkpoint;
use crate::error::{Result, RunError};
use crate::trained_policy::eval_weights;
use vlia_core::data_config::NormStatsChoice;

/// What an export does to the checkpoint; at least one is asked for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExportOptions {
    /// Merge the LoRA adapters into their weights (Burn's `materialize`): the same model
    /// as one without adapters, under the config minus `[train.lora]`.
    pub merge_lora: bool,
    /// Keep only the weights the policy acts with (the EMA copy when the run kept one and
    /// `eval.use_ema`), without the training copy or the optimiser state: for publishing.
    /// The config then says the file holds one copy (`train.ema_decay` unset), and forgets
    /// this machine's paths: `run.output_dir` goes back to its default (an evaluation
    /// anywhere writes under `runs/<name>/`) and the starting weights (`train.init_from`,
    /// `init_vlm_from`, `init_pi0_from`) and the statistics' origin (`data.norm_stats`
    /// back to `recompute`) are dropped, since the file holds the weights and statistics.
    pub eval_weights: bool,
}

impl ExportOptions {
    /// The one check of what was asked, before anything is read.
    pub fn check(&self) -> Result<()> {
        if !self.merge_lora && !self.eval_weights {
            return Err(RunError::Invalid(
                "say what to export: --merge-lora (merge a LoRA checkpoint's adapters into its weights), --eval-weights (keep only the weights the policy acts with), or both".into(),
            ));
        }
        Ok(())
    }
}

/// Rewrites `checkpoint` into `out` as `options` ask, with its config written beside it
/// (`<out>.toml`, returned) for `vlia eval` and `vlia serve`. The optimiser state is left
/// out: an exported checkpoint starts a new training (`train.init_from`, which then starts
/// from the exported weights), it does not resume the old one.
pub fn export(
    checkpoint: &Path,
    out: &Path,
    options: ExportOptions,
    registry: &vlia_core::Registry,
    device: &burn::prelude::Device,
) -> Result<PathBuf> {
    options.check()?;
    let mut meta = checkpoint::read_meta(checkpoint)?;
    let lora = meta.config.train.lora.is_some();
    if options.merge_lora && !lora {
        return Err(RunError::file(
            checkpoint,
            "this checkpoint was trained without [train.lora]: it has no adapters to merge",
        ));
    }
    if options.eval_weights && lora && !options.merge_lora {
        // A config without its starting weights could not rebuild the adapters' base.
        return Err(RunError::file(
            checkpoint,
            "this checkpoint has LoRA adapters: add --merge-lora, so that the exported weights are a plain model",
        ));
    }
    let setup = RunSetup::new(&meta.config, registry)?;
    let loaded = checkpoint::load_for(checkpoint, &setup, device)?;
    let (mut model, mut ema) = (loaded.model, loaded.ema);
    if options.merge_lora {
        meta.config.train.lora = None;
        model = model.valid().materialize();
        ema = ema.map(|e| e.valid().materialize());
    }
    if options.eval_weights {
        model = eval_weights(meta.config.eval.use_ema, model, ema.take());
        let train = &mut meta.config.train;
        train.ema_decay = None;
        train.init_from = None;
        train.init_vlm_from = None;
        train.init_pi0_from = None;
        meta.config.data.norm_stats = NormStatsChoice::Recompute;
        meta.config.run.output_dir = crate::config::default_output_dir();
    }
    checkpoint::save(out, &meta, &model, ema.as_ref(), None)?;
    let config_path = out.with_extension("toml");
    let toml = toml::to_string(&meta.config)
        .map_err(|e| RunError::Invalid(format!("cannot write the exported config: {e}")))?;
    vlia_core::io::atomic_write(&config_path, toml.as_bytes())?;
    Ok(config_path)
}
