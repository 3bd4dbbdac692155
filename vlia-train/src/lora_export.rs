//! `vlia export --merge-lora`: a LoRA-trained checkpoint rewritten with its adapters merged.

use std::path::{Path, PathBuf};

use burn::module::Module;

use crate::RunSetup;
use crate::checkpoint;
use crate::error::{Result, RunError};

/// A checkpoint trained with `[train.lora]`, rewritten with the adapters merged into
/// their weights (Burn's `materialize`): the same model as one without adapters, under
/// the same config minus `[train.lora]`, which is also written beside it (`<out>.toml`)
/// for `vlia eval` and `vlia serve`. The optimiser state is left out: merged weights
/// start a new training, they do not resume the old one.
pub fn export_merged(
    checkpoint: &Path,
    out: &Path,
    registry: &vlia_core::Registry,
    device: &burn::prelude::Device,
) -> Result<PathBuf> {
    let meta = checkpoint::read_meta(checkpoint)?;
    if meta.config.train.lora.is_none() {
        return Err(RunError::file(
            checkpoint,
            "this checkpoint was trained without [train.lora]: it has no adapters to merge",
        ));
    }
    let setup = RunSetup::new(&meta.config, registry)?;
    let loaded = checkpoint::load_for(checkpoint, &setup, device)?;
    let mut merged_meta = meta;
    merged_meta.config.train.lora = None;
    let model = loaded.model.valid().materialize();
    let ema = loaded.ema.map(|e| e.valid().materialize());
    checkpoint::save(out, &merged_meta, &model, ema.as_ref(), None)?;
    let config_path = out.with_extension("toml");
    let toml = toml::to_string(&merged_meta.config)
        .map_err(|e| RunError::Invalid(format!("cannot write the merged config: {e}")))?;
    vlia_core::io::atomic_write(&config_path, toml.as_bytes())?;
    Ok(config_path)
}
