//! `vlia export --merge-lora`: a LoRA-trained checkpoint with its adapters merged.

use std::path::Path;

use vlia_core::{DeviceChoice, Registry};
use vlia_train::lora_export::export_merged;

pub fn run(
    registry: &Registry,
    checkpoint: &Path,
    out: &Path,
    merge_lora: bool,
    device: DeviceChoice,
) -> Result<(), String> {
    if !merge_lora {
        return Err(
            "say what to export: --merge-lora (merge a LoRA checkpoint's adapters into its weights) is the one export there is".into(),
        );
    }
    if out == checkpoint {
        return Err(format!(
            "--out is the checkpoint itself ({}): write the merged weights to another file",
            out.display()
        ));
    }
    let device = device.device().map_err(|e| e.to_string())?;
    let config = export_merged(checkpoint, out, registry, &device).map_err(|e| e.to_string())?;
    println!(
        "merged weights written to {}, their config to {}",
        out.display(),
        config.display()
    );
    Ok(())
}
