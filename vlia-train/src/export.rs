//! `vlia export`: a checkpoint rewritten for use instead of for resuming its training.

use std::path::{Path, PathBuf};

use burn::module::Module;

use crate::RunSetup;
use crate::checkpoint;
use crate::error::{Result, RunError};
use crate::trained_policy::eval_weights;

/// What an export does to the checkpoint; at least one is asked for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExportOptions {
    /// Merge the LoRA adapters into their weights (Burn's `materialize`): the same model
    /// as one without adapters, under the config minus `[train.lora]`.
    pub merge_lora: bool,
    /// Keep only the weights the policy acts with (the EMA copy when the run kept one and
    /// `eval.use_ema`): half a finished run's checkpoint, for publishing. The config then
    /// says the file holds no EMA copy (`train.ema_decay` unset) and forgets where the run
    /// lived (`run.output_dir` back to its default), so an evaluation anywhere writes
    /// under `runs/<name>/`.
    pub eval_weights: bool,
}

/// Rewrites `checkpoint` into `out` as `options` ask, with its config written beside it
/// (`<out>.toml`, returned) for `vlia eval` and `vlia serve`. The optimiser state is left
/// out: an exported checkpoint starts a new training (`train.init_from`), it does not
/// resume the old one.
pub fn export(
    checkpoint: &Path,
    out: &Path,
    options: ExportOptions,
    registry: &vlia_core::Registry,
    device: &burn::prelude::Device,
) -> Result<PathBuf> {
    if !options.merge_lora && !options.eval_weights {
        return Err(RunError::Invalid(
            "nothing to export: ask to merge the LoRA adapters, to keep the eval weights only, or both".into(),
        ));
    }
    let mut meta = checkpoint::read_meta(checkpoint)?;
    if options.merge_lora && meta.config.train.lora.is_none() {
        return Err(RunError::file(
            checkpoint,
            "this checkpoint was trained without [train.lora]: it has no adapters to merge",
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
        meta.config.train.ema_decay = None;
        meta.config.run.output_dir = crate::config::default_output_dir();
    }
    checkpoint::save(out, &meta, &model, ema.as_ref(), None)?;
    let config_path = out.with_extension("toml");
    let toml = toml::to_string(&meta.config)
        .map_err(|e| RunError::Invalid(format!("cannot write the exported config: {e}")))?;
    vlia_core::io::atomic_write(&config_path, toml.as_bytes())?;
    Ok(config_path)
}
